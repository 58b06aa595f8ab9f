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
    // The turns are fractions, as the truth's own unwrapped angles give them.
    let truth = std::fs::read_to_string(root("fixtures/demo/truth.jsonl")).unwrap();
    for wheel in ["left", "right"] {
        let angles: Vec<f64> = truth
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter_map(|f| f["robots"][0]["wheels"].as_array()?.iter().find(|w| w["name"] == wheel)?["angle_rad"].as_f64())
            .collect();
        let tau = std::f64::consts::TAU;
        let turned: f64 = angles.windows(2).map(|p| (p[1] - p[0] + tau / 2.0).rem_euclid(tau) - tau / 2.0).sum::<f64>() / tau;
        let section = page.split(&format!("<section id=\"m3-1/{wheel}\">")).nth(1).unwrap();
        let cells: Vec<&str> = section.split("<td>").skip(1).map(|c| c.split("</td>").next().unwrap()).collect();
        let shown: f64 = cells[4].parse().unwrap_or_else(|_| panic!("{wheel}: turns cell {:?}", cells[4]));
        assert!((shown - turned).abs() < 0.01, "{wheel}: shows {shown} turns, the truth turned {turned:.3}");
        assert!(cells[4].contains('.'), "{wheel}: turns as a fraction");
    }
    // The histograms' counts are whole numbers: their y labels have no decimals.
    for chart in page.split("<svg").filter(|c| c.contains("error against truth")) {
        let labels: Vec<&str> = chart
            .split("<text")
            .filter(|t| t.contains("text-anchor=\"end\""))
            .filter_map(|t| t.split_once('>').map(|(_, rest)| rest.split("</text>").next().unwrap_or("").trim()))
            .collect();
        assert!(labels.len() >= 2 && labels.iter().all(|l| !l.contains('.')), "histogram y labels {labels:?}");
    }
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
