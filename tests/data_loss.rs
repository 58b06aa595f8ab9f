//! No command writes over what it reads or over another of its own
//! outputs: an output that is an input (by hard link, symlink or the same
//! name), two outputs that are one file, a glob's image given as the
//! calibration, a sequence list given as the codebook, and two `simulate`
//! runs into one folder are each refused before anything is written, and
//! the files are left byte for byte as they were.

mod common;
use common::*;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A copy of `src` in `dir` and a hard link of it named `link`.
fn copy_and_hard_link(dir: &Path, src: &Path, name: &str, link: &str) -> (PathBuf, PathBuf) {
    let copy = dir.join(name);
    std::fs::copy(src, &copy).unwrap();
    let hard = dir.join(link);
    std::fs::hard_link(&copy, &hard).unwrap();
    (copy, hard)
}

/// Runs `args`, which must fail naming `needle`, and checks that `kept`
/// still holds `bytes`.
fn refused_and_kept(args: &[&str], needle: &str, kept: &Path, bytes: &[u8]) {
    let err = fails(args);
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(std::fs::read(kept).unwrap() == bytes, "{args:?} changed {}", kept.display());
}

#[test]
fn read_refuses_a_hard_link_of_its_video_rig_or_truth_as_any_output() {
    let top = tempfile::tempdir().unwrap();
    // The rig names its codebook as ../codebooks/, as the demo's does.
    std::fs::create_dir_all(top.path().join("codebooks")).unwrap();
    std::fs::copy(root("fixtures/codebooks/2x10-2.json"), top.path().join("codebooks/2x10-2.json")).unwrap();
    let dir = top.path().join("demo");
    std::fs::create_dir(&dir).unwrap();
    let (video, video_hard) = copy_and_hard_link(&dir, &root("fixtures/demo/demo.mp4"), "in.mp4", "in_hard.mp4");
    let (rig, rig_hard) = copy_and_hard_link(&dir, &root("fixtures/demo/rig.json"), "rig.json", "rig_hard.json");
    let (truth, truth_hard) = copy_and_hard_link(&dir, &root("fixtures/demo/truth.jsonl"), "t.jsonl", "t_hard.jsonl");
    let calib = root("calib/sim-640x480.yaml");
    let base = ["read", s(&video), "--rig", s(&rig), "--calib", s(&calib), "--truth", s(&truth)];
    let video_bytes = std::fs::read(&video).unwrap();
    for flag in ["--out", "--annotate", "--mcap", "--csv"] {
        let args: Vec<&str> = base.iter().copied().chain([flag, s(&video_hard)]).collect();
        refused_and_kept(&args, "overwrite the input", &video, &video_bytes);
    }
    for (original, hard) in [(&rig, &rig_hard), (&truth, &truth_hard)] {
        let bytes = std::fs::read(original).unwrap();
        let args: Vec<&str> = base.iter().copied().chain(["--out", s(hard)]).collect();
        refused_and_kept(&args, "overwrite the input", original, &bytes);
    }
}

#[test]
fn read_refuses_one_file_as_two_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.jsonl");
    let same = dir.path().join("./sub/../r.jsonl");
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let err = fails(&["read", "--out", s(&out), "--csv", s(&same)]);
    assert!(err.contains("two outputs") && !err.contains("another process"), "{err}");
    assert!(!out.exists(), "nothing written");
    // /dev/null takes any number of outputs.
    let null = "/dev/null";
    read_demo(&["--out", null, "--csv", null, "--mcap", null]);
}

#[test]
fn report_and_rig_perturb_refuse_a_hard_link_of_their_input() {
    let dir = tempfile::tempdir().unwrap();
    let (readings, hard) = copy_and_hard_link(dir.path(), &root("fixtures/demo/readings.jsonl"), "r.jsonl", "r_hard.jsonl");
    let bytes = std::fs::read(&readings).unwrap();
    refused_and_kept(&["report", s(&readings), "--out", s(&hard)], "overwrite the input", &readings, &bytes);
    let (rig, rig_hard) = copy_and_hard_link(dir.path(), &root("fixtures/demo/rig.json"), "p.json", "p_hard.json");
    let bytes = std::fs::read(&rig).unwrap();
    refused_and_kept(&["rig", "perturb", s(&rig), "--out", s(&rig_hard)], "overwrite the input", &rig, &bytes);
}

#[test]
fn rig_fit_refuses_a_hard_link_of_the_rig_and_two_outputs_in_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let (rig, hard) = copy_and_hard_link(dir.path(), &root("fixtures/demo/rig.json"), "rig.json", "rig_hard.json");
    let bytes = std::fs::read(&rig).unwrap();
    let (video, calib) = (root("fixtures/demo/demo.mp4"), root("calib/sim-640x480.yaml"));
    let base = ["rig", "fit", s(&video), "--rig", s(&rig), "--calib", s(&calib)];
    let args: Vec<&str> = base.iter().copied().chain(["--out", s(&hard)]).collect();
    refused_and_kept(&args, "overwrite the input", &rig, &bytes);
    let fitted = dir.path().join("f.json");
    std::fs::write(&fitted, "earlier\n").unwrap();
    for flag in ["--json", "--report"] {
        let args: Vec<&str> = base.iter().copied().chain(["--out", s(&fitted), flag, s(&fitted)]).collect();
        refused_and_kept(&args, "two outputs", &fitted, b"earlier\n");
    }
}

#[test]
fn codebook_build_refuses_its_sequence_list_as_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let list = dir.path().join("seqs.txt");
    let text = b"0000011101\n1111100010\n";
    std::fs::write(&list, text).unwrap();
    refused_and_kept(
        &["codebook", "build", "--sequence", s(&list), "--window", "5", "--out", s(&list)],
        "overwrite the input",
        &list,
        text,
    );
}

#[test]
fn calibrate_refuses_an_image_of_its_glob_or_folder_as_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    std::fs::create_dir(&views).unwrap();
    let png = std::fs::read(root("fixtures/apriltag-imgs/tag36_11_00000.png")).unwrap();
    for n in ["v1.png", "v2.png", "v3.png"] {
        std::fs::write(views.join(n), &png).unwrap();
    }
    let glob = format!("{}/v*.png", views.display());
    let board = "chessboard:9x6:0.025";
    let target = views.join("v1.png");
    refused_and_kept(&["calibrate", "--board", board, &glob, "--out", s(&target)], "overwrite the input", &target, &png);
    let target = views.join("v3.png");
    refused_and_kept(&["calibrate", "--board", board, s(&views), "--out", s(&target)], "overwrite the input", &target, &png);
}

#[test]
fn a_second_simulate_into_the_same_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    let mut first = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["simulate", "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))])
        .args(["--frames", "2000", "--seed", "3", "--scene", "trajectory", "--out", s(&out)])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let truth = out.join("truth.jsonl");
    let started = Instant::now();
    while std::fs::read_to_string(&truth).map_or(0, |t| t.lines().count()) < 3 {
        assert!(started.elapsed() < Duration::from_secs(600), "the first simulate wrote no truth");
        assert!(first.try_wait().unwrap().is_none(), "the first simulate ended early");
        std::thread::sleep(Duration::from_millis(50));
    }
    let second = simulate_demo(&["--frames", "5", "--seed", "4", "--out", s(&out)]);
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success() && err.contains("another process") && err.contains("sim"), "{err}");
    // SAFETY: a signal to the child this test started.
    unsafe { libc::kill(first.id() as i32, libc::SIGINT) };
    let status = first.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    // The first run's truth is its own: one whole line a frame, in order.
    let lines = std::fs::read_to_string(&truth).unwrap();
    for (i, line) in lines.lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("line {}: {e}", i + 1));
        assert_eq!(v["frame"].as_u64(), Some(i as u64));
    }
}
