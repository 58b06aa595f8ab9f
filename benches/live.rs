//! Live: `codewheel read` on loopback HTTP MJPEG streams that ffmpeg
//! serves in real time (`-re`), as a child process, as a user runs it. For
//! each stream it gives the frames taken and dropped and the latency from
//! capture to the readings line (median, p95, max, from the summary):
//!
//! - the demo at 30 frames/s, 640x480, and scaled to 1920x1080 (1440x1080
//!   padded, with the calibration scaled to match);
//! - the 640x480 demo re-timed to 60, 90, 120, 180 and 240 frames/s, to find
//!   the highest rate read without a drop;
//! - an arena at scale: 32 robots at 1920x1080 and 60 frames/s (the
//!   simulator's trajectories, noise 0.3, the matrix's rig and wide lens;
//!   `CODEWHEEL_LIVE_ROBOTS` sets the count, 0 leaves it out).
//!
//! Each stream is the demo looped to `CODEWHEEL_LIVE_SECONDS` seconds (10
//! by default). `cargo bench --bench live`; results go to
//! docs/performance.md ("Live"). `cargo bench --bench live -- ros2`
//! measures instead the latency from capture to ROS 2 publication of
//! `read --ros2` on the 640x480 stream, heard by an outside Zenoh listener.

#[path = "common/mod.rs"]
mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A simulated clip of `n` robots driving at 1920x1080, its rig and its
/// calibration (the matrix's), `seconds` long at `rate` frames/s: 150
/// frames rendered at 30 frames/s, re-timed and looped.
fn arena(dir: &Path, n: usize, rate: u32, seconds: f64) -> (PathBuf, PathBuf, PathBuf) {
    let (rig, calib) = (common::rig(dir, n), common::calib(dir, 1920, 1080, n));
    let rendered = dir.join("arena.mp4");
    let st = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["simulate", "--scene", "trajectory", "--supersample", "2", "--seed", "5", "--speed", "0.2", "--wobble", "3"])
        .args(["--frames", "150", "--noise", "0.3", "--camera-height", "2.2", "--no-png", "--rig"])
        .arg(&rig)
        .arg("--calib")
        .arg(&calib)
        .arg("--out")
        .arg(dir.join("arena"))
        .arg("--video")
        .arg(&rendered)
        .stderr(Stdio::null())
        .status()
        .expect("codewheel simulate");
    assert!(st.success(), "simulate failed");
    let f = f64::from(rate) / 30.0;
    let loops = ((seconds * 30.0 / 150.0 * f).ceil() as i64 - 1).max(0).to_string();
    let out = dir.join(format!("arena{n}-{rate}.avi"));
    let (pts, r) = (format!("setpts=PTS/{f}"), rate.to_string());
    ffmpeg(&[
        "-stream_loop",
        &loops,
        "-i",
        rendered.to_str().unwrap(),
        "-vf",
        &pts,
        "-r",
        &r,
        "-c:v",
        "mjpeg",
        "-q:v",
        "3",
        out.to_str().unwrap(),
    ]);
    (out, rig, calib)
}

fn ffmpeg(args: &[&str]) {
    let st = Command::new("ffmpeg").args(["-hide_banner", "-loglevel", "error", "-y"]).args(args).status().expect("ffmpeg");
    assert!(st.success(), "ffmpeg {args:?}");
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The 640x480 calibration scaled by 2.25 and shifted by 240 px: the demo
/// scaled to 1440x1080 and padded to 1920x1080.
fn calib_1080(dir: &Path) -> PathBuf {
    let (f, cx, cy) = (700.0 * 2.25, (319.5 + 0.5) * 2.25 - 0.5 + 240.0, (239.5 + 0.5) * 2.25 - 0.5);
    let text = format!(
        "image_width: 1920\nimage_height: 1080\ncamera_name: sim-1920x1080\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{f}, 0.0, {cx}, 0.0, {f}, {cy}, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.05, 0.01, 0.0, 0.0, 0.0]\n"
    );
    let p = dir.join("sim-1920x1080.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

struct Run {
    label: String,
    taken: u64,
    read: u64,
    dropped: u64,
    /// Dropped after the pipeline's first [`START_FRAMES`] frames.
    dropped_after_start: u64,
    latency: String,
}

/// The pipeline's start: its first frames search the whole image and the
/// exposure, and take longer than a frame interval.
const START_FRAMES: u64 = 10;

/// ffmpeg serving `video` at `url` in real time, as HTTP MJPEG.
fn serve(video: &Path, url: &str) -> std::process::Child {
    Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-re", "-i"])
        .arg(video)
        .args(["-c:v", "mjpeg", "-q:v", "3", "-f", "mpjpeg", "-listen", "1", url])
        .stdin(Stdio::null())
        .spawn()
        .unwrap()
}

/// Serves `video` in real time and reads it with the demo's rig; the summary's figures.
fn run(label: &str, video: &Path, calib: &Path, dir: &Path) -> Run {
    run_rig(label, video, &root("fixtures/demo/rig.json"), calib, dir)
}

/// Serves `video` in real time and reads it with `rig`; the summary's figures.
fn run_rig(label: &str, video: &Path, rig: &Path, calib: &Path, dir: &Path) -> Run {
    let out = dir.join("r.jsonl");
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}/cam");
    let mut server = serve(video, &url);
    let mut reader = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["read", &url, "--rig"])
        .arg(rig)
        .arg("--calib")
        .arg(calib)
        .args(["--reconnect", "5", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    server.wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(reader.id() as i32, libc::SIGINT) };
    let err: Vec<String> = BufReader::new(reader.stderr.take().unwrap()).lines().map_while(|l| l.ok()).collect();
    reader.wait().unwrap();
    let live = err.iter().find(|l| l.starts_with("live: ") && l.contains("taken")).cloned().unwrap_or_default();
    let words: Vec<&str> = live.split_whitespace().collect();
    let before = |w: &str| words.iter().position(|x| *x == w).and_then(|i| words.get(i - 1)).and_then(|n| n.parse().ok()).unwrap_or(0);
    let latency = err.iter().find_map(|l| l.strip_prefix("latency from capture to readings line: ")).unwrap_or("-").to_string();
    let dropped_after_start = std::fs::read_to_string(&out)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["frame"].as_u64().is_some_and(|f| f >= START_FRAMES))
        .filter_map(|v| v["dropped_before"].as_u64())
        .sum();
    Run { label: label.into(), taken: before("frames"), read: before("read,"), dropped: before("dropped"), dropped_after_start, latency }
}

/// `read --ros2` on the 640x480 stream, an outside Zenoh listener
/// (tests/ros2/listen.py, the router) taking its messages: the latency from
/// capture (the readings line's `capture_s`, the wall clock when the frame
/// was taken from the source) to publication (its message's attachment
/// time), median, p95 and max, over the frames heard.
fn ros2_latency(video: &Path, calib: &Path, dir: &Path, seconds: f64) -> String {
    let (zport, port) = (free_port(), free_port());
    let heard = dir.join("heard.jsonl");
    let mut listener = Command::new("python3")
        .arg(root("tests/ros2/listen.py"))
        .args([zport.to_string(), format!("{}", seconds + 30.0), "1000000".into()])
        .arg(&heard)
        .arg("0")
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 with eclipse-zenoh and rosbags (make deps)");
    let mut line = String::new();
    BufReader::new(listener.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    let url = format!("http://127.0.0.1:{port}/cam");
    let mut server = serve(video, &url);
    let endpoint = format!("tcp/127.0.0.1:{zport}");
    let mut reader = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["read", &url, "--rig"])
        .arg(root("fixtures/demo/rig.json"))
        .arg("--calib")
        .arg(calib)
        .args(["--reconnect", "5", "--out", "/dev/null", "--ros2", "--zenoh-connect", &endpoint, "--zenoh-listen", "tcp/127.0.0.1:0"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    server.wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: signals to our own children.
    unsafe { libc::kill(reader.id() as i32, libc::SIGINT) };
    reader.wait().unwrap();
    unsafe { libc::kill(listener.id() as i32, libc::SIGINT) };
    listener.wait().unwrap();
    let heard: Vec<serde_json::Value> =
        std::fs::read_to_string(&heard).unwrap_or_default().lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let of = |topic: &'static str| heard.iter().filter(move |v| v["topic"] == topic);
    // Publication: a readings message's attachment time (bytes 8..16, little endian).
    let published = |v: &serde_json::Value| -> Option<i64> {
        let hex = v["attachment_hex"].as_str()?;
        i64::from_str_radix(&(0..8).rev().map(|i| &hex[16 + 2 * i..18 + 2 * i]).collect::<String>(), 16).ok()
    };
    // Capture: the line's capture_s on the stamps' time base, whose wall
    // clock at time 0 is a joint state's stamp less its frame's time_s.
    let lines: Vec<(serde_json::Value, i64)> = of("/codewheel/readings")
        .filter_map(|v| Some((serde_json::from_str(v["message"]["data"].as_str()?).ok()?, published(v)?)))
        .collect();
    let stamps: Vec<i64> = of("/codewheel/joint_states")
        .filter_map(|v| {
            let s = &v["message"]["header"]["stamp"];
            Some(s["sec"].as_i64()? * 1_000_000_000 + s["nanosec"].as_i64()?)
        })
        .collect();
    let Some((first, stamp)) = lines.first().zip(stamps.first()) else { return "no readings heard".into() };
    let epoch = stamp - (first.0["time_s"].as_f64().unwrap_or(0.0) * 1e9).round() as i64;
    let mut ms: Vec<f64> = lines
        .iter()
        .filter_map(|(line, sent)| Some((sent - epoch - (line["capture_s"].as_f64()? * 1e9).round() as i64) as f64 / 1e6))
        .collect();
    if ms.is_empty() {
        return "no joint states heard".into();
    }
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    format!("{} readings messages: median {:.1} ms, p95 {:.1} ms, max {:.1} ms", ms.len(), at(0.5), at(0.95), at(1.0))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    if !args.is_empty() && !args.iter().any(|a| "live".contains(a.as_str()) || a == "ros2") {
        return;
    }
    let seconds: f64 = std::env::var("CODEWHEEL_LIVE_SECONDS").ok().and_then(|v| v.parse().ok()).unwrap_or(10.0);
    let loops = ((seconds / 2.0).ceil() as i64 - 1).max(0).to_string();
    let dir = tempfile::tempdir().unwrap();
    let demo = root("fixtures/demo/demo.mp4");
    let calib = root("calib/sim-640x480.yaml");
    // Each stream made once as a file (MJPEG, quick to decode), looped to length.
    let make = |name: &str, filter: &str, rate: u32| -> PathBuf {
        let out = dir.path().join(name);
        let r = rate.to_string();
        ffmpeg(&[
            "-stream_loop",
            &loops,
            "-i",
            demo.to_str().unwrap(),
            "-vf",
            filter,
            "-r",
            &r,
            "-c:v",
            "mjpeg",
            "-q:v",
            "2",
            out.to_str().unwrap(),
        ]);
        out
    };
    let s30 = make("s30.avi", "null", 30);
    if args.iter().any(|a| a == "ros2") {
        println!(
            "ROS 2 (read --ros2, 640x480 at 30 frames/s), capture -> publication: {}",
            ros2_latency(&s30, &calib, dir.path(), seconds)
        );
        return;
    }
    let mut runs = vec![
        run("640x480, 30 frames/s", &s30, &calib, dir.path()),
        run("1920x1080, 30 frames/s", &make("s1080.avi", "scale=1440:1080,pad=1920:1080:240:0", 30), &calib_1080(dir.path()), dir.path()),
    ];
    for rate in [60u32, 90, 120, 180, 240] {
        let f = rate as f64 / 30.0;
        let video = make(&format!("s{rate}.avi"), &format!("setpts=PTS/{f}"), rate);
        let r = run(&format!("640x480, {rate} frames/s"), &video, &calib, dir.path());
        let dropped = r.dropped_after_start;
        runs.push(r);
        if dropped > 0 && rate >= 120 {
            break;
        }
    }
    let robots: usize = std::env::var("CODEWHEEL_LIVE_ROBOTS").ok().and_then(|v| v.parse().ok()).unwrap_or(32);
    if robots > 0 {
        let (video, rig, calib) = arena(dir.path(), robots, 60, seconds);
        runs.push(run_rig(&format!("1920x1080, {robots} robots, 60 frames/s"), &video, &rig, &calib, dir.path()));
    }
    println!("| stream (loopback HTTP MJPEG, {seconds} s) | frames taken | read | dropped | dropped after frame {START_FRAMES} | latency capture -> readings line |");
    println!("|---|---:|---:|---:|---:|---|");
    for r in &runs {
        println!("| {} | {} | {} | {} | {} | {} |", r.label, r.taken, r.read, r.dropped, r.dropped_after_start, r.latency);
    }
    let fine = |r: &&Run, n: u64| r.label.starts_with("640x480") && n == 0 && r.taken > 0;
    let best = runs.iter().rfind(|r| fine(r, r.dropped)).map_or("none".into(), |r| r.label.clone());
    let steady = runs.iter().rfind(|r| fine(r, r.dropped_after_start)).map_or("none".into(), |r| r.label.clone());
    println!("highest 640x480 rate read without a drop: {best}; without a drop after frame {START_FRAMES}: {steady}");
}
