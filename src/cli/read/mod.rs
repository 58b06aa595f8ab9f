//! `codewheel read`: the flags checked into a plan ([`plan`]), the
//! pipeline made and the source opened ([`open`]), the sinks made
//! ([`sinks`]), the library's reading loop ([`codewheel::read::run`]) and
//! the summary ([`summary`]).

mod open;
mod plan;
mod sinks;
mod summary;

use super::numbers::{number, FPS, STALL_TIMEOUT_S, TILT_SIGMA_DEG};
use anyhow::{Context, Result};
use clap::Args;
use codewheel::output::memory::Collected;
use codewheel::pipeline::DEFAULT_SAMPLES_PER_BIT;
use codewheel::read::{Placement, ReadOptions};
use open::Opened;
use plan::ReadPlan;
use sinks::Sinks;
use std::path::{Path, PathBuf};
use summary::Bar;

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
    /// Readings as JSON Lines (one line per frame, flushed as it is written: a video's
    /// up to --lookback frames after it is read, a live source's at once); stdout without it.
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
    /// Tag detector.
    #[arg(long, default_value = "apriltag", help = format!("Tag detector: {}", codewheel::fiducial::DetectorKind::help()))]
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
    /// Frames of a video held before they are written (default 60, 2 s at
    /// 30 frames/s; at most 128 MB of them, so 16 at 4K; 0: none, else at
    /// least 3): a robot found after frames it was missing in (its tag
    /// under a cable at the start, say) is followed back through them, and
    /// its readings there are added. The frames read before are written
    /// unchanged, up to this many frames late. For the readers that follow
    /// frames (motion, track): not for images read one by one with the
    /// blur reader, nor for live sources, whose frames are written as they
    /// are read.
    #[arg(long, value_name = "FRAMES")]
    lookback: Option<usize>,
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

/// Runs `read`: the flags checked into a plan, the pipeline made and the
/// source opened, the sinks opened, every frame read
/// ([`codewheel::read::run`]), the summary.
pub fn run(a: ReadArgs) -> Result<()> {
    let plan = ReadPlan::new(&a)?;
    let Opened { mut pipeline, frames, info } = open::open(&plan)?;
    codewheel::interrupt::install().context("cannot install the SIGINT and SIGTERM handlers")?;
    let mut collected = Collected::default();
    let Sinks { mut sinks, locks } = sinks::build(&plan, &info, &mut collected)?;
    let mut progress = Bar::new(if a.out.is_some() && !plan.live { Some(info.stated_frames.unwrap_or(0)) } else { None });
    let placement = plan.place.clone().map(|camera| Placement { camera, timebase: info.timebase });
    let lookback = if plan.live { 0 } else { a.lookback.unwrap_or(codewheel::pipeline::lookback::DEFAULT_LOOKBACK_FRAMES) };
    let options = ReadOptions { max_frames: a.max_frames, placement, lookback };
    let summary = codewheel::read::run(frames, &mut pipeline, &mut sinks, options, &mut progress);
    progress.bar.finish_and_clear();
    drop(sinks);
    drop(locks);
    summary::report(&plan, &pipeline, &info, &summary?, &progress, &collected.frames)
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
