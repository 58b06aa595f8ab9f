//! `codewheel report` on the committed demo: a self-contained page with
//! every wheel, its charts and, against the truth, its score.

mod common;

use common::{fails, ok, read_demo, root, s};

#[test]
fn report_of_the_demo_has_every_wheel() {
    let dir = tempfile::tempdir().unwrap();
    let (jsonl, html) = (dir.path().join("r.jsonl"), dir.path().join("report.html"));
    read_demo(&["--out", s(&jsonl)]);
    ok(&[
        "report",
        s(&jsonl),
        "--truth",
        s(&root("fixtures/demo/truth.jsonl")),
        "--rig",
        s(&root("fixtures/demo/rig.json")),
        "--out",
        s(&html),
    ]);
    let page = std::fs::read_to_string(&html).unwrap();
    for wheel in ["m3-1/left", "m3-1/right"] {
        assert!(page.contains(&format!("<section id=\"{wheel}\">")), "{wheel} missing");
        assert!(page.contains(&format!("{wheel}: angle, unwrapped")), "{wheel}: no angle chart");
        assert!(page.contains(&format!("{wheel}: confidence")), "{wheel}: no confidence chart");
        assert!(page.contains(&format!("{wheel}: error against truth")), "{wheel}: no histogram");
    }
    assert_eq!(page.matches("<svg").count(), 6, "three charts a wheel");
    assert!(page.contains("60 frames compared, 60 read"), "scores against the truth");
    // Self-contained: nothing is fetched.
    for fetch in ["<script", "<link", "<img", "src=", "url("] {
        assert!(!page.contains(fetch), "the page fetches something: {fetch}");
    }
    // Without a truth there are no histograms.
    ok(&["report", s(&jsonl), "--out", s(&html)]);
    let page = std::fs::read_to_string(&html).unwrap();
    assert_eq!(page.matches("<svg").count(), 4);
}

#[test]
fn report_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let html = dir.path().join("report.html");
    let err = fails(&["report", "no/such.jsonl", "--out", s(&html)]);
    assert!(err.contains("no/such.jsonl"), "{err}");
    let empty = dir.path().join("empty.jsonl");
    std::fs::write(&empty, "").unwrap();
    let err = fails(&["report", s(&empty), "--out", s(&html)]);
    assert!(err.contains("no readings"), "{err}");
    let bad = dir.path().join("bad.jsonl");
    std::fs::write(&bad, "{not json\n").unwrap();
    let err = fails(&["report", s(&bad), "--out", s(&html)]);
    assert!(err.contains("bad.jsonl"), "{err}");
}
