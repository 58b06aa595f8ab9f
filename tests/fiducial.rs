//! Tag detection and pose on the simulator's frames (exact truth) and on
//! AprilTag's own test photos with AprilTag's own detections of them
//! (`fixtures/apriltag-photos/`, CC BY-SA 2.0, see its SOURCE.md).

use codewheel::camera::Camera;
mod common;

use codewheel::fiducial::{
    tag_pose, ApriltagConfig, Detection, DetectorKind, MinContrast, TagDetector, APRILTAG_MIN_CONTRAST, AUTO_CONTRAST_FRACTION,
};
use codewheel::pipeline::{Pipeline, PipelineConfig};
use codewheel::rig::Rig;
use codewheel::sim::scene::{camera_pose, random_frame};
use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[test]
fn both_detectors_find_simulated_tags_at_the_truth_corners_in_order() {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    for tilt in [0.0f64, 30.0] {
        let mut sim = Simulator::new(
            camera.clone(),
            camera_pose(0.8, tilt.to_radians()),
            rig.clone(),
            SimConfig { noise: NoiseConfig::paper(0.0), ..SimConfig::default() },
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        for i in 0..5 {
            let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
            let f = sim.render(i, &state, &mut rng).unwrap();
            let truth = &f.truth.robots[0];
            let want = truth.tag_corners_px.unwrap();
            for (kind, tol) in [(DetectorKind::APRILTAG, 0.25), (DetectorKind::ARUCO, 2.5)] {
                let mut det = TagDetector::with_config(kind, ApriltagConfig { refine_edges: true, ..ApriltagConfig::default() }).unwrap();
                let found = det.detect(f.image.as_raw(), 640, 480).unwrap();
                // The baseline may miss a tag; AprilTag must not.
                if kind == DetectorKind::ARUCO && found.is_empty() {
                    continue;
                }
                assert_eq!(found.len(), 1, "{kind:?} tilt {tilt} frame {i}");
                assert_eq!(found[0].id, truth.tag_id);
                for k in 0..4 {
                    let e = dist(found[0].corners[k], want[k]);
                    assert!(e < tol, "{kind:?} tilt {tilt} frame {i} corner {k}: {e:.3} px ({:?} vs {:?})", found[0].corners, want);
                }
                // The pose from the detected corners is the truth pose.
                let pose = tag_pose(&camera, &found[0].corners, 0.05).unwrap();
                let t = pose.pose.translation();
                let dt = ((t.x - truth.tvec[0]).powi(2) + (t.y - truth.tvec[1]).powi(2) + (t.z - truth.tvec[2]).powi(2)).sqrt();
                if kind == DetectorKind::APRILTAG {
                    assert!(dt < 0.003, "tilt {tilt} frame {i}: translation off by {dt:.4} m");
                    assert!(pose.reprojection_error_px < 0.3);
                }
            }
        }
    }
}

/// AprilTag's own detections of the peer photos: `id, (x y) x 4`, AprilTag's
/// pixel convention (shifted here by -0.5 to docs/design.md's).
fn peer_truth(path: &Path) -> Vec<(i32, Vec<[f64; 2]>)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let (id, rest) = l.split_once(',').unwrap();
            let nums: Vec<f64> = rest.replace(['(', ')', ','], " ").split_whitespace().map(|v| v.parse().unwrap()).collect();
            (id.trim().parse().unwrap(), nums.chunks(2).map(|c| [c[0] - 0.5, c[1] - 0.5]).collect())
        })
        .collect()
}

/// Per photo: (expected tags, found, worst corner error of the found ones).
/// A JPEG's luma plane, decoded as AprilTag's reference detections read the
/// photos (its pjpeg gives Y, not grey made of RGB as `read` does).
fn jpeg_luma(path: &std::path::Path) -> (Vec<u8>, u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    let options = zune_core::options::DecoderOptions::default().jpeg_set_out_colorspace(zune_core::colorspace::ColorSpace::Luma);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(zune_core::bytestream::ZCursor::new(&bytes), options);
    let pixels = decoder.decode().unwrap();
    let (w, h) = decoder.dimensions().unwrap();
    assert_eq!(pixels.len(), w * h);
    (pixels, w as u32, h as u32)
}

/// A photo's tags matched with AprilTag's detections: the tags it lists,
/// those matched, the worst corner (pixels), and each matched tag's worst
/// corner and cell (pixels).
type PhotoMatch = (usize, usize, f64, Vec<f64>, Vec<f64>);

fn run_peer(kind: DetectorKind, config: ApriltagConfig) -> Vec<PhotoMatch> {
    let mut det = TagDetector::with_config(kind, config).unwrap();
    match_peer(|photo| {
        let (img, w, h) = jpeg_luma(photo);
        det.detect(&img, w, h).unwrap()
    })
}

/// The three peer photos, in name order.
fn peer_photos() -> Vec<PathBuf> {
    let dir = root("fixtures/apriltag-photos");
    let mut photos: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "jpg")).collect();
    photos.sort();
    assert_eq!(photos.len(), 3);
    photos
}

/// Per photo: (AprilTag's tags, those `detect` found, the worst corner
/// error of the found ones, each found one's worst corner error).
fn match_peer(mut detect: impl FnMut(&Path) -> Vec<Detection>) -> Vec<PhotoMatch> {
    peer_photos()
        .iter()
        .map(|photo| {
            let found = detect(photo);
            let truth = peer_truth(&photo.with_extension("txt"));
            let (mut errors, mut cells) = (Vec::new(), Vec::new());
            for (id, corners) in &truth {
                let centre = |c: &[[f64; 2]]| [c.iter().map(|p| p[0]).sum::<f64>() / 4.0, c.iter().map(|p| p[1]).sum::<f64>() / 4.0];
                let tc = centre(corners);
                // The detection of this tag: same id, nearest centre, within a few pixels.
                let m = found
                    .iter()
                    .filter(|d| d.id == *id)
                    .min_by(|a, b| dist(centre(&a.corners[..]), tc).total_cmp(&dist(centre(&b.corners[..]), tc)));
                if let Some(d) = m.filter(|d| dist(centre(&d.corners[..]), tc) < 5.0) {
                    // AprilTag lists the corners from the printed bottom-left,
                    // counter-clockwise in the image; ours start at the printed
                    // top-left and go clockwise: ours[k] is AprilTag's [3 - k].
                    let worst = (0..4).map(|k| dist(d.corners[k], corners[3 - k])).fold(0.0, f64::max);
                    let cell = (0..4).map(|k| dist(corners[k], corners[(k + 1) % 4])).fold(f64::INFINITY, f64::min) / 8.0;
                    errors.push(worst);
                    cells.push(cell);
                }
            }
            let worst = errors.iter().copied().fold(0.0, f64::max);
            (truth.len(), errors.len(), worst, errors, cells)
        })
        .collect()
}

#[test]
fn detect_with_its_default_settings_finds_all_47_peer_tags_within_half_a_cell_of_apriltags_corners() {
    // The binary's defaults (edge refinement on), its own JPEG reading.
    let results = match_peer(|photo| {
        let out = common::ok(&["detect", photo.to_str().unwrap(), "--json"]);
        let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        v["tags"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| Detection {
                id: t["id"].as_i64().unwrap() as i32,
                corners: serde_json::from_value(t["corners"].clone()).unwrap(),
                hamming: 0,
                margin: 0.0,
            })
            .collect()
    });
    assert_eq!(results.iter().map(|r| r.0).sum::<usize>(), 47);
    assert_eq!(results.iter().map(|r| r.1).sum::<usize>(), 47, "{results:?}");
    // AprilTag's reference corners are unrefined: the refined ones move
    // (outwards: the edges are found in the light, not in the photos' sRGB
    // values, whose blurred edges seem to lie inside the black square), but
    // by at most the refinement's half a cell.
    let moved: Vec<f64> = results.iter().flat_map(|r| r.3.iter().zip(&r.4).map(|(e, cell)| e / cell)).collect();
    let worst = moved.iter().copied().fold(0.0, f64::max);
    assert!(worst <= 0.5 + 1e-9, "a corner {worst:.3} cells from AprilTag's: {moved:.2?}");
}

#[test]
fn native_apriltag_matches_apriltag_on_the_peer_photos() {
    // The default settings are those of the reference detections, but for
    // the contrast floor (auto), which must change nothing here.
    let results = run_peer(DetectorKind::APRILTAG, ApriltagConfig::default());
    let expected: usize = results.iter().map(|r| r.0).sum();
    let found: usize = results.iter().map(|r| r.1).sum();
    assert_eq!(expected, 47);
    assert_eq!(found, 47, "{results:?}");
    let mut errs: Vec<f64> = results.iter().flat_map(|r| r.3.clone()).collect();
    errs.sort_by(f64::total_cmp);
    // Same settings: the corners agree to a thousandth of a pixel but for
    // three thin, oblique tags (0.11-0.14 px): one from the JPEG decoder
    // (zune-jpeg's against AprilTag's pjpeg), two from the AprilTag version
    // (Debian's 3.3.0 gives them with pjpeg's pixels too; a later AprilTag
    // made the reference).
    assert!(errs[errs.len() / 2] < 0.005, "median corner off by {:.4} px", errs[errs.len() / 2]);
    assert!(errs.iter().filter(|&&e| e < 0.1).count() >= 44, "{errs:?}");
    assert!(errs[errs.len() - 1] < 0.2, "worst corner off by {:.3} px", errs[errs.len() - 1]);
}

#[test]
fn the_auto_contrast_floor_finds_the_same_peer_tags_at_the_same_corners_as_apriltags_floor() {
    let auto = run_peer(DetectorKind::APRILTAG, ApriltagConfig::default());
    let reference = run_peer(
        DetectorKind::APRILTAG,
        ApriltagConfig { min_contrast: MinContrast::Fixed(APRILTAG_MIN_CONTRAST), ..ApriltagConfig::default() },
    );
    for (a, r) in auto.iter().zip(&reference) {
        assert_eq!(a.1, r.1);
        for (ea, er) in a.3.iter().zip(&r.3) {
            assert!((ea - er).abs() < 1e-9, "{ea} vs {er}");
        }
    }
}

/// A simulated frame (tilt 20 degrees, no noise) and its tag's truth corners.
fn sim_frame(seed: u64) -> (image::GrayImage, [[f64; 2]; 4]) {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let mut sim = Simulator::new(
        camera,
        camera_pose(0.8, 20f64.to_radians()),
        rig,
        SimConfig { noise: NoiseConfig::paper(0.0), ..SimConfig::default() },
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
    let f = sim.render(0, &state, &mut rng).unwrap();
    (f.image, f.truth.robots[0].tag_corners_px.unwrap().0)
}

/// `frame` with the tag and 40 px around it at `1 / dim` of the light.
fn in_shadow(frame: &image::GrayImage, corners: &[[f64; 2]; 4], dim: u8) -> image::GrayImage {
    let (x0, x1) =
        (corners.iter().map(|c| c[0]).fold(f64::INFINITY, f64::min) - 40.0, corners.iter().map(|c| c[0]).fold(0.0, f64::max) + 40.0);
    let (y0, y1) =
        (corners.iter().map(|c| c[1]).fold(f64::INFINITY, f64::min) - 40.0, corners.iter().map(|c| c[1]).fold(0.0, f64::max) + 40.0);
    image::GrayImage::from_fn(frame.width(), frame.height(), |x, y| {
        let v = frame.get_pixel(x, y)[0];
        let inside = (x0..x1).contains(&f64::from(x)) && (y0..y1).contains(&f64::from(y));
        image::Luma([if inside { v / dim } else { v }])
    })
}

#[test]
fn the_pipeline_looks_again_at_apriltags_floor_for_a_rig_tag_in_shadow() {
    let (frame, corners) = sim_frame(4);
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let mut pipe = Pipeline::new(camera, rig, PipelineConfig::default()).unwrap();
    let poses = pipe.robot_poses(0, 0.0, &in_shadow(&frame, &corners, 10)).unwrap();
    assert_eq!(poses.len(), 1);
}

#[test]
fn the_auto_contrast_floor_follows_a_dim_frame_and_misses_a_tag_in_deep_shadow() {
    let (frame, corners) = sim_frame(4);
    let count = |img: &image::GrayImage, min_contrast| {
        TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig { min_contrast, ..ApriltagConfig::default() })
            .unwrap()
            .detect(img.as_raw(), img.width(), img.height())
            .unwrap()
            .len()
    };
    let auto = MinContrast::Relative(AUTO_CONTRAST_FRACTION);
    let floor = MinContrast::Fixed(APRILTAG_MIN_CONTRAST);
    assert_eq!(count(&frame, auto), 1);
    // The whole frame at a tenth of its brightness: the tag's contrast is
    // about 20 grey levels, under a fixed floor of 30, but the auto floor
    // falls with the frame's range.
    let dim = image::GrayImage::from_fn(frame.width(), frame.height(), |x, y| image::Luma([frame.get_pixel(x, y)[0] / 10]));
    assert!(auto.floor(dim.as_raw(), dim.width(), dim.height()) < 10);
    assert_eq!(count(&dim, auto), 1);
    assert_eq!(count(&dim, MinContrast::Fixed(30)), 0);
    // Only the tag and its surround in shadow (a tenth of the light): under
    // a quarter of the frame's range, so auto misses it and AprilTag's own
    // floor finds it. This is the trade the README states.
    let shadow = in_shadow(&frame, &corners, 10);
    assert_eq!(count(&shadow, auto), 0);
    assert_eq!(count(&shadow, floor), 1);
}

#[test]
fn min_contrast_parses_auto_and_grey_levels_and_names_a_bad_value() {
    assert_eq!("auto".parse::<MinContrast>().unwrap(), MinContrast::Relative(AUTO_CONTRAST_FRACTION));
    assert_eq!("12".parse::<MinContrast>().unwrap(), MinContrast::Fixed(12));
    for bad in ["0", "256", "-3", "high"] {
        let e = bad.parse::<MinContrast>().unwrap_err().to_string();
        assert!(e.contains(bad) && e.contains("auto"), "{e}");
    }
}

#[test]
fn aruco_baseline_finds_part_of_the_peer_tags() {
    let results = run_peer(DetectorKind::ARUCO, ApriltagConfig::default());
    let found: usize = results.iter().map(|r| r.1).sum();
    // The shared notes measured about 20 of 47 with default parameters.
    assert!((12..=30).contains(&found), "aruco found {found}");
    let mut errs: Vec<f64> = results.iter().flat_map(|r| r.3.clone()).collect();
    errs.sort_by(f64::total_cmp);
    assert!(errs[errs.len() / 2] < 2.0, "median corner error {:.2}", errs[errs.len() / 2]);
}

/// Detectors share the family's decode table (36 MB at two corrected bits,
/// built once for the process): one made after another is dropped, and
/// several used at once on threads, find the same tag at the same corners.
#[test]
fn detectors_made_and_dropped_in_any_order_and_used_on_threads_find_the_same_tag() {
    let (frame, truth) = sim_frame(7);
    let detect = |det: &mut TagDetector| det.detect(frame.as_raw(), frame.width(), frame.height()).unwrap();
    let mut first = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
    let reference = detect(&mut first);
    assert_eq!(reference.len(), 1, "the simulated frame holds one tag");
    assert!(reference[0].corners.iter().zip(&truth).all(|(c, t)| dist(*c, *t) < 1.0));
    let mut second = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
    drop(first);
    assert_eq!(detect(&mut second), reference, "a detector outliving the one that built the table");
    drop(second);
    let found: Vec<Vec<_>> = std::thread::scope(|s| {
        let jobs: Vec<_> = (0..4)
            .map(|_| {
                s.spawn(|| {
                    let mut det = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
                    (0..5).map(|_| detect(&mut det)).last().unwrap()
                })
            })
            .collect();
        jobs.into_iter().map(|j| j.join().unwrap()).collect()
    });
    assert!(found.iter().all(|f| *f == reference), "detectors on four threads at once");
}

/// Every one of AprilTag's 47 tags, alone in its neighbourhood of the photo
/// (a crop of three tag widths around it, its neighbours greyed out), is found by `read`'s default
/// search (the whole frame at half resolution first, then the second looks
/// of a missing rig tag, at full resolution among them) within a pixel of
/// AprilTag's corners, and followed in the next frame by the search of its
/// region.
#[test]
fn reads_default_search_finds_and_follows_each_of_the_47_peer_tags() {
    use codewheel::fiducial::tracker::{TagSearch, TagTracker};
    // Read's search with libapriltag on one thread (its detections are the
    // same on any number): libapriltag 3.3's worker pool can call a stale
    // task as its threads start (AprilRobotics/apriltag#339), and the test
    // starts a tracker 47 times over.
    let defaults = TagSearch::default();
    let search = TagSearch { whole: ApriltagConfig { nthreads: 1, ..defaults.whole }, ..defaults };
    let (mut first, mut followed, mut total) = (0, 0, 0);
    let mut errors = Vec::new();
    for photo in peer_photos() {
        let (luma, w, h) = jpeg_luma(&photo);
        let image = image::GrayImage::from_raw(w, h, luma).unwrap();
        for (id, corners) in peer_truth(&photo.with_extension("txt")) {
            total += 1;
            let xs = corners.iter().map(|c| c[0]);
            let ys = corners.iter().map(|c| c[1]);
            let (x0, x1) = (xs.clone().fold(f64::INFINITY, f64::min), xs.fold(0.0, f64::max));
            let (y0, y1) = (ys.clone().fold(f64::INFINITY, f64::min), ys.fold(0.0, f64::max));
            let side = (x1 - x0).max(y1 - y0).max(24.0);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            let left = (cx - 1.5 * side).max(0.0) as u32;
            let top = (cy - 1.5 * side).max(0.0) as u32;
            let crop_w = ((3.0 * side) as u32).min(w - left);
            let crop_h = ((3.0 * side) as u32).min(h - top);
            // The photos hold tag 0 many times over, close together: its
            // neighbours are greyed out, beyond 0.2 of a tag width from its box.
            let mut crop = image::imageops::crop_imm(&image, left, top, crop_w, crop_h).to_image();
            let mean = (crop.pixels().map(|p| u64::from(p[0])).sum::<u64>() / u64::from(crop_w * crop_h)) as u8;
            for (x, y, p) in crop.enumerate_pixels_mut() {
                let (px, py) = (f64::from(x + left), f64::from(y + top));
                let margin = 0.2 * side;
                if px < x0 - margin || px > x1 + margin || py < y0 - margin || py > y1 + margin {
                    p[0] = mean;
                }
            }
            // The same tag: its centre within 2 px of AprilTag's; then its
            // worst corner's distance from AprilTag's.
            let centre = |c: &[[f64; 2]]| [c.iter().map(|p| p[0]).sum::<f64>() / 4.0, c.iter().map(|p| p[1]).sum::<f64>() / 4.0];
            let moved = |d: &Detection| d.corners.map(|c| [c[0] + f64::from(left), c[1] + f64::from(top)]);
            let near = |found: &[Detection]| {
                found
                    .iter()
                    .filter(|d| d.id == id && dist(centre(&moved(d)), centre(&corners)) < 2.0)
                    .map(|d| (0..4).map(|k| dist(moved(d)[k], corners[3 - k])).fold(0.0, f64::max))
                    .next()
            };
            let mut tracker = TagTracker::new(search, vec![id], true).unwrap();
            let at_first = near(&tracker.detect(&crop).unwrap());
            let next = near(&tracker.detect(&crop).unwrap());
            first += usize::from(at_first.is_some());
            followed += usize::from(at_first.is_some() && next.is_some());
            errors.extend(at_first);
        }
    }
    assert_eq!(total, 47);
    assert_eq!((first, followed), (47, 47), "found in the first frame, and again in the next, of 47");
    // AprilTag's reference corners are unrefined, read's are refined by
    // AprilTag (as `detect --no-refine-edges` against `detect` with
    // AprilTag's refinement, up to 2.3 px): each tag's worst corner within
    // the cell of the smallest tags (1.5 px) for nine tags in ten.
    errors.sort_by(f64::total_cmp);
    let (median, p90) = (errors[errors.len() / 2], errors[errors.len() * 9 / 10]);
    assert!(median < 0.6 && p90 < 1.5, "worst corner of each tag from AprilTag's: median {median:.2}, p90 {p90:.2} px, {errors:.2?}");
}
