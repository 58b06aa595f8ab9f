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

/// The set read with `--pose POSE`: each frame's rotation error (degrees)
/// and each wheel's error in bits, against the truth.
fn read_set(pose: &str) -> (Vec<f64>, Vec<f64>) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("read.jsonl");
    let frames = root("fixtures/blender/tilt/frame_*.png");
    let (rig_path, calib) = (root("fixtures/demo/rig.json"), root("fixtures/blender/calib.yaml"));
    ok(&["read", s(&frames), "--rig", s(&rig_path), "--calib", s(&calib), "--pose", pose, "--out", s(&out)]);
    let rig = Rig::load(&rig_path).unwrap();
    let truth = lines(&root("fixtures/blender/tilt/truth.jsonl"));
    let got = lines(&out);
    assert_eq!(got.len(), truth.len(), "--pose {pose}: one line a still");
    let (mut rotations, mut bits) = (Vec::new(), Vec::new());
    for (t, g) in truth.iter().zip(&got) {
        assert_eq!(t.frame, g.frame);
        let (tr, gr) = (&t.robots[0], g.robots.first().unwrap_or_else(|| panic!("--pose {pose}: frame {}: no robot", t.frame)));
        rotations.push(pose_rotation_error_deg(
            &CameraFromTag::from_rvec_tvec(gr.rvec, gr.tvec),
            &CameraFromTag::from_rvec_tvec(tr.rvec, tr.tvec),
        ));
        for (tw, gw) in tr.wheels.iter().zip(&gr.wheels) {
            let k = rig.bits_of(&tr.name, &tw.name) as f64;
            let err = match (gw.angle_rad, tw.angle_rad) {
                (Some(a), Some(b)) => angle_diff(a, b).abs() * k / TAU,
                _ => f64::INFINITY,
            };
            bits.push(err);
        }
    }
    (rotations, bits)
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn blenders_stills_read_within_one_bit_and_pose_closer_than_apriltags_estimator() {
    let (ours, bits) = read_set("floor");
    let (theirs, their_bits) = read_set("apriltag");
    assert_eq!(bits.len(), 80, "40 stills of two wheels");
    let within = |b: &[f64]| b.iter().filter(|e| **e <= 1.0).count();
    assert_eq!(within(&bits), 80, "wheels within one bit with the default pose: {bits:.2?}");
    assert!(within(&their_bits) >= 76, "with AprilTag's estimator: {their_bits:.2?}");
    let (m, p95, max) = (quantile(&ours, 0.5), quantile(&ours, 0.95), quantile(&ours, 1.0));
    // Measured 0.25 / 0.64 / 3.37 degrees, AprilTag's 0.56 / 2.18 / 2.44.
    assert!(m <= 0.5 && p95 <= 1.5 && max <= 4.5, "default pose: median {m:.2}, p95 {p95:.2}, max {max:.2} degrees");
    let (tm, tp95) = (quantile(&theirs, 0.5), quantile(&theirs, 0.95));
    assert!(m < tm && p95 < tp95, "ours {m:.2} / {p95:.2}, AprilTag's {tm:.2} / {tp95:.2} degrees");
}
