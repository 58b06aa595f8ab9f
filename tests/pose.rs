//! The tag's pose by each method: AprilTag's own estimator (an outside
//! implementation) agrees with the simulator's truth and with ours on
//! AprilTag's test photos, so both use one tag frame; the whole-tag
//! alignment converges from a pose degrees off and never fits worse than it
//! started; the floor prior removes the planar flip, and the treads pick
//! the true pose over it without a floor; tilted robots in noisy single
//! frames are posed within the targets; the automatic floor
//! is found from a drive's own poses.

use codewheel::analysis::evaluate::pose_rotation_error_deg;
use codewheel::camera::{Camera, Response};
use codewheel::fiducial::{
    apriltag_tag_pose, tag_pose, AlignOptions, Aligner, ApriltagConfig, Corners, DetectorKind, Floor, FloorPrior, PoseEstimator,
    PoseMethod, TagDetector, TagTemplate,
};
use codewheel::geometry::CameraFromTag;
use codewheel::pipeline::{Pipeline, PipelineConfig, ReaderOptions};
use codewheel::rig::Rig;
use codewheel::sim::scene::{camera_pose, random_frame, trajectory};
use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator, Tilt};
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

fn root(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// The demo's first robot alone, seen by the simulator's camera from 0.8 m, at noise `noise`.
fn simulator(noise: f64) -> Simulator {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let mut rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    rig.robots.truncate(1);
    Simulator::new(camera, camera_pose(0.8, 0.0), rig, SimConfig { noise: NoiseConfig::paper(noise), ..SimConfig::default() }).unwrap()
}

/// Frame `seed` of `sim`: the image, the tag's corners as detected, and the true pose.
fn frame(sim: &mut Simulator, seed: u64) -> (image::GrayImage, Corners, CameraFromTag) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
    let f = sim.render(seed, &state, &mut rng).unwrap();
    let mut det = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
    let found = det.detect(f.image.as_raw(), f.image.width(), f.image.height()).unwrap();
    let id = sim.rig().robots[0].tag_id;
    let d = found.iter().find(|d| d.id == id).expect("the tag is found");
    (f.image.clone(), d.corners, *sim.camera_from_world() * state.robots[0].world_from_tag)
}

#[test]
fn apriltags_own_estimator_agrees_with_the_truth_in_our_tag_frame() {
    let mut sim = simulator(0.0);
    let size = sim.rig().robots[0].tag_size;
    for seed in 0..6 {
        let (_, corners, truth) = frame(&mut sim, seed);
        let camera = sim.camera().clone();
        let theirs = apriltag_tag_pose(&camera, &corners, size).unwrap();
        let ours = tag_pose(&camera, &corners, size).unwrap();
        // A wrong frame conversion is off by 180 degrees, not by a few.
        let e = pose_rotation_error_deg(&theirs.pose, &truth);
        assert!(e < 5.0, "seed {seed}: AprilTag's pose {e:.2} degrees from the truth");
        assert!((theirs.pose.translation() - truth.translation()).norm() < 0.003, "seed {seed}");
        assert!(theirs.reprojection_error_px < 0.5, "seed {seed}: {}", theirs.reprojection_error_px);
        assert!(pose_rotation_error_deg(&theirs.pose, &ours.pose) < 5.0, "seed {seed}");
    }
}

#[test]
fn apriltags_estimator_and_ours_agree_on_apriltags_photos() {
    let dir = root("fixtures/apriltag-photos");
    let mut photos: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "jpg")).collect();
    photos.sort();
    let mut det = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
    let (mut compared, mut agree) = (0, 0);
    for photo in &photos {
        let img = codewheel::source::still::read_grey(photo).unwrap();
        let (w, h) = img.dimensions();
        // The photos' calibration is unknown: a pinhole of about 60 degrees across.
        let camera = Camera::centred(w, h, f64::from(w), [0.0; 5]);
        for d in det.detect(img.as_raw(), w, h).unwrap() {
            let (Ok(theirs), Ok(ours)) = (apriltag_tag_pose(&camera, &d.corners, 0.1), tag_pose(&camera, &d.corners, 0.1)) else {
                continue;
            };
            // The tag faces the camera in both: its z axis points back at the lens.
            for p in [&theirs.pose, &ours.pose] {
                let z = p.isometry().rotation * Vector3::z();
                assert!(z.dot(&p.translation()) < 0.0, "{}: tag {} faces away", photo.display(), d.id);
            }
            let e = pose_rotation_error_deg(&theirs.pose, &ours.pose);
            // A frame turned by half a turn about any axis would put every tag
            // near 180 degrees apart; the planar flip of a small tag, tens.
            assert!(e < 120.0, "{}: tag {} poses {e:.1} degrees apart", photo.display(), d.id);
            // About the tag's normal (the image-plane turn) the flip cannot
            // move them: the x axes' directions in the image agree.
            let x_dir = |p: &CameraFromTag| {
                let x = p.isometry().rotation * Vector3::x();
                x.y.atan2(x.x)
            };
            let d_x = (x_dir(&theirs.pose) - x_dir(&ours.pose)).rem_euclid(std::f64::consts::TAU);
            assert!(d_x.min(std::f64::consts::TAU - d_x) < 0.6, "{}: tag {} x axes {d_x:.2} rad apart", photo.display(), d.id);
            agree += usize::from(e < 10.0);
            compared += 1;
        }
    }
    assert!(agree * 10 >= compared * 7, "{agree} of {compared} tags within 10 degrees");
    assert!(compared >= 20, "only {compared} tags compared");
}

#[test]
fn the_alignment_converges_from_a_pose_degrees_off() {
    let mut sim = simulator(0.0);
    let (id, size) = (sim.rig().robots[0].tag_id, sim.rig().robots[0].tag_size);
    let template = TagTemplate::new(id, size).unwrap();
    let mut aligner = Aligner::new();
    for seed in 0..5 {
        let (image, _, truth) = frame(&mut sim, seed);
        // 3 degrees about a tilted axis and 2 mm off.
        let iso = truth.isometry();
        let turn = UnitQuaternion::from_scaled_axis(Vector3::new(1.0, 0.5, 0.2).normalize() * 3f64.to_radians());
        let start = CameraFromTag::from_isometry(nalgebra::Isometry3::from_parts(
            (iso.translation.vector + Vector3::new(0.002, -0.001, 0.0)).into(),
            turn * iso.rotation,
        ));
        let fit = aligner.align(sim.camera(), &image, &template, &[start], &AlignOptions::FRAME).expect("a fit");
        assert!(fit.cost <= fit.start_cost, "seed {seed}: the fit got worse");
        let e = pose_rotation_error_deg(&fit.pose, &truth);
        assert!(e < 1.0, "seed {seed}: {e:.2} degrees from the truth after aligning");
        assert!((fit.pose.translation() - truth.translation()).norm() < 0.001, "seed {seed}");
        assert!(fit.ncc > 0.95, "seed {seed}: a clean frame fits, ncc {}", fit.ncc);
    }
}

#[test]
fn the_alignment_fits_through_the_cameras_response() {
    // Frames rendered as a real camera sends them: blurred in linear light,
    // then sRGB-encoded. Aligned to the light the sRGB curve decodes, the
    // tag is where it is; taken as linear, a blurred edge's half-way value lies on its dark
    // side, the black square looks small and the tag far. (Blender's
    // renders, tests/blender.rs, show the same on frames we did not make.)
    let mut sim = simulator(0.6);
    sim.set_camera(Camera { response: Response::Srgb, ..sim.camera().clone() });
    let (id, size) = (sim.rig().robots[0].tag_id, sim.rig().robots[0].tag_size);
    let template = TagTemplate::new(id, size).unwrap();
    let mut aligner = Aligner::new();
    let (mut range, mut moved) = ([0.0f64; 2], [0.0f64; 2]);
    let n = 8;
    for seed in 0..n {
        let (image, corners, truth) = frame(&mut sim, 40 + seed);
        let start = tag_pose(sim.camera(), &corners, size).unwrap().pose;
        for (k, response) in [Response::Srgb, Response::Linear].into_iter().enumerate() {
            let camera = Camera { response, ..sim.camera().clone() };
            let fit = aligner.align(&camera, &image, &template, &[start], &AlignOptions::FRAME).expect("a fit");
            range[k] += (fit.pose.translation().norm() / truth.translation().norm() - 1.0) / n as f64;
            moved[k] += (fit.pose.translation() - truth.translation()).norm() / n as f64;
        }
    }
    let [(srgb, linear), (srgb_mm, linear_mm)] = [(range[0], range[1]), (moved[0] * 1e3, moved[1] * 1e3)];
    // Measured: -0.02% and +0.19%; 0.43 and 1.33 mm. (Fitted in the sRGB
    // values instead of the light: -0.08% and 0.60 mm.)
    let shown = format!("range off by {:.3}% through the response, {:.3}% taken as linear", srgb * 100.0, linear * 100.0);
    assert!(linear > 0.001, "taken as linear the tag reads far: {shown}");
    assert!(srgb.abs() < 0.25 * linear, "{shown}");
    assert!(srgb_mm < 0.5 * linear_mm, "the tag's centre {srgb_mm:.2} mm off through the response, {linear_mm:.2} mm taken as linear");
}

#[test]
fn the_floor_prior_removes_the_flip_on_noisy_frames() {
    let mut sim = simulator(1.0);
    let (id, size) = (sim.rig().robots[0].tag_id, sim.rig().robots[0].tag_size);
    let up = sim.camera_from_world().isometry().rotation * Vector3::z();
    let mut plain = PoseEstimator::new(PoseMethod::Photometric, &[(id, size)]).unwrap();
    let mut floor = PoseEstimator::new(PoseMethod::Floor, &[(id, size)]).unwrap();
    floor.set_floor(Floor::Given(up), 3.0).unwrap();
    assert_eq!(floor.floor_prior().map(|f| f.normal), Some(up));
    let (mut worst_plain, mut worst_floor) = (0.0f64, 0.0f64);
    for seed in 0..24 {
        let (image, corners, truth) = frame(&mut sim, seed);
        let camera = sim.camera().clone();
        worst_plain = worst_plain.max(pose_rotation_error_deg(&plain.estimate(0, &camera, &image, &corners).unwrap().pose, &truth));
        worst_floor = worst_floor.max(pose_rotation_error_deg(&floor.estimate(0, &camera, &image, &corners).unwrap().pose, &truth));
    }
    assert!(worst_floor < 5.0, "with the floor the worst frame is {worst_floor:.1} degrees off");
    assert!(worst_plain > worst_floor, "without it {worst_plain:.1}, with it {worst_floor:.1}");
}

/// Rotation errors (degrees) of `pose` on `frames` single frames of a robot
/// tilted by up to 4 degrees about each of the floor's axes at noise 1,
/// read one after another as `read` reads stills (the default floor learned
/// from the frames' own poses), in frame order; `None` for a frame whose tag
/// was not posed. Beside each, the error of the same method without the
/// treads' check: the estimator alone on AprilTag's corners.
fn tilted_stills(pose: PoseMethod, frames: u64) -> Vec<(Option<f64>, Option<f64>)> {
    let mut sim = simulator(1.0);
    let mut pipe = Pipeline::new(sim.camera().clone(), sim.rig().clone(), PipelineConfig { pose, ..PipelineConfig::default() }).unwrap();
    let (id, size) = (sim.rig().robots[0].tag_id, sim.rig().robots[0].tag_size);
    let mut alone = PoseEstimator::new(pose, &[(id, size)]).unwrap();
    let mut det = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
    let options = SceneOptions { tilt: Tilt::PerAxis(4f64.to_radians()), ..SceneOptions::default() };
    (0..frames)
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(100 + i);
            let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &options, 0.0, &mut rng).unwrap();
            let f = sim.render(i, &state, &mut rng).unwrap();
            let truth = *sim.camera_from_world() * state.robots[0].world_from_tag;
            let out = pipe.process(i, i as f64 / 30.0, &f.image).unwrap().readings;
            let read = out.robots.first().map(|r| pose_rotation_error_deg(&CameraFromTag::from_rvec_tvec(r.rvec, r.tvec), &truth));
            let found = det.detect(f.image.as_raw(), f.image.width(), f.image.height()).unwrap();
            let plain = found
                .iter()
                .find(|d| d.id == id)
                .and_then(|d| alone.estimate(0, sim.camera(), &f.image, &d.corners).ok())
                .map(|p| pose_rotation_error_deg(&p.pose, &truth));
            (read, plain)
        })
        .collect()
}

#[test]
fn tilted_robots_in_noisy_single_frames_are_posed_and_never_flipped() {
    // The default pose: within the targets (median 1.5, p95 4 degrees),
    // and no planar flip (15 to 30 degrees off) among them.
    let errors: Vec<f64> = tilted_stills(PoseMethod::Floor, 60).into_iter().map(|e| e.0.expect("every tag is posed")).collect();
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    let (median, p95, max) = (sorted[sorted.len() / 2], sorted[sorted.len() * 95 / 100], sorted[sorted.len() - 1]);
    assert!(median <= 1.5 && p95 <= 4.0 && max < 8.0, "median {median:.2}, p95 {p95:.2}, max {max:.2} degrees: {errors:.1?}");
    // Without the floor the tag's pixels alone take the flip in about one
    // frame in twenty; the treads, off the tag's plane, pick the true pose back.
    let plain = tilted_stills(PoseMethod::Photometric, 60);
    let flips = |e: &mut dyn Iterator<Item = Option<f64>>| e.flatten().filter(|e| *e > 8.0).count();
    let (with_treads, alone) = (flips(&mut plain.iter().map(|p| p.0)), flips(&mut plain.iter().map(|p| p.1)));
    assert!(alone >= 2, "the frames must hold flips for the check to catch: {alone} of 60 without the treads");
    assert!(with_treads <= 1, "{with_treads} of 60 frames more than 8 degrees off with the treads, {alone} without");
}

#[test]
fn the_automatic_floor_is_found_from_a_drive() {
    let sim_camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let cfw = camera_pose(0.8, 10f64.to_radians());
    let mut sim =
        Simulator::new(sim_camera.clone(), cfw, rig.clone(), SimConfig { noise: NoiseConfig::paper(0.5), ..SimConfig::default() }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let frames = trajectory(&sim_camera, &cfw, &rig, &SceneOptions::default(), 24, 30.0, 0.2, &mut rng).unwrap();
    let config = PipelineConfig { reader: ReaderOptions { temporal: true, ..ReaderOptions::BEST }, ..PipelineConfig::default() };
    assert_eq!(config.pose, PoseMethod::Floor);
    let mut pipe = Pipeline::new(sim_camera, rig, config).unwrap();
    let mut known_at = None;
    for (i, state) in frames.iter().enumerate() {
        let f = sim.render(i as u64, state, &mut rng).unwrap();
        let out = pipe.process(i as u64, state.time_s, &f.image).unwrap().readings;
        assert!(out.robots.iter().all(|r| r.tag_fit.is_some_and(|v| v > 0.7)), "frame {i}: {:?}", out.robots);
        if known_at.is_none() && pipe.floor_prior().is_some() {
            known_at = Some(i);
        }
    }
    let FloorPrior { normal, .. } = pipe.floor_prior().expect("the floor is known after a drive");
    let up = cfw.isometry().rotation * Vector3::z();
    assert!(normal.angle(&up).to_degrees() < 1.5, "floor {normal:?} vs {up:?}");
    assert!(known_at.is_some_and(|i| i < 12), "known from frame {known_at:?}");
}

#[test]
fn a_given_floor_must_be_a_direction_and_the_spread_positive() {
    let mut e = PoseEstimator::new(PoseMethod::Floor, &[(0, 0.05)]).unwrap();
    assert!(e.set_floor(Floor::Given(Vector3::zeros()), 3.0).is_err());
    assert!(e.set_floor(Floor::Given(Vector3::new(f64::NAN, 0.0, 1.0)), 3.0).is_err());
    assert!(e.set_floor(Floor::Auto, 0.0).is_err());
    assert!(e.set_floor(Floor::Auto, 3.0).is_ok());
    assert!(e.floor_prior().is_none(), "no floor before any pose");
    let err = "sideways".parse::<PoseMethod>().unwrap_err().to_string();
    assert!(err.contains("sideways") && err.contains("floor") && err.contains("apriltag"), "{err}");
}

#[test]
fn a_smeared_template_aligns_a_tag_that_moved_during_the_exposure() {
    // The robot drives at 0.4 m/s through a 20 ms exposure: the tag slides
    // 8 mm (about 6 px) over the pixels. The template averaged along that
    // slide fits the image better than the sharp one and lands nearer the
    // truth (the frame time's pose, the middle of the exposure).
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let mut rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    rig.robots.truncate(1);
    let exposure = 0.02;
    let config = SimConfig { noise: NoiseConfig::paper(0.2), exposure_s: exposure, ..SimConfig::default() };
    let mut sim = Simulator::new(camera, camera_pose(0.8, 0.0), rig, config).unwrap();
    let (id, size) = (sim.rig().robots[0].tag_id, sim.rig().robots[0].tag_size);
    let template = TagTemplate::new(id, size).unwrap();
    let mut aligner = Aligner::new();
    let (mut plain_err, mut smeared_err, mut better_fits) = (0.0, 0.0, 0);
    for seed in 0..6u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
        let heading = seed as f64;
        state.robots[0].velocity = Vector3::new(heading.cos(), heading.sin(), 0.0) * 0.4;
        let image = sim.render(seed, &state, &mut rng).unwrap().image.clone();
        let truth = *sim.camera_from_world() * state.robots[0].world_from_tag;
        let v_tag = state.robots[0].world_from_tag.inverse().apply_vector(&state.robots[0].velocity);
        let start = CameraFromTag::from_isometry(nalgebra::Isometry3::from_parts(
            (truth.isometry().translation.vector + Vector3::new(0.001, -0.001, 0.0)).into(),
            truth.isometry().rotation,
        ));
        let plain = aligner.align(sim.camera(), &image, &template, &[start], &AlignOptions::FRAME).expect("a fit");
        let options = AlignOptions { smear_m: [v_tag.x * exposure, v_tag.y * exposure], ..AlignOptions::FRAME };
        let smeared = aligner.align(sim.camera(), &image, &template, &[start], &options).expect("a fit");
        plain_err += (plain.pose.translation() - truth.translation()).norm() + 1e-3 * pose_rotation_error_deg(&plain.pose, &truth);
        smeared_err += (smeared.pose.translation() - truth.translation()).norm() + 1e-3 * pose_rotation_error_deg(&smeared.pose, &truth);
        better_fits += usize::from(smeared.ncc > plain.ncc);
    }
    assert_eq!(better_fits, 6, "the smeared template fits every moving tag better");
    assert!(smeared_err < plain_err, "smeared {smeared_err:.5}, plain {plain_err:.5}");
}

#[test]
fn a_tag_hidden_under_a_bar_is_followed_by_its_pattern_and_a_tag_gone_is_not() {
    // A robot driving at 0.2 m/s, posed from its corners in four frames;
    // in the fifth a dark bar a quarter of the tag wide lies across its
    // middle (AprilTag cannot decode it); in the sixth the robot is gone.
    let mut sim = simulator(0.3);
    let rig = sim.rig().clone();
    let (id, size) = (rig.robots[0].tag_id, rig.robots[0].tag_size);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let states = trajectory(sim.camera(), sim.camera_from_world(), &rig, &SceneOptions::default(), 6, 30.0, 0.2, &mut rng).unwrap();
    let camera = sim.camera().clone();
    let mut estimator = PoseEstimator::new(PoseMethod::Floor, &[(id, size)]).unwrap();
    estimator.set_temporal(true);
    let mut detector = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
    let workers = codewheel::workers::Workers::new(1).unwrap();
    for (i, state) in states.iter().enumerate().take(4) {
        let f = sim.render(i as u64, state, &mut rng).unwrap();
        let found = detector.detect(f.image.as_raw(), f.image.width(), f.image.height()).unwrap();
        let d = found.iter().find(|d| d.id == id).expect("the tag is found");
        estimator.set_frame(state.time_s, None);
        estimator.estimate(0, &camera, &f.image, &d.corners).unwrap();
    }
    let mut f = sim.render(4, &states[4], &mut rng).unwrap();
    let c = f.truth.robots[0].tag_corners_px.unwrap().0;
    // The bar runs from the middle of edge 0-3 to the middle of edge 1-2.
    let mid = |a: [f64; 2], b: [f64; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let (p, q) = (mid(c[0], c[3]), mid(c[1], c[2]));
    let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
    let len = dx.hypot(dy);
    let half_width = len / 8.0;
    for (x, y, px) in f.image.enumerate_pixels_mut() {
        let (u, v) = (f64::from(x) - p[0], f64::from(y) - p[1]);
        let along = (u * dx + v * dy) / len;
        let across = (u * dy - v * dx).abs() / len;
        if across <= half_width && (-0.3 * len..=1.3 * len).contains(&along) {
            px.0[0] = 25;
        }
    }
    let found = detector.detect(f.image.as_raw(), f.image.width(), f.image.height()).unwrap();
    assert!(found.iter().all(|d| d.id != id), "AprilTag found the covered tag");
    estimator.set_frame(states[4].time_s, None);
    let followed = estimator.follow_hidden(&[0], &camera, &f.image, &workers).pop().flatten().expect("the hidden tag is followed");
    let truth = *sim.camera_from_world() * states[4].robots[0].world_from_tag;
    let (moved, turned) = ((followed.pose.translation() - truth.translation()).norm(), pose_rotation_error_deg(&followed.pose, &truth));
    assert!(moved < 0.0015 && turned < 2.0, "followed {:.2} mm and {turned:.2} degrees from the truth", moved * 1000.0);
    // The points the alignment took as covered lie along the bar: a band
    // that goes on past the tag (where the treads are) and covers only the
    // bar's width.
    let band = estimator.hidden_band(0).expect("the bar is seen as a band");
    let at = |t: f64, off: f64| nalgebra::Point2::new(p[0] + t * dx + off * dy / len, p[1] + t * dy - off * dx / len);
    assert!((band.across.dot(&nalgebra::Vector2::new(dx, dy)) / len).abs() < 0.05, "{band:?} is not along the bar");
    assert!(band.half_width >= half_width && band.half_width <= half_width + 4.0, "{band:?}, the bar {half_width:.1} px either side");
    assert!(band.covers(&at(2.5, 0.0)) && band.covers(&at(-1.5, 0.5 * half_width)), "the band stops at the tag");
    assert!(!band.covers(&at(0.5, 3.0 * half_width)) && !band.covers(&at(2.5, -3.0 * half_width)), "the band is too wide");
    // The robot gone: bare floor where its tag would be.
    let floor = image::GrayImage::from_pixel(camera.width, camera.height, image::Luma([128]));
    estimator.set_frame(states[5].time_s, None);
    assert!(estimator.follow_hidden(&[0], &camera, &floor, &workers).pop().flatten().is_none(), "a tag that is gone is followed");
}
