//! The throughput matrix (docs/performance.md, "The matrix"): for each
//! resolution (640x480, 1280x720, 1920x1080, 3840x2160), robot count (1, 4,
//! 16, 32) and noise (0, 0.3), a simulated H.264 clip of the robots driving,
//! encoded again as a camera sends it (libx264, CRF 23), and on it, paired
//! in the same run (alternating, the median of the runs):
//! - `codewheel read` as a whole process (start-up included): frames/s;
//! - the cost of one more robot: `read`'s CPU (user and system, every
//!   thread) beyond the decoder's own CPU on the same clip, in milliseconds
//!   per robot-frame and per wheel-frame;
//! - FFmpeg's single-threaded decode-only (`ffmpeg -threads 1 ... -f null -`):
//!   frames/s, and the ratio of the two;
//! - the decoder alone, as `read` decodes (the library's `Source`, grey
//!   frames), in this process: frames/s;
//! - the read's memory high-water mark (the child's `ru_maxrss`) and its
//!   wheels read `ok`;
//! - the read's memory high-water mark over the first half of the clip
//!   (`--max-frames`): memory that stays flat is the same for both;
//! - the start-up: from the start of `read` to its first readings line on
//!   stdout, on the clip and on the clip's first frame as a PNG (the
//!   pipeline's own start-up, no FFmpeg); the decoder's first frame (the
//!   decoder opening the file and decoding one frame, in this process); and
//!   `--version`.
//!
//! `cargo bench --bench matrix` runs it all (long: the clips are rendered
//! first). `CODEWHEEL_MATRIX=quick` runs the targets only (640x480 one
//! robot at noise 0 and 0.3, 1920x1080 four robots at noise 0 and 0.3, and
//! 1920x1080 32 robots at noise 0.3); `CODEWHEEL_MATRIX_CELLS` names cells instead, as
//! `WIDTHxHEIGHT:ROBOTS:NOISE` separated by commas (`3840x2160:16:0`);
//! `CODEWHEEL_MATRIX_FRAMES` sets the clip length (default 300),
//! `CODEWHEEL_MATRIX_RUNS` the runs of each command (default 3). A table in
//! Markdown goes to stdout.

#[path = "common/mod.rs"]
mod common;

use codewheel::source::{DeviceRequest, Input, Source};
use common::{calib, rig, WIDE_LENS_PAST};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The camera height (metres) that fits `n` of the demo's robots in the
/// view: the demo's 0.8 m for one, higher for more (the same at every
/// resolution: the calibrations share their field of view).
fn camera_height(n: usize, w: u32, h: u32) -> f64 {
    let wide = f64::from(w) / f64::from(h) > 1.5;
    match (n, wide) {
        (1, _) => 0.8,
        (2..=4, true) => 1.5,
        (2..=4, false) => 1.3,
        (5..=WIDE_LENS_PAST, true) => 2.4,
        (5..=WIDE_LENS_PAST, false) => 2.2,
        // The wider lens.
        (_, _) => 2.2,
    }
}

/// The CPU time (user and system, every thread) this process has used.
fn own_cpu() -> Duration {
    // SAFETY: getrusage fills the rusage it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    cpu_of(&usage)
}

fn cpu_of(usage: &libc::rusage) -> Duration {
    let t = |v: libc::timeval| Duration::new(v.tv_sec as u64, v.tv_usec as u32 * 1000);
    t(usage.ru_utime) + t(usage.ru_stime)
}

/// A whole process's run: its wall time, CPU time (user and system, every
/// thread), peak resident set (MB) and stderr.
struct Ran {
    wall: Duration,
    cpu: Duration,
    rss_mb: f64,
    stderr: String,
}

/// Runs a whole process to its end.
// The child is reaped by `wait4` (for its own rusage), which clippy does not see.
#[allow(clippy::zombie_processes)]
fn run(cmd: &mut Command) -> Ran {
    let started = Instant::now();
    let child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let mut stderr = child.stderr.unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut s).ok();
        s
    });
    let mut status = 0;
    // SAFETY: an rusage filled by wait4 for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let wall = started.elapsed();
    let err = reader.join().unwrap_or_default();
    assert!(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "{cmd:?} failed: {err}");
    Ran { wall, cpu: cpu_of(&usage), rss_mb: usage.ru_maxrss as f64 / 1024.0, stderr: err }
}

/// The time from the start of `cmd` to its first line on stdout (the first
/// frame's readings: the JSON Lines writer flushes each line); the rest of
/// its output is drained and the child reaped.
fn first_line(cmd: &mut Command) -> Duration {
    let started = Instant::now();
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut out, &mut line).unwrap();
    let first = started.elapsed();
    assert!(line.starts_with('{'), "{cmd:?} wrote no readings line: {line:?}");
    std::io::copy(&mut out, &mut std::io::sink()).unwrap();
    assert!(child.wait().unwrap().success(), "{cmd:?} failed");
    first
}

/// One cell, `WIDTHxHEIGHT:ROBOTS:NOISE`.
fn parse_cell(text: &str) -> (u32, u32, usize, f64) {
    let bad = || panic!("CODEWHEEL_MATRIX_CELLS: {text:?} is not WIDTHxHEIGHT:ROBOTS:NOISE (3840x2160:16:0)");
    let parts: Vec<&str> = text.trim().split(':').collect();
    let [size, n, noise] = parts[..] else { bad() };
    let (w, h) = size.split_once('x').unwrap_or_else(|| bad());
    (
        w.parse().unwrap_or_else(|_| bad()),
        h.parse().unwrap_or_else(|_| bad()),
        n.parse().unwrap_or_else(|_| bad()),
        noise.parse().unwrap_or_else(|_| bad()),
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a filter that is not ours skips the matrix.
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    if !args.is_empty() && !args.iter().any(|a| "matrix".contains(a.as_str())) {
        return;
    }
    let quick = std::env::var("CODEWHEEL_MATRIX").is_ok_and(|v| v == "quick");
    let frames: usize = env_or("CODEWHEEL_MATRIX_FRAMES", 300);
    let runs: usize = env_or("CODEWHEEL_MATRIX_RUNS", 3);
    let cells: Vec<(u32, u32, usize, f64)> = if let Ok(list) = std::env::var("CODEWHEEL_MATRIX_CELLS") {
        list.split(',').map(parse_cell).collect()
    } else if quick {
        vec![(640, 480, 1, 0.0), (640, 480, 1, 0.3), (1920, 1080, 4, 0.0), (1920, 1080, 4, 0.3), (1920, 1080, 32, 0.3)]
    } else {
        let mut v = Vec::new();
        for (w, h) in [(640, 480), (1280, 720), (1920, 1080), (3840, 2160)] {
            for n in [1, 4, 16, 32] {
                for noise in [0.0, 0.3] {
                    v.push((w, h, n, noise));
                }
            }
        }
        v
    };
    let bin = env!("CARGO_BIN_EXE_codewheel");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let version: Vec<f64> = (0..runs.max(5)).map(|_| run(Command::new(bin).arg("--version")).wall.as_secs_f64()).collect();
    println!("`codewheel --version`: {:.0} ms (median of {})\n", 1e3 * median(version.clone()), version.len());
    println!("| frames | robots | noise | read, frames/s | ffmpeg -threads 1 decode-only, frames/s | read / ffmpeg | decoder alone (grey), frames/s | read / decoder | read CPU, ms a frame | decoder's CPU, ms a frame | beyond decoding, CPU ms per robot-frame | per wheel-frame | wheels ok | read VmHWM, MB | VmHWM, first half, MB | start-up: first readings | start-up, first frame as PNG | decoder's first frame |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (w, h, n, noise) in cells {
        let (rig, calib) = (rig(d, n), calib(d, w, h, n));
        let rendered = d.join(format!("{w}x{h}-{n}-{noise}-rendered.mp4"));
        let video = d.join(format!("{w}x{h}-{n}-{noise}.mp4"));
        let made = Instant::now();
        run(Command::new(bin)
            .args(["simulate", "--scene", "trajectory", "--supersample", "2", "--seed", "5", "--speed", "0.2", "--wobble", "3"])
            .args([
                "--rig".as_ref(),
                rig.as_os_str(),
                "--calib".as_ref(),
                calib.as_os_str(),
                "--out".as_ref(),
                d.join("sim").as_os_str(),
                "--video".as_ref(),
                rendered.as_os_str(),
            ])
            .args([
                "--no-png",
                "--frames",
                &frames.to_string(),
                "--noise",
                &noise.to_string(),
                "--camera-height",
                &camera_height(n, w, h).to_string(),
            ]));
        // As a real camera sends it: H.264 at CRF 23 (about 10 Mbit/s at
        // 1080p with 32 robots at noise 0.3), where the simulator's own
        // encoding keeps nearly every detail.
        run(Command::new("ffmpeg")
            .args(["-loglevel", "error", "-y", "-i"])
            .arg(&rendered)
            .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "23"])
            .arg(&video));
        std::fs::remove_file(&rendered).ok();
        eprintln!("{w}x{h}, {n} robots, noise {noise}: {frames} frames rendered and encoded in {:.0} s", made.elapsed().as_secs_f64());
        let out = d.join("r.jsonl");
        let read = |extra: &[&str]| {
            let mut c = Command::new(bin);
            c.arg("read").arg(&video).arg("--rig").arg(&rig).arg("--calib").arg(&calib).arg("--out").arg(&out).args(extra);
            run(&mut c)
        };
        // The clip's first frame as an image: the pipeline's start-up without FFmpeg.
        let png = d.join("first.png");
        run(Command::new("ffmpeg").args(["-loglevel", "error", "-y", "-i"]).arg(&video).args(["-frames:v", "1"]).arg(&png));
        let first_readings = |input: &Path, extra: &[&str]| {
            first_line(Command::new(bin).arg("read").arg(input).arg("--rig").arg(&rig).arg("--calib").arg(&calib).args(extra))
        };
        let (mut r_fps, mut f_fps, mut o_fps, mut hwm, mut half, mut start, mut start_png, mut first) =
            (vec![], vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
        let (mut r_cpu, mut o_cpu, mut beyond) = (vec![], vec![], vec![]);
        let mut ok_wheels = String::new();
        for _ in 0..runs {
            let ran = read(&[]);
            r_fps.push(frames as f64 / ran.wall.as_secs_f64());
            hwm.push(ran.rss_mb);
            if let Some(line) = ran.stderr.lines().find(|l| l.contains("wheels ok")) {
                let ok: f64 = line.split("wheels ok ").nth(1).and_then(|t| t.split(',').next()).and_then(|t| t.parse().ok()).unwrap_or(0.0);
                ok_wheels = format!("{:.1}%", 100.0 * ok / (frames * n * 2) as f64);
            }
            let ffmpeg =
                run(Command::new("ffmpeg").args(["-threads", "1", "-loglevel", "error", "-i"]).arg(&video).args(["-f", "null", "-"]));
            f_fps.push(frames as f64 / ffmpeg.wall.as_secs_f64());
            let (t, cpu) = (Instant::now(), own_cpu());
            let input = Input::Video(video.clone());
            let decoded = Source::open(&input, 30.0, DeviceRequest::default()).unwrap().filter(|f| f.image.is_ok()).count();
            o_fps.push(decoded as f64 / t.elapsed().as_secs_f64());
            // The decoder's CPU as `read` spends it (its decoder thread and FFmpeg's).
            let decoding = own_cpu().saturating_sub(cpu);
            r_cpu.push(1e3 * ran.cpu.as_secs_f64() / frames as f64);
            o_cpu.push(1e3 * decoding.as_secs_f64() / frames as f64);
            beyond.push(1e3 * (ran.cpu.as_secs_f64() - decoding.as_secs_f64()) / (frames * n) as f64);
            half.push(read(&["--max-frames", &(frames / 2).max(1).to_string()]).rss_mb);
            start.push(first_readings(&video, &[]).as_secs_f64());
            // The reader a video gets (an image alone gets `blur`).
            start_png.push(first_readings(&png, &["--reader", "motion"]).as_secs_f64());
            // The decoder opening the file and decoding one frame.
            let t = Instant::now();
            let mut decoder = codewheel::av::Decoder::open(video.to_str().unwrap(), &Default::default()).unwrap();
            assert!(matches!(decoder.next_frame(), Some(codewheel::av::Decoded::Frame { .. })));
            first.push(t.elapsed().as_secs_f64());
        }
        let (r, f, o) = (median(r_fps), median(f_fps), median(o_fps));
        let per_robot = median(beyond);
        println!(
            "| {w}x{h}, {frames} | {n} | {noise} | {r:.1} | {f:.1} | {:.2} | {o:.1} | {:.2} | {:.1} | {:.1} | {per_robot:.3} | {:.3} | {ok_wheels} | {:.0} | {:.0} | {:.0} ms | {:.0} ms | {:.0} ms |",
            r / f,
            r / o,
            median(r_cpu),
            median(o_cpu),
            per_robot / 2.0,
            median(hwm),
            median(half),
            1e3 * median(start),
            1e3 * median(start_png),
            1e3 * median(first)
        );
    }
}
