//! `codewheel read`: flags -> pipeline configuration and sinks -> the
//! library's reading loop ([`codewheel::read::run`]) -> the summary.

use super::numbers::{number, FPS, STALL_TIMEOUT_S, TILT_SIGMA_DEG};
use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::analysis::compare::WheelScore;
use codewheel::camera::Camera;
use codewheel::fiducial::{DetectorKind, Floor, MinContrast, PoseMethod};
use codewheel::output::annotate::AnnotatedOutput;
use codewheel::output::csv::CsvWriter;
use codewheel::output::foxglove::FoxgloveServer;
use codewheel::output::lock::OutputLock;
use codewheel::output::mcap::McapRecorder;
use codewheel::output::ros2::Ros2Sink;
use codewheel::output::udp::UdpSender;
use codewheel::output::video::is_video;
use codewheel::output::{FrameReadings, JsonLinesWriter, Sink, SinkFrame};
use codewheel::pipeline::motion::Exposure;
use codewheel::pipeline::{Pipeline, PipelineConfig, ReaderOptions, DEFAULT_SAMPLES_PER_BIT};
use codewheel::read::{Placement, Progress, ReadOptions};
use codewheel::rig::Rig;
use codewheel::source::clock::{parse_start_time, StartOrigin, Timebase};
use codewheel::source::live::{LiveOptions, LiveReport, Reconnect};
use codewheel::source::{DeviceRequest, Frame, Input, Prefetch, Source};
use codewheel::world::CameraPose;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Frames of a file decoded ahead of the pipeline.
const PREFETCH_FRAMES: usize = 4;

#[derive(Args, Debug)]
pub struct ReadArgs {
    /// Image file, directory or glob of images, video file, /dev/videoN,
    /// stream URL (rtsp://, http://, udp://, tcp://...) or gst:PIPELINE.
    /// Without it: the committed demo (fixtures/demo), compared with its truth.
    #[arg(long_help = input_help(false))]
    input: Option<String>,
    /// Rig file (default with no INPUT: fixtures/demo/rig.json).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Camera calibration (default with no INPUT: calib/sim-640x480.yaml).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Readings as JSON Lines (one line per frame, flushed as it is read); stdout without it.
    /// Each output file is locked for the run: a second run on it is refused.
    /// Ctrl-C or SIGTERM stops after the current frame with every output finished (exit 130/143).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Readings as CSV too (a row per wheel and frame).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Annotated output: a video (.mp4: H.264; .mkv: stays readable if the
    /// run is killed; .avi: Motion JPEG) or a directory of PNG frames.
    #[arg(long)]
    annotate: Option<PathBuf>,
    /// Tag detector: apriltag (native AprilTag 3) or aruco (OpenCV).
    #[arg(long, default_value = "apriltag")]
    detector: String,
    /// Least tag contrast (grey levels) the apriltag detector looks for:
    /// `auto` is a quarter of each frame's range, and a whole-frame search
    /// that misses a rig tag looks again at AprilTag's own floor of 5; a
    /// number fixes it.
    #[arg(long, default_value = "auto")]
    min_contrast: String,
    /// Samples per bit p.
    #[arg(long, default_value_t = DEFAULT_SAMPLES_PER_BIT)]
    samples_per_bit: usize,
    /// Wheel reader: motion (track with each sample's smear over the
    /// exposure modelled from the robot's and the wheel's motion; the
    /// default for a video file or a device), track (blur filtered over the
    /// frames), blur (every single-frame improvement; the default for
    /// images, which need not follow one another), long, wide, ncc, robust,
    /// or paper (the paper's decoder); see `codewheel evaluate`.
    #[arg(long)]
    reader: Option<String>,
    /// Tag pose: floor (the default: the whole tag aligned to the image,
    /// its tilt held softly to the floor once the floor is known),
    /// photometric (the alignment without the floor), junctions (the
    /// corners and the tag's cross junctions), corners (IPPE on the four
    /// corners), or apriltag (AprilTag's own estimate_tag_pose).
    #[arg(long, default_value = "floor")]
    pose: String,
    /// The floor for --pose floor: `auto` (estimated from the tags' own
    /// confident poses) or the floor's up direction in the camera frame,
    /// X,Y,Z (0,0,-1 for a camera looking straight down).
    #[arg(long, default_value = "auto", value_name = "auto|X,Y,Z")]
    floor: String,
    /// How far the tags tilt about the floor's normal (robot wobble), degrees.
    #[arg(long, default_value_t = codewheel::fiducial::DEFAULT_TILT_SIGMA_DEG, value_parser = number(TILT_SIGMA_DEG))]
    tilt_sigma: f64,
    /// The camera's exposure for the motion reader, milliseconds, or `auto`
    /// (found from the first frames in which the wheels move: the exposure
    /// whose smeared code fits the samples best).
    #[arg(long, default_value = "auto", value_name = "auto|MS")]
    exposure: String,
    /// Frames per second of an image sequence (for time stamps).
    #[arg(long, default_value_t = 30.0, value_parser = number(FPS))]
    fps: f64,
    /// Stop after this many frames.
    #[arg(long)]
    max_frames: Option<u64>,
    /// Worker threads for the robots of a frame (0: one per core). Each
    /// robot's tag search, pose and wheels run as a job of their own; the
    /// readings are the same for any number of threads.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// V4L2: requested frame width (a warning says when the device gives another).
    #[arg(long)]
    width: Option<u32>,
    /// V4L2: requested frame height.
    #[arg(long)]
    height: Option<u32>,
    /// V4L2: requested frame rate.
    #[arg(long, value_parser = number(FPS))]
    device_fps: Option<f64>,
    /// Live sources: how long to keep trying to open a source that cannot be
    /// opened or was lost (ended, stalled), before the run ends: seconds,
    /// `off` (a lost source ends the run) or `forever`. Attempts back off
    /// from 0.1 s to 1 s apart; the readings before are kept, and the first
    /// frame after the gap says how long it was (gap_before_s).
    #[arg(long, default_value = "10", value_name = "SECONDS|off|forever")]
    reconnect: String,
    /// Live sources: seconds without a frame after which a stream counts as
    /// stalled (FFmpeg's open and read timeouts) and is reopened.
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS", value_parser = number(STALL_TIMEOUT_S))]
    stall_timeout: f64,
    /// Testing: sleep this long on every frame, to read slower than the camera.
    #[arg(long, hide = true, value_name = "MS")]
    slow_down_ms: Option<u64>,
    /// Truth to compare with at the end (the demo's by default with no INPUT).
    #[arg(long)]
    truth: Option<PathBuf>,
    /// An MCAP recording too (ROS 2 JointState, PoseStamped per robot, the
    /// readings as JSON, and with --annotate the annotated frames as JPEG).
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// Also send each frame's readings line as one UDP datagram to HOST:PORT.
    #[arg(long, value_name = "HOST:PORT")]
    udp: Option<String>,
    /// The wall-clock time of a file's time 0, for the MCAP recording's log
    /// times and ROS stamps: RFC 3339 (2024-05-01T12:00:00Z,
    /// 2024-05-01T14:00:00.5+02:00) or Unix seconds (1714564800.5).
    /// Default: the video's creation time from its container (MP4/MOV,
    /// Matroska/WebM), else 0 (1970-01-01). A device is stamped with the
    /// wall clock.
    #[arg(long, value_name = "RFC3339|UNIX_S")]
    start_time: Option<String>,
    /// Serve the topics of --mcap live to Foxglove on HOST:PORT (WebSocket;
    /// in Foxglove: Open connection, ws://HOST:PORT; port 0 takes a free
    /// port, printed). A slow client loses its oldest messages, never slows
    /// the reading.
    #[arg(long, value_name = "HOST:PORT")]
    foxglove: Option<String>,
    /// With --foxglove: wait for a client to subscribe before reading the
    /// first frame.
    #[arg(long, requires = "foxglove")]
    foxglove_wait: bool,
    /// One of several cameras: its name, in every readings line (`camera`,
    /// with the frame's wall-clock `stamp_s`), the ROS 2 camera frame and the
    /// transforms (`NAME/ROBOT`), so that an arena's cameras share topics
    /// and `codewheel fuse` tells them apart. Default with --camera-pose:
    /// the pose file's camera_name.
    #[arg(long, value_name = "NAME")]
    camera_name: Option<String>,
    /// The camera's pose in the world (`codewheel world locate`): each
    /// robot's pose in the world too (`position`, `rotation` in the
    /// readings; /tf world -> camera -> robot and /codewheel/world/ROBOT
    /// over ROS 2).
    #[arg(long, value_name = "FILE")]
    camera_pose: Option<PathBuf>,
    #[command(flatten)]
    ros2: super::ros2::Ros2Args,
}

/// A file of the source tree (the committed demo, fixtures, calibrations):
/// from the working directory, else beside the binary's sources.
pub fn tree_path(rel: &str) -> PathBuf {
    let here = PathBuf::from(rel);
    if here.exists() {
        here
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
    }
}

pub fn run(a: ReadArgs) -> Result<()> {
    if a.max_frames == Some(0) {
        bail!("--max-frames 0 would read nothing: give at least 1, or leave it out to read every frame");
    }
    let demo = a.input.is_none();
    let input_spec = a.input.clone().unwrap_or_else(|| tree_path("fixtures/demo/demo.mp4").to_string_lossy().into_owned());
    let rig_path = match (&a.rig, demo) {
        (Some(r), _) => r.clone(),
        (None, true) => tree_path("fixtures/demo/rig.json"),
        (None, false) => bail!("--rig is needed with an INPUT"),
    };
    let calib_path = match (&a.calib, demo) {
        (Some(c), _) => c.clone(),
        (None, true) => tree_path("calib/sim-640x480.yaml"),
        (None, false) => bail!("--calib is needed with an INPUT"),
    };
    let truth_path = a.truth.clone().or_else(|| demo.then(|| tree_path("fixtures/demo/truth.jsonl")));
    let camera = Camera::load(&calib_path)?;
    for w in camera.warnings() {
        eprintln!("warning: {}: {w}", calib_path.display());
    }
    let rig = Rig::load(&rig_path)?;
    let input = Input::resolve(&input_spec)?;
    let live = input.live().is_some();
    let start_time = a.start_time.as_deref().map(parse_start_time).transpose().map_err(|e| anyhow::anyhow!("--start-time {e}"))?;
    if live && start_time.is_some() {
        bail!("--start-time is for files: a live source's frames are stamped with the wall clock when they were taken");
    }
    if matches!(input, Input::Stream(_) | Input::Pipeline(_)) && (a.width.is_some() || a.height.is_some() || a.device_fps.is_some()) {
        bail!("--width, --height and --device-fps ask a V4L2 device; {input_spec} sends the size and rate its camera or pipeline makes");
    }
    let reconnect = a.reconnect.parse::<Reconnect>()?;
    let camera_pose =
        a.camera_pose.as_ref().map(|p| CameraPose::load(p).and_then(|pose| pose.check_camera(&camera, p).map(|()| pose))).transpose()?;
    let placement = match (&a.camera_name, &camera_pose) {
        (Some(n), _) if codewheel::ros2::names::validate_node_name(n).is_err() => {
            bail!("--camera-name {n:?}: letters, digits and _, not starting with a digit (it names ROS 2 frames)")
        }
        (Some(n), pose) => Some((n.clone(), pose.as_ref().map(|p| p.world_from_camera))),
        (None, Some(pose)) => Some((pose.camera_name.clone(), Some(pose.world_from_camera))),
        (None, None) => None,
    };
    // The node's names and endpoints are checked before any frame is read.
    let ros2 = a.ros2.options(placement.as_ref().map_or(camera.name.as_str(), |p| p.0.as_str()), a.annotate.is_some())?.map(|mut o| {
        if let Some((name, wfc)) = &placement {
            o.placement = Some((name.clone(), *wfc));
        }
        o
    });
    // Frames of a video or a stream follow one another; images need not.
    let reader_name = a.reader.clone().unwrap_or_else(|| if matches!(input, Input::Images(_)) { "blur" } else { "motion" }.to_string());
    let mut reader = ReaderOptions::parse(&reader_name).context("--reader")?;
    reader.window.per_bit = a.samples_per_bit;
    let mut config = PipelineConfig {
        detector: a.detector.parse::<DetectorKind>()?,
        reader,
        pose: a.pose.parse::<PoseMethod>().context("--pose")?,
        floor: parse_floor(&a.floor)?,
        tilt_sigma_deg: a.tilt_sigma,
        exposure: a.exposure.parse::<Exposure>().context("--exposure")?,
        threads: a.threads,
        ..PipelineConfig::default()
    };
    let min_contrast = a.min_contrast.parse::<MinContrast>().context("--min-contrast")?;
    config.apriltag.min_contrast = min_contrast;
    config.apriltag_roi.min_contrast = min_contrast;
    let input_files = super::input_files(&input_spec);
    let inputs: Vec<&Path> = input_files
        .iter()
        .map(PathBuf::as_path)
        .chain([Some(rig_path.as_path()), Some(calib_path.as_path()), truth_path.as_deref()].into_iter().flatten())
        .collect();
    let outputs: Vec<&Path> = [&a.out, &a.csv, &a.mcap, &a.annotate].into_iter().flatten().map(PathBuf::as_path).collect();
    super::refuse_overwrite(&inputs, &outputs)?;
    // The truth is read and checked before the first frame, not after the run.
    let truth = truth_path.as_deref().map(super::compare::load_truth).transpose()?;
    // Frames are decoded on a thread of their own while the pipeline reads
    // the one before; a live source's thread keeps only the newest frame.
    let options = LiveOptions {
        device: DeviceRequest { width: a.width, height: a.height, fps: a.device_fps },
        reconnect,
        stall_timeout: std::time::Duration::from_secs_f64(a.stall_timeout),
    };
    // A live source's frames flow from its opening on: the pipeline is
    // made first. A file is opened (FFmpeg loaded, the stream probed) and
    // its first frames decoded while the pipeline is made (the rig's
    // codebooks, AprilTag's tables).
    let (w, h) = (camera.width, camera.height);
    let (mut pipe, live_counts, source_timebase, stated_frames, source_fps, frames): (_, _, _, _, _, Box<dyn Iterator<Item = Frame>>) =
        if live {
            let pipe = Pipeline::new(camera, rig, config)?;
            let source = Source::open_with(&input, a.fps, options)?;
            (pipe, source.live_counts(), source.timebase(), source.len_hint(), source.fps(), Box::new(source))
        } else {
            let (pipe, ahead) = std::thread::scope(|s| {
                let opening = s.spawn(|| Source::open_with(&input, a.fps, options).map(|source| source.prefetch(PREFETCH_FRAMES)));
                let pipe = Pipeline::new(camera, rig, config);
                let ahead = opening.join().map_err(|_| anyhow::anyhow!("{input_spec}: the thread opening it panicked"))?;
                match pipe {
                    Ok(pipe) => anyhow::Ok((pipe, ahead?)),
                    // The settings' error now, not after the frames being decoded.
                    Err(e) => {
                        ahead.map(Prefetch::abandon).ok();
                        Err(e.into())
                    }
                }
            })?;
            (pipe, None, ahead.timebase(), ahead.len_hint(), ahead.fps(), Box::new(ahead))
        };
    let timebase = start_time.map_or_else(|| source_timebase, |ns| Timebase::new(ns, StartOrigin::Given));
    if placement.is_some() {
        // One camera of several: robots come in from the neighbouring views.
        pipe.set_unseen_scan_every(codewheel::fiducial::tracker::ARENA_UNSEEN_SCAN_EVERY);
    }
    let mut collected = Collect::default();
    // Each output locked before anything truncates it: a second run on the
    // same file is refused (held until the run ends). An annotated folder is
    // locked as a folder; a bad --annotate name is left to its own error.
    let _locks = outputs
        .iter()
        .filter(|p| !(Some(**p) == a.annotate.as_deref() && !is_video(p) && p.extension().is_some()))
        .map(|p| OutputLock::acquire(p, Some(*p) == a.annotate.as_deref() && !is_video(p)))
        .collect::<codewheel::Result<Vec<_>>>()?;
    let mut sinks: Vec<Box<dyn Sink + '_>> = Vec::new();
    if let Some(t) = &a.annotate {
        sinks.push(Box::new(AnnotatedOutput::create(t, source_fps, w, h).context("--annotate")?));
    }
    match &a.out {
        Some(p) => sinks.push(Box::new(JsonLinesWriter::create(p)?)),
        // The demo without --out prints only its summary.
        None if demo => {}
        None => sinks.push(Box::new(JsonLinesWriter::stdout())),
    }
    if let Some(p) = &a.csv {
        sinks.push(Box::new(if live { CsvWriter::create_live(p)? } else { CsvWriter::create(p)? }));
    }
    if let Some(p) = &a.mcap {
        sinks.push(Box::new(McapRecorder::create(p, a.annotate.is_some())?.with_timebase(timebase)));
    }
    if let Some(addr) = &a.udp {
        sinks.push(Box::new(UdpSender::new(addr).context("--udp")?));
    }
    if truth_path.is_some() {
        sinks.push(Box::new(&mut collected));
    }
    codewheel::interrupt::install().context("cannot install the SIGINT and SIGTERM handlers")?;
    if let Some(addr) = &a.foxglove {
        let robots: Vec<&str> = pipe.rig().robots.iter().map(|r| r.name.as_str()).collect();
        let server = FoxgloveServer::start(addr, &robots).context("--foxglove")?.with_timebase(timebase);
        eprintln!("Foxglove: serving {} (in Foxglove: Open connection)", server.url());
        if a.foxglove_wait {
            eprintln!("waiting for a Foxglove client to subscribe");
            server.wait_for_client();
        }
        // Its images are drawn with the sample points when a client watches them.
        pipe.keep_windows(true);
        sinks.push(Box::new(server));
    }
    if let Some(options) = ros2 {
        let robots: Vec<String> = pipe.rig().robots.iter().map(|r| r.name.clone()).collect();
        let mut node = Ros2Sink::start(options, &robots).context("--ros2")?;
        node.set_timebase(timebase);
        eprintln!("{} (ros2 topic list: /codewheel/joint_states, /codewheel/tags/..., /tf, /codewheel/readings)", node.description());
        sinks.push(Box::new(node));
    }
    if let Some(ms) = a.slow_down_ms {
        sinks.insert(0, Box::new(SlowDown(std::time::Duration::from_millis(ms))));
    }
    let mut progress = Bar::new(if a.out.is_some() && !live { Some(stated_frames.unwrap_or(0)) } else { None });
    let placement = placement.map(|(camera, world_from_camera)| Placement { camera, world_from_camera, timebase });
    let summary = codewheel::read::run(frames, &mut pipe, &mut sinks, ReadOptions { max_frames: a.max_frames, placement }, &mut progress);
    progress.bar.finish_and_clear();
    drop(sinks);
    let summary = summary?;
    for note in &summary.notes {
        eprintln!("{note}");
    }
    if a.mcap.is_some() {
        eprintln!("MCAP {}", timebase.describe());
    }
    eprintln!(
        "{} frames in {:.2} s ({:.1} frames/s): wheels ok {}, low confidence {}, not visible {}; {} frames skipped",
        summary.frames,
        summary.elapsed.as_secs_f64(),
        summary.frames_per_second(),
        summary.ok,
        summary.low_confidence,
        summary.not_visible,
        summary.skipped
    );
    let floor = match (pipe.config().pose, pipe.floor_prior()) {
        (PoseMethod::Floor, Some(f)) => {
            let n = f.normal;
            let how = if matches!(pipe.config().floor, Floor::Auto) { "estimated" } else { "given" };
            format!(", floor {how} ({:.3}, {:.3}, {:.3})", n.x, n.y, n.z)
        }
        (PoseMethod::Floor, None) => ", floor not found (too few confident poses, or they disagree)".into(),
        _ => String::new(),
    };
    let exposure = match (pipe.config().reader.motion, pipe.config().exposure, pipe.exposure_s()) {
        (false, _, _) => String::new(),
        (true, Exposure::Given(_), Some(e)) => format!(", exposure {:.1} ms (given)", e * 1000.0),
        (true, _, Some(e)) => format!(", exposure {:.1} ms (found)", e * 1000.0),
        (true, _, None) => ", exposure not found (the wheels moved too little to tell)".into(),
    };
    eprintln!("reader {reader_name}, pose {}{floor}{exposure}", pipe.config().pose);
    if let Some(counts) = &live_counts {
        for line in live_summary(&counts.report(), &summary) {
            eprintln!("{line}");
        }
    }
    if !live {
        for note in
            [summary.missing_note(), summary.damaged_note(), summary.short_stream_note(stated_frames, a.max_frames)].into_iter().flatten()
        {
            eprintln!("warning: {note}");
        }
    }
    let unseen: Vec<_> =
        pipe.rig().robots.iter().filter(|r| summary.frames > summary.skipped && !progress.seen.contains(&r.tag_id)).collect();
    for r in unseen.iter().take(UNSEEN_LISTED) {
        eprintln!(
            "warning: robot {:?}: its tag {} was not seen in any of the {} frames (is the tag id in the rig right, is the tag in view?)",
            r.name, r.tag_id, summary.frames
        );
    }
    if unseen.len() > UNSEEN_LISTED {
        eprintln!("warning: and {} more robots whose tags were not seen", unseen.len() - UNSEEN_LISTED);
    }
    if let Some(sig) = summary.interrupted {
        return Err(super::Interrupted(sig).into());
    }
    if summary.frames == 0 {
        bail!("{input_spec}: no frames");
    }
    if summary.skipped == summary.frames {
        bail!("{input_spec}: no frame could be read");
    }
    if let (Some(tp), Some(truth)) = (truth_path, truth) {
        // Every truth frame the run was asked to read (--max-frames stops
        // early): a frame skipped or missing counts as not read, as in
        // `codewheel compare`.
        let stopped = a.max_frames.is_some_and(|m| summary.frames >= m);
        let asked = if stopped { summary.last_frame.unwrap_or(0) } else { u64::MAX };
        let truth: Vec<FrameReadings> = truth.into_iter().filter(|f| f.frame <= asked).collect();
        let scores = super::compare::score(&tp, &truth, &collected.0, |r, w| pipe.rig().bits_of(r, w), 1.0)?;
        print_scores(&scores, &tp);
    }
    Ok(())
}

/// The live part of the summary: frames taken and dropped, the latency,
/// each loss of the source and why it ended.
fn live_summary(report: &LiveReport, summary: &codewheel::read::Summary) -> Vec<String> {
    let seconds = summary.elapsed.as_secs_f64();
    let mut out = vec![format!(
        "live: {} frames taken from the source, {} read, {} dropped while the pipeline was busy ({:.1} a second, at most {} in one second)",
        report.taken,
        summary.frames,
        report.dropped,
        report.dropped_rate(seconds),
        report.max_dropped_in_a_second()
    )];
    if report.before_start > 0 {
        out.push(format!(
            "live: {} frames came before the first was asked for (the run starting), not counted as dropped",
            report.before_start
        ));
    }
    if let Some(l) = summary.latency.describe() {
        out.push(format!("latency from capture to readings line: {l} ({} frames)", summary.latency.count()));
    }
    for g in &report.gaps {
        let after = g.after_frame.map_or("before its first frame".to_string(), |f| format!("after frame {f} at {:.2} s", g.after_s));
        let resumed = match g.resumed_s {
            Some(t) => format!("frames again at {t:.2} s ({:.2} s later, {} attempts)", t - g.after_s, g.attempts),
            None => "no frame after it".to_string(),
        };
        out.push(format!("gap: source lost {after} ({}); {resumed}", g.why));
    }
    if let Some(why) = &report.ended {
        if summary.interrupted.is_none() {
            out.push(format!("the source ended: {why}"));
        }
    }
    out
}

/// The `--help` text of INPUT: how each input is recognised, and, when
/// `probe` is set, what this build can open here (which loads FFmpeg's and
/// GStreamer's libraries to find out: only a help request asks).
pub fn input_help(probe: bool) -> String {
    let opens = if probe {
        let (streams, cameras) = codewheel::source::live::backends();
        let none = |v: Vec<String>| if v.is_empty() { "nothing (see the error when one is opened)".to_string() } else { v.join(", ") };
        format!("\n         Here, this build opens streams and files with: {}; cameras with: {}.", none(streams), none(cameras))
    } else {
        String::new()
    };
    format!(
        "What to read, recognised in this order:
           /dev/videoN            a V4L2 device (FFmpeg's libavdevice)
           gst:PIPELINE           a GStreamer pipeline ending in appsink (GStreamer's libraries),
                                  e.g. 'gst:videotestsrc ! videoconvert ! appsink'
           SCHEME://...           a network stream for FFmpeg; schemes: {}
           a printf pattern       frame_%04d.png
           a glob or directory    images, sorted naturally
           a file                 a video (FFmpeg) or an image, by its extension
         Devices, streams and pipelines are live: the newest frame is read, dropped frames are counted,
         a lost source is reopened (--reconnect). Without INPUT: the committed demo, scored against its truth.{opens}",
        codewheel::source::live::STREAM_SCHEMES.join(", "),
    )
}

/// Sleeps on every frame (`--slow-down-ms`): a reader slower than its camera, for tests.
struct SlowDown(std::time::Duration);

impl Sink for SlowDown {
    fn write(&mut self, _frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> codewheel::Result<()> {
        std::thread::sleep(self.0);
        Ok(())
    }
}

/// Keeps every frame's readings (to score against a truth at the end).
#[derive(Default)]
struct Collect(Vec<FrameReadings>);

impl Sink for &mut Collect {
    fn write(&mut self, frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> codewheel::Result<()> {
        self.0.push(frame.readings.clone());
        Ok(())
    }
}

/// The progress bar of a file's frames (hidden for live input and stdout),
/// and the tags seen in the run.
struct Bar {
    bar: ProgressBar,
    seen: std::collections::HashSet<i32>,
}

impl Bar {
    fn new(len: Option<u64>) -> Self {
        let bar = match len {
            Some(n) => {
                let b = ProgressBar::new(n);
                b.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {per_sec}").unwrap_or(ProgressStyle::default_bar()));
                b
            }
            None => ProgressBar::hidden(),
        };
        Bar { bar, seen: Default::default() }
    }
}

impl Progress for Bar {
    fn frame(&mut self, readings: &FrameReadings) {
        self.seen.extend(readings.robots.iter().map(|r| r.tag_id));
        self.bar.inc(1);
    }
    fn warn(&mut self, message: &str) {
        self.bar.suspend(|| eprintln!("warning: {message}"));
    }
}

/// `--floor`: `auto` or X,Y,Z.
fn parse_floor(text: &str) -> Result<Floor> {
    if text == "auto" {
        return Ok(Floor::Auto);
    }
    let v: Vec<f64> = text.split(',').map(|p| p.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| {
        anyhow::anyhow!("--floor {text:?}: expected auto or the floor's up direction in the camera frame as X,Y,Z (e.g. 0,0,-1)")
    })?;
    match v[..] {
        [x, y, z] => Ok(Floor::Given(nalgebra::Vector3::new(x, y, z))),
        _ => bail!("--floor {text:?}: expected three numbers X,Y,Z"),
    }
}

/// Robots named one by one in the warning of tags never seen.
const UNSEEN_LISTED: usize = 5;

fn print_scores(scores: &[WheelScore], truth: &Path) {
    eprintln!("against {}:", truth.display());
    for s in scores {
        eprintln!(
            "  {:<16} {:>5} compared, {:>5} read, {:>6.2}% within one bit, median {:.3} bit ({:.2} deg), p95 {:.3} bit",
            s.name,
            s.compared,
            s.read,
            100.0 * s.fraction_correct,
            s.median_error_bits,
            s.median_error_deg,
            s.p95_error_bits
        );
    }
}
