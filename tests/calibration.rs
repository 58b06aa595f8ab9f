//! Calibration from simulated board views: 20 renders of a chessboard by a
//! known camera give back its intrinsics (fx, fy, cx, cy within 0.5%, k1
//! within 0.01), and wheels read with the recovered calibration are as
//! accurate as with the true one.

mod common;

use codewheel::calibration::{calibrate, Board, View};
use codewheel::camera::{Camera, Response};
use codewheel::sim::board::{random_pose, BoardScene};
use codewheel::sim::noise::{self, NoiseConfig};
use common::{fails, ok, root, s};
use image::GrayImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn renders(camera: &Camera, board: &Board, n: usize, seed: u64) -> Vec<GrayImage> {
    let scene = BoardScene::new(board).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = NoiseConfig { pose_m: 0.0, pose_rad: 0.0, ..NoiseConfig::paper(0.2) };
    (0..n)
        .map(|_| {
            let pose = random_pose(camera, board, &mut rng).expect("a pose in view");
            let clean = scene.render(camera, &pose, 3);
            let px = noise::apply(&clean, camera.width, camera.height, &noise, camera.response, &mut rng).unwrap();
            GrayImage::from_raw(camera.width, camera.height, px).unwrap()
        })
        .collect()
}

/// The views of `images` in which `board` is found.
fn detect_views(board: &Board, images: &[GrayImage]) -> Vec<View> {
    images
        .iter()
        .enumerate()
        .filter_map(|(i, img)| board.detect(img).unwrap().map(|corners| View { name: format!("view {i}"), corners }))
        .collect()
}

#[test]
fn twenty_chessboard_views_recover_the_camera() {
    let truth = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let board: Board = "chessboard:9x6:0.025".parse().unwrap();
    let images = renders(&truth, &board, 20, 12);
    let views = detect_views(&board, &images);
    assert!(views.len() >= 18, "the board is found in {} of 20 views", views.len());
    let cal = calibrate(&board, &views, truth.width, truth.height, true, "recovered").unwrap();
    let c = &cal.camera;
    for (got, want, what) in [(c.fx, truth.fx, "fx"), (c.fy, truth.fy, "fy"), (c.cx, truth.cx, "cx"), (c.cy, truth.cy, "cy")] {
        assert!((got - want).abs() / want < 0.005, "{what}: {got} against {want}");
    }
    assert!((c.dist[0] - truth.dist[0]).abs() < 0.01, "k1 {} against {}", c.dist[0], truth.dist[0]);
    assert!(cal.rms_px < 0.3, "rms {}", cal.rms_px);
    eprintln!("recovered {c:?}, rms {:.3} px, {} views", cal.rms_px, cal.views.len());
    // Wheels read through the recovered calibration: as accurate as through the true one.
    let (with_truth, with_recovered) = (accuracy(&truth, &truth), accuracy(&truth, c));
    eprintln!("within one bit: {with_truth:.4} with the true calibration, {with_recovered:.4} with the recovered one");
    assert!(with_truth >= 0.97, "{with_truth}");
    assert!(with_recovered >= with_truth - 0.02, "{with_recovered} against {with_truth}");
}

/// Fraction of wheels within one bit on 60 random frames rendered by
/// `truth` and read through `reader`.
fn accuracy(truth: &Camera, reader: &Camera) -> f64 {
    use codewheel::analysis::compare::angle_diff;
    use codewheel::pipeline::{Pipeline, PipelineConfig};
    use codewheel::rig::Rig;
    use codewheel::sim::{scene, SceneOptions, SimConfig, Simulator};
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let cfw = scene::camera_pose(0.8, 0.0);
    let mut sim =
        Simulator::new(truth.clone(), cfw, rig.clone(), SimConfig { noise: NoiseConfig::paper(0.3), ..SimConfig::default() }).unwrap();
    let mut pipe = Pipeline::new(reader.clone(), rig.clone(), PipelineConfig { tracking: false, ..PipelineConfig::default() }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut good, mut total) = (0, 0);
    for f in 0..60 {
        let state = scene::random_frame(truth, &cfw, &rig, &SceneOptions::default(), 0.0, &mut rng).unwrap();
        let frame = sim.render(f, &state, &mut rng).unwrap();
        let read = pipe.process(f, 0.0, &frame.image).unwrap().readings;
        for tr in &frame.truth.robots {
            let rr = read.robots.iter().find(|r| r.name == tr.name);
            for tw in &tr.wheels {
                total += 1;
                let rw = rr.and_then(|r| r.wheels.iter().find(|w| w.name == tw.name));
                if let (Some(t), Some(r)) = (tw.angle_rad, rw.and_then(|w| w.angle_rad)) {
                    if angle_diff(r, t).abs() * 170.0 / std::f64::consts::TAU <= 1.0 {
                        good += 1;
                    }
                }
            }
        }
    }
    good as f64 / total as f64
}

#[test]
fn charuco_views_detect_and_calibrate() {
    let truth = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let board: Board = "charuco:7x5:0.035:0.026".parse().unwrap();
    let images = renders(&truth, &board, 12, 21);
    let views = detect_views(&board, &images);
    assert!(views.len() >= 10, "ChArUco found in {} of 12 views", views.len());
    let cal = calibrate(&board, &views, truth.width, truth.height, true, "charuco").unwrap();
    // Corner ids and object points agree (a wrong layout would give pixels of error).
    assert!(cal.rms_px < 0.5, "rms {}", cal.rms_px);
    assert!((cal.camera.fx - truth.fx).abs() / truth.fx < 0.01, "fx {}", cal.camera.fx);
}

#[test]
fn calibrate_command_writes_ros_yaml_and_refuses_bad_views() {
    let truth = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let board: Board = "chessboard:9x6:0.025".parse().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    std::fs::create_dir(&views).unwrap();
    for (i, img) in renders(&truth, &board, 12, 31).iter().enumerate() {
        img.save(views.join(format!("view{i}.png"))).unwrap();
    }
    let out = dir.path().join("calib/cam.yaml");
    let stdout = ok(&["calibrate", "--board", "chessboard:9x6:0.025", s(&views), "--out", s(&out), "--name", "simcam"]);
    assert!(stdout.contains("RMS reprojection error"), "{stdout}");
    assert!(stdout.contains("view11.png"), "per-view errors name the views: {stdout}");
    let cam = Camera::load(&out).unwrap();
    assert_eq!((cam.width, cam.height, cam.name.as_str()), (640, 480, "simcam"));
    assert!((cam.fx - truth.fx).abs() / truth.fx < 0.01, "fx {}", cam.fx);
    assert_eq!(cam.response, Response::Srgb, "a real camera's response unless told");
    // --convert: OpenCV FileStorage in, ROS layout out.
    let cv = dir.path().join("cv.yaml");
    std::fs::write(&cv, "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 600., 0., 320., 0., 610., 240., 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.1, 0.02, 0., 0., 0. ]\n").unwrap();
    let ros = dir.path().join("ros.yaml");
    ok(&["calibrate", "--convert", s(&cv), "--out", s(&ros)]);
    let text = std::fs::read_to_string(&ros).unwrap();
    assert!(text.contains("camera_matrix:") && text.contains("distortion_model: plumb_bob"), "{text}");
    let c = Camera::load(&ros).unwrap();
    assert_eq!((c.fx, c.fy, c.dist[0]), (600.0, 610.0, -0.1));
    assert!(text.contains("camera_response: srgb"), "{text}");
    // --response says how the camera encodes light.
    let linear = dir.path().join("linear.yaml");
    ok(&["calibrate", "--convert", s(&cv), "--out", s(&linear), "--response", "linear"]);
    assert_eq!(Camera::load(&linear).unwrap().response, Response::Linear);
    let err = fails(&["calibrate", "--convert", s(&cv), "--out", s(&linear), "--response", "log"]);
    assert!(err.contains("\"log\"") && err.contains("linear, srgb"), "{err}");
    // No board anywhere.
    let blank = dir.path().join("blank");
    std::fs::create_dir(&blank).unwrap();
    for i in 0..3 {
        GrayImage::from_pixel(640, 480, image::Luma([128])).save(blank.join(format!("b{i}.png"))).unwrap();
    }
    let err = fails(&["calibrate", "--board", "chessboard:9x6:0.025", s(&blank), "--out", s(&out)]);
    assert!(err.contains("no board") && err.contains("3 images"), "{err}");
    // Too few views.
    let few = dir.path().join("few");
    std::fs::create_dir(&few).unwrap();
    for i in 0..3 {
        std::fs::copy(views.join(format!("view{i}.png")), few.join(format!("v{i}.png"))).unwrap();
    }
    let err = fails(&["calibrate", "--board", "chessboard:9x6:0.025", s(&few), "--out", s(&out)]);
    assert!(err.contains("only 3") && err.contains("at least 6"), "{err}");
    // Mixed sizes.
    GrayImage::from_pixel(320, 240, image::Luma([128])).save(few.join("v9.png")).unwrap();
    let err = fails(&["calibrate", "--board", "chessboard:9x6:0.025", s(&few), "--out", s(&out)]);
    assert!(err.contains("mixed image sizes") && err.contains("v9.png"), "{err}");
    // A bad board spec.
    let err = fails(&["calibrate", "--board", "chessboard:9x6", s(&few), "--out", s(&out)]);
    assert!(err.contains("chessboard:9x6"), "{err}");
}

#[test]
fn boards_print_at_true_scale() {
    let dir = tempfile::tempdir().unwrap();
    let (svg, png, pdf) = (dir.path().join("b.svg"), dir.path().join("b.png"), dir.path().join("b.pdf"));
    ok(&["print", "--board", "chessboard:9x6:0.025", "--dpi", "254", "--out", s(&svg), "--out", s(&png), "--out", s(&pdf)]);
    // 10 x 7 squares and a square of border each side: 300 x 225 mm; 10 px a mm at 254 dpi.
    let img = image::open(&png).unwrap().to_luma8();
    assert_eq!((img.width(), img.height()), (3000, 2250));
    // The board the printed page shows is the board the detector looks for.
    let board: Board = "chessboard:9x6:0.025".parse().unwrap();
    let small = image::imageops::resize(&img, 800, 600, image::imageops::FilterType::Triangle);
    assert!(board.detect(&small).unwrap().is_some(), "the printed board is detected");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("width=\"300.000mm\"") && text.matches("<rect").count() == 1 + 35);
    let bytes = std::fs::read(&pdf).unwrap();
    assert!(bytes.starts_with(b"%PDF-1.4") && String::from_utf8_lossy(&bytes).contains("/MediaBox [0 0 850.394 637.795]"));
    let err = fails(&["print", "--board", "charuco:5x7:0.04:0.03", "--out", s(&svg)]);
    assert!(err.contains("PDF or PNG"), "{err}");
}

/// Issue 33, 14: seven copies of one view leave the camera undetermined
/// (it wrote fx 110746, fy 181228 with exit 0); the calibration is refused,
/// saying why, by the library and by `calibrate`.
#[test]
fn identical_views_are_refused_as_undetermined() {
    let truth = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let board: Board = "chessboard:9x6:0.025".parse().unwrap();
    let image = renders(&truth, &board, 1, 12).remove(0);
    let views = detect_views(&board, &vec![image.clone(); 7]);
    assert_eq!(views.len(), 7);
    let err = calibrate(&board, &views, truth.width, truth.height, true, "same").unwrap_err().to_string();
    assert!(err.contains("do not determine the camera") && err.contains("only 1 of the 7 views differ"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    for i in 0..7 {
        image.save(dir.path().join(format!("same{i}.png"))).unwrap();
    }
    let out = dir.path().join("cam.yaml");
    let err = fails(&["calibrate", "--board", "chessboard:9x6:0.025", s(dir.path()), "--out", s(&out)]);
    assert!(err.contains("only 1 of the 7 views differ"), "{err}");
    assert!(!out.exists(), "no calibration is written");
}
