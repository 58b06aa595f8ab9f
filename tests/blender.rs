//! An outside test set: stills of the demo robot that Blender's Cycles path
//! tracer rendered (`fixtures/blender`, made by
//! `tools/blender/render_stills.py` from the rig, the calibration and
//! AprilTag's own tag image: glossy paper, printed treads, soft shadows,
//! sRGB output, sensor noise, the robot tilted by up to 4 degrees about
//! each of the floor's axes), not by our simulator. Read as a user reads
//! stills, every wheel is within one bit, and the default pose is closer to
//! the truth than AprilTag's own estimator on the same corners.

mod common;
use codewheel::analysis::compare::angle_diff;
use codewheel::analysis::evaluate::pose_rotation_error_deg;
use codewheel::geometry::CameraFromTag;
use codewheel::readings::FrameReadings;
use codewheel::rig::Rig;
use common::*;
use std::f64::consts::TAU;
use std::path::Path;

fn lines(path: &Path) -> Vec<FrameReadings> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// A reading of the set against its truth.
struct Read {
    /// Each frame's rotation error, degrees.
    rotations: Vec<f64>,
    /// Each wheel's error, bits.
    bits: Vec<f64>,
    /// Each frame's distance from the true tag centre, mm.
    moved_mm: Vec<f64>,
    /// Each frame's range read over the true one, less 1.
    range: Vec<f64>,
}

/// The set read with `--pose POSE` and the set's calibration, its camera
/// response `response` (`None`: as the file says).
fn read_set(pose: &str, response: Option<&str>) -> Read {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("read.jsonl");
    let frames = root("fixtures/blender/tilt/frame_*.png");
    let (rig_path, mut calib) = (root("fixtures/demo/rig.json"), root("fixtures/blender/calib.yaml"));
    if let Some(r) = response {
        let text = std::fs::read_to_string(&calib).unwrap().replace("camera_response: srgb", &format!("camera_response: {r}"));
        calib = dir.path().join("calib.yaml");
        std::fs::write(&calib, text).unwrap();
    }
    ok(&["read", s(&frames), "--rig", s(&rig_path), "--calib", s(&calib), "--pose", pose, "--out", s(&out)]);
    let rig = Rig::load(&rig_path).unwrap();
    let truth = lines(&root("fixtures/blender/tilt/truth.jsonl"));
    let got = lines(&out);
    assert_eq!(got.len(), truth.len(), "--pose {pose}: one line a still");
    let mut read = Read { rotations: vec![], bits: vec![], moved_mm: vec![], range: vec![] };
    for (t, g) in truth.iter().zip(&got) {
        assert_eq!(t.frame, g.frame);
        let (tr, gr) = (&t.robots[0], g.robots.first().unwrap_or_else(|| panic!("--pose {pose}: frame {}: no robot", t.frame)));
        let (got, truth) = (CameraFromTag::from_rvec_tvec(gr.rvec, gr.tvec), CameraFromTag::from_rvec_tvec(tr.rvec, tr.tvec));
        read.rotations.push(pose_rotation_error_deg(&got, &truth));
        read.moved_mm.push((got.translation() - truth.translation()).norm() * 1e3);
        read.range.push(got.translation().norm() / truth.translation().norm() - 1.0);
        for (tw, gw) in tr.wheels.iter().zip(&gr.wheels) {
            let k = rig.bits_of(&tr.name, &tw.name) as f64;
            let err = match (gw.angle_rad, tw.angle_rad) {
                (Some(a), Some(b)) => angle_diff(a, b).abs() * k / TAU,
                _ => f64::INFINITY,
            };
            read.bits.push(err);
        }
    }
    read
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn blenders_stills_read_within_one_bit_and_pose_closer_than_apriltags_estimator() {
    let Read { rotations: ours, bits, .. } = read_set("floor", None);
    let Read { rotations: theirs, bits: their_bits, .. } = read_set("apriltag", None);
    assert_eq!(bits.len(), 80, "40 stills of two wheels");
    let within = |b: &[f64]| b.iter().filter(|e| **e <= 1.0).count();
    assert_eq!(within(&bits), 80, "wheels within one bit with the default pose: {bits:.2?}");
    assert!(within(&their_bits) >= 76, "with AprilTag's estimator: {their_bits:.2?}");
    let (m, p95, max) = (quantile(&ours, 0.5), quantile(&ours, 0.95), quantile(&ours, 1.0));
    // Measured 0.25 / 1.22 / 4.08 degrees, AprilTag's 0.56 / 2.18 / 2.44.
    assert!(m <= 0.5 && p95 <= 1.5 && max <= 4.5, "default pose: median {m:.2}, p95 {p95:.2}, max {max:.2} degrees");
    let (tm, tp95) = (quantile(&theirs, 0.5), quantile(&theirs, 0.95));
    assert!(m < tm && p95 < tp95, "ours {m:.2} / {p95:.2}, AprilTag's {tm:.2} / {tp95:.2} degrees");
}

#[test]
fn blenders_srgb_stills_are_posed_through_the_cameras_response() {
    // Cycles blurs in linear light and writes sRGB, as a camera does. The
    // whole-tag alignment fitted to the light the calibration's sRGB
    // response decodes finds the tag where it is; the same fit taken as
    // linear reads it far (a blurred edge's half-way value lies on its dark
    // side).
    let srgb = read_set("photometric", None);
    let linear = read_set("photometric", Some("linear"));
    let (m, lm) = (quantile(&srgb.moved_mm, 0.5), quantile(&linear.moved_mm, 0.5));
    let (r, lr) = (quantile(&srgb.range, 0.5), quantile(&linear.range, 0.5));
    // Measured: 0.34 mm and +0.05% through sRGB, 1.17 mm and +0.16% as linear.
    assert!(m < 0.6 && m < 0.5 * lm, "the tag's centre off by {m:.2} mm through sRGB, {lm:.2} mm as linear");
    assert!(r.abs() < 0.001 && lr > 0.001, "range off by {:.3}% through sRGB, {:.3}% as linear", r * 100.0, lr * 100.0);
    let (p95, lp95) = (quantile(&srgb.rotations, 0.95), quantile(&linear.rotations, 0.95));
    // Measured: 0.38 and 0.62 degrees.
    assert!(p95 < 0.5 && p95 < lp95, "rotation p95 {p95:.2} degrees through sRGB, {lp95:.2} as linear");
    assert_eq!(srgb.bits.iter().filter(|b| **b <= 1.0).count(), 80);
}
