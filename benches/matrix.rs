//! The throughput matrix (docs/performance.md, "The matrix"): for each
//! resolution (640x480, 1280x720, 1920x1080, 3840x2160), robot count (1, 4,
//! 16) and noise (0, 0.5), a simulated H.264 clip of the robots driving, and
//! on it, paired in the same run (alternating, the median of the runs):
//! - `codewheel read` as a whole process (start-up included): frames/s;
//! - FFmpeg's single-threaded decode-only (`ffmpeg -threads 1 ... -f null -`):
//!   frames/s, and the ratio of the two;
//! - the decoder alone, as `read` decodes (the library's `Source`, grey
//!   frames), in this process: frames/s;
//! - the read's memory high-water mark (the child's `ru_maxrss`) and its
//!   wheels read `ok`;
//! - the start-up: `read --max-frames 1` as a whole process, the decoder's
//!   first frame (the decoder opening the file and decoding one frame, in this
//!   process) and `--version`.
//!
//! `cargo bench --bench matrix` runs it all (long: the clips are rendered
//! first). `CODEWHEEL_MATRIX=quick` runs the issue's two targets only
//! (640x480 one robot at noise 0.3, 1920x1080 four robots at noise 0 and
//! 0.3); `CODEWHEEL_MATRIX_FRAMES` sets the clip length (default 300),
//! `CODEWHEEL_MATRIX_RUNS` the runs of each command (default 3). A table in
//! Markdown goes to stdout.

use codewheel::source::{DeviceRequest, Input, Source};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// A rig of `n` copies of the demo's robot, tags 0 to n - 1.
fn rig(dir: &Path, n: usize) -> PathBuf {
    let codebook = root("fixtures/codebooks/2x10-2.json");
    let wheel = |name: &str, y: f64| {
        format!(
            r#"{{ "name": "{name}", "center": [0.0, {y}, -0.03], "axle": [0.0, 1.0, 0.0], "up": [0.0, 0.0, 1.0], "radius": 0.055, "width": 0.012, "codebook": {:?} }}"#,
            codebook.to_str().unwrap()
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
    std::fs::write(&path, format!(r#"{{ "format": "codewheel-rig/2", "tag_family": "tag36h11", "robots": [{}] }}"#, robots.join(", ")))
        .unwrap();
    path
}

/// The simulator's camera at `w x h`, the same field of view across.
fn calib(dir: &Path, w: u32, h: u32) -> PathBuf {
    let path = dir.join(format!("sim-{w}x{h}.yaml"));
    codewheel::camera::Camera::centred(w, h, 700.0 * f64::from(w) / 640.0, [-0.05, 0.01, 0.0, 0.0, 0.0]).save(&path).unwrap();
    path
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
        (_, true) => 2.4,
        (_, false) => 2.2,
    }
}

/// A whole process's wall time, peak resident set (MB) and stderr.
// The child is reaped by `wait4` (for its own rusage), which clippy does not see.
#[allow(clippy::zombie_processes)]
fn run(cmd: &mut Command) -> (Duration, f64, String) {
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
    (wall, usage.ru_maxrss as f64 / 1024.0, err)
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
    let cells: Vec<(u32, u32, usize, f64)> = if quick {
        vec![(640, 480, 1, 0.3), (1920, 1080, 4, 0.0), (1920, 1080, 4, 0.3)]
    } else {
        let mut v = Vec::new();
        for (w, h) in [(640, 480), (1280, 720), (1920, 1080), (3840, 2160)] {
            for n in [1, 4, 16] {
                for noise in [0.0, 0.5] {
                    v.push((w, h, n, noise));
                }
            }
        }
        v
    };
    let bin = env!("CARGO_BIN_EXE_codewheel");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let version: Vec<f64> = (0..runs.max(5)).map(|_| run(Command::new(bin).arg("--version")).0.as_secs_f64()).collect();
    println!("`codewheel --version`: {:.0} ms (median of {})\n", 1e3 * median(version.clone()), version.len());
    println!("| frames | robots | noise | read, frames/s | ffmpeg -threads 1 decode-only, frames/s | read / ffmpeg | decoder alone (grey), frames/s | read / decoder | wheels ok | read VmHWM, MB | start-up: read --max-frames 1 | decoder's first frame |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (w, h, n, noise) in cells {
        let (rig, calib) = (rig(d, n), calib(d, w, h));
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
                video.as_os_str(),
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
        eprintln!("{w}x{h}, {n} robots, noise {noise}: {frames} frames rendered in {:.0} s", made.elapsed().as_secs_f64());
        let out = d.join("r.jsonl");
        let read = |extra: &[&str]| {
            let mut c = Command::new(bin);
            c.arg("read").arg(&video).arg("--rig").arg(&rig).arg("--calib").arg(&calib).arg("--out").arg(&out).args(extra);
            run(&mut c)
        };
        let (mut r_fps, mut f_fps, mut o_fps, mut hwm, mut start, mut first) = (vec![], vec![], vec![], vec![], vec![], vec![]);
        let mut ok_wheels = String::new();
        for _ in 0..runs {
            let (wall, rss, err) = read(&[]);
            r_fps.push(frames as f64 / wall.as_secs_f64());
            hwm.push(rss);
            if let Some(line) = err.lines().find(|l| l.contains("wheels ok")) {
                let ok: f64 = line.split("wheels ok ").nth(1).and_then(|t| t.split(',').next()).and_then(|t| t.parse().ok()).unwrap_or(0.0);
                ok_wheels = format!("{:.1}%", 100.0 * ok / (frames * n * 2) as f64);
            }
            let (wall, _, _) =
                run(Command::new("ffmpeg").args(["-threads", "1", "-loglevel", "error", "-i"]).arg(&video).args(["-f", "null", "-"]));
            f_fps.push(frames as f64 / wall.as_secs_f64());
            let t = Instant::now();
            let input = Input::Video(video.clone());
            let decoded = Source::open(&input, 30.0, DeviceRequest::default()).unwrap().filter(|f| f.image.is_ok()).count();
            o_fps.push(decoded as f64 / t.elapsed().as_secs_f64());
            start.push(read(&["--max-frames", "1"]).0.as_secs_f64());
            // The decoder opening the file and decoding one frame.
            let t = Instant::now();
            let mut decoder = codewheel::source::av::Decoder::open(video.to_str().unwrap(), &Default::default()).unwrap();
            assert!(matches!(decoder.next_frame(), Some(codewheel::source::av::Decoded::Frame { .. })));
            first.push(t.elapsed().as_secs_f64());
        }
        let (r, f, o) = (median(r_fps), median(f_fps), median(o_fps));
        println!(
            "| {w}x{h}, {frames} | {n} | {noise} | {r:.1} | {f:.1} | {:.2} | {o:.1} | {:.2} | {ok_wheels} | {:.0} | {:.0} ms | {:.0} ms |",
            r / f,
            r / o,
            median(hwm),
            1e3 * median(start),
            1e3 * median(first)
        );
    }
}
