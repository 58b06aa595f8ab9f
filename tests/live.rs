//! Live sources on loopback, without hardware: ffmpeg serves the committed
//! demo as HTTP multipart MJPEG in real time (`-re`, `-listen 1`: it waits
//! for its one client), `codewheel read` reads it as a camera. Checked: the
//! frames read match the demo's truth, the latency is measured, a server
//! killed mid-stream is reported and reconnected to, a reader slower than
//! the camera drops (and counts) frames with its latency bounded, Ctrl-C
//! ends a run that waits on a source, a GStreamer pipeline is read, and a
//! device's accepted size and rate are compared with the request.
//!
//! The tests run one at a time (each takes real seconds of both cores).

mod common;

use codewheel::output::read_json_lines;
use codewheel::readings::FrameReadings;
use codewheel::source::live::{apply_request, request_differences};
use codewheel::source::DeviceRequest;
use common::{free_port, root, s};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One live test at a time: two at once would share two cores with two
/// encoders and two readers.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Bits of the demo's wheels (K = 170).
const K: f64 = 170.0;

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// ffmpeg serving `input` (with `pre` input options) as MJPEG over HTTP on `port`, in real time.
fn serve(port: u16, pre: &[&str], input: &Path) -> Child {
    Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-re"])
        .args(pre)
        .arg("-i")
        .arg(input)
        .args(["-c:v", "mjpeg", "-q:v", "3", "-f", "mpjpeg", "-listen", "1"])
        .arg(format!("http://127.0.0.1:{port}/cam"))
        .stdin(Stdio::null())
        .spawn()
        .expect("ffmpeg (make deps installs it)")
}

/// `codewheel read URL` on the demo's rig and camera, readings to `out`.
fn reader(input: &str, out: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["read", input, "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))])
        .args(["--out", s(out)])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for `child` up to `limit`; kills it and fails past that.
fn wait(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
    let until = Instant::now() + limit;
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if Instant::now() > until {
            let _ = child.kill();
            panic!("{what} did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn interrupt(child: &Child) {
    // SAFETY: sending a signal to our own child process.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
}

fn stderr_of(child: &mut Child) -> String {
    let mut text = String::new();
    if let Some(e) = child.stderr.take() {
        for line in BufReader::new(e).lines().map_while(|l| l.ok()) {
            text.push_str(&line);
            text.push('\n');
        }
    }
    text
}

/// The complete lines of a readings file written so far.
fn lines(path: &Path) -> Vec<FrameReadings> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines().filter(|l| l.ends_with('}')).filter_map(|l| serde_json::from_str(l).ok()).collect()
}

/// Waits until `path` holds `n` lines (or `limit` passes); the lines.
fn wait_lines(path: &Path, n: usize, limit: Duration) -> Vec<FrameReadings> {
    let until = Instant::now() + limit;
    loop {
        let got = lines(path);
        if got.len() >= n || Instant::now() > until {
            return got;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Wheels of `read` within one bit of the truth frame of the same number: (within, compared).
fn within_one_bit(read: &[FrameReadings], truth: &[FrameReadings]) -> (usize, usize) {
    let (mut good, mut all) = (0, 0);
    for f in read {
        let Some(t) = truth.iter().find(|t| t.frame == f.frame) else { continue };
        for (tr, rr) in t.robots.iter().zip(&f.robots) {
            for tw in &tr.wheels {
                all += 1;
                let Some(rw) = rr.wheels.iter().find(|w| w.name == tw.name) else { continue };
                if let (Some(a), Some(b)) = (rw.read_angle(), tw.angle_rad) {
                    let d = (a - b).rem_euclid(std::f64::consts::TAU);
                    if d.min(std::f64::consts::TAU - d) * K / std::f64::consts::TAU <= 1.0 {
                        good += 1;
                    }
                }
            }
        }
    }
    (good, all)
}

/// The three latency figures of the summary, ms: (median, p95, max).
fn latency_ms(stderr: &str) -> (f64, f64, f64) {
    let line = stderr.lines().find(|l| l.starts_with("latency from capture")).unwrap_or_else(|| panic!("no latency in:\n{stderr}"));
    let num = |key: &str| -> f64 {
        let at = line.find(key).unwrap_or_else(|| panic!("{key} in {line}")) + key.len();
        line[at..].split_whitespace().next().unwrap().parse().unwrap()
    };
    (num("median "), num("p95 "), num("max "))
}

/// The number after `key` in the summary's `live:` line.
fn live_count(stderr: &str, before: &str) -> u64 {
    let line =
        stderr.lines().find(|l| l.starts_with("live: ") && l.contains(before)).unwrap_or_else(|| panic!("no live line in:\n{stderr}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    let i = words.iter().position(|w| *w == before).unwrap();
    words[i - 1].parse().unwrap()
}

#[test]
fn an_http_mjpeg_stream_read_live_matches_the_truth_and_its_latency_is_measured() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.jsonl");
    let port = free_port();
    let mut server = serve(port, &[], &root("fixtures/demo/demo.mp4"));
    // The reader tries again until ffmpeg listens; ffmpeg starts its clock when it connects.
    let url = format!("http://127.0.0.1:{port}/cam");
    let mut read = reader(&url, &out, &["--reconnect", "20"]);
    let st = wait(&mut server, Duration::from_secs(60), "the ffmpeg server");
    assert!(st.success(), "ffmpeg: {st}");
    // The stream is over; the reader waits to reconnect: Ctrl-C ends it, with its summary.
    wait_lines(&out, 60, Duration::from_secs(5));
    interrupt(&read);
    let st = wait(&mut read, Duration::from_secs(10), "the reader after SIGINT");
    let err = stderr_of(&mut read);
    assert_eq!(st.code(), Some(130), "{err}");
    let got = lines(&out);
    let truth = read_json_lines(root("fixtures/demo/truth.jsonl")).unwrap();
    // Every frame the server sent is accounted for: read, dropped, or before the start.
    let dropped: u64 = got.iter().map(|f| f.dropped_before.expect("a live line says its drops")).sum();
    let taken = live_count(&err, "frames");
    assert_eq!(taken, 60, "{err}");
    let before_start = err
        .lines()
        .find(|l| l.contains("before the first was asked for"))
        .map_or(0, |l| l.trim_start_matches("live: ").split_whitespace().next().unwrap().parse::<u64>().unwrap());
    assert_eq!(got.len() as u64 + dropped + before_start, taken, "{err}");
    // Numbers count the frames taken: frame k is the demo's frame k.
    assert!(got.windows(2).all(|w| w[1].frame == w[0].frame + 1 + w[1].dropped_before.unwrap()), "{err}");
    // A pipeline slower than the camera drops frames by design, counted
    // above; how many a busy machine drops is the bench's to measure
    // (benches/live.rs), not this test's: half the frames at least.
    assert!(got.len() >= 30, "at least half of the 60 frames read: {} ({err})", got.len());
    let (good, all) = within_one_bit(&got, &truth);
    assert!(all >= 2 * got.len() && good as f64 >= 0.95 * all as f64, "{good} of {all} wheels within one bit\n{err}");
    // Capture times on the readings' time base, never after the frame was read.
    assert!(got.iter().all(|f| f.capture_s.is_some_and(|c| c >= 0.0 && (c - f.time_s).abs() < 1.0)));
    let (median, p95, max) = latency_ms(&err);
    assert!(median > 0.0 && median <= p95 && p95 <= max, "{err}");
    assert!(median < 100.0, "median latency {median} ms\n{err}");
    assert!(err.contains("lost after frame 59"), "{err}");
}

#[test]
fn a_server_killed_mid_stream_is_a_gap_and_the_reader_resumes_when_a_new_one_starts() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.jsonl");
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}/cam");
    let mut first = serve(port, &[], &root("fixtures/demo/demo.mp4"));
    let mut read = reader(&url, &out, &["--reconnect", "30"]);
    let before = wait_lines(&out, 15, Duration::from_secs(30));
    assert!(before.len() >= 15, "the first server's frames: {}", before.len());
    first.kill().unwrap();
    first.wait().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let kept = lines(&out).len();
    let second_started = Instant::now();
    let mut second = serve(port, &[], &root("fixtures/demo/demo.mp4"));
    // The first line after the gap says so.
    let resumed = loop {
        let got = lines(&out);
        if let Some(i) = got.iter().position(|f| f.gap_before_s.is_some()) {
            break Some((i, got));
        }
        if second_started.elapsed() > Duration::from_secs(20) {
            break None;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let resumed_after = second_started.elapsed();
    let st = wait(&mut second, Duration::from_secs(60), "the second server");
    assert!(st.success());
    std::thread::sleep(Duration::from_millis(300));
    interrupt(&read);
    wait(&mut read, Duration::from_secs(10), "the reader after SIGINT");
    let err = stderr_of(&mut read);
    let (i, got) = resumed.unwrap_or_else(|| panic!("no frame after the gap\n{err}"));
    assert!(resumed_after < Duration::from_secs(2), "readings resumed {resumed_after:?} after the new server started\n{err}");
    // The readings before the gap are kept, in order; the gap is said.
    assert!(i >= kept.min(15), "{i} lines before the gap, {kept} were written\n{err}");
    assert_eq!(&got[..i], &lines(&out)[..i]);
    let gap = got[i].gap_before_s.unwrap();
    assert!(gap > 1.4 && gap < 10.0, "gap {gap} s\n{err}");
    assert!(got.windows(2).all(|w| w[1].frame > w[0].frame && w[1].time_s > w[0].time_s), "{err}");
    assert!(err.contains("lost after frame") && err.contains("open again after"), "{err}");
    assert!(err.lines().any(|l| l.starts_with("gap: source lost after frame") && l.contains("frames again at")), "{err}");
    // FFmpeg's own messages come in codewheel's form, each refused
    // reconnection said once, not once an attempt.
    assert!(!err.lines().any(|l| l.starts_with('[')), "a raw FFmpeg line\n{err}");
    assert!(err.lines().filter(|l| l.starts_with("warning: FFmpeg (tcp)") && l.contains("refused")).count() <= 1, "{err}");
    // The second server's frames are read too.
    let all = lines(&out);
    assert!(all.len() - i >= 40, "{} frames after the gap\n{err}", all.len() - i);
}

#[test]
fn a_reader_slower_than_the_camera_drops_frames_counts_them_and_keeps_its_latency_bounded() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.jsonl");
    let port = free_port();
    // 180 frames at 30 frames/s (the demo three times); the reader takes 80 ms more a frame.
    let mut server = serve(port, &["-stream_loop", "2"], &root("fixtures/demo/demo.mp4"));
    let url = format!("http://127.0.0.1:{port}/cam");
    let mut read = reader(&url, &out, &["--reconnect", "20", "--slow-down-ms", "80"]);
    wait(&mut server, Duration::from_secs(60), "the ffmpeg server");
    std::thread::sleep(Duration::from_millis(500));
    interrupt(&read);
    wait(&mut read, Duration::from_secs(10), "the reader after SIGINT");
    let err = stderr_of(&mut read);
    let got = lines(&out);
    let dropped: u64 = got.iter().map(|f| f.dropped_before.unwrap()).sum();
    assert_eq!(live_count(&err, "frames"), 180, "{err}");
    assert_eq!(live_count(&err, "dropped"), dropped, "{err}");
    // At most one frame in 80 ms + processing: well over half are dropped.
    assert!(dropped >= 90 && got.len() >= 30, "{} read, {dropped} dropped\n{err}", got.len());
    // The newest frame is read: a queue would have reached seconds by the end.
    let (median, _p95, max) = latency_ms(&err);
    assert!(median >= 80.0, "the slow-down is in the latency: {median} ms");
    assert!(max < 600.0, "max latency {max} ms\n{err}");
    // What is read is still right.
    let truth = read_json_lines(root("fixtures/demo/truth.jsonl")).unwrap();
    let demo: Vec<FrameReadings> = got.iter().map(|f| FrameReadings { frame: f.frame % 60, ..f.clone() }).collect();
    let (good, all) = within_one_bit(&demo, &truth);
    assert!(good as f64 >= 0.9 * all as f64, "{good} of {all}");
}

#[test]
fn ctrl_c_ends_a_run_whose_stream_stalls() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.jsonl");
    let port = free_port();
    let mut server = serve(port, &["-stream_loop", "-1"], &root("fixtures/demo/demo.mp4"));
    let url = format!("http://127.0.0.1:{port}/cam");
    let mut read = reader(&url, &out, &["--reconnect", "20", "--stall-timeout", "30"]);
    assert!(wait_lines(&out, 10, Duration::from_secs(30)).len() >= 10);
    // The server stops sending, the connection stays open: the reader's read hangs.
    // SAFETY: signals to our own children.
    unsafe { libc::kill(server.id() as i32, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(500));
    let asked = Instant::now();
    interrupt(&read);
    let st = wait(&mut read, Duration::from_secs(15), "the reader after SIGINT");
    let took = asked.elapsed();
    unsafe { libc::kill(server.id() as i32, libc::SIGCONT) };
    let _ = server.kill();
    let _ = server.wait();
    let err = stderr_of(&mut read);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(took < Duration::from_secs(5), "Ctrl-C took {took:?} on a stalled stream\n{err}");
    assert!(err.contains("live: ") && err.contains("latency from capture"), "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.ends_with('\n') && text.lines().all(|l| serde_json::from_str::<FrameReadings>(l).is_ok()));
}

#[test]
fn a_gstreamer_pipeline_is_read_live_through_the_gstreamer_shim() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let raw = common::raw_grey_demo(dir.path());
    let pipeline = format!(
        "gst:filesrc location={} ! rawvideoparse width=640 height=480 format=gray8 framerate=30/1 ! videoconvert ! appsink",
        raw.display()
    );
    let out = dir.path().join("r.jsonl");
    let mut read = reader(&pipeline, &out, &["--reconnect", "off", "--truth", s(&root("fixtures/demo/truth.jsonl"))]);
    let st = wait(&mut read, Duration::from_secs(60), "the reader");
    let err = stderr_of(&mut read);
    assert!(st.success(), "{err}");
    let got = lines(&out);
    let truth = read_json_lines(root("fixtures/demo/truth.jsonl")).unwrap();
    let (good, all) = within_one_bit(&got, &truth);
    assert!(got.len() >= 57 && good as f64 >= 0.95 * all as f64, "{} frames, {good} of {all}\n{err}", got.len());
    assert!(err.contains("the source ended"), "{err}");
}

#[test]
fn inputs_that_are_not_there_fail_naming_the_input() {
    let _one = serial();
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}/cam");
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let started = Instant::now();
    let err = common::fails(&["read", &url, "--rig", s(&rig), "--calib", s(&calib), "--reconnect", "1"]);
    assert!(err.contains(&url) && err.contains("cannot open"), "{err}");
    assert_eq!(err.matches(&url).count(), 2, "the retry's warning and the error each name the input once: {err}");
    // The attempts within the budget are said, and FFmpeg's refusal, said
    // once, with how often it came again.
    assert!(err.contains("trying again for 1 s") && err.contains("more times"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10), "{:?}", started.elapsed());
    let err = common::fails(&["read", "foo://camera", "--rig", s(&rig), "--calib", s(&calib)]);
    assert!(err.contains("foo://camera") && err.contains("rtsp://"), "{err}");
    let err = common::fails(&["read", "gst:videotestsrc", "--rig", s(&rig), "--calib", s(&calib)]);
    assert!(err.contains("appsink"), "{err}");
    let err = common::fails(&["read", &url, "--rig", s(&rig), "--calib", s(&calib), "--width", "1280"]);
    assert!(err.contains("V4L2 device"), "{err}");
    let err = common::fails(&["read", &url, "--rig", s(&rig), "--calib", s(&calib), "--reconnect", "soon"]);
    assert!(err.contains("--reconnect") && err.contains("forever"), "{err}");
    // --help says how inputs are recognised and which back ends this OpenCV has.
    let help = common::ok(&["read", "--help"]);
    assert!(help.contains("gst:PIPELINE") && help.contains("rtsp") && help.contains("FFMPEG") && help.contains("V4L2"), "{help}");
}

#[test]
fn a_device_request_is_compared_with_what_the_capture_accepted() {
    // No V4L2 device here: the request is compared, as a device's is, with
    // what the opened stream gives: the demo video's size and rate.
    let demo = codewheel::av::Decoder::open(s(&root("fixtures/demo/demo.mp4")), &Default::default()).unwrap();
    let asked = DeviceRequest { width: Some(1280), height: Some(480), fps: Some(60.0) };
    let w = apply_request(demo.info(), &asked);
    assert_eq!(w, ["asked for width 1280, the device gives 640", "asked for 60 frames/s, the device gives 30"], "{w:?}");
    let same = DeviceRequest { width: Some(640), height: Some(480), fps: Some(30.0) };
    assert!(apply_request(demo.info(), &same).is_empty(), "values it gives already are no difference");
    assert!(apply_request(demo.info(), &DeviceRequest::default()).is_empty());
    // 29.97 is 30 as drivers report it; a device that says nothing is said.
    let given = DeviceRequest { width: Some(640), height: None, fps: Some(29.97) };
    assert!(request_differences(&DeviceRequest { fps: Some(30.0), ..same }, &given)
        .iter()
        .all(|m| m == "asked for height 480, the device does not say its height"));
}
