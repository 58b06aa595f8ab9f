//! End-to-end runs of the `codewheel` binary in temporary directories: the
//! sequence, codebook and print subcommands, their outputs re-read, and bad
//! input refused with a message naming the file and a non-zero exit.

mod common;
use common::*;

use codewheel::codebook::Codebook;
use std::path::Path;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/codebooks").join(name)
}

#[test]
fn search_writes_a_valid_codebook() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("8-2.json");
    let stdout = ok(&["sequence", "search", "--n", "8", "--d", "2", "--out", s(&out)]);
    assert!(stdout.contains("length 63") && stdout.contains("proven optimal"), "{stdout}");
    let book = Codebook::load(&out).unwrap();
    assert_eq!((book.length(), book.window(), book.min_distance()), (63, 8, 2));
    let json = ok(&["sequence", "search", "--n", "6", "--d", "3", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["length"], 7);
    assert_eq!(v["proven_optimal"], true);
}

#[test]
fn random_sequences_are_reproducible() {
    let a = ok(&["sequence", "random", "--n", "8", "--length", "170", "--seed", "3"]);
    let b = ok(&["sequence", "random", "--n", "8", "--length", "170", "--seed", "3"]);
    let c = ok(&["sequence", "random", "--n", "8", "--length", "170", "--seed", "4"]);
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(a.trim().len(), 170);
}

#[test]
fn build_then_check() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("2x8-1.json");
    ok(&["codebook", "build", "--generate", "2x(8,1)", "--length", "60", "--seed", "2", "--out", s(&out)]);
    let stdout = ok(&["codebook", "check", s(&out)]);
    assert!(stdout.contains("ok: 2 x K=60"), "{stdout}");
    // From explicit sequences and from a file of them.
    let book = Codebook::load(&out).unwrap();
    let list = dir.path().join("seqs.txt");
    let lines: Vec<String> = book.sequences().iter().map(|q| q.to_string()).collect();
    std::fs::write(&list, lines.join("\n")).unwrap();
    let again = dir.path().join("again.json");
    ok(&["codebook", "build", "--sequence", s(&list), "--window", "8", "--out", s(&again)]);
    let rebuilt = Codebook::load(&again).unwrap();
    assert_eq!(rebuilt.min_distance(), book.min_distance());
    let err = fails(&["codebook", "build", "--sequence", "0101", "--sequence", "01100", "--window", "3", "--out", s(&again)]);
    assert!(err.contains("lengths"), "{err}");
}

#[test]
fn the_paper_encoders_are_committed_and_valid() {
    let shapes = [("10-1", 1, 10), ("8-1", 1, 8), ("10-2", 1, 10), ("2x8-1", 2, 8), ("3x8-1", 3, 8), ("2x10-2", 2, 10)];
    for (name, strips, window) in shapes {
        let book = Codebook::load(fixture(&format!("{name}.json"))).unwrap();
        assert_eq!((book.strips(), book.window(), book.length()), (strips, window, 170), "{name}");
        let d_each = if name.ends_with("-2") { 2 } else { 1 };
        assert!(book.per_sequence_min_distance().iter().all(|&d| d >= d_each), "{name}");
        assert!(book.source().is_some_and(|s| s.contains("--seed")), "{name} records no seed");
    }
}

#[test]
fn corrupt_codebooks_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture("2x10-2.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["min_distance"] = serde_json::json!(9);
    let bad = dir.path().join("claims.json");
    std::fs::write(&bad, v.to_string()).unwrap();
    let err = fails(&["codebook", "check", s(&bad)]);
    assert!(err.contains("claims.json") && err.contains("min_distance claims 9"), "{err}");
    let truncated = dir.path().join("truncated.json");
    std::fs::write(&truncated, &text[..text.len() / 2]).unwrap();
    let err = fails(&["codebook", "check", s(&truncated)]);
    assert!(err.contains("truncated.json") && err.contains("malformed JSON"), "{err}");
    let err = fails(&["codebook", "check", "/nonexistent/book.json"]);
    assert!(err.contains("/nonexistent/book.json"), "{err}");
}

#[test]
fn bad_flags_are_refused() {
    let err = fails(&["sequence", "search", "--n", "6", "--d", "2", "--length", "40"]);
    assert!(err.contains("Singleton bound"), "{err}");
    let err = fails(&["sequence", "search", "--n", "6", "--d", "2", "--method", "magic"]);
    assert!(err.contains("unknown method"), "{err}");
    let err = fails(&["sequence", "search", "--n", "6", "--d", "2", "--time-limit", "0"]);
    assert!(err.contains("--time-limit"), "{err}");
    let err = fails(&["sequence", "search", "--n", "30", "--d", "2"]);
    assert!(err.contains("bits a vertex"), "{err}");
    let err = fails(&["sequence", "table", "--n", "9..3"]);
    assert!(err.contains("--n"), "{err}");
    let err = fails(&["calibrate"]);
    assert!(err.contains("--out"), "{err}");
}

/// Prints a codebook, reads the PNG back and recovers every bit of every
/// strip at the centres of the bits (artwork layout of docs/design.md).
#[test]
fn printed_png_gives_back_the_sequences() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["3x8-1", "2x10-2"] {
        let book = Codebook::load(fixture(&format!("{name}.json"))).unwrap();
        let png = dir.path().join(format!("{name}.png"));
        let svg = dir.path().join(format!("{name}.svg"));
        let pdf = dir.path().join(format!("{name}.pdf"));
        let (radius, width, margin, dpi) = (0.055, 0.012, 0.006, 300.0);
        ok(&[
            "print",
            "--codebook",
            s(&fixture(&format!("{name}.json"))),
            "--radius",
            "0.055",
            "--width",
            "0.012",
            "--margin",
            "0.006",
            "--dpi",
            "300",
            "--out",
            s(&png),
            "--out",
            s(&svg),
            "--out",
            s(&pdf),
        ]);
        let img = image::open(&png).unwrap().to_luma8();
        let px = dpi / 0.0254;
        let length = 2.0 * std::f64::consts::PI * radius;
        assert_eq!(img.width(), ((length + 2.0 * margin) * px).ceil() as u32);
        let (k, m) = (book.length(), book.strips());
        for (l, seq) in book.sequences().iter().enumerate() {
            let y = (margin + (l as f64 + 0.5) * width / m as f64) * px;
            let read: Vec<u8> = (0..k)
                .map(|i| {
                    let x = (margin + (i as f64 + 0.5) * length / k as f64) * px;
                    u8::from(img.get_pixel(x as u32, y as u32).0[0] > 127)
                })
                .collect();
            assert_eq!(read, seq.symbols(), "{name} strip {l}");
        }
        assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
        check_pdf_xref(&std::fs::read(&pdf).unwrap());
    }
}

/// Every object offset in the PDF's cross-reference table points at that object.
fn check_pdf_xref(pdf: &[u8]) {
    let text = String::from_utf8_lossy(pdf);
    let start: usize = text.rsplit("startxref\n").next().unwrap().lines().next().unwrap().parse().unwrap();
    assert!(text[start..].starts_with("xref"));
    let offsets: Vec<usize> = text[start..].lines().skip(3).take_while(|l| l.ends_with(" n ")).map(|l| l[..10].parse().unwrap()).collect();
    assert_eq!(offsets.len(), 5);
    for (i, off) in offsets.iter().enumerate() {
        assert!(text[*off..].starts_with(&format!("{} 0 obj", i + 1)), "object {}", i + 1);
    }
}

/// Issue 15, crashes 1, 2 and 4: a time limit too long for a `Duration`, a
/// full standard output and a noise range of astronomically many levels are
/// clear errors with exit code 1, not panics.
#[test]
fn absurd_limits_and_a_full_stdout_are_errors_not_panics() {
    for cmd in [&["sequence", "search", "--n", "8", "--d", "2", "--time-limit", "1e20"][..], &["sequence", "table", "--time-limit", "1e20"]]
    {
        let err = fails(cmd);
        assert!(err.contains("--time-limit") && err.contains("is outside"), "{cmd:?}: {err}");
    }
    for noise in ["0:1e300:1e-300", "0:1:1e-12"] {
        let err = fails(&["evaluate", "--noise", noise, "--trials", "1"]);
        assert!(err.contains("levels") || err.contains("1e300 is outside"), "{noise}: {err}");
    }
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").expect("/dev/full");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["sequence", "random", "--n", "8", "--length", "200", "--seed", "1"])
        .stdout(full)
        .output()
        .expect("run codewheel");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("standard output") && !err.contains("panicked"), "{err}");
}

/// Issue 15, crash 5: a board too large to print is refused with the limit
/// before any page is drawn (200 x 200 corners once asked for 14 GB), and a
/// page too large to rasterise says which dpi fits; SVG has no pixels.
#[test]
fn boards_too_large_to_print_are_refused_with_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["png", "pdf"] {
        let out = dir.path().join(format!("board.{ext}"));
        let err = fails(&["print", "--board", "chessboard:200x200:0.025", "--out", s(&out)]);
        assert!(err.contains("chessboard:200x200:0.025") && err.contains("at most 100 x 100 inner corners"), "{err}");
        let err = fails(&["print", "--board", "chessboard:30x20:0.025", "--out", s(&out)]);
        assert!(err.contains("19488x13583 pixels at 600 dpi") && err.contains("492 dpi or less"), "{err}");
        assert!(!out.exists(), "{ext} written");
    }
    let err = fails(&["print", "--board", "charuco:5x7:1:0.5", "--out", s(&dir.path().join("c.pdf"))]);
    assert!(err.contains("at most 3 m a side"), "{err}");
    let svg = dir.path().join("board.svg");
    ok(&["print", "--board", "chessboard:30x20:0.025", "--out", s(&svg)]);
    assert!(std::fs::read_to_string(&svg).unwrap().matches("<rect").count() > 31 * 21 / 2);
}

/// Issue 15, crash 6 and runaway 7: the time limit holds to the end of a
/// search, the re-verification of its sequence included (all K = 65536
/// windows of a (16,1)-sequence: 9.6 s at a 0.5 s limit before), and so
/// does the exact search on a large graph; checking that codebook takes no
/// all-pairs scan (36 s before), nor does building one of its single
/// sequence (an 8 GiB distance matrix before), while two such sequences
/// are refused with the phasing limit instead of that matrix.
#[test]
fn time_limits_hold_and_long_sequences_are_checked_or_refused_quickly() {
    let dir = tempfile::tempdir().unwrap();
    let book = dir.path().join("16-1.json");
    // A functional bound, not a speed measurement: each of these took 9.6 s
    // to minutes before (a check outside the limit, an all-pairs scan) and
    // takes about a second now; 8 s leaves room for a loaded CI machine.
    let quick = |what: &str, started: std::time::Instant| {
        let took = started.elapsed().as_secs_f64();
        assert!(took < 8.0, "{what} took {took:.1} s");
    };
    let started = std::time::Instant::now();
    let stdout = ok(&["sequence", "search", "--n", "16", "--d", "1", "--time-limit", "0.5", "--out", s(&book)]);
    quick("search (16,1)", started);
    assert!(stdout.contains("length 65536 (delta 1)"), "{stdout}");
    let started = std::time::Instant::now();
    let stdout = ok(&["codebook", "check", s(&book)]);
    quick("codebook check", started);
    assert!(stdout.contains("K=65536") && stdout.contains("min distance 1"), "{stdout}");
    let started = std::time::Instant::now();
    let out = codewheel(&["sequence", "search", "--n", "16", "--d", "2", "--method", "exact", "--time-limit", "0.5"]);
    quick("exact (16,2)", started);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));

    let again = dir.path().join("again.json");
    let started = std::time::Instant::now();
    ok(&["codebook", "build", "--sequence", s(&book), "--window", "16", "--out", s(&again)]);
    quick("building one sequence", started);
    assert_eq!(Codebook::load(&again).unwrap().min_distance(), 1);
    let err = fails(&["codebook", "build", "--sequence", s(&book), "--sequence", s(&book), "--window", "16", "--out", s(&again)]);
    assert!(err.contains("length 65536") && err.contains("at most 4096"), "{err}");
}

/// Issue 15, runaway 9: an endless input (`/dev/zero`) as rig, calibration,
/// codebook, sequence list, scene or readings is refused at its cap, with
/// the file's name, not read until memory runs out.
#[test]
fn endless_inputs_are_refused_at_their_cap() {
    let (rig, calib, video) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"), root("fixtures/demo/demo.mp4"));
    let dir = tempfile::tempdir().unwrap();
    let (out, converted, truth) = (dir.path().join("out.jsonl"), dir.path().join("rig.json"), root("fixtures/demo/truth.jsonl"));
    let z = "/dev/zero";
    let cases: [(&[&str], &str); 7] = [
        (&["read", s(&video), "--rig", z, "--calib", s(&calib), "--out", s(&out)], "16 MiB, the most read of a rig file"),
        (&["read", s(&video), "--rig", s(&rig), "--calib", z, "--out", s(&out)], "16 MiB, the most read of a calibration file"),
        (&["codebook", "check", z], "16 MiB, the most read of a codebook file"),
        (&["codebook", "build", "--sequence", z, "--window", "8", "--out", s(&out)], "16 MiB, the most read of a sequence file"),
        (&["simulate", "--rig", s(&rig), "--calib", s(&calib), "--scene", z, "--frames", "1", "--out", s(dir.path())], "of a scene file"),
        (&["compare", s(&truth), z], "256 MiB, the most read of a JSON Lines file"),
        (&["rig", "convert-frame", z, "--out", s(&converted)], "the most read of a rig file"),
    ];
    for (args, expect) in cases {
        let err = fails(args);
        assert!(err.contains("/dev/zero: larger than") && err.contains(expect), "{args:?}: {err}");
    }
}

/// Issue 33, 12: `sequence random` and `codebook build --generate` of an
/// (n,1)-sequence hold their `--time-limit` for n >= 19 (n = 21 took about
/// 41 s, n = 24 did not end in 30 s): they stop at the limit, saying so.
#[test]
fn random_sequences_hold_the_time_limit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cb.json");
    for args in [
        &["sequence", "random", "--n", "21", "--length", "2000000", "--time-limit", "1"][..],
        &["codebook", "build", "--generate", "(21,1)", "--length", "2000000", "--time-limit", "1", "--out", s(&out)],
    ] {
        let started = std::time::Instant::now();
        let err = fails(args);
        let took = started.elapsed().as_secs_f64();
        assert!(took < 10.0, "{args:?} took {took:.1} s with --time-limit 1");
        assert!(err.contains("within the time limit"), "{args:?}: {err}");
    }
    assert!(!out.exists());
}
