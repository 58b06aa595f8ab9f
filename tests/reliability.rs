//! What an interrupted, killed, limited or doubled run leaves behind, on real
//! child processes and real signals, checked with outside readers (the
//! Python `mcap` package, ffprobe):
//! - SIGINT / SIGTERM: `read` and `simulate --video` stop after the current
//!   frame, finish every output (MCAP summary and footer, the video closed,
//!   JSON Lines and CSV complete) and exit with 128 + the signal;
//! - SIGKILL: the MCAP keeps every chunk but the open one (about a second of
//!   frames), an .mkv stays readable;
//! - a file-size limit: the annotated output's failure is an error naming
//!   the file, never a success;
//! - a second run on the same output is refused, the first run unharmed.

mod common;
use common::*;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// setrlimit's file-size resource on Linux (the libc crate does not name it).
const RLIMIT_FSZ: libc::__rlimit_resource_t = 1;

/// How long a child may take to reach a point before the test gives up
/// (a failure, not a measurement: a loaded machine gets plenty of room).
const PATIENCE: Duration = Duration::from_secs(600);

/// The committed demo (60 frames, 30 fps) written `times` over into one
/// Motion JPEG video: a long input made in seconds.
fn looped_demo(dir: &Path, times: usize) -> PathBuf {
    let out = dir.join("long.avi");
    let loops = (times.max(1) - 1).to_string();
    ffmpeg(&["-stream_loop", &loops, "-i", s(&root("fixtures/demo/demo.mp4")), "-c:v", "mjpeg", "-q:v", "3", s(&out)]);
    assert_eq!(decoded_frames(&out), 60 * times as u64);
    out
}

/// `codewheel read INPUT` with the demo's rig and calibration and `extra`
/// flags, started as a child process.
fn spawn_read(input: &Path, extra: &[&str]) -> Child {
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mut args = vec!["read", s(input), "--rig", s(&rig), "--calib", s(&calib)];
    args.extend_from_slice(extra);
    Command::new(env!("CARGO_BIN_EXE_codewheel")).args(&args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()
}

/// Lines in a file (0 while it is not there).
fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map(|t| t.lines().count()).unwrap_or(0)
}

/// Waits until `path` has at least `n` lines while `child` runs.
fn wait_for_lines(child: &mut Child, path: &Path, n: usize) {
    let start = Instant::now();
    while lines(path) < n {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before {} had {n} lines", path.display());
        assert!(start.elapsed() < PATIENCE, "{} never reached {n} lines", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

/// Waits for the child; returns its exit code (None: killed) and stderr.
fn finish(child: Child) -> (Option<i32>, String) {
    let out = child.wait_with_output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Messages per topic that the Python `mcap` package reads from `path`:
/// with `seeking`, through the summary (which must be there); without,
/// streaming from the start until the file stops making sense (a killed
/// recording's open chunk). Also the summary's own message count (-1
/// when streaming).
fn python_mcap(path: &Path, seeking: bool) -> (std::collections::BTreeMap<String, u64>, i64) {
    let script = r#"
import json, sys
from mcap.reader import make_reader, NonSeekingReader
path, seeking = sys.argv[1], sys.argv[2] == "1"
counts, total = {}, -1
with open(path, "rb") as f:
    if seeking:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        total = summary.statistics.message_count
        for _schema, channel, _message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    else:
        try:
            for _schema, channel, _message in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
        except Exception as e:
            print("stopped: %r" % e, file=sys.stderr)
print(json.dumps({"counts": counts, "total": total}))
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(path)
        .arg(if seeking { "1" } else { "0" })
        .output()
        .expect("python3 with the mcap package (make deps installs it: python3 -m pip install mcap)");
    assert!(out.status.success(), "the Python mcap reader failed on {}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let counts = v["counts"].as_object().unwrap().iter().map(|(k, n)| (k.clone(), n.as_u64().unwrap())).collect();
    (counts, v["total"].as_i64().unwrap())
}

#[test]
fn sigint_and_sigterm_finish_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let input = looped_demo(dir.path(), 30);
    for (sig, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        let p = |n: &str| dir.path().join(format!("{sig}-{n}"));
        let (out, csv, mcap, video) = (p("r.jsonl"), p("r.csv"), p("r.mcap"), p("a.mp4"));
        let mut child = spawn_read(&input, &["--out", s(&out), "--csv", s(&csv), "--mcap", s(&mcap), "--annotate", s(&video)]);
        wait_for_lines(&mut child, &out, 45);
        signal(&child, sig);
        let (status, err) = finish(child);
        assert_eq!(status, Some(code), "{err}");
        assert!(err.contains("interrupted by SIG") && err.contains("every output finished"), "{err}");
        // Stopped by the signal, not by a damaged file.
        assert!(!err.contains("damaged or truncated") && err.contains("of the 1800 its container states"), "{err}");
        let readings = codewheel::output::read_json_lines(&out).unwrap();
        let n = readings.len();
        assert!((45..1800).contains(&n), "{n} frames");
        assert!(readings.iter().enumerate().all(|(i, f)| f.frame == i as u64), "frames in order, none lost");
        assert!(err.contains(&format!("{n} frames in")), "the summary is printed: {err}");
        let rows: usize = readings.iter().flat_map(|f| &f.robots).map(|r| r.wheels.len()).sum();
        assert_eq!(lines(&csv), 1 + rows, "every CSV row written");
        // The MCAP is complete: the summary reads, and holds every frame.
        let (counts, total) = python_mcap(&mcap, true);
        assert_eq!(counts["/codewheel/readings"], n as u64, "{counts:?}");
        assert_eq!(counts["/codewheel/image_annotated"], n as u64, "{counts:?}");
        assert_eq!(total as u64, counts.values().sum::<u64>());
        // The video is closed: its index is there, with every frame.
        assert_eq!(decoded_frames(&video), n as u64);
    }
}

#[test]
fn sigkill_loses_at_most_a_second_of_the_mcap_and_the_mkv_stays_readable() {
    let dir = tempfile::tempdir().unwrap();
    let input = looped_demo(dir.path(), 30);
    let (out, mcap, video) = (dir.path().join("r.jsonl"), dir.path().join("r.mcap"), dir.path().join("a.mkv"));
    let mut child = spawn_read(&input, &["--out", s(&out), "--mcap", s(&mcap), "--annotate", s(&video)]);
    wait_for_lines(&mut child, &out, 400);
    signal(&child, libc::SIGKILL);
    let (status, _) = finish(child);
    assert_eq!(status, None, "killed");
    let written = lines(&out) as u64;
    let (counts, _) = python_mcap(&mcap, false);
    let kept = counts.get("/codewheel/readings").copied().unwrap_or(0);
    // The open chunk holds at most a second of frames (30 at 30 fps), and
    // the frame in hand may be in the JSON Lines but not yet in the MCAP.
    let chunk = (30.0 * codewheel::output::mcap::CHUNK_NANOS as f64 / 1e9).ceil() as u64;
    assert!(kept <= written && written - kept <= chunk + 1, "{kept} of {written} frames kept in the MCAP");
    assert_eq!(counts.get("/codewheel/joint_states").copied().unwrap_or(0), kept, "{counts:?}");
    // A killed Matroska file keeps its frames up to its last cluster.
    let frames = decoded_frames(&video);
    assert!(frames > 0 && frames <= written, "{frames} frames readable from the killed mkv, {written} written");
}

/// `simulate` of a 5000-frame drive into `video` and `out`, as a child
/// whose stderr is piped.
fn simulate_5000_frames(video: &Path, out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["simulate", "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))])
        .args(["--frames", "5000", "--seed", "3", "--scene", "trajectory", "--no-png", "--video", s(video), "--out", s(out)])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn simulate_video_is_closed_on_sigint() {
    let dir = tempfile::tempdir().unwrap();
    let (out, video) = (dir.path().join("sim"), dir.path().join("v.mp4"));
    let mut child = simulate_5000_frames(&video, &out);
    let truth = out.join("truth.jsonl");
    wait_for_lines(&mut child, &truth, 10);
    signal(&child, libc::SIGINT);
    let (status, err) = finish(child);
    assert_eq!(status, Some(130), "{err}");
    let n = lines(&truth) as u64;
    assert!(n < 5000 && err.contains(&format!("wrote {n} of 5000 frames")), "{err}");
    assert_eq!(decoded_frames(&video), n, "the video holds every frame of the truth");
}

#[test]
fn a_killed_simulate_leaves_an_mp4_that_plays_up_to_its_last_fragment() {
    let dir = tempfile::tempdir().unwrap();
    let (out, video) = (dir.path().join("sim"), dir.path().join("v.mp4"));
    let mut child = simulate_5000_frames(&video, &out);
    let truth = out.join("truth.jsonl");
    wait_for_lines(&mut child, &truth, 200);
    signal(&child, libc::SIGKILL);
    let (status, _) = finish(child);
    assert_eq!(status, None, "killed");
    let written = lines(&truth) as u64;
    // The fragments before the open one are whole: at most the open
    // fragment (a keyframe interval, 30 frames), the frames inside the
    // encoder (x264's lookahead) and the file's last buffer are lost.
    let frames = decoded_frames(&video);
    assert!(frames <= written && frames + 90 >= written, "{frames} frames readable from the killed mp4, {written} written");
    let times = ffprobe(&video, &[], "frame=best_effort_timestamp_time");
    let times: Vec<f64> = times.lines().filter_map(|l| l.trim().trim_end_matches(',').parse().ok()).collect();
    assert_eq!(times.len() as u64, frames, "every frame has its timestamp");
    assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
}

#[test]
fn a_second_run_on_the_same_outputs_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let input = looped_demo(dir.path(), 30);
    let (out, mcap, ann) = (dir.path().join("r.jsonl"), dir.path().join("r.mcap"), dir.path().join("frames"));
    let mut first = spawn_read(&input, &["--out", s(&out), "--mcap", s(&mcap), "--annotate", s(&ann)]);
    wait_for_lines(&mut first, &out, 10);
    let other = dir.path().join("other.jsonl");
    for (flag, path) in [("--out", &out), ("--mcap", &mcap), ("--annotate", &ann)] {
        let o = if flag == "--out" { vec![flag, s(path)] } else { vec!["--out", s(&other), flag, s(path)] };
        let second = spawn_read(&input, &o);
        let (status, err) = finish(second);
        assert_eq!(status, Some(1), "{flag}: {err}");
        assert!(err.contains(s(path)) && err.contains("another process is writing"), "{flag}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    signal(&first, libc::SIGINT);
    let (status, err) = finish(first);
    assert_eq!(status, Some(130), "{err}");
    // The first run's outputs are its own: every line a frame, in order.
    let readings = codewheel::output::read_json_lines(&out).unwrap();
    assert!(readings.iter().enumerate().all(|(i, f)| f.frame == i as u64));
    let (counts, _) = python_mcap(&mcap, true);
    assert_eq!(counts["/codewheel/readings"], readings.len() as u64);
}

/// `codewheel read` on the demo with a file-size limit of `bytes` on its
/// process (setrlimit RLIMIT_FSZ, as `ulimit -f` does); exit code and stderr.
fn read_demo_limited(bytes: u64, extra: &[&str]) -> (Option<i32>, String) {
    let mut args = vec![
        "read".to_string(),
        s(&root("fixtures/demo/demo.mp4")).into(),
        "--rig".into(),
        s(&root("fixtures/demo/rig.json")).into(),
        "--calib".into(),
        s(&root("calib/sim-640x480.yaml")).into(),
    ];
    args.extend(extra.iter().map(|a| a.to_string()));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_codewheel"));
    cmd.args(&args).stdout(Stdio::null()).stderr(Stdio::piped());
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            let lim = libc::rlimit { rlim_cur: bytes, rlim_max: bytes };
            if libc::setrlimit(RLIMIT_FSZ, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The child starts with SIGXFSZ at its default (a kill), as
            // from a shell: the binary itself must turn it into an error.
            libc::signal(libc::SIGXFSZ, libc::SIG_DFL);
            Ok(())
        });
    }
    finish(cmd.spawn().unwrap())
}

#[test]
fn a_file_size_limit_on_the_annotated_output_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    // The readings go to stdout (not limited); the annotated frames
    // (about 100 kB of H.264, 30 kB a PNG) do not fit.
    let limit = 20_000;
    for target in ["a.mp4", "a.mkv", "a.avi", "frames"] {
        let ann = dir.path().join(target);
        let (status, err) = read_demo_limited(limit, &["--annotate", s(&ann)]);
        assert_eq!(status, Some(1), "{target}: {err}");
        assert!(err.contains(s(&ann)), "{target}: the error names the file: {err}");
        assert!(!err.contains("annotated frames:"), "{target}: no success note: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Without the limit the same run succeeds (the limit is what fails).
    let ann = dir.path().join("b.mp4");
    let (status, err) = read_demo_limited(1 << 40, &["--out", s(&dir.path().join("b.jsonl")), "--annotate", s(&ann)]);
    assert_eq!(status, Some(0), "{err}");
    assert_eq!(decoded_frames(&ann), 60);
}

#[test]
fn a_file_size_limit_on_the_mcap_or_the_readings_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    for flag in ["--mcap", "--out", "--csv"] {
        let path = dir.path().join(format!("r{flag}"));
        let (status, err) = read_demo_limited(5_000, &["--max-frames", "60", flag, s(&path)]);
        assert_eq!(status, Some(1), "{flag}: {err}");
        assert!(err.contains(s(&path)) && err.contains("too large"), "{flag}: {err}");
    }
}

#[test]
fn simulate_video_under_a_file_size_limit_fails_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("v.mp4");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_codewheel"));
    cmd.args(["simulate", "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))])
        .args(["--frames", "40", "--seed", "3", "--noise", "2", "--no-png", "--video", s(&video), "--out", s(&dir.path().join("sim"))])
        .stderr(Stdio::piped());
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit { rlim_cur: 60_000, rlim_max: 60_000 };
            libc::setrlimit(RLIMIT_FSZ, &lim);
            Ok(())
        });
    }
    let (status, err) = finish(cmd.spawn().unwrap());
    assert_eq!(status, Some(1), "{err}");
    assert!(err.contains(s(&video)) && !err.contains("wrote 40"), "{err}");
}
