//! The FFmpeg decoder of `codewheel::av` against outside readers of
//! the same files: its grey frames against ffmpeg's own grey output and
//! against the BGR-then-grey conversion videos were read with before
//! (ffmpeg's BGR output, OpenCV's `cvtColor`); its timestamps against
//! ffprobe's for a clip with B-frames, to the last frame; and the message
//! when FFmpeg's libraries are missing. ffmpeg and ffprobe come with `make deps`.

mod common;
use common::*;

use codewheel::av::{Decoded, Decoder, OpenOptions};
use opencv::prelude::*;
use std::path::Path;
use std::process::Command;

/// Every frame of `video` as the decoder gives it: pixels and timestamp.
fn decode(video: &Path) -> Vec<(Vec<u8>, Option<f64>)> {
    let mut d = Decoder::open(s(video), &OpenOptions::default()).unwrap();
    let mut out = Vec::new();
    while let Some(step) = d.next_frame() {
        match step {
            Decoded::Frame { image, time_s, .. } => out.push((image.into_raw(), time_s)),
            Decoded::Bad { reason, .. } | Decoded::Lost(reason) => panic!("{}: {reason}", video.display()),
        }
    }
    out
}

/// `video`'s frames as ffmpeg writes them in `pix_fmt`, raw, one after the other.
fn ffmpeg_raw(video: &Path, pix_fmt: &str) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i", s(video), "-f", "rawvideo", "-pix_fmt", pix_fmt, "-"])
        .output()
        .expect("ffmpeg runs (make deps installs it)");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out.stdout
}

/// The mean and the largest absolute difference of two equal-length buffers.
fn difference(a: &[u8], b: &[u8]) -> (f64, u8) {
    assert_eq!(a.len(), b.len());
    let (mut sum, mut max) = (0u64, 0u8);
    for (x, y) in a.iter().zip(b) {
        let d = x.abs_diff(*y);
        sum += u64::from(d);
        max = max.max(d);
    }
    (sum as f64 / a.len().max(1) as f64, max)
}

/// A 1-second test clip: a moving colour pattern, so that chroma is not
/// flat, in limited-range yuv420p H.264 with B-frames.
fn clip(dir: &Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = dir.join(name);
    let mut args = vec!["-f", "lavfi", "-i", "testsrc2=size=320x240:rate=25:duration=1", "-c:v", "libx264", "-preset", "fast"];
    args.extend_from_slice(extra);
    args.push(s(&out));
    ffmpeg(&args);
    out
}

/// `video`'s frames through the conversion videos were read with before:
/// BGR from swscale (ffmpeg's `bgr24`), then OpenCV's BGR to grey.
fn bgr_then_grey(video: &Path) -> Vec<u8> {
    let bgr = ffmpeg_raw(video, "bgr24");
    let (w, h) = video_size(video);
    let mut old = Vec::with_capacity(bgr.len() / 3);
    for frame in bgr.chunks(w as usize * h as usize * 3) {
        let m = opencv::core::Mat::new_rows_cols_with_data(h as i32, w as i32 * 3, frame).unwrap();
        let m = m.reshape(3, h as i32).unwrap();
        let mut g = opencv::core::Mat::default();
        opencv::imgproc::cvt_color(&m, &mut g, opencv::imgproc::COLOR_BGR2GRAY, 0).unwrap();
        old.extend_from_slice(g.data_bytes().unwrap());
    }
    old
}

#[test]
fn grey_frames_are_ffmpegs_grey_output() {
    let dir = tempfile::tempdir().unwrap();
    let colour = clip(dir.path(), "colour.mp4", &["-pix_fmt", "yuv420p"]);
    let full = clip(dir.path(), "full.mp4", &["-pix_fmt", "yuvj420p"]);
    let mjpeg = dir.path().join("colour.avi");
    ffmpeg(&["-i", s(&colour), "-c:v", "mjpeg", "-q:v", "3", s(&mjpeg)]);
    let yuyv = dir.path().join("yuyv.mkv");
    ffmpeg(&["-i", s(&colour), "-c:v", "rawvideo", "-pix_fmt", "yuyv422", s(&yuyv)]);
    // Limited and full range, the luma plane copied or through swscale.
    for video in [root("fixtures/demo/demo.mp4"), colour, full, mjpeg, yuyv] {
        let ours: Vec<u8> = decode(&video).into_iter().flat_map(|f| f.0).collect();
        assert!(!ours.is_empty(), "{}", video.display());
        let (mean, max) = difference(&ours, &ffmpeg_raw(&video, "gray"));
        let (old_mean, _) = difference(&ours, &bgr_then_grey(&video));
        eprintln!("{}: against ffmpeg's gray: mean {mean:.4}, max {max}; against BGR then grey: mean {old_mean:.3}", video.display());
        assert!(mean < 0.5 && max <= 1, "{}: mean {mean}, max {max}", video.display());
    }
}

#[test]
fn the_demos_grey_frames_are_nearer_the_frames_it_was_made_from_than_bgr_then_grey() {
    // The demo's frames as the simulator drew them (fixtures/demo/README.md).
    let dir = tempfile::tempdir().unwrap();
    let o = simulate_demo(
        &["--frames", "60", "--fps", "30", "--seed", "1", "--noise", "0.3", "--awgn-max", "0"]
            .into_iter()
            .chain(["--scene", "trajectory", "--speed", "0.15", "--motion-blur", "0.2", "--out", s(dir.path())])
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let drawn: Vec<u8> =
        (0..60).flat_map(|i| image::open(dir.path().join(format!("frame_{i:06}.png"))).unwrap().into_luma8().into_raw()).collect();
    let demo = root("fixtures/demo/demo.mp4");
    let ours: Vec<u8> = decode(&demo).into_iter().flat_map(|f| f.0).collect();
    let (new, _) = difference(&ours, &drawn);
    let (old, _) = difference(&bgr_then_grey(&demo), &drawn);
    eprintln!("against the drawn frames: decoder's grey {new:.3}, BGR then grey {old:.3}");
    assert!(new < old && new < 1.5, "decoder's grey {new}, BGR then grey {old}");
}

#[test]
fn b_frame_timestamps_are_ffprobes_to_the_last_frame() {
    let dir = tempfile::tempdir().unwrap();
    let video = clip(dir.path(), "b.mp4", &["-bf", "3", "-pix_fmt", "yuv420p"]);
    let b_frames = ffprobe(&video, &[], "stream=has_b_frames");
    assert!(b_frames.trim().parse::<u32>().unwrap_or(0) > 0, "the clip has B-frames: {b_frames}");
    let want: Vec<f64> = ffprobe(&video, &[], "frame=best_effort_timestamp_time")
        .lines()
        .filter_map(|l| l.trim().trim_end_matches(',').parse().ok())
        .collect();
    let got: Vec<f64> = decode(&video).iter().map(|f| f.1.expect("every frame has a timestamp")).collect();
    assert_eq!(got.len(), want.len());
    assert_eq!(want.len(), 25);
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((g - w).abs() < 1e-6, "frame {i}: {g} s, ffprobe {w} s");
    }
    // And read through `codewheel read`: no complaint about the timestamps.
    let o = codewheel(&["read", s(&video), "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("timestamp"), "{err}");
}

#[test]
fn ffmpegs_own_messages_are_warnings_naming_ffmpeg_and_its_part() {
    // A truncated MP4: FFmpeg's demuxer says why before the open fails.
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(root("fixtures/demo/demo.mp4")).unwrap();
    let video = dir.path().join("cut.mp4");
    std::fs::write(&video, &bytes[..bytes.len() / 3]).unwrap();
    let o = codewheel(&["read", s(&video), "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(!err.lines().any(|l| l.starts_with('[')), "a raw FFmpeg line\n{err}");
    assert!(err.lines().any(|l| l.starts_with("warning: FFmpeg (mov,mp4") && l.ends_with("moov atom not found")), "{err}");
    assert!(err.lines().any(|l| l.starts_with("error: ") && l.contains("cut.mp4")), "{err}");
}

#[test]
fn missing_ffmpeg_libraries_are_said_with_the_packages_to_install() {
    let empty = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .env(codewheel::av::LIBRARY_DIR_VAR, empty.path())
        .args(["read", s(&root("fixtures/demo/demo.mp4")), "--max-frames", "1"])
        .args(["--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("demo.mp4") && err.contains("reading videos needs FFmpeg's libraries (libav"), "{err}");
    assert!(err.contains("Debian: libavformat"), "{err}");
    // Commands that touch no video run without them.
    let o = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .env(codewheel::av::LIBRARY_DIR_VAR, empty.path())
        .args(["codebook", "check", s(&root("fixtures/codebooks/2x10-2.json"))])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The demo with 300 bytes in the middle of its picture data overwritten,
/// as a damaged download or a bad sector leaves a file.
fn damaged_demo(dir: &Path) -> std::path::PathBuf {
    let mut bytes = std::fs::read(root("fixtures/demo/demo.mp4")).unwrap();
    let at = bytes.len() * 35 / 100;
    let mut x: u32 = 0x9e37_79b9;
    for b in &mut bytes[at..at + 300] {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *b = (x >> 24) as u8;
    }
    let path = dir.join("damaged.mp4");
    std::fs::write(&path, bytes).unwrap();
    path
}

#[test]
fn frames_the_decoder_flags_as_damaged_are_never_read_ok() {
    let dir = tempfile::tempdir().unwrap();
    let video = damaged_demo(dir.path());
    // FFmpeg itself says the file is damaged.
    let ffmpeg = Command::new("ffmpeg").args(["-v", "error", "-i", s(&video), "-f", "null", "-"]).output().unwrap();
    assert!(String::from_utf8_lossy(&ffmpeg.stderr).contains("Error at MB"), "the damage must be in the pictures");
    let out = dir.path().join("r.jsonl");
    let o = codewheel(
        &["read", s(&video), "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))]
            .iter()
            .copied()
            .chain(["--out", s(&out)])
            .collect::<Vec<_>>(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("flagged as damaged"), "{err}");
    let readings = codewheel::output::read_json_lines(&out).unwrap();
    let truth = codewheel::output::read_json_lines(root("fixtures/demo/truth.jsonl")).unwrap();
    let damaged: Vec<u64> = readings.iter().filter(|f| f.damaged == Some(true)).map(|f| f.frame).collect();
    assert!(!damaged.is_empty() && damaged.len() < 30, "{damaged:?}");
    let bit = std::f64::consts::TAU
        / codewheel::rig::Rig::load(root("fixtures/demo/rig.json")).unwrap().robots[0].wheels[0].codebook.length() as f64;
    let mut wrong = 0;
    for (f, t) in readings.iter().zip(&truth) {
        for (w, tw) in f.robots.iter().flat_map(|r| &r.wheels).zip(t.robots.iter().flat_map(|r| &r.wheels)) {
            if f.damaged == Some(true) {
                assert_ne!(w.status, codewheel::readings::WheelStatus::Ok, "frame {}: a damaged frame's wheel read ok", f.frame);
            }
            let e = w.read_angle().map(|a| {
                ((a - tw.angle_rad.unwrap() + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI).abs()
            });
            if e.is_some_and(|e| e > bit) {
                wrong += 1;
                assert_ne!(w.status, codewheel::readings::WheelStatus::Ok, "frame {}: {} bits off and ok", f.frame, e.unwrap() / bit);
            }
        }
    }
    assert!(wrong > 0, "the damage changed no reading: the test shows nothing");
    // The frames before the damage are read as before.
    let first = damaged[0];
    assert!(readings.iter().take(first as usize).all(|f| f
        .robots
        .iter()
        .flat_map(|r| &r.wheels)
        .all(|w| w.status == codewheel::readings::WheelStatus::Ok)));
}
