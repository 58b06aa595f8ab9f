//! `codewheel read`, `detect` and `compare` end to end: the committed demo,
//! readings written and re-read, and bad input refused with a clear message
//! and a non-zero exit, never a panic; a bad frame is reported and skipped.

mod common;
use common::*;

use std::path::Path;

#[test]
fn the_demo_reads_and_scores_itself() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.jsonl");
    let csv = dir.path().join("r.csv");
    let o = codewheel(&["read", "--out", s(&out), "--csv", s(&csv)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("60 frames"), "{err}");
    // A video: frames follow one another, so the temporal reader and the
    // floor found from the tags' own poses.
    assert!(err.contains("reader motion, pose floor, floor estimated"), "{err}");
    assert!(err.contains("ms (found)"), "the exposure found is reported: {err}");
    // The simulator's calibration says its frames are linear.
    assert!(err.contains("camera response linear"), "{err}");
    let readings = codewheel::output::read_json_lines(&out).unwrap();
    assert_eq!(readings.len(), 60);
    let truth = codewheel::output::read_json_lines(root("fixtures/demo/truth.jsonl")).unwrap();
    let scores = codewheel::analysis::compare::compare(&truth, &readings, |_, _| 170, 1.0);
    let all = scores.last().unwrap();
    assert!(all.fraction_correct >= 0.98, "{all:?}");
    assert!(all.median_error_bits < 0.2, "{all:?}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(rows.lines().count(), 1 + 120);
    // The compare subcommand agrees.
    let o = codewheel(&["compare", s(&root("fixtures/demo/truth.jsonl")), s(&out), "--rig", s(&root("fixtures/demo/rig.json")), "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v.as_array().unwrap().last().unwrap()["correct"], all.correct);
}

#[test]
fn a_setting_the_pipeline_refuses_is_said_for_a_video_being_decoded() {
    // The video's frames are being decoded when the pipeline refuses the
    // setting: the error, not a panic or a hang.
    let dir = tempfile::tempdir().unwrap();
    let o = codewheel(&["read", "--samples-per-bit", "0", "--out", s(&dir.path().join("r.jsonl"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("samples per bit 0"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn image_directories_read_and_a_bad_frame_is_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    let o = simulate_demo(&["--frames", "4", "--seed", "8", "--out", s(&frames)]);
    assert!(o.status.success());
    // A corrupt frame in the middle, and one of the wrong size.
    std::fs::write(frames.join("frame_000001.png"), b"not a png").unwrap();
    image::GrayImage::new(320, 240).save(frames.join("frame_000002.png")).unwrap();
    let out = dir.path().join("r.jsonl");
    let o = codewheel(&[
        "read",
        s(&frames),
        "--rig",
        s(&root("fixtures/demo/rig.json")),
        "--calib",
        s(&root("calib/sim-640x480.yaml")),
        "--out",
        s(&out),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("frame 1 skipped") && err.contains("frame_000001.png"), "{err}");
    assert!(err.contains("frame 2 skipped") && err.contains("320x240"), "{err}");
    // Images need not follow one another: read one by one.
    assert!(err.contains("reader blur, pose floor"), "{err}");
    let readings = codewheel::output::read_json_lines(&out).unwrap();
    assert_eq!(readings.len(), 4);
    assert!(readings[1].error.is_some() && readings[2].error.is_some());
    let truth = codewheel::output::read_json_lines(frames.join("truth.jsonl")).unwrap();
    for i in [0usize, 3] {
        let scores = codewheel::analysis::compare::compare(&truth[i..=i], &readings[i..=i], |_, _| 170, 1.0);
        assert_eq!(scores.last().unwrap().fraction_correct, 1.0, "frame {i}");
    }
    // --truth scores every truth frame: the two skipped count as not read.
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let truth_path = frames.join("truth.jsonl");
    let scored = dir.path().join("scored.jsonl");
    let args = ["read", s(&frames), "--rig", s(&rig), "--calib", s(&calib), "--out", s(&scored), "--truth", s(&truth_path)];
    let o = codewheel(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let all = err.lines().find(|l| l.trim_start().starts_with("all ")).unwrap_or_else(|| panic!("no score: {err}"));
    assert!(all.contains("8 compared") && all.contains("4 read") && all.contains("50.00%"), "{all}");
    // A truth that cannot be read is refused before the first frame.
    let bad = dir.path().join("bad-truth.jsonl");
    std::fs::write(&bad, "not json\n").unwrap();
    let never = dir.path().join("never.jsonl");
    let err = fails(&["read", s(&frames), "--rig", s(&rig), "--calib", s(&calib), "--out", s(&never), "--truth", s(&bad)]);
    assert!(err.contains("bad-truth.jsonl"), "{err}");
    assert!(!never.exists(), "frames were read before the truth was checked");
}

#[test]
fn bad_inputs_fail_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let rig = root("fixtures/demo/rig.json");
    let calib = root("calib/sim-640x480.yaml");
    let base = |input: &str, rig: &Path, calib: &Path| -> Vec<String> {
        vec![
            "read".into(),
            input.into(),
            "--rig".into(),
            s(rig).into(),
            "--calib".into(),
            s(calib).into(),
            "--out".into(),
            s(&dir.path().join("o.jsonl")).into(),
        ]
    };
    let run = |v: Vec<String>| fails(&v.iter().map(String::as_str).collect::<Vec<_>>());
    // A truncated video: cut the demo to its first 10 kB.
    let truncated = dir.path().join("cut.mp4");
    let bytes = std::fs::read(root("fixtures/demo/demo.mp4")).unwrap();
    std::fs::write(&truncated, &bytes[..10_000]).unwrap();
    let out = codewheel(&base(s(&truncated), &rig, &calib).iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    if !out.status.success() {
        assert!(err.contains("cut.mp4"), "{err}");
    }
    // Flags that would do nothing, said so.
    let mut zero = base(s(&root("fixtures/demo/demo.mp4")), &rig, &calib);
    zero.extend(["--max-frames".into(), "0".into()]);
    let err = run(zero);
    assert!(err.contains("--max-frames 0 would read nothing"), "{err}");
    let mut port0 = base(s(&root("fixtures/demo/demo.mp4")), &rig, &calib);
    port0.extend(["--udp".into(), "127.0.0.1:0".into()]);
    let err = run(port0);
    assert!(err.contains("port 0"), "{err}");
    let err =
        fails(&["compare", s(&root("fixtures/demo/truth.jsonl")), s(&root("fixtures/demo/readings.jsonl")), "--tolerance-bits", "inf"]);
    assert!(err.contains("--tolerance-bits") && err.contains("inf is not a finite number"), "{err}");
    // A file that is not an image.
    let txt = dir.path().join("notes.png");
    std::fs::write(&txt, "hello").unwrap();
    let err = run(base(s(&txt), &rig, &calib));
    assert!(err.contains("notes.png") && err.contains("no frame could be read"), "{err}");
    // A rig naming a codebook that does not exist.
    let bad_rig = dir.path().join("rig.json");
    std::fs::write(&bad_rig, std::fs::read_to_string(&rig).unwrap().replace("../codebooks/2x10-2.json", "gone.json")).unwrap();
    let err = run(base(s(&root("fixtures/demo/demo.mp4")), &bad_rig, &calib));
    assert!(err.contains("gone.json"), "{err}");
    // A calibration whose camera matrix is 3x4.
    let bad_calib = dir.path().join("cam.yaml");
    std::fs::write(
        &bad_calib,
        std::fs::read_to_string(&calib).unwrap().replacen(
            "cols: 3\n  data: [700.0, 0.0, 319.5, 0.0, 700.0, 239.5, 0.0, 0.0, 1.0]",
            "cols: 4\n  data: [700.0, 0.0, 319.5, 0.0, 700.0, 239.5, 0.0, 0.0, 1.0]",
            1,
        ),
    )
    .unwrap();
    let err = run(base(s(&root("fixtures/demo/demo.mp4")), &rig, &bad_calib));
    assert!(err.contains("cam.yaml") && err.contains("3x3"), "{err}");
    // A device that does not exist.
    let err = run(base("/dev/video93", &rig, &calib));
    assert!(err.contains("/dev/video93"), "{err}");
    // A missing input.
    let err = run(base("/nonexistent/run.mp4", &rig, &calib));
    assert!(err.contains("/nonexistent/run.mp4"), "{err}");
    let err = fails(&["read", "x.mp4"]);
    assert!(err.contains("--rig"), "{err}");
    // A pose method, a floor and a tilt spread that make no sense.
    for (flag, value, says) in
        [("--pose", "guess", "floor"), ("--floor", "down", "X,Y,Z"), ("--floor", "0,0,0", "non-zero"), ("--tilt-sigma", "0", "is outside")]
    {
        let mut v = base(s(&root("fixtures/demo/demo.mp4")), &rig, &calib);
        v.extend([flag.into(), value.into()]);
        let err = run(v);
        assert!(err.contains(says), "{flag} {value}: {err}");
    }
    // A contrast floor that is no grey level.
    let mut v = base(s(&root("fixtures/demo/demo.mp4")), &rig, &calib);
    v.extend(["--min-contrast".into(), "0".into()]);
    let err = run(v);
    assert!(err.contains("--min-contrast") && err.contains("\"0\""), "{err}");
}

#[test]
fn detect_prints_the_schema_on_the_peer_photos() {
    let dir = root("fixtures/apriltag-photos");
    let photo = dir.join("34139872896_defdb2f8d9_c.jpg");
    let o = codewheel(&["detect", s(&photo), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["tags"].as_array().unwrap().len(), 10);
    assert_eq!(v["tags"][0]["family"], "tag36h11");
    assert_eq!(v["tags"][0]["corners"].as_array().unwrap().len(), 4);
    let err = fails(&["detect", s(&photo), "--tag-size", "0.05"]);
    assert!(err.contains("--calib"), "{err}");
    let err = fails(&["detect", "/nonexistent.png"]);
    assert!(err.contains("/nonexistent.png"), "{err}");
    // AprilTag's own floor finds the same ten tags.
    let o = codewheel(&["detect", s(&photo), "--json", "--min-contrast", "5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let floor: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(floor["tags"], v["tags"]);
    let err = fails(&["detect", s(&photo), "--min-contrast", "high"]);
    assert!(err.contains("--min-contrast") && err.contains("high"), "{err}");
}

#[test]
fn no_output_may_overwrite_an_input() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.json");
    let text = std::fs::read_to_string(root("fixtures/demo/rig.json"))
        .unwrap()
        .replace("../codebooks/", &format!("{}/", root("fixtures/codebooks").display()));
    std::fs::write(&rig, &text).unwrap();
    let video = root("fixtures/demo/demo.mp4");
    let calib = root("calib/sim-640x480.yaml");
    for flag in ["--out", "--csv", "--mcap"] {
        let err = fails(&["read", s(&video), "--rig", s(&rig), "--calib", s(&calib), flag, s(&rig)]);
        assert!(err.contains("overwrite") && err.contains("rig.json"), "{flag}: {err}");
    }
    assert_eq!(std::fs::read_to_string(&rig).unwrap(), text, "the rig was written over");
    let book = dir.path().join("book.json");
    std::fs::copy(root("fixtures/codebooks/10-2.json"), &book).unwrap();
    let err = fails(&["print", "--codebook", s(&book), "--radius", "0.05", "--width", "0.01", "--out", s(&book)]);
    assert!(err.contains("overwrite"), "{err}");
    let err = fails(&["report", s(&rig), "--out", s(&rig)]);
    assert!(err.contains("overwrite"), "{err}");
    assert_eq!(std::fs::read_to_string(&rig).unwrap(), text);
}

/// Issue 33, 18: `read --truth` scores as `compare` does, by one scoring:
/// an empty truth and one that marks no wheel ok are refused (they gave
/// "NaN%" with exit 0); a frame the truth repeats is counted once; a last
/// line cut short is left out with a warning, not refused. Each `read`
/// summary agrees with `compare` on the same readings and truth.
#[test]
fn read_truth_scores_as_compare_does() {
    let dir = tempfile::tempdir().unwrap();
    let lines: Vec<String> =
        std::fs::read_to_string(root("fixtures/demo/truth.jsonl")).unwrap().lines().take(10).map(String::from).collect();
    let write = |name: &str, text: String| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let whole = lines.join("\n") + "\n";
    let plain = write("plain.jsonl", whole.clone());
    let twice = write("twice.jsonl", whole.clone() + &whole);
    let cut = write("cut.jsonl", whole[..whole.len() - 40].to_string());
    let empty = write("empty.jsonl", String::new());
    let hidden = write("hidden.jsonl", whole.replace("\"status\":\"ok\"", "\"status\":\"not_visible\""));
    let out = dir.path().join("r.jsonl");
    let (video, rig, calib) = (root("fixtures/demo/demo.mp4"), root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let read = |truth: &Path| {
        codewheel(&["read", s(&video), "--rig", s(&rig), "--calib", s(&calib), "--max-frames", "10", "--out", s(&out), "--truth", s(truth)])
    };
    let all_line = |err: &str| {
        err.lines().find(|l| l.trim_start().starts_with("all ")).map(|l| l.split_whitespace().take(2).collect::<Vec<_>>().join(" "))
    };
    let o = read(&plain);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    assert_eq!(all_line(&err).as_deref(), Some("all 20"), "{err}");
    // The same readings scored by compare: the same count.
    let compared = ok(&["compare", s(&plain), s(&out)]);
    assert!(compared.lines().any(|l| l.split_whitespace().take(2).eq(["all", "20"])), "{compared}");
    let o = read(&twice);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success() && err.contains("counted once"), "{err}");
    assert_eq!(all_line(&err).as_deref(), Some("all 20"), "a repeated frame counted twice: {err}");
    let o = read(&cut);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success() && err.contains("cut short"), "{err}");
    assert_eq!(all_line(&err).as_deref(), Some("all 18"), "{err}");
    for (truth, says) in [(&empty, "holds no frames"), (&hidden, "marks no wheel ok")] {
        let err = fails(&["read", s(&video), "--rig", s(&rig), "--calib", s(&calib), "--max-frames", "10", "--truth", s(truth)]);
        assert!(err.contains(s(truth)) && err.contains(says) && !err.contains("NaN"), "{err}");
        let err = fails(&["compare", s(truth), s(&out)]);
        assert!(err.contains(says), "{err}");
    }
}
