//! `read --annotate out.mp4` plays in a browser: Debian's headless Chromium
//! loads the file in a `<video>` and reports its metadata (readyState and
//! duration), where an MPEG-4 part 2 mp4 (ffmpeg's `mpeg4` encoder) is
//! refused. Chromium is installed by `make deps`; without it the test
//! says so and skips.

mod common;
use common::*;

use std::path::Path;
use std::process::Command;

/// What a `<video>` in headless Chromium makes of `video`: `ready=R
/// duration=D` once its metadata loaded, or `error=CODE`.
fn chromium_verdict(dir: &Path, video: &Path) -> Option<String> {
    let page = dir.join(format!("{}.html", video.file_stem()?.to_str()?));
    let name = video.file_name()?.to_str()?;
    std::fs::write(
        &page,
        format!(
            r#"<!doctype html><html><body><div id="result">pending</div>
<video id="v" preload="metadata" muted src="{name}"></video>
<script>
const v = document.getElementById("v"), r = document.getElementById("result");
v.addEventListener("loadedmetadata", () => {{ r.textContent = "ready=" + v.readyState + " duration=" + v.duration.toFixed(3); }});
v.addEventListener("error", () => {{ r.textContent = "error=" + (v.error ? v.error.code : "?"); }});
</script></body></html>"#
        ),
    )
    .ok()?;
    let profile = tempfile::tempdir().ok()?;
    let out = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .ok()?;
    let dom = String::from_utf8_lossy(&out.stdout);
    let start = dom.find("<div id=\"result\">")? + "<div id=\"result\">".len();
    Some(dom[start..].split('<').next()?.to_string())
}

fn chromium_available() -> bool {
    let found = Command::new("chromium").arg("--version").output().is_ok_and(|o| o.status.success());
    if !found {
        eprintln!("SKIPPED: Debian's `chromium` is not installed (make deps installs it)");
    }
    found
}

#[test]
fn the_annotated_mp4_plays_in_chromium() {
    if !chromium_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("annotated.mp4");
    let o = codewheel(&["read", "--annotate", s(&video), "--max-frames", "45"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("annotated frames: 45 frames (H.264)"), "{err}");
    assert!(!err.contains("warning: "), "no codec fallback here: {err}");
    // 45 frames at the demo's 30 frames/s: 1.5 s.
    let verdict = chromium_verdict(dir.path(), &video).expect("chromium ran");
    let field = |k: &str| verdict.split(' ').find_map(|f| f.strip_prefix(k)).and_then(|v| v.parse::<f64>().ok());
    assert!(field("ready=").is_some_and(|r| r >= 1.0), "Chromium on the annotated mp4: {verdict}");
    assert!(field("duration=").is_some_and(|d| (d - 1.5).abs() < 0.05), "Chromium on the annotated mp4: {verdict}");

    // The test tells the two apart: an MPEG-4 part 2 mp4 of the same frames is refused.
    let old = dir.path().join("mp4v.mp4");
    ffmpeg(&["-i", s(&video), "-c:v", "mpeg4", "-q:v", "3", s(&old)]);
    let verdict = chromium_verdict(dir.path(), &old).expect("chromium ran");
    assert!(verdict.starts_with("error="), "mp4v should not play: {verdict}");
}
