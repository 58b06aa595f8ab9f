//! Soak: a long stream through the whole `codewheel read` with `--out
//! --mcap --csv --annotate`, as a child process, checking that memory stays
//! flat and that no frame is lost. Not a timing: it fails (panics) when
//! the resident memory of the second half of the run grows past the first
//! half's by more than `GROWTH_LIMIT_MB`, or when the readings lines, CSV
//! rows or MCAP messages differ from the frames read.
//!
//! `cargo bench --bench soak` streams 30 minutes of frames (54000 at 30
//! frames/s: the committed demo looped); `CODEWHEEL_SOAK_MINUTES=2` is the
//! short setting. Results go to docs/performance.md ("Soak").

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Growth of the resident set allowed between the first and the last
/// quarter of the run (MB): caches settling, not a leak of frames.
const GROWTH_LIMIT_MB: f64 = 16.0;

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// The demo looped to `frames` frames, as MPEG-4 part 2 (small and quick to write).
fn long_input(dir: &Path, frames: usize) -> PathBuf {
    let out = dir.join("soak.mkv");
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-stream_loop", "-1", "-i"])
        .arg(root("fixtures/demo/demo.mp4"))
        .args(["-frames:v", &frames.to_string(), "-c:v", "mpeg4", "-q:v", "3"])
        .arg(&out)
        .status()
        .expect("ffmpeg runs (make deps installs it)");
    assert!(status.success(), "ffmpeg could not write {}", out.display());
    out
}

/// A field of /proc/PID/status in kB (VmRSS, VmHWM).
fn status_kb(pid: u32, field: &str) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() {
    // `cargo bench` passes `--bench`; a filter that is not ours skips the soak.
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    if !args.is_empty() && !args.iter().any(|a| "soak".contains(a.as_str())) {
        return;
    }
    let minutes: f64 = std::env::var("CODEWHEEL_SOAK_MINUTES").ok().and_then(|v| v.parse().ok()).unwrap_or(30.0);
    let frames = (minutes * 60.0 * 30.0).round().max(60.0) as usize;
    let dir = tempfile::tempdir().unwrap();
    let made = Instant::now();
    let input = long_input(dir.path(), frames);
    eprintln!("soak: {frames} frames ({minutes} min at 30 frames/s) made in {:.0} s", made.elapsed().as_secs_f64());
    let p = |n: &str| dir.path().join(n);
    let (out, csv, mcap, video) = (p("r.jsonl"), p("r.csv"), p("r.mcap"), p("a.mp4"));
    let started = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .arg("read")
        .arg(&input)
        .arg("--rig")
        .arg(root("fixtures/demo/rig.json"))
        .arg("--calib")
        .arg(root("calib/sim-640x480.yaml"))
        .args(["--out", out.to_str().unwrap(), "--csv", csv.to_str().unwrap()])
        .args(["--mcap", mcap.to_str().unwrap(), "--annotate", video.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // (seconds since start, resident set in MB, frames written)
    let mut samples: Vec<(f64, f64, usize)> = Vec::new();
    let mut hwm = 0.0;
    while child.try_wait().unwrap().is_none() {
        if let Some(rss) = status_kb(child.id(), "VmRSS:") {
            let lines = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
            samples.push((started.elapsed().as_secs_f64(), rss / 1024.0, lines as usize));
            hwm = status_kb(child.id(), "VmHWM:").unwrap_or(hwm);
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    let output = child.wait_with_output().unwrap();
    let elapsed = started.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "read failed: {err}");
    let readings = codewheel::output::read_json_lines(&out).unwrap();
    assert_eq!(readings.len(), frames, "readings lines = frames: {err}");
    assert!(readings.iter().enumerate().all(|(i, f)| f.frame == i as u64 && f.error.is_none()), "every frame, in order, read");
    let rows: usize = readings.iter().flat_map(|f| &f.robots).map(|r| r.wheels.len()).sum();
    let csv_rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    assert_eq!(csv_rows, rows, "CSV rows = wheel readings");
    let bytes = std::fs::read(&mcap).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("MCAP summary");
    let per_channel = &summary.stats.as_ref().unwrap().channel_message_counts;
    let readings_channel = summary.channels.values().find(|c| c.topic == "/codewheel/readings").unwrap().id;
    assert_eq!(per_channel[&readings_channel] as usize, frames, "MCAP readings messages = frames");
    // Memory: the first and the last quarter of the samples taken while frames flowed.
    let flowing: Vec<_> = samples.iter().filter(|s| s.2 > 0).collect();
    assert!(flowing.len() >= 8, "too few samples ({}) to judge memory", flowing.len());
    let q = flowing.len() / 4;
    let mean = |s: &[&(f64, f64, usize)]| s.iter().map(|x| x.1).sum::<f64>() / s.len() as f64;
    let (first, last) = (mean(&flowing[..q]), mean(&flowing[flowing.len() - q..]));
    let max_last = flowing[flowing.len() - q..].iter().map(|x| x.1).fold(0.0, f64::max);
    eprintln!(
        "soak: {frames} frames in {elapsed:.0} s ({:.1} frames/s); resident {first:.1} MB in the first quarter, {last:.1} MB in the last (max {max_last:.1}), VmHWM {:.1} MB; {} readings lines, {csv_rows} CSV rows, {} MCAP readings messages; MCAP {:.0} MB, video {:.0} MB",
        frames as f64 / elapsed,
        hwm / 1024.0,
        readings.len(),
        per_channel[&readings_channel],
        bytes.len() as f64 / 1e6,
        std::fs::metadata(&video).map(|m| m.len()).unwrap_or(0) as f64 / 1e6,
    );
    assert!(last - first <= GROWTH_LIMIT_MB, "resident memory grew from {first:.1} MB to {last:.1} MB");
}
