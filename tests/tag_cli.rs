//! `codewheel print --tag` and `codewheel rig convert-frame` end to end: the
//! printed page is read back by the detector, an old-frame rig is refused
//! with the command that converts it, and the converted rig holds the same
//! wheels.

mod common;
use common::*;

use codewheel::rig::Rig;

#[test]
fn a_printed_tag_reads_back_with_its_printed_top_left_as_corner_0() {
    let dir = tempfile::tempdir().unwrap();
    let (svg, pdf, png) = (dir.path().join("t.svg"), dir.path().join("t.pdf"), dir.path().join("t.png"));
    let out = ok(&["print", "--tag", "4", "--size", "0.04", "--out", s(&svg), "--out", s(&pdf), "--out", s(&png), "--dpi", "300"]);
    assert!(out.contains("id 4") && out.contains("40.0 mm"), "{out}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("tag36h11 id 4") && text.contains("x right, y up"));
    assert!(std::fs::read(&pdf).unwrap().starts_with(b"%PDF-"));
    // The page read back: one tag, id 4, 40 mm at 300 dpi is 472 px a side,
    // its first corner the top-left one (smallest x + y) and clockwise.
    // The page's pixels are the ink's cover (linear), not a camera's sRGB.
    let v: serde_json::Value = serde_json::from_str(&ok(&["detect", s(&png), "--json", "--response", "linear"])).unwrap();
    let tags = v["tags"].as_array().unwrap();
    assert_eq!(tags.len(), 1, "{v}");
    assert_eq!(tags[0]["id"], 4);
    let c: Vec<[f64; 2]> =
        tags[0]["corners"].as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).collect();
    let edge = (c[1][0] - c[0][0]).hypot(c[1][1] - c[0][1]);
    assert!((edge - 0.04 / 0.0254 * 300.0).abs() < 2.0, "edge {edge} px");
    assert!(c[0][0] < c[1][0] && c[0][1] < c[3][1], "corner 0 is not the printed top-left: {c:?}");
    assert!((c[1][1] - c[0][1]).abs() < 1.0 && (c[2][0] - c[1][0]).abs() < 1.0, "{c:?}");
    // Where the page puts the black square's top-left corner: the ring (10
    // cells of 5 mm) centred on a 100 mm page, 8 mm from the top, one cell in.
    let px = 300.0 / 0.0254;
    let truth = [(0.025 + 0.005) * px - 0.5, (0.008 + 0.005) * px - 0.5];
    let off = |c: &[f64; 2]| (c[0] - truth[0]).hypot(c[1] - truth[1]);
    assert!(off(&c[0]) < 0.3, "corner 0 at {:?}, the page puts it at {truth:?}", c[0]);
    // AprilTag's reference settings (no edge refinement) land further off.
    let v: serde_json::Value = serde_json::from_str(&ok(&["detect", s(&png), "--json", "--no-refine-edges"])).unwrap();
    let p = &v["tags"][0]["corners"][0];
    assert!(off(&[p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]) > off(&c[0]));
    // Bad ids and sizes, and a size without a tag.
    let err = fails(&["print", "--tag", "587", "--size", "0.05", "--out", s(&svg)]);
    assert!(err.contains("587") && err.contains("586"), "{err}");
    let err = fails(&["print", "--tag", "1", "--size", "0.0001", "--out", s(&svg)]);
    assert!(err.contains("0.0001"), "{err}");
    let err = fails(&["print", "--tag", "1", "--out", s(&svg)]);
    assert!(err.contains("--size"), "{err}");
}

#[test]
fn an_old_frame_rig_is_refused_and_converted_to_the_same_wheels() {
    let dir = tempfile::tempdir().unwrap();
    let books = root("fixtures/codebooks");
    let old = serde_json::json!({ "format": "codewheel-rig/1", "tag_family": "tag36h11", "robots": [ { "name": "r", "tag_id": 2, "tag_size": 0.05,
        "body": { "min": [-0.02, -0.05, -0.06], "max": [0.04, 0.05, 0.0] },
        "wheels": [
            { "name": "left", "center": [0.03, 0.06, -0.03], "axle": [0.0, 1.0, 0.0], "up": [0.0, 0.0, 1.0], "radius": 0.055, "width": 0.012, "codebook": books.join("2x10-2.json") },
            { "name": "right", "center": [-0.02, -0.06, -0.03], "axle": [0.0, -1.0, 0.0], "up": [0.1, 0.0, 1.0], "radius": 0.055, "width": 0.012, "codebook": "../../books/10-2.json" } ] } ] });
    // A relative codebook path: the input lives two folders below the codebook's folder.
    let input_dir = dir.path().join("a/b");
    std::fs::create_dir_all(&input_dir).unwrap();
    std::fs::create_dir_all(dir.path().join("books")).unwrap();
    std::fs::copy(books.join("10-2.json"), dir.path().join("books/10-2.json")).unwrap();
    let input = input_dir.join("old.json");
    std::fs::write(&input, old.to_string()).unwrap();
    let err = fails(&["read", "fixtures/demo/demo.mp4", "--rig", s(&input), "--calib", "calib/sim-640x480.yaml"]);
    assert!(err.contains("codewheel-rig/1") && err.contains("rig convert-frame") && err.contains("old.json"), "{err}");
    // Converted into another folder: codebook paths still resolve.
    let out = dir.path().join("new.json");
    ok(&["rig", "convert-frame", s(&input), "--out", s(&out)]);
    let rig = Rig::load(&out).unwrap();
    let r = &rig.robots[0];
    let (l, rt) = (&r.wheels[0], &r.wheels[1]);
    assert_eq!([l.center.x, l.center.y, l.center.z], [-0.03, -0.06, -0.03]);
    assert_eq!([l.axle.x, l.axle.y, l.axle.z], [0.0, -1.0, 0.0]);
    assert_eq!([rt.center.x, rt.center.y, rt.center.z], [0.02, 0.06, -0.03]);
    assert_eq!([rt.axle.x, rt.axle.y, rt.axle.z], [0.0, 1.0, 0.0]);
    assert!(rt.up.x < 0.0 && rt.up.z > 0.0, "{:?}", rt.up);
    assert_eq!((r.body.min.x, r.body.min.y, r.body.max.x, r.body.max.y), (-0.04, -0.05, 0.02, 0.05));
    assert_eq!(rt.codebook.length(), 170);
    // Its output in YAML loads too; converting twice, or onto the input, is refused.
    let yaml = dir.path().join("new.yaml");
    ok(&["rig", "convert-frame", s(&input), "--out", s(&yaml)]);
    assert_eq!(Rig::load(&yaml).unwrap().robots[0].wheels.len(), 2);
    let err = fails(&["rig", "convert-frame", s(&out), "--out", s(&dir.path().join("again.json"))]);
    assert!(err.contains("already"), "{err}");
    let err = fails(&["rig", "convert-frame", s(&input), "--out", s(&input)]);
    assert!(err.contains("overwrite"), "{err}");
}
