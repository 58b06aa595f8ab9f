//! Golden test of the committed codebooks: each is rebuilt from the command
//! recorded in its `source` field and must come out byte for byte the same
//! (the generators are deterministic for a seed). `REGENERATE=1` rewrites
//! the fixtures instead.

use codewheel::codebook::Codebook;
use std::path::Path;
use std::process::Command;

/// Splits a command line on spaces, keeping double-quoted words whole.
fn split(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut word = String::new();
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ' ' if !quoted => {
                if !word.is_empty() {
                    out.push(std::mem::take(&mut word));
                }
            }
            _ => word.push(c),
        }
    }
    if !word.is_empty() {
        out.push(word);
    }
    out
}

#[test]
fn committed_codebooks_regenerate_identically() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/codebooks");
    let regenerate = std::env::var_os("REGENERATE").is_some();
    let tmp = tempfile::tempdir().unwrap();
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        seen += 1;
        let book = Codebook::load(&path).unwrap();
        let source = book.source().expect("fixture records its command").to_string();
        let args = split(&source);
        assert_eq!(args[0], "codewheel", "{source}");
        let out = if regenerate { path.clone() } else { tmp.path().join(path.file_name().unwrap()) };
        let status = Command::new(env!("CARGO_BIN_EXE_codewheel")).args(&args[1..]).arg("--out").arg(&out).output().unwrap();
        assert!(status.status.success(), "{source}: {}", String::from_utf8_lossy(&status.stderr));
        if !regenerate {
            let want = std::fs::read_to_string(&path).unwrap();
            let got = std::fs::read_to_string(&out).unwrap();
            assert_eq!(got, want, "{} differs when rebuilt with: {source}", path.display());
        }
    }
    assert_eq!(seen, 7);
}
