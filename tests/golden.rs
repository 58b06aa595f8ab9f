//! Golden readings of the committed demo: `codewheel read` on
//! `fixtures/demo/demo.mp4` must give `fixtures/demo/readings.jsonl` byte
//! for byte, so any change in output is seen. `REGENERATE=1 cargo test
//! --release --test golden` rewrites the file after a change that is meant.

mod common;
use common::*;

#[test]
fn the_demo_reads_as_its_golden_readings() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("readings.jsonl");
    ok(&["read", "--out", s(&out)]);
    let got = std::fs::read_to_string(&out).unwrap();
    let golden = root("fixtures/demo/readings.jsonl");
    if std::env::var_os("REGENERATE").is_some() {
        std::fs::write(&golden, &got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&golden).unwrap();
    if got != want {
        let line = got.lines().zip(want.lines()).position(|(a, b)| a != b).map_or(got.lines().count().min(want.lines().count()), |i| i);
        panic!(
            "the demo's readings differ from {} from line {} on (REGENERATE=1 rewrites it if the change is meant):\n got: {}\nwant: {}",
            golden.display(),
            line + 1,
            got.lines().nth(line).unwrap_or("<end>"),
            want.lines().nth(line).unwrap_or("<end>")
        );
    }
    assert_eq!(got.lines().count(), 60);
}
