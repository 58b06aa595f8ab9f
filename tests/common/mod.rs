//! Helpers shared by the end-to-end tests: run the binary, require failure
//! without a panic, name files of the source tree.

#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A path in the source tree.
pub fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A path as the `&str` the command line wants.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// Runs `codewheel` from the source tree.
pub fn codewheel(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_codewheel")).current_dir(env!("CARGO_MANIFEST_DIR")).args(args).output().expect("run codewheel")
}

/// Runs a command that must fail, without panicking; returns its stderr.
pub fn fails(args: &[&str]) -> String {
    let out = codewheel(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} should fail: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

/// Runs a command that must succeed; returns its stdout.
pub fn ok(args: &[&str]) -> String {
    let out = codewheel(args);
    assert!(out.status.success(), "{args:?} failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `codewheel read` on the committed demo video with its rig and
/// calibration, plus `extra` flags; must succeed; returns its stdout.
pub fn read_demo(extra: &[&str]) -> String {
    let (video, rig, calib) = (root("fixtures/demo/demo.mp4"), root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mut args = vec!["read", s(&video), "--rig", s(&rig), "--calib", s(&calib)];
    args.extend_from_slice(extra);
    ok(&args)
}

/// Runs `codewheel simulate` with the demo's rig and the simulator's
/// calibration, plus `extra` flags; returns its output.
pub fn simulate_demo(extra: &[&str]) -> Output {
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mut args = vec!["simulate", "--rig", s(&rig), "--calib", s(&calib)];
    args.extend_from_slice(extra);
    codewheel(&args)
}

/// A rig of `n` copies of the demo's robot (tags 0 to n - 1, robots `r0`
/// to `r{n-1}`), written into `dir`.
pub fn many_robots_rig(dir: &Path, n: usize) -> PathBuf {
    let codebook = root("fixtures/codebooks/2x10-2.json");
    let wheel = |name: &str, y: f64| {
        format!(
            r#"{{ "name": "{name}", "center": [0.0, {y}, -0.03], "axle": [0.0, 1.0, 0.0], "up": [0.0, 0.0, 1.0], "radius": 0.055, "width": 0.012, "codebook": {:?} }}"#,
            s(&codebook)
        )
    };
    let robots: Vec<String> = (0..n)
        .map(|k| {
            format!(
                r#"{{ "name": "r{k}", "tag_id": {k}, "tag_size": 0.05, "wheels": [{}, {}] }}"#,
                wheel("left", 0.06),
                wheel("right", -0.06)
            )
        })
        .collect();
    let path = dir.join(format!("rig-{n}.json"));
    let text = format!(r#"{{ "format": "codewheel-rig/2", "tag_family": "tag36h11", "robots": [{}] }}"#, robots.join(", "));
    std::fs::write(&path, text).expect("write the rig");
    path
}

/// The simulator's camera (calib/sim-640x480.yaml: 700 px focal length,
/// its distortion) at `width x height`, the same field of view across,
/// written into `dir`.
pub fn scaled_calibration(dir: &Path, width: u32, height: u32) -> PathBuf {
    let path = dir.join(format!("sim-{width}x{height}.yaml"));
    let f = 700.0 * f64::from(width) / 640.0;
    codewheel::camera::Camera::centred(width, height, f, [-0.05, 0.01, 0.0, 0.0, 0.0]).save(&path).expect("write the calibration");
    path
}

/// Runs the ffmpeg command-line tool (`make deps` installs it) quietly with
/// `args`; panics with its message when it fails.
pub fn ffmpeg(args: &[&str]) {
    let out = Command::new("ffmpeg").args(["-v", "error", "-y"]).args(args).output().expect("ffmpeg runs (make deps installs it)");
    assert!(out.status.success(), "ffmpeg {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// The demo decoded by ffmpeg to raw 8-bit grey frames (640x480, one after
/// another) in `dir`, for GStreamer's `rawvideoparse`.
pub fn raw_grey_demo(dir: &Path) -> PathBuf {
    let raw = dir.join("demo.gray");
    ffmpeg(&["-i", s(&root("fixtures/demo/demo.mp4")), "-f", "rawvideo", "-pix_fmt", "gray", s(&raw)]);
    raw
}

/// ffprobe's answer for the first video stream of `video`: `entries` (e.g.
/// `stream=width,height`) as comma-separated values, one line each.
pub fn ffprobe(video: &Path, extra: &[&str], entries: &str) -> String {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0"])
        .args(extra)
        .args(["-show_entries", entries, "-of", "csv=p=0"])
        .arg(video)
        .output()
        .expect("ffprobe runs (make deps installs ffmpeg)");
    assert!(out.status.success(), "ffprobe on {}: {}", video.display(), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// The frames ffprobe decodes from `video`, reading it to the end.
pub fn decoded_frames(video: &Path) -> u64 {
    let n = ffprobe(video, &["-count_frames"], "stream=nb_read_frames");
    n.lines().next().and_then(|l| l.trim().parse().ok()).unwrap_or_else(|| panic!("ffprobe counts no frames in {}: {n:?}", video.display()))
}

/// The width and height ffprobe finds in `video`.
pub fn video_size(video: &Path) -> (u32, u32) {
    let wh = ffprobe(video, &[], "stream=width,height");
    let mut it = wh.split(',').map(|v| v.trim().parse::<u32>().unwrap_or(0));
    (it.next().unwrap_or(0), it.next().unwrap_or(0))
}

/// A free TCP port on 127.0.0.1.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Zenoh's Python package as the router and listener on 127.0.0.1:`port`
/// (tests/ros2/listen.py: multicast and gossip off), for at most `seconds`
/// or until `count` readings messages, recording into `out`; returns once
/// it listens.
pub fn zenoh_listener(port: u16, seconds: u32, count: u32, out: &Path) -> std::process::Child {
    use std::io::BufRead;
    let mut child = Command::new("python3")
        .arg(root("tests/ros2/listen.py"))
        .args([port.to_string(), seconds.to_string(), count.to_string(), s(out).to_string(), "0".to_string()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .expect("python3 (make deps installs it, with eclipse-zenoh and rosbags)");
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "listening", "the listener did not start");
    child
}

/// The exposure `read`'s summary says it found (`exposure 20.1 ms (found)`),
/// in milliseconds; panics with the summary when it found none.
pub fn found_exposure_ms(summary: &str) -> f64 {
    summary
        .split("exposure ")
        .nth(1)
        .and_then(|t| t.split(" ms (found)").next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no exposure found in: {summary}"))
}
