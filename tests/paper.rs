//! `codewheel print --paper`: artwork on office paper at true scale. A tread
//! strip longer than the sheet is cut into overlapping pieces whose pixels
//! are the bare strip's own; every sheet's 100 mm scale bar measures 100 mm;
//! poppler's `pdftoppm`, an outside reader, draws the PDF's sheets as the
//! PNG ones; a board that does not fit is refused, or shrunk when asked.

mod common;
use common::*;

use codewheel::artwork::{Artwork, ArtworkConfig, Layout, Paper};
use codewheel::codebook::Codebook;

const DPI: f64 = 200.0;

fn px(m: f64) -> f64 {
    m / 0.0254 * DPI
}

/// The runs of dark pixels along row `y` of `img`: (start, length).
fn dark_runs(img: &image::GrayImage, y: u32) -> Vec<(u32, u32)> {
    let mut runs = Vec::new();
    let mut start = None;
    for x in 0..=img.width() {
        let dark = x < img.width() && img.get_pixel(x, y).0[0] < 128;
        match (dark, start) {
            (true, None) => start = Some(x),
            (false, Some(s)) => {
                runs.push((s, x - s));
                start = None;
            }
            _ => {}
        }
    }
    runs
}

/// The scale bar's black segments: the row with five runs of 10 mm in a row.
fn scale_bar_segments(img: &image::GrayImage) -> Option<Vec<(u32, u32)>> {
    let ten = px(0.01);
    (0..img.height())
        .rev()
        .map(|y| dark_runs(img, y))
        .find(|runs| runs.windows(5).any(|w| w.iter().all(|&(_, n)| (f64::from(n) - ten).abs() < 3.0)))
}

#[test]
fn a_long_strip_is_cut_into_overlapping_pieces_of_its_own_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let book_path = root("fixtures/codebooks/2x10-2.json");
    let (bare, sheets, pdf) = (dir.path().join("bare.png"), dir.path().join("a4.png"), dir.path().join("a4.pdf"));
    let common = ["print", "--codebook", s(&book_path), "--radius", "0.055", "--width", "0.012", "--dpi", "200"];
    // The README's tread does not fit an office sheet, and the bare page says so.
    let out = ok(&[&common[..], &["--out", s(&bare)]].concat());
    assert!(out.contains("does not fit") && out.contains("A4") && out.contains("Letter") && out.contains("--paper"), "{out}");
    let out = ok(&[&common[..], &["--paper", "a4", "--out", s(&sheets), "--out", s(&pdf)]].concat());
    let book = Codebook::load(&book_path).unwrap();
    let art = Artwork::new(&book, &ArtworkConfig { radius_m: 0.055, width_m: 0.012, margin_m: 0.006, marks: true }).unwrap();
    let paper: Paper = "a4".parse().unwrap();
    let layout = Layout::new(&art, &paper).unwrap();
    assert!(layout.pieces >= 2, "a 357.6 mm strip on A4 is cut");
    assert!(out.contains(&format!("{} piece", layout.pieces)), "{out}");
    // The pieces cover the strip end to end and overlap by 16 mm.
    let pieces: Vec<_> = layout.sheets.iter().flat_map(|s| &s.pieces).collect();
    assert_eq!(pieces.first().unwrap().x0, 0.0);
    assert!((pieces.last().unwrap().x1 - art.page_size_m().0).abs() < 1e-12);
    for p in pieces.windows(2) {
        assert!(p[0].x1 - p[1].x0 >= 0.016 - 1e-12, "pieces overlap: {p:?}");
    }
    let bare = image::open(&bare).unwrap().to_luma8();
    let files = codewheel::artwork::paper::sheet_paths(&sheets, layout.sheets.len());
    for (file, sheet) in files.iter().zip(&layout.sheets) {
        let img = image::open(file).unwrap().to_luma8();
        // A4 at 200 dpi, as it lies.
        let (w, h) = sheet.size_m;
        assert_eq!((img.width(), img.height()), (px(w).round() as u32, px(h).round() as u32), "{}", file.display());
        // Inside the 10 mm margins, and every pixel of a piece is the bare strip's.
        for p in &sheet.pieces {
            let (ax, ay) = (px(p.at.0).round() as u32, px(p.at.1).round() as u32);
            let (x0, x1) = (px(p.x0).round() as u32, (px(p.x1).round() as u32).min(bare.width()));
            assert!(p.at.0 >= 0.01 - 1e-9 && p.at.0 + (p.x1 - p.x0) <= w - 0.01 + 1e-9);
            for y in 0..bare.height() {
                for x in x0..x1 {
                    assert_eq!(img.get_pixel(ax + x - x0, ay + y), bare.get_pixel(x, y), "sheet pixel of strip ({x}, {y})");
                }
            }
        }
        // The scale bar: black segments of 10 mm, every other one of ten.
        let bar = scale_bar_segments(&img).unwrap_or_else(|| panic!("{}: no scale bar", file.display()));
        assert!(bar.len() >= 5);
        let run = f64::from(bar[4].0 + bar[4].1 - bar[0].0);
        assert!((run - px(0.09)).abs() < 3.0, "five black and four white segments are 90 mm: {run} px");
    }
    // The PDF, drawn by poppler, shows the same sheets.
    let pdftoppm = std::process::Command::new("pdftoppm")
        .args(["-r", "200", "-gray", "-png", s(&pdf), s(&dir.path().join("poppler"))])
        .status()
        .expect("pdftoppm (poppler-utils, installed by make deps)");
    assert!(pdftoppm.success());
    let mut drawn: Vec<_> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().path()).filter(|p| p.to_string_lossy().contains("poppler")).collect();
    drawn.sort();
    assert_eq!(drawn.len(), layout.sheets.len(), "one PDF page a sheet");
    for (file, sheet) in drawn.iter().zip(&layout.sheets) {
        let img = image::open(file).unwrap().to_luma8();
        let (w, h) = sheet.size_m;
        assert!((f64::from(img.width()) - px(w)).abs() <= 1.0 && (f64::from(img.height()) - px(h)).abs() <= 1.0);
        // Each code bit at its centre: black or white as in the bare strip.
        for p in &sheet.pieces {
            let (ax, ay) = (px(p.at.0), px(p.at.1));
            for l in 0..book.strips() {
                for i in 0..book.length() {
                    let (bx, by, bw, bh) = art.bit_rect(l, i);
                    let cx = bx + bw / 2.0;
                    if cx < p.x0 + bw || cx > p.x1 - bw {
                        continue;
                    }
                    let (sx, sy) = (ax + px(cx - p.x0), ay + px(by + bh / 2.0));
                    let want = bare.get_pixel(px(cx) as u32, px(by + bh / 2.0) as u32).0[0];
                    let got = img.get_pixel(sx as u32, sy as u32).0[0];
                    assert!(want.abs_diff(got) < 64, "{}: bit {i} of strip {l}: poppler {got}, ours {want}", file.display());
                }
            }
        }
        assert!(scale_bar_segments(&img).is_some(), "{}: poppler draws the scale bar", file.display());
    }
}

#[test]
fn tags_and_boards_fit_the_sheet_or_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A tag is centred on one sheet and still reads as itself.
    let tag = dir.path().join("tag.png");
    let out = ok(&["print", "--tag", "7", "--size", "0.05", "--paper", "letter", "--dpi", "200", "--out", s(&tag)]);
    assert!(out.contains("1 sheet of Letter"), "{out}");
    let img = image::open(&tag).unwrap().to_luma8();
    assert_eq!((img.width(), img.height()), (1700, 2200));
    assert!(scale_bar_segments(&img).is_some());
    let v: serde_json::Value = serde_json::from_str(&ok(&["detect", s(&tag), "--json"])).unwrap();
    assert_eq!(v["tags"].as_array().unwrap().len(), 1);
    assert_eq!(v["tags"][0]["id"], 7);
    // A 9x6 board of 25 mm squares (300 x 225 mm) does not fit A4.
    let board = dir.path().join("board.pdf");
    let err = fails(&["print", "--board", "chessboard:9x6:0.025", "--paper", "a4", "--out", s(&board)]);
    assert!(err.contains("does not fit") && err.contains("A4") && err.contains("--shrink"), "{err}");
    // Shrunk when asked: the largest tenth of a millimetre that fits, said.
    let png = dir.path().join("board.png");
    let out = ok(&["print", "--board", "chessboard:9x6:0.025", "--paper", "a4", "--shrink", "--dpi", "200", "--out", s(&png)]);
    assert!(out.contains("chessboard:9x6:0.0197"), "{out}");
    let img = image::open(&png).unwrap().to_luma8();
    assert_eq!((img.width(), img.height()), (2339, 1654), "A4 landscape");
    let board: codewheel::calibration::Board = "chessboard:9x6:0.0197".parse().unwrap();
    let small = image::imageops::resize(&img, 1170, 827, image::imageops::FilterType::Triangle);
    assert!(board.detect(&small).unwrap().is_some(), "the shrunk board is detected");
    // Bad papers.
    let err = fails(&["print", "--tag", "7", "--size", "0.05", "--paper", "b5", "--out", s(&tag)]);
    assert!(err.contains("b5") && err.contains("letter"), "{err}");
    let err = fails(&["print", "--tag", "7", "--size", "0.05", "--paper", "50x50", "--out", s(&tag)]);
    assert!(err.contains("120 mm"), "{err}");
    let err = fails(&["print", "--tag", "7", "--size", "0.3", "--paper", "a5", "--out", s(&tag)]);
    assert!(err.contains("does not fit") && !err.contains("--shrink"), "{err}");
}
