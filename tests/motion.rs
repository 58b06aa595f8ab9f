//! Motion-aware reading end to end (issue 20): a drive rendered with motion
//! blur (every pixel's samples spread over the exposure, the robot moving
//! and its wheels rolling during it), written as a video, read with
//! `codewheel read`'s defaults, and scored against the simulator's truth.

mod common;
use common::*;

use codewheel::output::read_json_lines;
use codewheel::readings::{FrameReadings, WheelStatus};
use std::f64::consts::TAU;

/// Per wheel of every frame: the error in bits and whether it was `ok`.
fn errors(truth: &[FrameReadings], readings: &[FrameReadings]) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    for (t, r) in truth.iter().zip(readings) {
        let (Some(tr), Some(rr)) = (t.robots.first(), r.robots.first()) else { continue };
        for (tw, rw) in tr.wheels.iter().zip(&rr.wheels) {
            let (Some(a), Some(b)) = (tw.read_angle(), rw.read_angle()) else { continue };
            let d = (b - a + TAU / 2.0).rem_euclid(TAU) - TAU / 2.0;
            out.push((d.abs() * 170.0 / TAU, rw.status == WheelStatus::Ok));
        }
    }
    out
}

/// Simulates a drive of `frames` frames at `speed` m/s and `exposure` ms
/// (noise 0.3) as a video; returns the directory, the video and the truth.
fn drive(speed: &str, exposure: &str, frames: &str) -> (tempfile::TempDir, std::path::PathBuf, Vec<FrameReadings>) {
    drive_with(speed, exposure, frames, &[])
}

/// [`drive`] with more flags of `simulate`.
fn drive_with(speed: &str, exposure: &str, frames: &str, extra: &[&str]) -> (tempfile::TempDir, std::path::PathBuf, Vec<FrameReadings>) {
    drive_seeded("1", speed, exposure, frames, extra)
}

/// [`drive_with`] with the simulator's seed.
fn drive_seeded(
    seed: &str,
    speed: &str,
    exposure: &str,
    frames: &str,
    extra: &[&str],
) -> (tempfile::TempDir, std::path::PathBuf, Vec<FrameReadings>) {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("drive.mp4");
    let mut args = vec![
        "--scene",
        "trajectory",
        "--frames",
        frames,
        "--seed",
        seed,
        "--noise",
        "0.3",
        "--speed",
        speed,
        "--exposure",
        exposure,
        "--supersample",
        "3",
        "--video",
        s(&video),
        "--no-png",
        "--out",
        s(dir.path()),
    ];
    args.extend_from_slice(extra);
    let o = simulate_demo(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let truth = read_json_lines(dir.path().join("truth.jsonl")).unwrap();
    (dir, video, truth)
}

fn read(video: &std::path::Path, out: &std::path::Path, extra: &[&str]) -> String {
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mut args = vec!["read", s(video), "--rig", s(&rig), "--calib", s(&calib), "--out", s(out)];
    args.extend_from_slice(extra);
    let o = codewheel(&args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

#[test]
fn a_fast_drive_with_a_long_exposure_is_read_and_its_exposure_found() {
    // 0.25 m/s with 20 ms of exposure on a tight circle: the outer wheel's
    // code smears over about 9 bits at the tread's top. The plain temporal
    // reader slides by up to 3 bits on it; the motion reader does not.
    let (dir, video, truth) = drive("0.25", "20", "60");
    let out = dir.path().join("motion.jsonl");
    let summary = read(&video, &out, &[]);
    assert!(summary.contains("reader motion"), "{summary}");
    let found = found_exposure_ms(&summary);
    assert!((found - 20.0).abs() < 3.0, "exposure found {found} ms for 20 ms");
    let motion = errors(&truth, &read_json_lines(&out).unwrap());
    assert_eq!(motion.len(), 120);
    let within = motion.iter().filter(|e| e.0 <= 1.0).count();
    let ok: Vec<_> = motion.iter().filter(|e| e.1).collect();
    assert!(within >= 114, "motion reader: {within} of 120 within one bit");
    assert!(ok.len() >= 100 && ok.iter().all(|e| e.0 <= 1.0), "ok readings: {ok:?}");
    // The same frames with the exposure given.
    let given = dir.path().join("given.jsonl");
    let summary = read(&video, &given, &["--exposure", "20"]);
    assert!(summary.contains("exposure 20.0 ms (given)"), "{summary}");
    let given = errors(&truth, &read_json_lines(&given).unwrap());
    assert!(given.iter().filter(|e| e.0 <= 1.0).count() >= 114);
    // The reader before it.
    let track = dir.path().join("track.jsonl");
    read(&video, &track, &["--reader", "track"]);
    let track = errors(&truth, &read_json_lines(&track).unwrap());
    let track_within = track.iter().filter(|e| e.0 <= 1.0).count();
    assert!(track_within + 20 <= within, "track {track_within} within one bit, motion {within}");
}

#[test]
fn a_smear_too_long_to_read_is_never_ok() {
    // 0.6 m/s for a whole frame interval: the outer wheel smears over 40
    // bits and more. Whatever is read there is low_confidence.
    let (dir, video, truth) = drive("0.6", "33", "30");
    let out = dir.path().join("r.jsonl");
    read(&video, &out, &["--exposure", "33"]);
    let errors = errors(&truth, &read_json_lines(&out).unwrap());
    let wrong_ok = errors.iter().filter(|e| e.1 && e.0 > 1.0).count();
    assert_eq!(wrong_ok, 0, "{errors:?}");
}

#[test]
fn a_drive_under_a_cable_keeps_the_robot_and_reads_past_it() {
    // A black cable 8 mm thick, 0.25 m over the floor, across the robot's
    // circle: in about half the frames it lies over the tag, which
    // AprilTag then cannot decode, and over a tread. Read as before this
    // was built, the robot was lost in 42 of the 90 frames (96 of 180
    // wheels within one bit); now its tag is followed under the cable
    // (170 within one bit), and the cable's band masked from the treads.
    let (dir, video, truth) = drive_with("0.25", "20", "90", &["--cable"]);
    let out = dir.path().join("cable.jsonl");
    read(&video, &out, &[]);
    let readings = read_json_lines(&out).unwrap();
    let hidden = readings.iter().filter(|r| r.robots.first().is_some_and(|r| r.tag_hidden)).count();
    let posed = readings.iter().filter(|r| !r.robots.is_empty()).count();
    assert!(hidden >= 20, "the cable hid the tag in {hidden} frames");
    assert_eq!(posed, 90, "the robot was posed in {posed} of 90 frames");
    let e = errors(&truth, &readings);
    let within = e.iter().filter(|e| e.0 <= 1.0).count();
    let ok: Vec<_> = e.iter().filter(|e| e.1).collect();
    let wrong = ok.iter().filter(|e| e.0 > 1.0).count();
    // Where the cable lies over the tag, the points of the tag it covers
    // lie along it, and the treads' samples under that band are left out.
    assert!(within >= 176, "{within} of {} wheels within one bit", e.len());
    assert!(ok.len() >= 170 && wrong == 0, "{wrong} of {} ok readings wrong", ok.len());
}

#[test]
fn a_robot_under_the_cable_from_the_start_is_followed_back_from_where_it_is_found() {
    // This drive starts with the cable over the tag: AprilTag finds it
    // first in frame 11 (the whole frame is searched every 11th frame
    // while a robot is unseen, and the tag comes clear in frame 5), so a
    // forward reading has nothing to follow in frames 0-10. Read with the
    // frames held back, the robot is followed back from frame 12 to frame 0.
    let (dir, video, truth) = drive_seeded("2", "0.25", "20", "40", &["--cable"]);
    let forward = dir.path().join("forward.jsonl");
    read(&video, &forward, &["--lookback", "0"]);
    let forward = read_json_lines(&forward).unwrap();
    let missing: Vec<u64> = forward.iter().filter(|r| r.robots.is_empty()).map(|r| r.frame).collect();
    assert!(missing.len() >= 8 && missing[0] == 0, "forward, the robot is missing in frames {missing:?}");
    let out = dir.path().join("back.jsonl");
    let summary = read(&video, &out, &[]);
    assert!(summary.contains(&format!("{} robot-frames added by following robots back", missing.len())), "{summary}");
    let back = read_json_lines(&out).unwrap();
    assert_eq!(back.len(), 40);
    assert!(back.iter().all(|r| r.robots.len() == 1), "a frame without the robot");
    // The frames read forwards are written as they were read.
    for (f, b) in forward.iter().zip(&back) {
        if !f.robots.is_empty() {
            assert_eq!(f, b, "frame {} changed", f.frame);
        }
    }
    // The frames added read as the hidden frames of a forward drive do,
    // the cable's band over the tag masked from the treads.
    let pick = |r: &[FrameReadings]| r.iter().filter(|r| missing.contains(&r.frame)).cloned().collect::<Vec<_>>();
    let added = errors(&pick(&truth), &pick(&back));
    assert_eq!(added.len(), 2 * missing.len());
    let within = added.iter().filter(|e| e.0 <= 1.0).count();
    let wrong_ok = added.iter().filter(|e| e.1 && e.0 > 1.0).count();
    assert!(within * 10 >= added.len() * 9, "{within} of {} added wheels within one bit", added.len());
    assert!(wrong_ok == 0, "{wrong_ok} wrong ok readings added: {added:?}");
    let pose_mm = pick(&back)
        .iter()
        .zip(&pick(&truth))
        .map(|(b, t)| {
            let (b, t) = (b.robots[0].tvec, t.robots[0].tvec);
            (0..3).map(|i| (b[i] - t[i]).powi(2)).sum::<f64>().sqrt() * 1000.0
        })
        .fold(0.0f64, f64::max);
    assert!(pose_mm < 8.0, "an added pose is {pose_mm:.1} mm off");
}
