//! The accuracy evaluation: a small sweep keeps the paper's coarse ordering
//! (the regression test of issue 4), draws are deterministic, and the
//! command writes its files and refuses bad input.

mod common;

use codewheel::analysis::evaluate::{run, Cell, Encoder, EvalConfig, Mode, DEFAULT_POSE_DEG, DEFAULT_POSE_M};
use codewheel::camera::Camera;
use codewheel::decode::LOW_CONFIDENCE;
use codewheel::fiducial::PoseMethod;
use codewheel::pipeline::ReaderOptions;
use codewheel::rig::Rig;
use codewheel::sim::{scene::camera_pose, NoiseConfig, SceneOptions, DEFAULT_SUPERSAMPLE};
use common::{codewheel, fails, ok, root, s};

const ENCODERS: [&str; 6] = ["10-1", "8-1", "10-2", "2x8-1", "3x8-1", "2x10-2"];

fn config(trials: usize, levels: Vec<f64>, seed: u64) -> EvalConfig {
    EvalConfig {
        camera: Camera::load(root("calib/sim-640x480.yaml")).unwrap(),
        camera_from_world: camera_pose(0.8, 0.0),
        rig: Rig::load(root("fixtures/demo/rig.json")).unwrap(),
        encoders: ENCODERS.iter().map(|e| Encoder::load(&root(&format!("fixtures/codebooks/{e}.json"))).unwrap()).collect(),
        readers: vec![("paper".into(), ReaderOptions::PAPER), ("best".into(), ReaderOptions::BEST)],
        poses: vec![PoseMethod::Floor],
        low_confidence: LOW_CONFIDENCE,
        levels,
        noise: NoiseConfig { pose_m: DEFAULT_POSE_M, pose_rad: DEFAULT_POSE_DEG.to_radians(), ..NoiseConfig::paper(1.0) },
        trials,
        seed,
        mode: Mode::Paper,
        occlusion: 0.0,
        tilt: SceneOptions::default().tilt,
        supersample: DEFAULT_SUPERSAMPLE,
        video_frames: 10,
        speed_m_s: 0.1,
        exposure_s: 0.0,
    }
}

fn cell<'a>(cells: &'a [Cell], encoder: &str, reader: &str, noise: f64) -> &'a Cell {
    cells.iter().find(|c| c.encoder == encoder && c.reader == reader && c.noise == noise).expect("cell")
}

#[test]
fn small_sweep_keeps_the_coarse_ordering() {
    let cells = run(&config(100, vec![0.0, 1.5], 7), &|| {}).unwrap();
    assert_eq!(cells.len(), 6 * 2 * 2);
    for e in ENCODERS {
        for r in ["paper", "best"] {
            let c = cell(&cells, e, r, 0.0);
            assert!(c.fraction() >= 0.98, "{e} {r} at noise 0: {}", c.fraction());
            assert!(c.median_error_bits < 0.5, "{e} {r}: median {}", c.median_error_bits);
        }
    }
    // The paper's decoder at the highest level: two (10,2) well ahead of one (8,1).
    let (two, one) = (cell(&cells, "2x10-2", "paper", 1.5), cell(&cells, "8-1", "paper", 1.5));
    assert!(two.fraction() > one.fraction() + 0.1, "2x10-2 {} vs 8-1 {}", two.fraction(), one.fraction());
    // Our reader is never worse than the paper's on the same draws.
    for e in ENCODERS {
        let (best, paper) = (cell(&cells, e, "best", 1.5), cell(&cells, e, "paper", 1.5));
        assert!(best.correct >= paper.correct, "{e}: best {} < paper {}", best.correct, paper.correct);
    }
    assert!(cell(&cells, "2x10-2", "best", 1.5).fraction() >= 0.95);
}

#[test]
fn sweeps_are_deterministic_for_a_seed() {
    let mut c = config(12, vec![1.2], 3);
    c.encoders.truncate(2);
    let a = run(&c, &|| {}).unwrap();
    let b = run(&c, &|| {}).unwrap();
    assert_eq!(a, b);
    c.seed = 4;
    let d = run(&c, &|| {}).unwrap();
    let errs = |x: &[Cell]| x.iter().map(|c| c.median_error_bits).collect::<Vec<_>>();
    assert_ne!(errs(&a), errs(&d), "another seed should draw other poses");
}

#[test]
fn pipeline_mode_detects_the_tag_and_reads() {
    let mut c = config(6, vec![0.0], 5);
    c.encoders = vec![Encoder::load(&root("fixtures/codebooks/2x10-2.json")).unwrap()];
    c.mode = Mode::Pipeline;
    let cells = run(&c, &|| {}).unwrap();
    for cell in &cells {
        assert!(cell.read >= 5, "{cell:?}");
        assert!(cell.correct >= 5, "{cell:?}");
        assert_eq!(cell.found, 6, "{cell:?}");
        assert!(cell.rotation_deg.unwrap().0 < 1.0 && cell.translation_mm.unwrap().0 < 1.0, "a clean pose: {cell:?}");
    }
}

/// The pose methods on noisy single frames (the pose wall of issue 14): the
/// whole-tag alignment with the floor prior is more accurate than the
/// corners and junctions, has no flip outliers, and beats AprilTag's own
/// estimator on the same detections.
#[test]
fn pipeline_mode_compares_pose_methods_on_noisy_frames() {
    let mut c = config(30, vec![1.0], 11);
    c.encoders = vec![Encoder::load(&root("fixtures/codebooks/2x10-2.json")).unwrap()];
    c.readers = vec![("best".into(), ReaderOptions::BEST)];
    c.mode = Mode::Pipeline;
    c.poses = vec![PoseMethod::Junctions, PoseMethod::Floor, PoseMethod::Apriltag];
    let cells = run(&c, &|| {}).unwrap();
    let pose = |name: &str| cells.iter().find(|x| x.pose == name).expect("cell");
    let (old, new, apriltag) = (pose("junctions"), pose("floor"), pose("apriltag"));
    assert_eq!(new.found, 30, "{new:?}");
    let rot = |c: &Cell| c.rotation_deg.expect("poses");
    assert!(rot(new).0 < rot(old).0, "median: floor {:?} vs junctions {:?}", rot(new), rot(old));
    assert!(rot(new).1 < 4.0, "p95 {:?}: a flip got through", rot(new));
    assert!(rot(new).0 < rot(apriltag).0, "floor {:?} vs AprilTag {:?}", rot(new), rot(apriltag));
    assert!(new.correct >= old.correct, "wheels: floor {} vs junctions {}", new.correct, old.correct);
}

#[test]
fn evaluate_writes_its_tables_and_charts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ev");
    let stdout = ok(&["evaluate", "--trials", "8", "--noise", "0,1", "--readers", "paper,blur", "--out", s(&out)]);
    assert!(stdout.contains("below 95%"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 6 * 2 * 2, "{csv}");
    assert!(csv.lines().nth(1).unwrap().starts_with("10-1,given,paper,0.000,8,"));
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("| 2x10-2 | given | blur |"), "{md}");
    assert!(md.contains("Precision of `ok`"), "{md}");
    for chart in ["fig7", "readers"] {
        let svg = std::fs::read_to_string(out.join(format!("{chart}.svg"))).unwrap();
        assert!(svg.contains("2x10-2") || svg.contains("blur"), "{chart}.svg lacks its curves");
        let png = image::open(out.join(format!("{chart}.png"))).unwrap();
        assert_eq!((png.width(), png.height()), codewheel::analysis::plot::SIZE);
    }
}

#[test]
fn evaluate_refuses_bad_input() {
    let err = fails(&["evaluate", "--mode", "sideways", "--trials", "1"]);
    assert!(err.contains("sideways"), "{err}");
    let err = fails(&["evaluate", "--noise", "1:0:0.1", "--trials", "1"]);
    assert!(err.contains("--noise"), "{err}");
    let err = fails(&["evaluate", "--readers", "magic", "--trials", "1"]);
    assert!(err.contains("magic"), "{err}");
    let err = fails(&["evaluate", "--encoders", "no/such.json", "--trials", "1"]);
    assert!(err.contains("no/such.json"), "{err}");
    let err = fails(&["evaluate", "--mode", "pipeline", "--poses", "guess", "--trials", "1"]);
    assert!(err.contains("guess") && err.contains("photometric"), "{err}");
    let err = fails(&["evaluate", "--trials", "0"]);
    assert!(err.contains("trials"), "{err}");
    let help = codewheel(&["evaluate", "--help"]);
    assert!(String::from_utf8_lossy(&help.stdout).contains("--occlusion"));
}

#[test]
fn video_mode_tracks_the_wheels() {
    let mut c = config(8, vec![0.0, 1.7], 9);
    c.encoders = vec![Encoder::load(&root("fixtures/codebooks/2x10-2.json")).unwrap()];
    c.mode = Mode::Video;
    c.readers = vec![("best".into(), ReaderOptions::BEST), ("track".into(), ReaderOptions { temporal: true, ..ReaderOptions::BEST })];
    let cells = run(&c, &|| {}).unwrap();
    // Every frame of every trial is a reading.
    assert!(cells.iter().all(|cell| cell.trials == 8 * 10), "{cells:?}");
    assert!(cell(&cells, "2x10-2", "track", 0.0).fraction() >= 0.99);
    // Near the breakdown, filtering over frames is no worse than reading each alone.
    let (track, best) = (cell(&cells, "2x10-2", "track", 1.7), cell(&cells, "2x10-2", "best", 1.7));
    assert!(track.correct + 2 >= best.correct, "track {} vs best {}", track.correct, best.correct);
}

#[test]
fn the_motion_map_puts_the_motion_reader_ahead_where_the_smear_is_long() {
    use codewheel::analysis::motion_map;
    let mut c = config(3, vec![0.3], 5);
    c.mode = Mode::Video;
    c.video_frames = 12;
    c.encoders.retain(|e| e.name == "2x10-2");
    c.readers = ["track", "motion"].iter().map(|r| (r.to_string(), ReaderOptions::named(r).unwrap())).collect();
    let cells = motion_map::run(&c, &[0.05, 0.35], &[0.0, 25.0], &|| {}).unwrap();
    assert_eq!(cells.len(), 2 * 2 * 2);
    let at = |r: &str, speed: f64, ms: f64| {
        cells.iter().find(|m| m.cell.reader == r && m.speed_m_s == speed && m.exposure_ms == ms).expect("a point").cell.fraction()
    };
    // Still or short: both read; fast with a long exposure: only the motion reader.
    for r in ["track", "motion"] {
        assert!(at(r, 0.05, 0.0) >= 0.95 && at(r, 0.05, 25.0) >= 0.95 && at(r, 0.35, 0.0) >= 0.95, "{r}");
    }
    assert!(at("motion", 0.35, 25.0) >= 0.95, "motion {}", at("motion", 0.35, 25.0));
    assert!(at("track", 0.35, 25.0) < 0.9, "track {}", at("track", 0.35, 25.0));
    assert!(motion_map::area(&cells, "2x10-2", 0.3, "motion") > motion_map::area(&cells, "2x10-2", 0.3, "track"));
    let md = motion_map::to_markdown(&cells);
    assert!(md.contains("Area (grid points at 95% and over): `track` 3; `motion` 4 (1.33x `track`)"), "{md}");
    let svg = motion_map::svg(&cells);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>") && svg.matches("<rect ").count() == 1 + 8);
    assert_eq!(motion_map::to_csv(&cells).lines().count(), 1 + 8);
    // Bad grids and modes are refused.
    assert!(motion_map::run(&c, &[], &[0.0], &|| {}).is_err());
    assert!(motion_map::run(&c, &[0.1], &[40.0], &|| {}).is_err(), "an exposure longer than the frame interval");
    c.mode = Mode::Paper;
    assert!(motion_map::run(&c, &[0.1], &[0.0], &|| {}).is_err());
}

#[test]
fn the_map_flags_need_video_mode_and_each_other() {
    let out = tempfile::tempdir().unwrap();
    let err = fails(&["evaluate", "--speeds", "0.1", "--exposures", "0", "--trials", "1", "--out", s(out.path())]);
    assert!(err.contains("--mode video"), "{err}");
    let err = fails(&["evaluate", "--mode", "video", "--speeds", "0.1", "--out", s(out.path())]);
    assert!(err.contains("--exposures"), "{err}");
}
