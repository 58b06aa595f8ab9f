//! The tag frame against AprilTag's own tag images (`fixtures/apriltag-imgs/`,
//! the PNGs people print; BSD-2, see its SOURCE.md). Nothing here comes from
//! the project's own drawing of a tag: each image is the official file,
//! scaled with nearest-neighbour sampling, turned and warped, and the
//! printed corners' positions follow from that alone.

use codewheel::camera::Camera;
use codewheel::fiducial::{tag36h11_count, tag_bitmap, tag_image, tag_pose, DetectorKind, TagDetector, TAG_IMAGE_SIDE};
use image::{GrayImage, Luma};
use opencv::core::{Mat, Scalar, Size, BORDER_CONSTANT};
use opencv::prelude::*;
use std::path::Path;

const GREY: u8 = 128;

fn official(id: i32) -> GrayImage {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("fixtures/apriltag-imgs/tag36_11_{id:05}.png"));
    let rgba = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8();
    GrayImage::from_fn(rgba.width(), rgba.height(), |x, y| {
        let [r, g, b, a] = rgba.get_pixel(x, y).0;
        assert!(r == g && g == b && a == 255, "{} pixel ({x}, {y}) is not opaque grey", path.display());
        Luma([r])
    })
}

#[test]
fn the_tag_drawn_everywhere_is_apriltags_own_image_pixel_for_pixel() {
    assert_eq!(tag36h11_count(), 587);
    for id in 0..10 {
        let want = official(id);
        let ours = tag_image(id).unwrap();
        assert_eq!((ours.width(), ours.height()), (TAG_IMAGE_SIDE, TAG_IMAGE_SIDE));
        assert_eq!(ours.as_raw(), want.as_raw(), "tag {id}");
        // The 8 x 8 bitmap that the simulator paints and the pose refinement
        // models is the official image without its white ring.
        let bitmap = tag_bitmap(id).unwrap();
        for y in 0..8 {
            for x in 0..8 {
                assert_eq!(bitmap[(y * 8 + x) as usize], want.get_pixel(x + 1, y + 1)[0], "tag {id} cell ({x}, {y})");
            }
        }
    }
    for bad in [-1, 587, i32::MAX] {
        let e = tag_image(bad).unwrap_err().to_string();
        assert!(e.contains(&bad.to_string()) && e.contains("586"), "{e}");
    }
}

/// The official image of `id` scaled by `k` (nearest neighbour) and turned
/// clockwise by `quarter` quarter turns, with the printed corners
/// (top-left, top-right, bottom-right, bottom-left of the outer black
/// square) in its pixel coordinates (pixel centres at integers).
fn scaled_turned(id: i32, k: u32, quarter: u32) -> (GrayImage, [[f64; 2]; 4]) {
    let img = image::imageops::resize(&official(id), TAG_IMAGE_SIDE * k, TAG_IMAGE_SIDE * k, image::imageops::FilterType::Nearest);
    let (a, b) = (f64::from(k) - 0.5, f64::from(9 * k) - 0.5);
    let mut corners = [[a, a], [b, a], [b, b], [a, b]];
    let side = f64::from(TAG_IMAGE_SIDE * k);
    let mut img = img;
    for _ in 0..quarter {
        // A clockwise quarter turn moves (x, y) to (side - 1 - y, x).
        img = image::imageops::rotate90(&img);
        corners = corners.map(|[x, y]| [side - 1.0 - y, x]);
    }
    (img, corners)
}

fn paste(canvas: &mut GrayImage, tag: &GrayImage, at: (u32, u32)) {
    image::imageops::replace(canvas, tag, i64::from(at.0), i64::from(at.1));
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Detects `canvas` with both detectors and requires the printed corners in
/// order: AprilTag's within `tol` pixels, aruco's (the baseline, whose corners
/// are about a pixel off) nearest to the right printed corner. Returns
/// whether aruco found the tag (AprilTag must).
fn require_printed_order(canvas: &GrayImage, id: i32, want: &[[f64; 2]; 4], tol: f64, what: &str) -> bool {
    let mut aruco_found = false;
    for kind in [DetectorKind::APRILTAG, DetectorKind::ARUCO] {
        let mut det = TagDetector::new(kind).unwrap();
        let found = det.detect(canvas.as_raw(), canvas.width(), canvas.height()).unwrap();
        if kind == DetectorKind::ARUCO && found.is_empty() {
            continue;
        }
        aruco_found |= kind == DetectorKind::ARUCO;
        assert_eq!(found.len(), 1, "{kind:?} {what}: {found:?}");
        assert_eq!(found[0].id, id, "{kind:?} {what}");
        for c in 0..4 {
            let got = found[0].corners[c];
            let nearest = (0..4).min_by(|&a, &b| dist(got, want[a]).total_cmp(&dist(got, want[b]))).unwrap();
            assert_eq!(nearest, c, "{kind:?} {what}: corner {c} at {got:?} is the printed corner {nearest} ({want:?})");
            if kind == DetectorKind::APRILTAG {
                assert!(dist(got, want[c]) < tol, "{what}: corner {c} at {got:?}, printed at {:?}", want[c]);
            }
        }
    }
    aruco_found
}

#[test]
fn official_tags_read_with_the_printed_top_left_as_corner_0_in_every_quarter_turn() {
    let mut aruco = 0;
    for id in 0..10 {
        for k in [5u32, 9, 16] {
            for quarter in 0..4 {
                let (tag, corners) = scaled_turned(id, k, quarter);
                let mut canvas = GrayImage::from_pixel(640, 480, Luma([GREY]));
                let at = (211 - 3 * k + 7 * id as u32, 111 + quarter * 5);
                paste(&mut canvas, &tag, at);
                let want = corners.map(|[x, y]| [x + f64::from(at.0), y + f64::from(at.1)]);
                aruco += usize::from(require_printed_order(
                    &canvas,
                    id,
                    &want,
                    0.5,
                    &format!("tag {id}, {k} px a cell, {} degrees", quarter * 90),
                ));
            }
        }
    }
    // The baseline misses the larger pastes (its adaptive threshold windows,
    // 3 to 23 px, are smaller than a 9 or 16 px cell's flat interior); the
    // order is checked on the ones it finds.
    assert!(aruco >= 30, "aruco found {aruco} of 120");
}

/// Applies the 3 x 3 homography `h` (row major) to a point.
fn apply(h: &[f64; 9], [x, y]: [f64; 2]) -> [f64; 2] {
    let w = h[6] * x + h[7] * y + h[8];
    [(h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w]
}

/// `tag` warped onto a grey 640 x 480 canvas by the homography that sends
/// its printed corners `from` to `to`; returns the canvas and the homography.
fn warped(tag: &GrayImage, from: &[[f64; 2]; 4], to: &[[f64; 2]; 4]) -> (GrayImage, [f64; 9]) {
    let pts = |p: &[[f64; 2]; 4]| {
        opencv::core::Vector::<opencv::core::Point2f>::from_iter(p.iter().map(|q| opencv::core::Point2f::new(q[0] as f32, q[1] as f32)))
    };
    let h = opencv::imgproc::get_perspective_transform(&pts(from), &pts(to), opencv::core::DECOMP_LU).unwrap();
    let mut hv = [0.0; 9];
    for (i, v) in hv.iter_mut().enumerate() {
        *v = *h.at_2d::<f64>(i as i32 / 3, i as i32 % 3).unwrap();
    }
    let src = Mat::new_rows_cols_with_data(tag.height() as i32, tag.width() as i32, tag.as_raw()).unwrap();
    let mut dst = Mat::default();
    opencv::imgproc::warp_perspective(
        &src,
        &mut dst,
        &h,
        Size::new(640, 480),
        opencv::imgproc::INTER_LINEAR,
        BORDER_CONSTANT,
        Scalar::all(f64::from(GREY)),
    )
    .unwrap();
    let canvas = GrayImage::from_raw(640, 480, dst.data_bytes().unwrap().to_vec()).unwrap();
    (canvas, hv)
}

#[test]
fn official_tags_read_with_the_printed_top_left_as_corner_0_under_perspective() {
    // Quadrilaterals for the printed corners (top-left first, clockwise in
    // the image): a tag leaning away, one upside down and
    // seen obliquely, one strongly foreshortened.
    let targets: [[[f64; 2]; 4]; 3] = [
        [[250.0, 140.0], [390.0, 150.0], [420.0, 300.0], [230.0, 290.0]],
        [[400.0, 300.0], [260.0, 330.0], [230.0, 200.0], [370.0, 170.0]],
        [[200.0, 200.0], [330.0, 180.0], [345.0, 240.0], [195.0, 265.0]],
    ];
    let mut aruco = 0;
    for id in 0..10 {
        let (tag, corners) = scaled_turned(id, 12, 0);
        for (n, to) in targets.iter().enumerate() {
            let (canvas, h) = warped(&tag, &corners, to);
            let want = corners.map(|c| apply(&h, c));
            aruco += usize::from(require_printed_order(&canvas, id, &want, 0.5, &format!("tag {id}, warp {n}")));
        }
    }
    assert!(aruco >= 15, "aruco found {aruco} of 30");
}

#[test]
fn the_pose_of_an_official_tag_has_x_to_the_printed_right_and_y_to_the_printed_top() {
    let camera = Camera::centred(640, 480, 600.0, [0.0; 5]);
    let size = 0.05;
    for quarter in 0..4 {
        let (tag, corners) = scaled_turned(3, 12, quarter);
        let mut canvas = GrayImage::from_pixel(640, 480, Luma([GREY]));
        paste(&mut canvas, &tag, (260, 180));
        let want = corners.map(|[x, y]| [x + 260.0, y + 180.0]);
        let mut det = TagDetector::new(DetectorKind::APRILTAG).unwrap();
        let found = det.detect(canvas.as_raw(), 640, 480).unwrap();
        let tp = tag_pose(&camera, &found[0].corners, size).unwrap();
        // Face-on and square to the image: the case OpenCV 4.6's IPPE
        // cannot turn into a rotation vector in the tag frame itself.
        assert!(tp.reprojection_error_px < 0.05, "{} degrees: {}", quarter * 90, tp.reprojection_error_px);
        let pose = tp.pose;
        let project = |x: f64, y: f64| {
            let p = camera.project(&pose.apply(&nalgebra::Point3::new(x, y, 0.0)).coords).unwrap();
            [p.x, p.y]
        };
        let mid = |a: [f64; 2], b: [f64; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        // The tag frame's +x lands on the middle of the printed right edge,
        // +y on the middle of the printed top edge, the origin on the centre.
        let right = mid(want[1], want[2]);
        let top = mid(want[0], want[1]);
        let centre = mid(want[0], want[2]);
        assert!(
            dist(project(size / 2.0, 0.0), right) < 0.5,
            "{} degrees: +x at {:?}, printed right at {right:?}",
            quarter * 90,
            project(size / 2.0, 0.0)
        );
        assert!(
            dist(project(0.0, size / 2.0), top) < 0.5,
            "{} degrees: +y at {:?}, printed top at {top:?}",
            quarter * 90,
            project(0.0, size / 2.0)
        );
        assert!(dist(project(0.0, 0.0), centre) < 0.5);
        // z out of the printed face, towards the camera.
        let z = pose.rotation() * nalgebra::Vector3::z();
        assert!(z.z < -0.9, "{} degrees: z axis {z:?} points away from the camera", quarter * 90);
    }
}

/// A one-robot rig whose wheels are not symmetric about the tag: the left
/// wheel ahead of the tag centre (x = +0.03 m) with the 2x(10,2) codebook,
/// the right one behind it (x = -0.02 m) with a single (10,2) strip.
fn asymmetric_rig(dir: &Path) -> codewheel::rig::Rig {
    let books = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/codebooks");
    let wheel = |name: &str, x: f64, y: f64, book: &str| {
        serde_json::json!({ "name": name, "center": [x, y, -0.03], "axle": [0.0, 1.0, 0.0], "up": [0.0, 0.0, 1.0],
            "radius": 0.055, "width": 0.012, "codebook": books.join(book) })
    };
    let v = serde_json::json!({ "format": "codewheel-rig/2", "tag_family": "tag36h11", "robots": [
        { "name": "m", "tag_id": 3, "tag_size": 0.05, "wheels": [wheel("left", 0.03, 0.07, "2x10-2.json"), wheel("right", -0.02, -0.07, "10-2.json")] } ] });
    let p = dir.join("asymmetric.json");
    std::fs::write(&p, v.to_string()).unwrap();
    codewheel::rig::Rig::load(&p).unwrap()
}

fn still(world_from_tag: codewheel::geometry::WorldFromTag, angles: Vec<f64>) -> codewheel::sim::FrameState {
    let n = angles.len();
    codewheel::sim::FrameState {
        time_s: 0.0,
        robots: vec![codewheel::sim::RobotState {
            robot: 0,
            world_from_tag,
            wheel_angles: angles,
            velocity: nalgebra::Vector3::zeros(),
            yaw_rate: 0.0,
            wheel_rates: vec![0.0; n],
            occluders: Vec::new(),
        }],
    }
}

#[test]
fn the_simulator_paints_the_official_tag_upright_in_the_tag_frame() {
    use codewheel::geometry::WorldFromTag;
    use codewheel::sim::{scene::camera_pose, SimConfig, Simulator};
    let dir = tempfile::tempdir().unwrap();
    let rig = asymmetric_rig(dir.path());
    // Straight down: the world's x is the image's right, its y the image's up.
    let camera = Camera::centred(640, 480, 700.0, [0.0; 5]);
    let cfw = camera_pose(0.5, 0.0);
    let height = rig.robots[0].ride_height();
    let mut sim = Simulator::new(camera.clone(), cfw, rig, SimConfig::default()).unwrap();
    let wft = WorldFromTag::from_rotation(nalgebra::Rotation3::identity(), nalgebra::Vector3::new(0.0, 0.0, height));
    let clean = sim.render_clean(&still(wft, vec![0.0, 0.0])).to_vec();
    let official = official(3);
    let (s, cell) = (0.05, 0.05 / 8.0);
    for j in 0..10u32 {
        for i in 0..10u32 {
            // Cell (i, j) of the official image, row 0 at the top as printed.
            let (x, y) = (-s / 2.0 - cell + (f64::from(i) + 0.5) * cell, s / 2.0 + cell - (f64::from(j) + 0.5) * cell);
            let p = camera.project(&cfw.apply(&wft.apply(&nalgebra::Point3::new(x, y, 0.0))).coords).unwrap();
            let v = clean[p.y.round() as usize * 640 + p.x.round() as usize];
            assert_eq!(v > 0.5, official.get_pixel(i, j)[0] > 127, "cell ({i}, {j}) at pixel {p:?}: {v}");
        }
    }
}

#[test]
fn a_robot_with_wheels_off_the_tag_axis_reads_each_wheel_by_name() {
    use codewheel::pipeline::{Pipeline, PipelineConfig};
    use codewheel::readings::WheelStatus;
    use codewheel::sim::scene::{camera_pose, random_frame};
    use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator};
    use rand::SeedableRng;
    let dir = tempfile::tempdir().unwrap();
    let rig = asymmetric_rig(dir.path());
    let camera = Camera::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/sim-640x480.yaml")).unwrap();
    let mut sim = Simulator::new(
        camera.clone(),
        camera_pose(0.8, 0.25),
        rig.clone(),
        SimConfig { noise: NoiseConfig::paper(0.2), ..SimConfig::default() },
    )
    .unwrap();
    let mut pipe = Pipeline::new(camera, rig.clone(), PipelineConfig::default()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let mut read = [0usize; 2];
    for frame in 0..16 {
        let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
        let f = sim.render(frame, &state, &mut rng).unwrap();
        let got = pipe.process(frame, 0.0, &f.image).unwrap().readings;
        let robot = got.robots.iter().find(|r| r.name == "m").unwrap_or_else(|| panic!("frame {frame}: robot not found"));
        for (k, wheel) in rig.robots[0].wheels.iter().enumerate() {
            let truth = f.truth.robots[0].wheels.iter().find(|w| w.name == wheel.name).unwrap();
            if truth.status != WheelStatus::Ok {
                continue;
            }
            let reading = robot.wheels.iter().find(|w| w.name == wheel.name).unwrap();
            let kk = wheel.codebook.length() as f64;
            let d = (reading.angle_rad.unwrap() - truth.angle_rad.unwrap() + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            let bits = d.abs() * kk / std::f64::consts::TAU;
            assert!(bits <= 1.0, "frame {frame} wheel {}: {bits:.2} bits off", wheel.name);
            read[k] += 1;
        }
    }
    assert!(read[0] >= 12 && read[1] >= 12, "wheels read: {read:?}");
}
