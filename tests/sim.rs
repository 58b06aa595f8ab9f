//! The simulator against the real parts: OpenCV's aruco detector finds the
//! rendered tag where the truth says, the tread sampled at the projected bit
//! centres gives back the codebook at the truth angle, the truth pose
//! reprojects onto the truth corners, and renders are deterministic.

use codewheel::camera::Camera;
use codewheel::geometry::CameraFromTag;
use codewheel::readings::WheelStatus;
use codewheel::rig::Rig;
use codewheel::sim::scene::{camera_pose, random_frame, trajectory};
use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, SimFrame, Simulator};
use image::GrayImage;
use nalgebra::Point3;
use opencv::core::{Mat, Point2f, Vector};
use opencv::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

fn root(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn simulator(noise: f64, tilt_deg: f64) -> Simulator {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let config = SimConfig { noise: NoiseConfig::paper(noise), ..SimConfig::default() };
    Simulator::new(camera, camera_pose(0.8, tilt_deg.to_radians()), rig, config).unwrap()
}

fn frames(sim: &mut Simulator, n: usize, seed: u64) -> Vec<SimFrame> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
            sim.render(i as u64, &state, &mut rng).unwrap()
        })
        .collect()
}

fn bilinear(img: &GrayImage, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let at = |dx: f64, dy: f64| f64::from(img.get_pixel((x0 + dx) as u32, (y0 + dy) as u32).0[0]);
    at(0., 0.) * (1. - fx) * (1. - fy) + at(1., 0.) * fx * (1. - fy) + at(0., 1.) * (1. - fx) * fy + at(1., 1.) * fx * fy
}

#[test]
fn aruco_finds_the_rendered_tag_at_the_truth_corners() {
    for tilt in [0.0, 25.0] {
        let mut sim = simulator(0.0, tilt);
        for f in frames(&mut sim, 6, 11) {
            let mat = Mat::new_rows_cols_with_data(480, 640, f.image.as_raw()).unwrap();
            let dict = opencv::aruco::get_predefined_dictionary(opencv::aruco::PREDEFINED_DICTIONARY_NAME::DICT_APRILTAG_36h11).unwrap();
            let mut params = opencv::aruco::DetectorParameters::create().unwrap();
            // CORNER_REFINE_APRILTAG: the refinement that gets within half a
            // pixel; its corners use AprilTag's convention (pixel centres at
            // +0.5, see docs/design.md), hence the -0.5 below.
            params.set_corner_refinement_method(3);
            let mut corners: Vector<Vector<Point2f>> = Vector::new();
            let mut ids: Vector<i32> = Vector::new();
            let mut rejected: Vector<Vector<Point2f>> = Vector::new();
            opencv::aruco::detect_markers(&mat, &dict, &mut corners, &mut ids, &params, &mut rejected).unwrap();
            let robot = &f.truth.robots[0];
            assert_eq!(ids.to_vec(), vec![robot.tag_id], "tilt {tilt}, frame {}", f.truth.frame);
            let truth = robot.tag_corners_px.unwrap();
            // OpenCV 4.6's dictionary holds the tag turned by 180 degrees
            // against AprilTag's image, which the simulator paints: its
            // corner k is the printed corner k + 2.
            for (k, c) in corners.get(0).unwrap().iter().enumerate() {
                let t = truth[(k + 2) % 4];
                let err = ((f64::from(c.x) - 0.5 - t[0]).powi(2) + (f64::from(c.y) - 0.5 - t[1]).powi(2)).sqrt();
                assert!(err < 0.5, "tilt {tilt}, frame {}: corner off by {err:.3} px", f.truth.frame);
            }
        }
    }
}

#[test]
fn truth_pose_reprojects_onto_truth_corners() {
    let mut sim = simulator(0.0, 10.0);
    for f in frames(&mut sim, 4, 3) {
        let r = &f.truth.robots[0];
        let pose = CameraFromTag::from_rvec_tvec(r.rvec, r.tvec);
        let h = 0.025;
        for ((x, y), t) in [(-h, h), (h, h), (h, -h), (-h, -h)].into_iter().zip(r.tag_corners_px.unwrap().0) {
            let p = sim.camera().project(&pose.apply(&Point3::new(x, y, 0.0)).coords).unwrap();
            assert!((p.x - t[0]).abs() < 1e-6 && (p.y - t[1]).abs() < 1e-6);
        }
    }
}

/// Every bit of the reading window of every visible wheel, sampled at its
/// projected centre, is the codebook's symbol at the truth angle.
#[test]
fn tread_bits_at_the_truth_angle_match_the_codebook() {
    for tilt in [0.0, 20.0] {
        let mut sim = simulator(0.0, tilt);
        let rng_frames = frames(&mut sim, 8, 5);
        let mut checked = 0;
        for f in &rng_frames {
            let r = &f.truth.robots[0];
            let robot = sim.rig().robot_by_tag(r.tag_id).unwrap();
            let pose = CameraFromTag::from_rvec_tvec(r.rvec, r.tvec);
            for (wheel, reading) in robot.wheels.iter().zip(&r.wheels) {
                if reading.status != WheelStatus::Ok {
                    continue;
                }
                let theta = reading.angle_rad.unwrap();
                let book = &wheel.codebook;
                let k = book.length() as f64;
                let s0 = wheel.code_coordinate(0.0, theta);
                let n = book.window() as i64;
                for l in 0..book.strips() {
                    for j in -n / 2..n / 2 {
                        let bit = ((s0.floor() as i64 + j).rem_euclid(k as i64)) as usize;
                        let alpha = wheel.body_angle(bit as f64 + 0.5, theta);
                        let p = pose.apply(&wheel.point(alpha, wheel.strip_center(l)));
                        let px = sim.camera().project(&p.coords).unwrap();
                        let v = bilinear(&f.image, px.x, px.y);
                        let want = book.sequences()[l].symbols()[bit];
                        assert_eq!(
                            u8::from(v > 118.0),
                            want,
                            "tilt {tilt} frame {} wheel {} strip {l} bit {bit}: {v:.0}",
                            f.truth.frame,
                            wheel.name
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked >= 8 * 20, "only {checked} bits checked");
    }
}

#[test]
fn renders_are_deterministic_for_a_seed() {
    let mut a = simulator(0.7, 0.0);
    let mut b = simulator(0.7, 0.0);
    let fa = frames(&mut a, 2, 9);
    let fb = frames(&mut b, 2, 9);
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x.image, y.image);
        assert_eq!(x.truth, y.truth);
    }
    let fc = frames(&mut a, 1, 10);
    assert_ne!(fa[0].image, fc[0].image);
}

#[test]
fn trajectories_roll_the_wheels_smoothly() {
    let sim = simulator(0.0, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let states = trajectory(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 30, 30.0, 0.1, &mut rng).unwrap();
    let radius = sim.rig().robots[0].wheels[0].radius;
    let wrap = |d: f64| (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    for pair in states.windows(2) {
        let (a, b) = (&pair[0].robots[0], &pair[1].robots[0]);
        let moved = (b.world_from_tag.translation() - a.world_from_tag.translation()).norm();
        assert!((moved - 0.1 / 30.0).abs() < 1e-4, "moved {moved}");
        // The demo's wheels sit at y = +-0.06: on any circle the turning parts
        // cancel, and the mean of the two wheels rolls the distance driven.
        let left = wrap(b.wheel_angles[0] - a.wheel_angles[0]);
        let right = wrap(b.wheel_angles[1] - a.wheel_angles[1]);
        let rolled = (left + right) / 2.0 * radius;
        assert!((rolled.abs() - moved).abs() < 1e-3 * moved + 1e-9, "rolled {rolled}, moved {moved}");
    }
}
