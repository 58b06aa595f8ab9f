//! Every parser of the files and flag values a user gives, fed arbitrary
//! bytes and mutations of valid inputs: codebooks, rigs (JSON and YAML),
//! calibrations (ROS camera_info YAML, OpenCV FileStorage YAML and XML),
//! readings (JSON Lines), scenes, board specs, noise and speed levels, and
//! the `--exposure`, `--pose`, `--reader`, `--min-contrast`, `--method`,
//! codebook `--spec` and sequence values. The property: a parser never
//! panics, and gives either a value or an error with a message (a file's
//! error names the file).
//!
//! The inputs are proptest's (seeded, a bounded number of cases so the file
//! runs in seconds in `make test`), not coverage-guided: cargo-fuzz needs a
//! nightly toolchain, which this machine does not have, so it was not used.

mod common;

use codewheel::analysis::evaluate::parse_levels;
use codewheel::calibration::Board;
use codewheel::camera::Camera;
use codewheel::codebook::{Codebook, Spec};
use codewheel::fiducial::apriltag::MinContrast;
use codewheel::fiducial::estimator::PoseMethod;
use codewheel::output::{read_json_lines, read_json_lines_cut};
use codewheel::pipeline::motion::Exposure;
use codewheel::pipeline::ReaderOptions;
use codewheel::rig::Rig;
use codewheel::sequence::search::Method;
use codewheel::sequence::Sequence;
use common::root;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::path::Path;

/// Cases per parser and kind of input.
const CASES: u32 = 160;

/// Tokens spliced into valid inputs: the values that break naive parsers.
const TOKENS: &[&str] = &[
    "-1",
    "0",
    "1e309",
    "-1e309",
    "NaN",
    "nan",
    ".inf",
    "null",
    "true",
    "[",
    "]",
    "{",
    "}",
    "\"",
    ",",
    ":",
    "\n",
    "99999999999999999999",
    "2147483648",
    "-2147483649",
    "4294967296",
    "1e-320",
    "abc",
    "!!opencv-matrix",
    "<",
    ">",
    "</data>",
    "\u{0}",
    "é",
];

/// One change to a valid input.
#[derive(Clone, Debug)]
enum Edit {
    /// Cut the input at this fraction of its length.
    Truncate(f64),
    /// Set the byte at this fraction of the length.
    Byte(f64, u8),
    /// Insert a token at this fraction.
    Insert(f64, usize),
    /// Remove this many bytes at this fraction.
    Remove(f64, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0.0..1.0).prop_map(Edit::Truncate),
        (0.0..1.0, any::<u8>()).prop_map(|(f, b)| Edit::Byte(f, b)),
        (0.0..1.0, 0..TOKENS.len()).prop_map(|(f, t)| Edit::Insert(f, t)),
        (0.0..1.0, 1..12usize).prop_map(|(f, n)| Edit::Remove(f, n)),
    ]
}

fn apply(base: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut v = base.to_vec();
    let at = |f: f64, len: usize| ((f * len as f64) as usize).min(len);
    for e in edits {
        match *e {
            Edit::Truncate(f) => v.truncate(at(f, v.len())),
            Edit::Byte(f, b) if !v.is_empty() => {
                let i = at(f, v.len() - 1);
                v[i] = b;
            }
            Edit::Byte(..) => {}
            Edit::Insert(f, t) => {
                let i = at(f, v.len());
                v.splice(i..i, TOKENS[t].bytes());
            }
            Edit::Remove(f, n) => {
                let i = at(f, v.len());
                let j = (i + n).min(v.len());
                v.drain(i..j);
            }
        }
    }
    v
}

/// Arbitrary bytes, or a valid input with a few edits.
fn input(valid: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..400),
        proptest::collection::vec(edit(), 1..5).prop_map(move |e| apply(&valid, &e)),
    ]
}

fn runner() -> TestRunner {
    // Seeded: a failure reproduces on every run.
    let config = Config { cases: CASES, failure_persistence: None, ..Config::default() };
    TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]))
}

/// Runs `parse` on files of `name` in a temporary folder holding `valid`
/// mutated; every error must name the file.
fn fuzz_file(name: &str, valid: &[u8], setup: impl Fn(&Path), parse: impl Fn(&Path) -> Result<(), String>) {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let path = dir.path().join(name);
    runner()
        .run(&input(valid.to_vec()), |bytes| {
            std::fs::write(&path, &bytes).unwrap();
            match parse(&path) {
                Ok(()) => {}
                Err(e) => prop_assert!(e.contains(name), "{name}: the error does not name the file: {e}"),
            }
            Ok(())
        })
        .unwrap();
    // The valid input itself parses (the harness reads what it writes).
    std::fs::write(&path, valid).unwrap();
    assert_eq!(parse(&path), Ok(()), "{name}: the valid input");
}

/// Runs `parse` on arbitrary strings and mutations of `valid`; an error
/// must say something.
fn fuzz_value(what: &str, valid: &str, parse: impl Fn(&str) -> Result<(), String>) {
    assert_eq!(parse(valid), Ok(()), "{what}: the valid value {valid:?}");
    runner()
        .run(&input(valid.as_bytes().to_vec()), |bytes| {
            let text = String::from_utf8_lossy(&bytes);
            if let Err(e) = parse(&text) {
                prop_assert!(!e.trim().is_empty(), "{what} {text:?}: an empty error");
            }
            Ok(())
        })
        .unwrap();
}

fn text(path: &str) -> Vec<u8> {
    std::fs::read(root(path)).unwrap()
}

/// The codebooks the demo rig names, next to the rig in `dir` (the rig
/// names `../codebooks/...`).
fn rig_folder(dir: &Path) {
    let books = dir.join("codebooks");
    std::fs::create_dir_all(&books).unwrap();
    std::fs::copy(root("fixtures/codebooks/2x10-2.json"), books.join("2x10-2.json")).unwrap();
}

#[test]
fn codebooks() {
    fuzz_file("book.json", &text("fixtures/codebooks/2x10-2.json"), |_| {}, |p| Codebook::load(p).map(drop).map_err(|e| e.to_string()));
}

#[test]
fn rigs_json_and_yaml() {
    let json = text("fixtures/demo/rig.json");
    let value: serde_json::Value = serde_json::from_slice(&json).unwrap();
    let yaml = serde_yaml_ng::to_string(&value).unwrap().replace("../codebooks", "codebooks");
    let json = String::from_utf8(json).unwrap().replace("../codebooks", "codebooks");
    let load = |p: &Path| Rig::load(p).map(drop).map_err(|e| e.to_string());
    fuzz_file("rig.json", json.as_bytes(), rig_folder, load);
    fuzz_file("rig.yaml", yaml.as_bytes(), rig_folder, load);
}

/// An OpenCV FileStorage calibration as the calibration tutorial writes it.
const OPENCV_YAML: &str = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 800., 0., 319.5, 0., 801., 239.5, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.1, 0.02, 0., 0., 0. ]\n";

#[test]
fn calibrations_ros_and_opencv() {
    let load = |p: &Path| Camera::load(p).map(drop).map_err(|e| e.to_string());
    fuzz_file("cam.yaml", &text("calib/sim-640x480.yaml"), |_| {}, load);
    fuzz_file("cv.yaml", OPENCV_YAML.as_bytes(), |_| {}, load);
    fuzz_file("cv.xml", &text("fixtures/calibrations/out_camera_data.xml"), |_| {}, load);
}

#[test]
fn readings_json_lines() {
    let mut lines = text("fixtures/demo/readings.jsonl");
    lines.truncate(lines.iter().enumerate().filter(|(_, &b)| b == b'\n').nth(3).map_or(lines.len(), |(i, _)| i + 1));
    fuzz_file("r.jsonl", &lines, |_| {}, |p| read_json_lines(p).map(drop).map_err(|e| e.to_string()));
    fuzz_file("r.jsonl", &lines, |_| {}, |p| read_json_lines_cut(p).map(drop).map_err(|e| e.to_string()));
}

#[test]
fn scenes() {
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let scene = br#"{ "format": "codewheel-scene/1", "frames": [ { "time_s": 0.0, "robots": [ { "name": "m3-1", "position": [0.0, 0.1], "yaw": 0.3, "wheels": { "left": 1.0, "right": 2.0 } } ] } ] }"#;
    fuzz_file("scene.json", scene, |_| {}, |p| codewheel::sim::scene::load_scene(p, &rig).map(drop).map_err(|e| e.to_string()));
}

#[test]
fn flag_values() {
    fn done<T, E: std::fmt::Display>(r: Result<T, E>) -> Result<(), String> {
        r.map(drop).map_err(|e| e.to_string())
    }
    fuzz_value("--board", "chessboard:9x6:0.025", |t| done(t.parse::<Board>()));
    fuzz_value("--board", "charuco:5x7:0.04:0.03", |t| done(t.parse::<Board>()));
    fuzz_value("--noise", "0:1.5:0.1", |t| done(parse_levels(t)));
    fuzz_value("--speeds", "0.1,0.2,0.4", |t| done(parse_levels(t)));
    fuzz_value("--exposure", "auto", |t| done(t.parse::<Exposure>()));
    fuzz_value("--exposure", "12.5", |t| done(t.parse::<Exposure>()));
    fuzz_value("--pose", "photometric", |t| done(t.parse::<PoseMethod>()));
    fuzz_value("--reader", "motion", |t| done(ReaderOptions::parse(t)));
    fuzz_value("--min-contrast", "auto", |t| done(t.parse::<MinContrast>()));
    fuzz_value("--method", "auto", |t| done(t.parse::<Method>()));
    fuzz_value("--spec", "2x(10,2)", |t| done(t.parse::<Spec>()));
    fuzz_value("--sequence", "0011101000", |t| done(Sequence::parse(2, t)));
}
