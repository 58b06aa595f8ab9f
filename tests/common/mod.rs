//! Helpers shared by the end-to-end tests: run the binary, require failure
//! without a panic, name files of the source tree.

#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A path in the source tree.
pub fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A path as the `&str` the command line wants.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// Runs `codewheel` from the source tree.
pub fn codewheel(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_codewheel")).current_dir(env!("CARGO_MANIFEST_DIR")).args(args).output().expect("run codewheel")
}

/// Runs a command that must fail, without panicking; returns its stderr.
pub fn fails(args: &[&str]) -> String {
    let out = codewheel(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} should fail: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

/// Runs a command that must succeed; returns its stdout.
pub fn ok(args: &[&str]) -> String {
    let out = codewheel(args);
    assert!(out.status.success(), "{args:?} failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `codewheel read` on the committed demo video with its rig and
/// calibration, plus `extra` flags; must succeed; returns its stdout.
pub fn read_demo(extra: &[&str]) -> String {
    let (video, rig, calib) = (root("fixtures/demo/demo.mp4"), root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mut args = vec!["read", s(&video), "--rig", s(&rig), "--calib", s(&calib)];
    args.extend_from_slice(extra);
    ok(&args)
}

/// Runs `codewheel simulate` with the demo's rig and the simulator's
/// calibration, plus `extra` flags; returns its output.
pub fn simulate_demo(extra: &[&str]) -> Output {
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mut args = vec!["simulate", "--rig", s(&rig), "--calib", s(&calib)];
    args.extend_from_slice(extra);
    codewheel(&args)
}
