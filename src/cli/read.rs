//! `codewheel read`, `detect` and `compare`: flags -> pipeline configuration
//! -> frames in, readings out (JSON Lines, CSV, annotated frames or video).

use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::camera::Camera;
use codewheel::analysis::compare::{compare, WheelScore};
use codewheel::fiducial::{tag_corner_points, ApriltagConfig, DetectorKind, MinContrast, TagDetector};
use codewheel::geometry::CameraFromTag;
use codewheel::output::{read_json_lines, FrameReadings, JsonLinesWriter, WheelStatus};
use codewheel::output::mcap::McapRecorder;
use codewheel::pipeline::{detect_with_pose, Pipeline, PipelineConfig, ReaderOptions, DEFAULT_SAMPLES_PER_BIT};
use codewheel::rig::Rig;
use codewheel::source::{DeviceRequest, Input, Source};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Point3;
use opencv::core::{Mat, Point, Scalar, Size};
use opencv::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Frames of a file decoded ahead of the pipeline.
const PREFETCH_FRAMES: usize = 4;

#[derive(Args, Debug)]
pub struct ReadArgs {
    /// Image file, directory or glob of images, video file, or /dev/videoN.
    /// Without it: the committed demo (fixtures/demo), compared with its truth.
    input: Option<String>,
    /// Rig file (default with no INPUT: fixtures/demo/rig.json).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Camera calibration (default with no INPUT: calib/sim-640x480.yaml).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Readings as JSON Lines (one line per frame, flushed as it is read); stdout without it.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Readings as CSV too (a row per wheel and frame).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Annotated output: a video (.mp4/.avi) or a directory of PNG frames.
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
    /// Wheel reader: blur (every single-frame improvement, the default),
    /// track (blur filtered over the frames of a video or live stream; not
    /// for unrelated images), long, wide, ncc, robust, or paper (the
    /// paper's decoder); see `codewheel evaluate`.
    #[arg(long, default_value = "blur")]
    reader: String,
    /// Frames per second of an image sequence (for time stamps).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Stop after this many frames.
    #[arg(long)]
    max_frames: Option<u64>,
    /// V4L2: requested frame width.
    #[arg(long)]
    width: Option<u32>,
    /// V4L2: requested frame height.
    #[arg(long)]
    height: Option<u32>,
    /// V4L2: requested frame rate.
    #[arg(long)]
    device_fps: Option<f64>,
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

struct Annotator {
    video: Option<opencv::videoio::VideoWriter>,
    dir: Option<PathBuf>,
    target: PathBuf,
}

impl Annotator {
    fn new(target: &Path, fps: f64, w: u32, h: u32) -> Result<Self> {
        let ext = target.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("mp4") | Some("avi") => {
                let fourcc = if ext.as_deref() == Some("mp4") { opencv::videoio::VideoWriter::fourcc('m', 'p', '4', 'v')? } else { opencv::videoio::VideoWriter::fourcc('M', 'J', 'P', 'G')? };
                let writer = opencv::videoio::VideoWriter::new(target, fourcc, fps, Size::new(w as i32, h as i32), true)?;
                if !writer.is_opened()? {
                    bail!("{}: OpenCV cannot open a video writer there", target.display());
                }
                Ok(Annotator { video: Some(writer), dir: None, target: target.into() })
            }
            Some(_) => bail!("{}: --annotate takes a .mp4/.avi video or a directory", target.display()),
            None => {
                std::fs::create_dir_all(target).with_context(|| format!("cannot create {}", target.display()))?;
                Ok(Annotator { video: None, dir: Some(target.into()), target: target.into() })
            }
        }
    }

    /// Draws and writes one annotated frame; returns it (BGR).
    fn draw(&mut self, image: &image::GrayImage, readings: &FrameReadings, pipe: &Pipeline) -> Result<Mat> {
        let grey = Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.as_raw())?;
        let mut img = Mat::default();
        opencv::imgproc::cvt_color(&grey, &mut img, opencv::imgproc::COLOR_GRAY2BGR, 0)?;
        let camera = pipe.camera();
        let pt = |p: &nalgebra::Point2<f64>| Point::new(p.x.round() as i32, p.y.round() as i32);
        for r in &readings.robots {
            let Some(robot) = pipe.rig().robot_by_tag(r.tag_id) else { continue };
            let pose = CameraFromTag::from_rvec_tvec(r.rvec, r.tvec);
            let s = robot.tag_size;
            let proj = |x: f64, y: f64, z: f64| camera.project(&pose.apply(&Point3::new(x, y, z)).coords);
            let corners: Vec<_> = tag_corner_points(s).iter().filter_map(|p| proj(p.x, p.y, p.z)).collect();
            for i in 0..corners.len() {
                opencv::imgproc::line(&mut img, pt(&corners[i]), pt(&corners[(i + 1) % corners.len()]), Scalar::new(0.0, 255.0, 0.0, 0.0), 1, opencv::imgproc::LINE_AA, 0)?;
            }
            if let Some(o) = proj(0.0, 0.0, 0.0) {
                for (axis, colour) in [((s, 0.0, 0.0), (0.0, 0.0, 255.0)), ((0.0, s, 0.0), (0.0, 255.0, 0.0)), ((0.0, 0.0, s), (255.0, 0.0, 0.0))] {
                    if let Some(e) = proj(axis.0, axis.1, axis.2) {
                        opencv::imgproc::line(&mut img, pt(&o), pt(&e), Scalar::new(colour.0, colour.1, colour.2, 0.0), 2, opencv::imgproc::LINE_AA, 0)?;
                    }
                }
            }
            for (i, w) in r.wheels.iter().enumerate() {
                let text = match w.angle_deg {
                    Some(a) => format!("{} {a:.1} deg {:?} {:.2}", w.name, w.status, w.confidence),
                    None => format!("{} not visible", w.name),
                };
                let anchor = corners.first().map(pt).unwrap_or(Point::new(5, 15));
                opencv::imgproc::put_text(&mut img, &text, Point::new(anchor.x, anchor.y - 8 - 14 * i as i32), opencv::imgproc::FONT_HERSHEY_SIMPLEX, 0.4, Scalar::new(0.0, 255.0, 255.0, 0.0), 1, opencv::imgproc::LINE_AA, false)?;
            }
        }
        for (_, _, window) in pipe.windows() {
            for (p, ok) in window.points.iter().zip(&window.valid) {
                if p.x.is_finite() && p.y.is_finite() {
                    let colour = if *ok { Scalar::new(0.0, 220.0, 255.0, 0.0) } else { Scalar::new(0.0, 0.0, 255.0, 0.0) };
                    opencv::imgproc::circle(&mut img, pt(p), 0, colour, -1, opencv::imgproc::LINE_8, 0)?;
                }
            }
        }
        if let Some(v) = self.video.as_mut() {
            v.write(&img)?;
        } else if let Some(dir) = &self.dir {
            let path = dir.join(format!("frame_{:06}.png", readings.frame));
            opencv::imgcodecs::imwrite(&path, &img, &opencv::core::Vector::new())?;
        }
        Ok(img)
    }

    fn finish(self) -> Result<PathBuf> {
        if let Some(mut v) = self.video {
            v.release()?;
        }
        Ok(self.target)
    }
}

fn csv_header(out: &mut impl Write) -> std::io::Result<()> {
    writeln!(out, "frame,time_s,robot,tag_id,wheel,status,angle_rad,angle_deg,confidence")
}

fn csv_rows(out: &mut impl Write, f: &FrameReadings) -> std::io::Result<()> {
    for r in &f.robots {
        for w in &r.wheels {
            let status = serde_json::to_value(w.status).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
            let a = |v: Option<f64>| v.map(|x| format!("{x:.6}")).unwrap_or_default();
            writeln!(out, "{},{:.6},{},{},{},{status},{},{},{:.4}", f.frame, f.time_s, r.name, r.tag_id, w.name, a(w.angle_rad), a(w.angle_deg), w.confidence)?;
        }
    }
    out.flush()
}

pub fn run(a: ReadArgs) -> Result<()> {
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
    if !(a.fps > 0.0 && a.fps.is_finite()) {
        bail!("--fps must be positive");
    }
    let camera = Camera::load(&calib_path)?;
    let rig = Rig::load(&rig_path)?;
    let mut reader = ReaderOptions::parse(&a.reader).context("--reader")?;
    reader.window.per_bit = a.samples_per_bit;
    let mut config = PipelineConfig { detector: a.detector.parse::<DetectorKind>()?, reader, ..PipelineConfig::default() };
    let min_contrast = a.min_contrast.parse::<MinContrast>().context("--min-contrast")?;
    config.apriltag.min_contrast = min_contrast;
    config.apriltag_roi.min_contrast = min_contrast;
    let input = Input::resolve(&input_spec)?;
    let live = matches!(input, Input::Device(_));
    // Frames are decoded on a thread of their own while the pipeline reads
    // the one before; a live device keeps at most one frame waiting.
    let mut source = Source::open(&input, a.fps, DeviceRequest { width: a.width, height: a.height, fps: a.device_fps })?.prefetch(if live { 1 } else { PREFETCH_FRAMES });
    let (w, h) = (camera.width, camera.height);
    let mut pipe = Pipeline::new(camera, rig, config)?;
    let mut annotator = match &a.annotate {
        Some(t) => {
            pipe.keep_windows(true);
            Some(Annotator::new(t, source.fps(), w, h)?)
        }
        None => None,
    };
    let mut jsonl = match &a.out {
        Some(p) => Some(JsonLinesWriter::create(p)?),
        None => None,
    };
    let mut csv = match &a.csv {
        Some(p) => {
            let mut f = std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?);
            csv_header(&mut f)?;
            Some(f)
        }
        None => None,
    };
    let mut mcap = match &a.mcap {
        Some(p) => Some(McapRecorder::create(p, annotator.is_some())?),
        None => None,
    };
    let udp = match &a.udp {
        Some(addr) => Some(udp_socket(addr)?),
        None => None,
    };
    let bar = if jsonl.is_some() && !live {
        let b = ProgressBar::new(source.len_hint().unwrap_or(0));
        b.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {per_sec}").unwrap_or(ProgressStyle::default_bar()));
        b
    } else {
        ProgressBar::hidden()
    };
    let started = Instant::now();
    let (mut frames, mut bad, mut ok, mut low, mut hidden) = (0u64, 0u64, 0u64, 0u64, 0u64);
    let mut all: Vec<FrameReadings> = Vec::new();
    let mut udp_warned = false;
    let stdout = std::io::stdout();
    for frame in source.by_ref() {
        if a.max_frames.is_some_and(|m| frames >= m) {
            break;
        }
        frames += 1;
        let mut jpeg = None;
        let readings = match frame.image.and_then(|img| pipe.process(frame.index, frame.time_s, &img).map(|r| (r, img))) {
            Ok((r, img)) => {
                if let Some(an) = annotator.as_mut() {
                    let drawn = an.draw(&img, &r, &pipe)?;
                    if mcap.is_some() {
                        let mut buf = opencv::core::Vector::<u8>::new();
                        opencv::imgcodecs::imencode(".jpg", &drawn, &mut buf, &opencv::core::Vector::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, 85]))?;
                        jpeg = Some(buf.to_vec());
                    }
                }
                r
            }
            Err(e) => {
                bad += 1;
                bar.suspend(|| eprintln!("warning: frame {} skipped: {e}", frame.index));
                FrameReadings { frame: frame.index, time_s: frame.time_s, robots: Vec::new(), error: Some(e.to_string()) }
            }
        };
        for w in readings.robots.iter().flat_map(|r| &r.wheels) {
            match w.status {
                WheelStatus::Ok => ok += 1,
                WheelStatus::LowConfidence => low += 1,
                WheelStatus::NotVisible => hidden += 1,
            }
        }
        match jsonl.as_mut() {
            Some(j) => j.write(&readings)?,
            // The demo without --out prints only its summary.
            None if demo => {}
            None => {
                let mut lock = stdout.lock();
                writeln!(lock, "{}", serde_json::to_string(&readings)?)?;
                lock.flush()?;
            }
        }
        if let Some(c) = csv.as_mut() {
            csv_rows(c, &readings)?;
        }
        if let Some(m) = mcap.as_mut() {
            m.write_frame(&readings, jpeg.as_deref())?;
        }
        if let Some((socket, addr)) = &udp {
            // A datagram nobody listens to is not an error; a failed send is said once.
            if let Err(e) = socket.send_to(serde_json::to_string(&readings)?.as_bytes(), addr) {
                if !udp_warned {
                    bar.suspend(|| eprintln!("warning: UDP send to {addr} failed: {e}"));
                    udp_warned = true;
                }
            }
        }
        bar.inc(1);
        if truth_path.is_some() {
            all.push(readings);
        }
    }
    bar.finish_and_clear();
    if let Some(an) = annotator {
        let t = an.finish()?;
        eprintln!("annotated frames: {}", t.display());
    }
    if let (Some(m), Some(p)) = (mcap, &a.mcap) {
        m.finish()?;
        eprintln!("MCAP recording: {}", p.display());
    }
    let secs = started.elapsed().as_secs_f64();
    eprintln!(
        "{frames} frames in {secs:.2} s ({:.1} frames/s): wheels ok {ok}, low confidence {low}, not visible {hidden}; {bad} frames skipped",
        frames as f64 / secs.max(1e-9)
    );
    if frames == 0 {
        bail!("{input_spec}: no frames");
    }
    if bad == frames {
        bail!("{input_spec}: no frame could be read");
    }
    if let Some(tp) = truth_path {
        // Only the frames this run read (--max-frames may stop early).
        let read: std::collections::HashSet<u64> = all.iter().map(|f| f.frame).collect();
        let truth: Vec<FrameReadings> = read_json_lines(&tp)?.into_iter().filter(|f| read.contains(&f.frame)).collect();
        let scores = compare(&truth, &all, |r, w| wheel_bits(pipe.rig(), r, w), 1.0);
        print_scores(&scores, &tp);
    }
    Ok(())
}

/// A UDP socket for datagrams to `addr` (HOST:PORT), bound on the same address family.
fn udp_socket(addr: &str) -> Result<(std::net::UdpSocket, std::net::SocketAddr)> {
    use std::net::ToSocketAddrs;
    let target = addr
        .to_socket_addrs()
        .with_context(|| format!("--udp {addr:?}: not a HOST:PORT address"))?
        .next()
        .with_context(|| format!("--udp {addr:?}: the host has no address"))?;
    let local = if target.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
    let socket = std::net::UdpSocket::bind(local).with_context(|| format!("cannot open a UDP socket for {addr}"))?;
    Ok((socket, target))
}

fn wheel_bits(rig: &Rig, robot: &str, wheel: &str) -> usize {
    rig.robots.iter().find(|r| r.name == robot).and_then(|r| r.wheels.iter().find(|w| w.name == wheel)).map_or(170, |w| w.codebook.length())
}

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

#[derive(Args, Debug)]
pub struct DetectArgs {
    /// Images.
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Calibration (for poses, with --tag-size).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Tag size in metres (the outer black square).
    #[arg(long)]
    tag_size: Option<f64>,
    /// One JSON line per image (docs/design.md's tag-detection schema).
    #[arg(long)]
    json: bool,
    /// apriltag or aruco.
    #[arg(long, default_value = "apriltag")]
    detector: String,
    /// Least tag contrast (grey levels) the apriltag detector looks for:
    /// `auto` is a quarter of each image's range (1st to 99th percentile),
    /// which skips faint texture (1.7x faster on busy photos); 5 is
    /// AprilTag's own floor, for tags in deep shadow.
    #[arg(long, default_value = "auto")]
    min_contrast: String,
}

pub fn detect(a: DetectArgs) -> Result<()> {
    if a.calib.is_some() != a.tag_size.is_some() {
        bail!("poses need both --calib and --tag-size");
    }
    if let Some(s) = a.tag_size {
        if !(s > 0.0 && s.is_finite()) {
            bail!("--tag-size must be positive");
        }
    }
    let camera = a.calib.as_ref().map(Camera::load).transpose()?;
    let config = ApriltagConfig { min_contrast: a.min_contrast.parse::<MinContrast>().context("--min-contrast")?, ..ApriltagConfig::default() };
    let mut det = TagDetector::with_config(a.detector.parse::<DetectorKind>()?, config)?;
    let mut failed = 0;
    for path in &a.images {
        let name = path.to_string_lossy();
        let result = (|| -> Result<()> {
            let mat = opencv::imgcodecs::imread(path, opencv::imgcodecs::IMREAD_GRAYSCALE)?;
            if mat.empty() {
                bail!("{name}: not an image OpenCV can decode");
            }
            let img = image::GrayImage::from_raw(mat.cols() as u32, mat.rows() as u32, mat.data_bytes()?.to_vec()).context("image size")?;
            if let Some(c) = &camera {
                if (img.width(), img.height()) != (c.width, c.height) {
                    bail!("{name} is {}x{}, the calibration is {}x{}", img.width(), img.height(), c.width, c.height);
                }
            }
            let t = Instant::now();
            let found = detect_with_pose(&mut det, &img, camera.as_ref(), a.tag_size)?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            if a.json {
                let tags: Vec<serde_json::Value> = found
                    .iter()
                    .map(|(d, pose)| {
                        let mut v = serde_json::json!({ "family": "tag36h11", "id": d.id, "corners": d.corners });
                        if let Some(p) = pose {
                            let (r, t) = p.pose.rvec_tvec();
                            v["rvec"] = serde_json::json!(r);
                            v["tvec"] = serde_json::json!(t);
                            v["reprojection_error_px"] = serde_json::json!(p.reprojection_error_px);
                            v["ambiguous"] = serde_json::json!(p.ambiguous);
                        }
                        v
                    })
                    .collect();
                println!("{}", serde_json::json!({ "image": name, "width": img.width(), "height": img.height(), "tags": tags }));
            } else {
                println!("{name}: {} tags in {ms:.1} ms", found.len());
                for (d, pose) in &found {
                    let c = d.corners;
                    let extra = pose.map(|p| format!("  t = [{:.3} {:.3} {:.3}] m, {:.2} px{}", p.pose.translation().x, p.pose.translation().y, p.pose.translation().z, p.reprojection_error_px, if p.ambiguous { ", ambiguous" } else { "" })).unwrap_or_default();
                    println!("  id {:>3}  ({:.1}, {:.1}) ({:.1}, {:.1}) ({:.1}, {:.1}) ({:.1}, {:.1}){extra}", d.id, c[0][0], c[0][1], c[1][0], c[1][1], c[2][0], c[2][1], c[3][0], c[3][1]);
                }
            }
            Ok(())
        })();
        if let Err(e) = result {
            failed += 1;
            eprintln!("error: {e:#}");
        }
    }
    if failed > 0 {
        bail!("{failed} of {} images could not be read", a.images.len());
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Truth (the simulator's truth.jsonl).
    truth: PathBuf,
    /// Readings (codewheel read's output).
    readings: PathBuf,
    /// Rig, for each wheel's K (default: K = 170 for every wheel).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Tolerance in bits (1 = the paper's +-2 pi / K).
    #[arg(long, default_value_t = 1.0)]
    tolerance_bits: f64,
    /// Print the scores as JSON.
    #[arg(long)]
    json: bool,
}

pub fn compare_cmd(a: CompareArgs) -> Result<()> {
    if !(a.tolerance_bits >= 0.0 && a.tolerance_bits.is_finite()) {
        bail!("--tolerance-bits must not be negative");
    }
    let truth = read_json_lines(&a.truth)?;
    let readings = read_json_lines(&a.readings)?;
    let rig = a.rig.as_ref().map(Rig::load).transpose()?;
    let scores = compare(&truth, &readings, |r, w| rig.as_ref().map_or(170, |rig| wheel_bits(rig, r, w)), a.tolerance_bits);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&scores)?);
    } else {
        println!("{:<16} {:>8} {:>8} {:>9} {:>12} {:>10}", "wheel", "compared", "read", "correct", "median bit", "p95 bit");
        for s in &scores {
            println!("{:<16} {:>8} {:>8} {:>8.2}% {:>12.3} {:>10.3}", s.name, s.compared, s.read, 100.0 * s.fraction_correct, s.median_error_bits, s.p95_error_bits);
        }
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Readings (codewheel read's output, JSON Lines).
    readings: PathBuf,
    /// Truth to compare with (the simulator's truth.jsonl): adds the error histograms.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Rig, for each wheel's K (default: K = 170 for every wheel).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// The HTML page to write (self-contained: charts inline as SVG).
    #[arg(long)]
    out: PathBuf,
}

pub fn report_cmd(a: ReportArgs) -> Result<()> {
    let readings = read_json_lines(&a.readings)?;
    if readings.is_empty() {
        bail!("{}: no readings lines", a.readings.display());
    }
    let truth = a.truth.as_ref().map(read_json_lines).transpose()?;
    let rig = a.rig.as_ref().map(Rig::load).transpose()?;
    let title = format!("codewheel report: {}", a.readings.display());
    let page = codewheel::analysis::report::html(&title, &readings, truth.as_deref(), |r, w| rig.as_ref().map_or(170, |rig| wheel_bits(rig, r, w)))?;
    std::fs::write(&a.out, page).with_context(|| format!("cannot write {}", a.out.display()))?;
    println!("wrote {}", a.out.display());
    Ok(())
}
