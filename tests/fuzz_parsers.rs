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
use codewheel::number::Limits;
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
    fuzz_value("--noise", "0:1.5:0.1", |t| done(parse_levels(t, "--noise", Limits::new(0.0, 10.0, ""))));
    fuzz_value("--speeds", "0.1,0.2,0.4", |t| done(parse_levels(t, "--speeds", Limits::new(0.0, 10.0, "m/s"))));
    fuzz_value("--exposure", "auto", |t| done(t.parse::<Exposure>()));
    fuzz_value("--exposure", "12.5", |t| done(t.parse::<Exposure>()));
    fuzz_value("--pose", "photometric", |t| done(t.parse::<PoseMethod>()));
    fuzz_value("--reader", "motion", |t| done(ReaderOptions::parse(t)));
    fuzz_value("--min-contrast", "auto", |t| done(t.parse::<MinContrast>()));
    fuzz_value("--method", "auto", |t| done(t.parse::<Method>()));
    fuzz_value("--spec", "2x(10,2)", |t| done(t.parse::<Spec>()));
    fuzz_value("--sequence", "0011101000", |t| done(Sequence::parse(2, t)));
}

/// NaN, the infinities and 1e300: refused by every number flag and field.
const NOT_NUMBERS: [&str; 4] = ["NaN", "inf", "-inf", "1e300"];

/// Every `f64` flag of every subcommand: NaN, the infinities, 1e300 and
/// the values that mean nothing for the flag (0 for a rate or a size, a
/// negative speed, a probability above 1) are refused by the flag's
/// parser, naming the flag and what it allows, before any file is read
/// (the inputs named do not exist, so a value let through fails later with
/// another message).
#[test]
fn number_flags_refuse_nan_infinities_huge_and_meaningless_values() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let svg = dir.path().join("x.svg");
    let (o, svg) = (common::s(&out), common::s(&svg));
    let m = "/nonexistent/codewheel-test";
    let evaluate: &[&str] = &["evaluate", "--encoders", m, "--out", o];
    let speeds: &[&str] = &["evaluate", "--mode", "video", "--exposures", "0", "--trials", "1", "--out", o];
    let exposures: &[&str] = &["evaluate", "--mode", "video", "--speeds", "0.1", "--trials", "1", "--out", o];
    let simulate: &[&str] = &["simulate", "--rig", m, "--calib", m, "--out", o];
    let read: &[&str] = &["read", m, "--rig", m, "--calib", m];
    let cases: &[(&[&str], &str, &[&str])] = &[
        (evaluate, "--low-confidence", &["-0.1", "1.5"]),
        (evaluate, "--occlusion", &["-1", "2"]),
        (evaluate, "--camera-height", &["0", "-1"]),
        (evaluate, "--blur-max", &["-1"]),
        (evaluate, "--awgn-max", &["-1"]),
        (evaluate, "--range-loss-max", &["-1", "2"]),
        (evaluate, "--pose-m-max", &["-1"]),
        (evaluate, "--pose-deg-max", &["-1"]),
        (evaluate, "--speed", &["-1"]),
        (evaluate, "--exposure", &["-1"]),
        (evaluate, "--noise", &["-1", "0,1e300", "0:1e300:0.1"]),
        (speeds, "--speeds", &["-1", "0.1,1e300"]),
        (exposures, "--exposures", &["-1", "0,1e300"]),
        (simulate, "--noise", &["-1"]),
        (simulate, "--fps", &["0", "-1", "1e-320"]),
        (simulate, "--wobble", &["-1", "21"]),
        (simulate, "--speed", &["-1"]),
        (simulate, "--camera-height", &["0", "-1"]),
        (simulate, "--camera-tilt", &["81", "-81"]),
        (simulate, "--motion-blur", &["-1", "2"]),
        (simulate, "--exposure", &["-1"]),
        (simulate, "--lighting", &["-1", "2"]),
        (simulate, "--occlusion", &["-1", "2"]),
        (simulate, "--pose-m-max", &["-1"]),
        (simulate, "--pose-deg-max", &["-1"]),
        (simulate, "--blur-max", &["-1"]),
        (simulate, "--awgn-max", &["-1"]),
        (simulate, "--range-loss-max", &["-1", "2"]),
        (read, "--fps", &["0", "-1", "1e-320"]),
        (read, "--device-fps", &["0", "-1"]),
        (read, "--tilt-sigma", &["0", "-1"]),
        (read, "--stall-timeout", &["0", "-1"]),
        (&["rig", "fit", m, "--rig", m, "--calib", m, "--out", o], "--fps", &["0", "-1"]),
        (&["rig", "perturb", m, "--out", o], "--center-mm", &["-1"]),
        (&["rig", "perturb", m, "--out", o], "--axle-deg", &["-1"]),
        (&["rig", "perturb", m, "--out", o], "--radius-percent", &["-1", "100"]),
        (&["compare", m, m], "--tolerance-bits", &["-1"]),
        (&["detect", m, "--calib", m], "--tag-size", &["0", "-1", "1e-300"]),
        (&["print", "--codebook", m, "--width", "0.012", "--out", svg], "--radius", &["0", "-1", "1e-300"]),
        (&["print", "--codebook", m, "--radius", "0.055", "--out", svg], "--width", &["0", "-1", "1e-300"]),
        (&["print", "--codebook", m, "--radius", "0.055", "--width", "0.012", "--out", svg], "--margin", &["-1"]),
        (&["print", "--codebook", m, "--radius", "0.055", "--width", "0.012", "--out", svg], "--dpi", &["0", "-1"]),
        (&["print", "--tag", "0", "--out", svg], "--size", &["0", "-1"]),
        (&["codebook", "build", "--sequence", m, "--window", "10", "--out", o], "--time-limit", &["0", "-1"]),
        (&["sequence", "search", "--n", "10", "--d", "1"], "--time-limit", &["0", "-1"]),
        (&["sequence", "table", "--n", "9", "--d", "1"], "--time-limit", &["0", "-1"]),
        (&["echo", "/codewheel/readings"], "--timeout", &["0", "-1"]),
        (simulate, "--overlap", &["-1"]),
        (simulate, "--floor-tag-size", &["0", "-1"]),
        (&["world", "locate", m, "--world", m, "--calib", m, "--out", o], "--max-error-px", &["0", "-1"]),
        (&["fuse", "--cameras", "a,b", "--world", m, "--out", o], "--silence", &["0", "-1"]),
        (&["fuse", "--cameras", "a,b", "--world", m, "--out", o], "--tolerance", &["0", "-1"]),
        (&["fuse", "--cameras", "a,b", "--world", m, "--out", o], "--duration", &["0", "-1"]),
        (&[read[0], read[1], read[2], read[3], read[4], read[5], "--ros2"], "--ros2-wait", &["0", "-1"]),
    ];
    for (base, flag, meaningless) in cases {
        for value in NOT_NUMBERS.iter().chain(meaningless.iter()) {
            let arg = format!("{flag}={value}");
            let mut args = base.to_vec();
            args.push(&arg);
            let err = common::fails(&args);
            assert!(
                err.contains(flag) && (err.contains("not a finite number") || err.contains("is outside")),
                "{args:?}: the error does not name the flag and what it allows: {err}"
            );
        }
    }
    // The one integer flag with a narrower range than its type: a JPEG quality.
    for value in ["0", "101", "255"] {
        let arg = format!("--jpeg={value}");
        let mut args = simulate.to_vec();
        args.push(&arg);
        let err = common::fails(&args);
        assert!(err.contains("--jpeg") && err.contains("1..=100"), "{args:?}: {err}");
    }
}

/// The number fields of a rig and a calibration: NaN and the infinities
/// (YAML can write them), 1e300 and 1e308, a radius of 1e-300, zero and
/// negative sizes, a zero offset of many turns, and axle or up vectors
/// whose length overflows or vanishes when squared are refused, naming the
/// file and the field; a non-unit but sane direction is still taken.
#[test]
fn number_fields_of_rigs_and_calibrations_refuse_nan_infinities_huge_and_meaningless_values() {
    let dir = tempfile::tempdir().unwrap();
    rig_folder(dir.path());
    let base: serde_json::Value = serde_json::from_slice(&text("fixtures/demo/rig.json")).unwrap();
    // The demo rig with one field of its first wheel (or robot) set to `value`.
    let write = |field: &str, value: serde_json::Value, yaml: bool| -> std::path::PathBuf {
        let mut v = base.clone();
        for w in v["robots"][0]["wheels"].as_array_mut().unwrap() {
            w["codebook"] = "codebooks/2x10-2.json".into();
        }
        match field {
            "tag_size" => v["robots"][0]["tag_size"] = value,
            f => v["robots"][0]["wheels"][0][f] = value,
        }
        let path = dir.path().join(if yaml { "rig.yaml" } else { "rig.json" });
        std::fs::write(&path, if yaml { serde_yaml_ng::to_string(&v).unwrap() } else { v.to_string() }).unwrap();
        path
    };
    let rig_with = |field: &str, value: serde_json::Value| Rig::load(write(field, value, false)).map_err(|e| e.to_string());
    use serde_json::json as j;
    let cases: Vec<(&str, Vec<serde_json::Value>)> = vec![
        ("radius", vec![j!(1e300), j!(1e-300), j!(0.0), j!(-0.055)]),
        ("width", vec![j!(1e300), j!(1e-300), j!(0.0), j!(-0.012)]),
        ("tag_size", vec![j!(1e300), j!(1e-300), j!(0.0), j!(-0.05)]),
        ("zero_offset", vec![j!(1e308), j!(-1e308), j!(100.0)]),
        ("center", vec![j!([0.0, 1e300, -0.03]), j!([1e308, 0.06, -0.03])]),
        ("axle", vec![j!([0.0, 1e200, 1e200]), j!([0.0, 1e300, 0.0]), j!([0.0, 1e-200, 0.0]), j!([0.0, 0.0, 0.0])]),
        ("up", vec![j!([0.0, 0.0, 1e300]), j!([0.0, 0.0, 1e-300])]),
    ];
    for (field, values) in &cases {
        for value in values {
            let e = rig_with(field, value.clone()).err().unwrap_or_else(|| panic!("{field} {value} was taken"));
            assert!(e.contains("rig.json") && e.contains(field), "{field} {value}: {e}");
        }
    }
    // YAML writes NaN and the infinities; a rig file's fields refuse them.
    for field in ["radius", "width", "tag_size", "zero_offset"] {
        for value in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let path = write(field, j!(0.0), true);
            let yaml = std::fs::read_to_string(&path).unwrap();
            let bad = if value.is_nan() {
                ".nan"
            } else if value > 0.0 {
                ".inf"
            } else {
                "-.inf"
            };
            let edited = yaml.replacen(&format!("{field}: 0.0"), &format!("{field}: {bad}"), 1);
            assert_ne!(edited, yaml, "{field}: not in the YAML");
            std::fs::write(&path, edited).unwrap();
            let e = Rig::load(&path).map_err(|e| e.to_string());
            let e = e.err().unwrap_or_else(|| panic!("{field} {value} was taken"));
            assert!(e.contains("rig.yaml") && e.contains(field), "{field} {value}: {e}");
        }
    }
    // A direction of length 2 (or 1e-3) is a direction: normalised and taken.
    let rig = rig_with("axle", j!([0.0, 2.0, 0.0])).unwrap();
    assert!((rig.robots[0].wheels[0].axle.y - 1.0).abs() < 1e-12);
    rig_with("up", j!([0.0, 0.0, 1e-3])).unwrap();
    // A calibration's focal length of 1e300 px (or 0) is refused, naming the file.
    let calib = String::from_utf8(text("calib/sim-640x480.yaml")).unwrap();
    for fx in ["1e300", "0.0", "-700.0", ".nan", ".inf"] {
        let path = dir.path().join("cam.yaml");
        std::fs::write(&path, calib.replacen("data: [700.0,", &format!("data: [{fx},"), 1)).unwrap();
        let e = Camera::load(&path).err().unwrap_or_else(|| panic!("fx {fx} was taken")).to_string();
        assert!(e.contains("cam.yaml") && e.contains("fx"), "fx {fx}: {e}");
    }
}
