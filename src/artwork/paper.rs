//! Printing on paper of a standard size (`print --paper`). A page of artwork
//! (a tread strip, a tag, a board) is laid out on sheets that a desktop
//! printer takes, at true scale:
//! - a page that fits the sheet's printable area (either way round) is
//!   centred on one sheet;
//! - a tread strip longer than the sheet is cut into pieces along its length
//!   that overlap by [`OVERLAP_M`], stacked on as few sheets as they fill.
//!   Numbered joint marks above and below the strip, in the middle of each
//!   overlap, say where to cut a piece and where to lay it on the one
//!   before;
//! - a tag or a board that does not fit is refused (a board's squares may be
//!   shrunk to fit, when asked: [`Board::shrunk_to_fit`](crate::calibration::Board::shrunk_to_fit)).
//!
//! Every sheet carries a footer: a 100 mm scale bar to check the print with
//! a ruler, and the artwork's spec with the sheet's number. PDF output is one
//! file of all sheets; SVG and PNG write a file a sheet.

use super::{draw_texts, pdf_document, save_page_png, svg_document, xml_escape, PdfPage, METRES_PER_INCH};
use crate::error::{Error, Result};
use image::GrayImage;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Blank margin kept on every side of a sheet: most printers cannot print
/// closer than 5 mm to the edge, some 6.35 mm.
pub const SHEET_MARGIN_M: f64 = 0.010;
/// How much consecutive pieces of a strip overlap.
pub const OVERLAP_M: f64 = 0.016;
/// The footer: scale bar and spec line.
const FOOTER_M: f64 = 0.012;
/// Band above each piece for its label and joint numbers.
const LABEL_M: f64 = 0.006;
/// Gap below each piece (the lower joint marks sit in it).
const GAP_M: f64 = 0.006;
/// Text height of labels and footers.
const TEXT_M: f64 = 0.0028;
/// Line width of the marks.
const LINE_M: f64 = 0.0002;
/// The scale bar: this long, in ten segments.
pub const SCALE_BAR_M: f64 = 0.1;
const SCALE_BAR_H_M: f64 = 0.002;

/// The sizes [`Paper`] parses.
pub const PAPERS: &str = "a3, a4, a5, letter, legal, tabloid, or WIDTHxHEIGHT in millimetres (e.g. 210x297)";

/// A sheet of paper (its portrait size).
#[derive(Clone, Debug, PartialEq)]
pub struct Paper {
    /// What it is called (`A4`, `Letter`, `100x150 mm`).
    pub name: String,
    /// Short side (metres).
    pub width_m: f64,
    /// Long side (metres).
    pub height_m: f64,
}

impl std::str::FromStr for Paper {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let named = |name: &str, w_mm: f64, h_mm: f64| Paper { name: name.into(), width_m: w_mm * 1e-3, height_m: h_mm * 1e-3 };
        let paper = match s.trim().to_ascii_lowercase().as_str() {
            "a3" => named("A3", 297.0, 420.0),
            "a4" => named("A4", 210.0, 297.0),
            "a5" => named("A5", 148.0, 210.0),
            "letter" => named("Letter", 215.9, 279.4),
            "legal" => named("Legal", 215.9, 355.6),
            "tabloid" | "ledger" => named("Tabloid", 279.4, 431.8),
            custom => {
                let bad = || Error::InvalidParameter(format!("paper {s:?}: not a known size ({PAPERS})"));
                let size = custom.strip_suffix("mm").unwrap_or(custom);
                let (w, h) = size.split_once('x').ok_or_else(bad)?;
                let (w, h): (f64, f64) = (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
                let least = 2.0 * SHEET_MARGIN_M * 1e3 + SCALE_BAR_M * 1e3;
                if !(w.is_finite() && h.is_finite() && w.min(h) >= least && w.max(h) <= 5000.0) {
                    return Err(Error::InvalidParameter(format!(
                        "paper {s:?}: each side must be {least:.0} mm to 5000 mm (the margins and the 100 mm scale bar must fit)"
                    )));
                }
                named(&format!("{w}x{h} mm"), w.min(h), w.max(h))
            }
        };
        Ok(paper)
    }
}

impl Paper {
    /// The printable area `(width, height)` of the sheet, portrait or
    /// landscape, less the footer.
    fn area(&self, landscape: bool) -> (f64, f64) {
        let (w, h) = if landscape { (self.height_m, self.width_m) } else { (self.width_m, self.height_m) };
        (w - 2.0 * SHEET_MARGIN_M, h - 2.0 * SHEET_MARGIN_M - FOOTER_M)
    }

    /// Whether a `w x h` page fits the printable area, either way round.
    pub fn fits(&self, w: f64, h: f64) -> bool {
        [false, true].iter().any(|&l| {
            let (aw, ah) = self.area(l);
            w <= aw && h <= ah
        })
    }

    /// The printable area, as text (for messages).
    pub fn describe_area(&self) -> String {
        let (w, h) = self.area(false);
        format!("{} (printable {:.0} x {:.0} mm after {:.0} mm margins and the footer)", self.name, w * 1e3, h * 1e3, SHEET_MARGIN_M * 1e3)
    }

    /// The largest factor by which a `w x h` page may be scaled to fit.
    pub fn fit_scale(&self, w: f64, h: f64) -> f64 {
        [false, true]
            .iter()
            .map(|&l| {
                let (aw, ah) = self.area(l);
                (aw / w).min(ah / h)
            })
            .fold(0.0, f64::max)
    }
}

/// A page of artwork that can be put on paper: its size, its drawing in the
/// three formats, and its spec for the footer.
pub trait Printable {
    /// The page size `(width, height)` in metres.
    fn page_m(&self) -> (f64, f64);
    /// SVG elements drawing the page in millimetres (origin top-left, y
    /// down), without the root element.
    ///
    /// # Errors
    /// When the page has no vector form (a ChArUco board).
    fn svg_elements(&self) -> Result<String>;
    /// PDF operators drawing the page in points (origin bottom-left of the
    /// page; `/F1` is Helvetica, `/Im1` the image returned with them).
    ///
    /// # Errors
    /// When the page cannot be drawn at `dpi` (an image page).
    fn pdf_content(&self, dpi: f64) -> Result<(String, Option<GrayImage>)>;
    /// The page rasterised at `dpi`.
    ///
    /// # Errors
    /// When the page cannot be rasterised at `dpi`.
    fn raster(&self, dpi: f64) -> Result<GrayImage>;
    /// One line saying what the page is (printed in each sheet's footer).
    fn spec(&self) -> String;
    /// Whether the page may be cut into pieces along its length (a strip).
    fn splittable(&self) -> bool {
        false
    }
}

/// A piece of the page on a sheet: the page's `x0..x1` (full height) at
/// `(x, y)` on the sheet.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    /// Start of the piece along the page (metres).
    pub x0: f64,
    /// End of the piece along the page.
    pub x1: f64,
    /// Where its top-left corner is on the sheet.
    pub at: (f64, f64),
}

/// One thing drawn on a sheet besides the pieces (metres, origin top-left).
#[derive(Clone, Debug)]
enum Mark {
    /// A filled rectangle of grey `g` (0 black, 1 white).
    Rect { x: f64, y: f64, w: f64, h: f64, g: f64 },
    /// Black text with its baseline's left end at `(x, y)`.
    Text { x: f64, y: f64, size: f64, text: String },
}

/// One sheet: its size, its pieces and its marks.
#[derive(Clone, Debug)]
pub struct Sheet {
    /// Sheet size `(width, height)` as it lies (landscape or portrait).
    pub size_m: (f64, f64),
    /// The pieces on it.
    pub pieces: Vec<Piece>,
    marks: Vec<Mark>,
}

/// A page of artwork laid out on sheets of paper.
pub struct Layout<'a, P: Printable + ?Sized> {
    art: &'a P,
    /// The sheets, in order.
    pub sheets: Vec<Sheet>,
    /// How many pieces the page was cut into.
    pub pieces: usize,
}

impl<'a, P: Printable + ?Sized> Layout<'a, P> {
    /// Lays `art` out on `paper`: on one sheet when it fits (portrait
    /// preferred), else, for a strip, in overlapping pieces on the fewest
    /// sheets (then the fewest pieces).
    ///
    /// # Errors
    /// When the page does not fit and cannot be cut, or is taller than the
    /// sheet's printable area.
    pub fn new(art: &'a P, paper: &Paper) -> Result<Self> {
        let (w, h) = art.page_m();
        let spec = art.spec();
        for landscape in [false, true] {
            let (aw, ah) = paper.area(landscape);
            if w <= aw && h <= ah {
                let size = sheet_size(paper, landscape);
                let at = (SHEET_MARGIN_M + (aw - w) / 2.0, SHEET_MARGIN_M + (ah - h) / 2.0);
                let mut sheet = Sheet { size_m: size, pieces: vec![Piece { x0: 0.0, x1: w, at }], marks: Vec::new() };
                footer(&mut sheet, &format!("{spec}  |  {}{}", paper.name, if landscape { " landscape" } else { "" }));
                return Ok(Layout { art, sheets: vec![sheet], pieces: 1 });
            }
        }
        let (tw, th) = (w * 1e3, h * 1e3);
        if !art.splittable() {
            return Err(Error::InvalidParameter(format!(
                "a {tw:.1} x {th:.1} mm page does not fit {} either way round",
                paper.describe_area()
            )));
        }
        // Cut along the length: pieces as wide as the sheet, overlapping.
        // (sheets, pieces, landscape, rows a sheet) of the better orientation.
        let mut best: Option<(usize, usize, bool, usize)> = None;
        for landscape in [false, true] {
            let (aw, ah) = paper.area(landscape);
            let row = LABEL_M + h + GAP_M;
            if row > ah || aw <= 2.0 * OVERLAP_M {
                continue;
            }
            let pieces = ((w - OVERLAP_M) / (aw - OVERLAP_M)).ceil().max(1.0) as usize;
            let rows = (ah / row).floor().max(1.0) as usize;
            let sheets = pieces.div_ceil(rows);
            if best.is_none_or(|(s, p, _, _)| (sheets, pieces) < (s, p)) {
                best = Some((sheets, pieces, landscape, rows));
            }
        }
        let Some((_, n, landscape, rows)) = best else {
            return Err(Error::InvalidParameter(format!("a strip {th:.1} mm wide does not fit across {}", paper.describe_area())));
        };
        let (aw, _) = paper.area(landscape);
        let row = LABEL_M + h + GAP_M;
        let step = aw - OVERLAP_M;
        let size = sheet_size(paper, landscape);
        let mut sheets: Vec<Sheet> = Vec::new();
        for i in 0..n {
            if i % rows == 0 {
                sheets.push(Sheet { size_m: size, pieces: Vec::new(), marks: Vec::new() });
            }
            let x0 = i as f64 * step;
            let x1 = (x0 + aw).min(w);
            let at = (SHEET_MARGIN_M, SHEET_MARGIN_M + (i % rows) as f64 * row + LABEL_M);
            let sheet = sheets.last_mut().expect("a sheet was pushed");
            let mut label = format!("piece {} of {n}", i + 1);
            if i > 0 {
                let _ = write!(label, ": cut on mark {i}, lay on mark {i} of piece {i}");
            }
            // The label starts past the overlap, clear of the joint mark in it.
            let lx = at.0 + if i > 0 { OVERLAP_M } else { 0.0 };
            sheet.marks.push(Mark::Text { x: lx, y: at.1 - LABEL_M * 0.3, size: TEXT_M, text: label });
            // Joint marks: mark j in the middle of the overlap of pieces j and j + 1.
            for (joint, x) in [(i, x0 + OVERLAP_M / 2.0), (i + 1, x0 + step + OVERLAP_M / 2.0)] {
                if joint == 0 || joint >= n {
                    continue;
                }
                let sx = at.0 + (x - x0);
                for (y, len) in [(at.1 - LABEL_M * 0.25, LABEL_M * 0.25), (at.1 + h, GAP_M * 0.6)] {
                    sheet.marks.push(Mark::Rect { x: sx - LINE_M / 2.0, y, w: LINE_M, h: len, g: 0.0 });
                }
                sheet.marks.push(Mark::Text { x: sx + 0.0006, y: at.1 + h + GAP_M * 0.6, size: TEXT_M, text: joint.to_string() });
            }
            sheet.pieces.push(Piece { x0, x1, at });
        }
        let count = sheets.len();
        for (k, sheet) in sheets.iter_mut().enumerate() {
            let orientation = if landscape { " landscape" } else { "" };
            footer(sheet, &format!("{spec}  |  {}{orientation}, sheet {} of {count}", paper.name, k + 1));
        }
        Ok(Layout { art, sheets, pieces: n })
    }

    /// The sheets as SVG documents, one a sheet.
    ///
    /// # Errors
    /// When the artwork has no vector form.
    pub fn to_svg(&self) -> Result<Vec<String>> {
        let elements = self.art.svg_elements()?;
        let (_, h) = self.art.page_m();
        let mm = |v: f64| v * 1e3;
        Ok(self
            .sheets
            .iter()
            .map(|sheet| {
                let mut s = String::new();
                for p in &sheet.pieces {
                    let _ = writeln!(
                        s,
                        r#"<svg x="{:.4}" y="{:.4}" width="{:.4}" height="{:.4}" viewBox="{:.4} 0 {:.4} {:.4}" overflow="hidden">"#,
                        mm(p.at.0),
                        mm(p.at.1),
                        mm(p.x1 - p.x0),
                        mm(h),
                        mm(p.x0),
                        mm(p.x1 - p.x0),
                        mm(h)
                    );
                    s.push_str(&elements);
                    s.push_str("</svg>\n");
                }
                for m in &sheet.marks {
                    match m {
                        Mark::Rect { x, y, w, h, g } => {
                            let v = (g * 255.0).round() as u8;
                            let _ = writeln!(
                                s,
                                r#"<rect x="{:.4}" y="{:.4}" width="{:.4}" height="{:.4}" fill="rgb({v},{v},{v})"/>"#,
                                mm(*x),
                                mm(*y),
                                mm(*w),
                                mm(*h)
                            );
                        }
                        Mark::Text { x, y, size, text } => {
                            let _ = writeln!(
                                s,
                                r#"<text x="{:.4}" y="{:.4}" font-family="Helvetica, Arial, sans-serif" font-size="{:.3}">{}</text>"#,
                                mm(*x),
                                mm(*y),
                                mm(*size),
                                xml_escape(text)
                            );
                        }
                    }
                }
                svg_document(sheet.size_m.0, sheet.size_m.1, &s)
            })
            .collect())
    }

    /// All sheets as one PDF (the artwork's own drawing, clipped to each piece).
    ///
    /// # Errors
    /// When the artwork cannot be drawn at `dpi`.
    pub fn to_pdf(&self, dpi: f64) -> Result<Vec<u8>> {
        let pt = |v: f64| v / METRES_PER_INCH * 72.0;
        let (content, image) = self.art.pdf_content(dpi)?;
        let (_, h) = self.art.page_m();
        let pages: Vec<PdfPage> = self
            .sheets
            .iter()
            .map(|sheet| {
                let sh = pt(sheet.size_m.1);
                let mut c = String::new();
                for p in &sheet.pieces {
                    // Clip to the piece on the sheet, then move the page's
                    // (x0, top) to the piece's top-left corner.
                    let (cx, cy, cw, ch) = (pt(p.at.0), sh - pt(p.at.1 + h), pt(p.x1 - p.x0), pt(h));
                    let _ = writeln!(c, "q {cx:.3} {cy:.3} {cw:.3} {ch:.3} re W n 1 0 0 1 {:.3} {cy:.3} cm", cx - pt(p.x0));
                    c.push_str(&content);
                    c.push_str("Q\n");
                }
                for m in &sheet.marks {
                    match m {
                        Mark::Rect { x, y, w, h, g } => {
                            let _ = writeln!(c, "{g:.3} g {:.3} {:.3} {:.3} {:.3} re f", pt(*x), sh - pt(y + h), pt(*w), pt(*h));
                        }
                        Mark::Text { x, y, size, text } => {
                            let _ = writeln!(
                                c,
                                "0 g BT /F1 {:.2} Tf {:.3} {:.3} Td ({}) Tj ET",
                                pt(*size),
                                pt(*x),
                                sh - pt(*y),
                                super::pdf_escape(text)
                            );
                        }
                    }
                }
                PdfPage { width_pt: pt(sheet.size_m.0), height_pt: sh, content: c }
            })
            .collect();
        Ok(pdf_document(&pages, image.as_ref()))
    }

    /// The sheets rasterised at `dpi`: each piece is the artwork's own
    /// raster, cropped at whole pixels.
    ///
    /// # Errors
    /// When the artwork cannot be rasterised at `dpi`, or the sheet would be too large.
    pub fn to_png(&self, dpi: f64) -> Result<Vec<GrayImage>> {
        let raster = self.art.raster(dpi)?;
        let px = dpi / METRES_PER_INCH;
        let at = |v: f64| (v * px).round() as i64;
        let mut out = Vec::new();
        for sheet in &self.sheets {
            let (w, h) = ((sheet.size_m.0 * px).round(), (sheet.size_m.1 * px).round());
            if w.max(h) > 30000.0 {
                return Err(Error::InvalidParameter(format!("a {w}x{h} pixel sheet at {dpi} dpi is too large")));
            }
            let mut img = GrayImage::from_pixel(w as u32, h as u32, image::Luma([255]));
            for p in &sheet.pieces {
                let (x0, x1) = (at(p.x0).max(0), at(p.x1).min(i64::from(raster.width())));
                let piece = image::imageops::crop_imm(&raster, x0 as u32, 0, (x1 - x0).max(0) as u32, raster.height()).to_image();
                image::imageops::replace(&mut img, &piece, at(p.at.0), at(p.at.1));
            }
            for m in &sheet.marks {
                if let Mark::Rect { x, y, w, h, g } = m {
                    let v = (g * 255.0).round() as u8;
                    for yy in at(*y).max(0)..at(y + h).max(at(*y) + 1).min(i64::from(img.height())) {
                        for xx in at(*x).max(0)..at(x + w).max(at(*x) + 1).min(i64::from(img.width())) {
                            img.put_pixel(xx as u32, yy as u32, image::Luma([v]));
                        }
                    }
                }
            }
            let texts: Vec<(f64, f64, f64, &str)> = sheet
                .marks
                .iter()
                .filter_map(|m| match m {
                    Mark::Text { x, y, size, text } => Some((*x, *y, *size, text.as_str())),
                    Mark::Rect { .. } => None,
                })
                .collect();
            draw_texts(&mut img, px, &texts)?;
            out.push(img);
        }
        Ok(out)
    }

    /// Writes the sheets to `path` in the format its extension names: one
    /// PDF of all sheets; SVG or PNG as `path` when there is one sheet, else
    /// `STEM-1.EXT`, `STEM-2.EXT`, ... Returns the files written.
    ///
    /// # Errors
    /// On an unknown extension, a drawing that fails or a failed write.
    pub fn save(&self, path: &Path, dpi: f64) -> Result<Vec<PathBuf>> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        let write = |p: &Path, bytes: &[u8]| std::fs::write(p, bytes).map_err(|e| Error::io(p, e));
        match ext.as_deref() {
            Some("pdf") => {
                write(path, &self.to_pdf(dpi)?)?;
                Ok(vec![path.to_path_buf()])
            }
            Some("svg") => {
                let pages = self.to_svg()?;
                let paths = sheet_paths(path, pages.len());
                for (p, svg) in paths.iter().zip(&pages) {
                    write(p, svg.as_bytes())?;
                }
                Ok(paths)
            }
            Some("png") => {
                let pages = self.to_png(dpi)?;
                let paths = sheet_paths(path, pages.len());
                for (p, img) in paths.iter().zip(&pages) {
                    save_page_png(p, img, dpi)?;
                }
                Ok(paths)
            }
            _ => Err(Error::InvalidParameter(format!("{}: unknown format (use .svg, .pdf or .png)", path.display()))),
        }
    }
}

/// The files an SVG or PNG output of `sheets` sheets is written to: `path`
/// itself for one sheet, else `STEM-1.EXT` and on.
pub fn sheet_paths(path: &Path, sheets: usize) -> Vec<PathBuf> {
    if sheets <= 1 {
        return vec![path.to_path_buf()];
    }
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    (1..=sheets).map(|k| path.with_file_name(format!("{stem}-{k}.{ext}"))).collect()
}

fn sheet_size(paper: &Paper, landscape: bool) -> (f64, f64) {
    if landscape {
        (paper.height_m, paper.width_m)
    } else {
        (paper.width_m, paper.height_m)
    }
}

/// The footer of `sheet`: the 100 mm scale bar (ten segments, alternately
/// black and outlined white) with its length, and `text` below it.
fn footer(sheet: &mut Sheet, text: &str) {
    let (x, y) = (SHEET_MARGIN_M, sheet.size_m.1 - SHEET_MARGIN_M - FOOTER_M + 0.001);
    let seg = SCALE_BAR_M / 10.0;
    for k in 0..10 {
        let x0 = x + f64::from(k) * seg;
        if k % 2 == 0 {
            sheet.marks.push(Mark::Rect { x: x0, y, w: seg, h: SCALE_BAR_H_M, g: 0.0 });
        }
    }
    // The white segments' outline, and the ticks at both ends.
    for (ry, rh) in [(y, LINE_M), (y + SCALE_BAR_H_M - LINE_M, LINE_M)] {
        sheet.marks.push(Mark::Rect { x, y: ry, w: SCALE_BAR_M, h: rh, g: 0.0 });
    }
    for rx in [x, x + SCALE_BAR_M - LINE_M] {
        sheet.marks.push(Mark::Rect { x: rx, y: y - 0.001, w: LINE_M, h: SCALE_BAR_H_M + 0.002, g: 0.0 });
    }
    sheet.marks.push(Mark::Text {
        x: x + SCALE_BAR_M + 0.003,
        y: y + SCALE_BAR_H_M,
        size: TEXT_M,
        text: "100 mm: check with a ruler; print at 100% (no fitting)".into(),
    });
    sheet.marks.push(Mark::Text { x, y: y + SCALE_BAR_H_M + 0.0055, size: TEXT_M, text: text.into() });
}
