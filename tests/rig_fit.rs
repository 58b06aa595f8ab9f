//! `codewheel rig fit` end to end: a perturbed demo rig fitted back from
//! simulated frames, the refusals, and the rig's `zero_offset` as the reader
//! applies it.

mod common;

use codewheel::output::read_json_lines;
use codewheel::readings::FrameReadings;
use codewheel::rig::Rig;
use common::{fails, ok, root, s, simulate_demo};
use std::f64::consts::{PI, TAU};
use std::path::Path;

fn simulate(dir: &Path, extra: &[&str]) {
    let out = simulate_demo(&[&["--out", s(dir)], extra].concat());
    assert!(out.status.success(), "simulate: {}", String::from_utf8_lossy(&out.stderr));
}

fn diff(a: f64, b: f64) -> f64 {
    (a - b + PI).rem_euclid(TAU) - PI
}

#[test]
fn a_perturbed_rig_is_fitted_back_to_the_true_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("drive");
    simulate(&frames, &["--scene", "trajectory", "--frames", "48", "--noise", "0.3", "--seed", "1"]);
    let (truth_rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let rough = dir.path().join("rough.json");
    ok(&["rig", "perturb", s(&truth_rig), "--out", s(&rough), "--seed", "1"]);
    let fitted = dir.path().join("fitted.json");
    let summary = dir.path().join("fit.json");
    let report = dir.path().join("fit.html");
    let truth = frames.join("truth.jsonl");
    let out = ok(&[
        "rig",
        "fit",
        s(&frames),
        "--rig",
        s(&rough),
        "--calib",
        s(&calib),
        "--out",
        s(&fitted),
        "--truth",
        s(&truth),
        "--json",
        s(&summary),
        "--report",
        s(&report),
    ]);
    assert!(out.contains("rough rig:") && out.contains("fitted rig:"), "{out}");
    // The output loads and validates like any rig.
    let (t, r, f) = (Rig::load(&truth_rig).unwrap(), Rig::load(&rough).unwrap(), Rig::load(&fitted).unwrap());
    for ((tw, rw), fw) in t.robots[0].wheels.iter().zip(&r.robots[0].wheels).zip(&f.robots[0].wheels) {
        let moved = 1000.0 * (rw.center - tw.center).norm();
        let err = 1000.0 * (fw.center - tw.center).abs();
        let axle = codewheel::rig_fit::axle_error_deg(&fw.axle, &tw.axle);
        assert!(moved > 1.0, "the perturbation moved {} by {moved} mm only", tw.name);
        // The targets: every coordinate of the centre within 0.5 mm,
        // the axle within 0.5 degrees (docs/accuracy.md, 100 frames; these
        // are 48).
        assert!(err.max() < 0.5, "{}: centre off by {err:?} mm", tw.name);
        assert!(err.norm() < moved, "{}: centre off by {err:?} mm, the rough one by {moved} mm", tw.name);
        assert!(axle < 0.5, "{}: axle off by {axle} deg", tw.name);
        assert!((fw.radius / tw.radius - 1.0).abs() < 0.003, "{}: radius {}", tw.name, fw.radius);
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    for w in s["wheels"].as_array().unwrap() {
        let before = w["accuracy_rough"]["within_one_bit"].as_f64().unwrap();
        let after = w["accuracy_fitted"]["within_one_bit"].as_f64().unwrap();
        assert!(after >= 0.995 && after >= before, "{}: {before} -> {after}", w["wheel"]);
        assert!(w["objective_fitted"].as_f64() > w["objective_rough"].as_f64());
    }
    // The report: a section per wheel with its six changes, and the
    // confidence and the error against the truth per frame as charts, each
    // with a curve for either rig.
    let html = std::fs::read_to_string(&report).unwrap();
    for w in &t.robots[0].wheels {
        let name = format!("m3-1/{}", w.name);
        let at = html.find(&format!("<section id=\"{name}\">")).unwrap_or_else(|| panic!("no section for {name}"));
        let section = &html[at..at + html[at..].find("</section>").unwrap()];
        for (p, _) in codewheel::rig_fit::PARAMETERS {
            assert!(section.contains(&format!("<tr><td>{p}</td>")), "{name}: no row for {p}");
        }
        assert_eq!(section.matches("<svg").count(), 2, "{name}: the confidence and error charts");
        assert!(section.contains("rough rig") && section.contains("fitted rig") && section.contains("error against the truth"));
    }
}

/// The boundary crossings of the strips, measured on simulated frames at
/// the true pose and wheel angle: with the true wheel they sit on the
/// boundary, and with the wheel's model moved along its axle by `dx` they
/// are found `-dx` from where the moved model puts the boundary.
#[test]
fn strip_boundaries_are_found_where_the_simulator_drew_them() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("drive");
    simulate(&frames, &["--scene", "trajectory", "--frames", "12", "--noise", "0.3", "--seed", "3"]);
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let camera = codewheel::camera::Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let truth = read_json_lines(frames.join("truth.jsonl")).unwrap();
    let window = codewheel::rig_fit::FitConfig::default().window;
    for dx in [0.0, 0.5, -0.8] {
        for (k, wheel) in rig.robots[0].wheels.iter().enumerate() {
            let mut robot = rig.robots[0].clone();
            robot.wheels[k] = codewheel::rig_fit::moved_wheel(wheel, &[dx, 0.0, 0.0, 0.0, 0.0, 0.0]);
            let mut found = Vec::new();
            for t in &truth {
                let r = &t.robots[0];
                let pose = codewheel::geometry::CameraFromTag::from_rvec_tvec(r.rvec, r.tvec);
                let theta = r.wheels[k].angle_rad.unwrap();
                let image = image::open(frames.join(format!("frame_{:06}.png", t.frame))).unwrap().to_luma8();
                let win = codewheel::projection::reading_window_with(&camera, &pose, &robot, &robot.wheels[k], &window);
                found.extend(codewheel::rig_fit::boundary::crossings(&camera, &robot.wheels[k], &pose, &image, &win, theta));
            }
            assert!(found.len() >= truth.len() * 2, "{}: {} crossings in {} frames", wheel.name, found.len(), truth.len());
            let mean = 1000.0 * found.iter().sum::<f64>() / found.len() as f64;
            assert!((mean + dx).abs() < 0.1, "{} moved by {dx} mm: crossings {mean:+.3} mm from the model's boundary", wheel.name);
        }
    }
}

#[test]
fn wheels_that_never_turn_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // The robot slides across the floor with its wheels held still.
    let frames: Vec<serde_json::Value> = (0..16)
        .map(|i| {
            let t = f64::from(i) / 30.0;
            serde_json::json!({ "time_s": t, "robots": [ { "name": "m3-1", "position": [-0.08 + 0.01 * f64::from(i), 0.02], "yaw": 0.3 + 0.02 * f64::from(i),
                "wheels": { "left": 1.0, "right": 4.0 } } ] })
        })
        .collect();
    let scene = dir.path().join("scene.json");
    std::fs::write(&scene, serde_json::json!({ "format": "codewheel-scene/1", "frames": frames }).to_string()).unwrap();
    let out = dir.path().join("frames");
    simulate(&out, &["--scene", s(&scene), "--noise", "0.2"]);
    let fitted = dir.path().join("fitted.json");
    let err = fails(&[
        "rig",
        "fit",
        s(&out),
        "--rig",
        s(&root("fixtures/demo/rig.json")),
        "--calib",
        s(&root("calib/sim-640x480.yaml")),
        "--out",
        s(&fitted),
    ]);
    assert!(err.contains("does not turn") && err.contains("m3-1/left"), "{err}");
    assert!(!fitted.exists());
    // Too few frames: refused as such.
    let few = dir.path().join("few");
    simulate(&few, &["--scene", "trajectory", "--frames", "4"]);
    let err = fails(&[
        "rig",
        "fit",
        s(&few),
        "--rig",
        s(&root("fixtures/demo/rig.json")),
        "--calib",
        s(&root("calib/sim-640x480.yaml")),
        "--out",
        s(&fitted),
    ]);
    assert!(err.contains("only 4 frames"), "{err}");
}

fn angles(f: &[FrameReadings]) -> Vec<(u64, String, Option<f64>)> {
    f.iter()
        .flat_map(|fr| fr.robots.iter().flat_map(move |r| r.wheels.iter().map(move |w| (fr.frame, w.name.clone(), w.read_angle()))))
        .collect()
}

#[test]
fn a_rig_with_zero_offset_reads_the_angle_less_the_offset() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    simulate(&frames, &["--frames", "6", "--seed", "2"]);
    let x = 1.0;
    // The demo rig with a zero_offset on every wheel (in the demo's folder, so the codebooks resolve).
    let text = std::fs::read_to_string(root("fixtures/demo/rig.json"))
        .unwrap()
        .replace("\"radius\": 0.055,", &format!("\"radius\": 0.055, \"zero_offset\": {x},"));
    let shifted = dir.path().join("rig.json");
    std::fs::write(&shifted, text.replace("../codebooks/", &format!("{}/", root("fixtures/codebooks").display()))).unwrap();
    assert!(Rig::load(&shifted).unwrap().robots[0].wheels.iter().all(|w| (w.zero_offset - x).abs() < 1e-12));
    let calib = root("calib/sim-640x480.yaml");
    let (plain, offset) = (dir.path().join("plain.jsonl"), dir.path().join("offset.jsonl"));
    ok(&["read", s(&frames), "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&calib), "--out", s(&plain)]);
    ok(&["read", s(&frames), "--rig", s(&shifted), "--calib", s(&calib), "--out", s(&offset)]);
    let (a, b) = (angles(&read_json_lines(&plain).unwrap()), angles(&read_json_lines(&offset).unwrap()));
    assert_eq!(a.len(), b.len());
    let mut compared = 0;
    for (p, o) in a.iter().zip(&b) {
        if let (Some(p), Some(o)) = (p.2, o.2) {
            assert!(diff(o, p - x).abs() < 1e-9, "{:?}: {o} is not {p} - {x}", p);
            compared += 1;
        }
    }
    assert!(compared >= 8, "only {compared} wheels read");
    // The simulator's truth of a rig with a zero_offset is what its reader reports.
    let sim = dir.path().join("sim-offset");
    let out = codewheel_sim(&shifted, &sim);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truth = read_json_lines(sim.join("truth.jsonl")).unwrap();
    let plain_truth = read_json_lines(frames.join("truth.jsonl")).unwrap();
    for (t, p) in angles(&truth).iter().zip(angles(&plain_truth).iter()) {
        if let (Some(t), Some(p)) = (t.2, p.2) {
            assert!(diff(t, p - x).abs() < 1e-9);
        }
    }
}

fn codewheel_sim(rig: &Path, out: &Path) -> std::process::Output {
    common::codewheel(&[
        "simulate",
        "--rig",
        s(rig),
        "--calib",
        s(&root("calib/sim-640x480.yaml")),
        "--frames",
        "6",
        "--seed",
        "2",
        "--out",
        s(out),
    ])
}

#[test]
fn bad_fit_requests_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let rig = root("fixtures/demo/rig.json");
    let calib = root("calib/sim-640x480.yaml");
    let video = root("fixtures/demo/demo.mp4");
    let err = fails(&["rig", "fit", s(&video), "--rig", s(&rig), "--calib", s(&calib), "--out", s(&rig)]);
    assert!(err.contains("overwrite"), "{err}");
    let out = dir.path().join("f.json");
    let err = fails(&["rig", "fit", s(&video), "--rig", s(&rig), "--calib", s(&calib), "--out", s(&out), "--wheels", "m3-1/middle"]);
    assert!(err.contains("middle"), "{err}");
    let err = fails(&["rig", "fit", s(&video), "--rig", s(&rig), "--calib", s(&calib), "--out", s(&dir.path().join("f.yaml"))]);
    assert!(err.contains("format"), "{err}");
    // An MCAP of `read --mcap` holds annotated frames only: said, not tried as a video.
    let mcap = dir.path().join("run.mcap");
    ok(&["read", s(&video), "--rig", s(&rig), "--calib", s(&calib), "--mcap", s(&mcap), "--out", s(&dir.path().join("r.jsonl"))]);
    let err = fails(&["rig", "fit", s(&mcap), "--rig", s(&rig), "--calib", s(&calib), "--out", s(&out)]);
    assert!(err.contains("run.mcap") && err.contains("annotated frames") && err.contains("the video"), "{err}");
}

/// Issue 33, 19: `--zero-frame` may name any frame that shows the wheel,
/// not only one of the `--frames` the fit spreads over the recording (15
/// of 16 frames is not among the 8 taken); the wheel's zero_offset is its
/// true angle there. A frame past the recording is refused as such.
#[test]
fn the_zero_frame_may_be_a_frame_the_fit_did_not_use() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("drive");
    simulate(&frames, &["--scene", "trajectory", "--frames", "16", "--speed", "0.5", "--seed", "1"]);
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let fitted = dir.path().join("fitted.json");
    let fit = |zero: &'static str| {
        ["rig", "fit", s(&frames), "--rig", s(&rig), "--calib", s(&calib), "--out", s(&fitted), "--frames", "8", "--zero-frame", zero]
    };
    ok(&fit("15"));
    let truth = read_json_lines(frames.join("truth.jsonl")).unwrap();
    let at = truth.iter().find(|f| f.frame == 15).unwrap();
    for w in &Rig::load(&fitted).unwrap().robots[0].wheels {
        let want = at.robots[0].wheels.iter().find(|t| t.name == w.name).and_then(|t| t.angle_rad).unwrap();
        assert!(diff(w.zero_offset, want).abs() < TAU / 170.0, "{}: zero_offset {} for a true angle {want}", w.name, w.zero_offset);
    }
    let err = fails(&fit("99"));
    assert!(err.contains("frame 99 (--zero-frame) is not in the recording"), "{err}");
}
