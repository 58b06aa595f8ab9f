//! Printable artwork: tread strips here, tags in [`tag`]. Tread strips: the codebook's sequences laid out at true scale,
//! to be printed and wrapped around a wheel (docs/design.md, "Artwork").
//!
//! The strip is `2 pi R` long and `w` wide; code coordinate `s = 0` is at its
//! left end and grows to the right; strip 0 (sequence 0) is at the top edge.
//! Symbol `q-1` is white (paper), `0` black, others grey in even steps. Outside
//! the code, in the margin, sit crop marks at the four corners, seam marks at
//! both ends (where `s = 0` meets `s = K` on the wheel) and, when the margin
//! is wide enough, a caption. Three back ends draw the same layout: SVG and
//! PDF as vector art, PNG rasterised with exact area coverage.

pub mod board;
pub mod paper;
pub mod tag;

pub use paper::{Layout, Paper, Printable};
pub use tag::TagArtwork;

use crate::codebook::Codebook;
use crate::error::{Error, Result};
use image::{GrayImage, Luma};
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::Path;

/// Default margin around the strip: room for the marks and the caption.
pub const DEFAULT_MARGIN_M: f64 = 0.006;
/// Default PNG resolution.
pub const DEFAULT_DPI: f64 = 600.0;
/// Line width of the marks (0.2 mm: visible, and thin enough to cut on).
const MARK_WIDTH_M: f64 = 0.0002;
/// Caption height; the caption is left out when the margin is smaller than twice this.
const CAPTION_M: f64 = 0.0022;
const METRES_PER_INCH: f64 = 0.0254;

/// Wheel and page parameters of the artwork.
#[derive(Clone, Debug)]
pub struct ArtworkConfig {
    /// Wheel radius `R` in metres (the strip is `2 pi R` long).
    pub radius_m: f64,
    /// Tread width `w` in metres (the strip's height).
    pub width_m: f64,
    /// Blank margin around the strip, in metres.
    pub margin_m: f64,
    /// Whether to draw the seam and crop marks.
    pub marks: bool,
}

/// A strip laid out in page coordinates (metres, origin top-left, y down).
#[derive(Clone, Debug)]
pub struct Artwork {
    page_w: f64,
    page_h: f64,
    origin: (f64, f64),
    length: f64,
    width: f64,
    /// `rows[l][i]`: grey level of bit `i` of strip `l`, 0 black .. 1 white.
    rows: Vec<Vec<f64>>,
    marks: Vec<Rect>,
    caption: Option<String>,
    spec: String,
}

#[derive(Clone, Copy, Debug)]
struct Rect {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
}

impl Artwork {
    /// Lays out `book` on a wheel.
    ///
    /// # Errors
    /// When the radius or width is outside [`crate::rig::RADIUS_M`] or
    /// [`crate::rig::WIDTH_M`], or the margin is negative.
    pub fn new(book: &Codebook, config: &ArtworkConfig) -> Result<Self> {
        let ArtworkConfig { radius_m, width_m, margin_m, marks } = *config;
        crate::rig::RADIUS_M.check(radius_m).map_err(|e| Error::InvalidParameter(format!("radius {e}")))?;
        crate::rig::WIDTH_M.check(width_m).map_err(|e| Error::InvalidParameter(format!("width {e}")))?;
        if !(margin_m >= 0.0 && margin_m.is_finite()) {
            return Err(Error::InvalidParameter(format!("margin {margin_m} m must not be negative")));
        }
        let length = 2.0 * PI * radius_m;
        let top = (q_max(book) as f64).max(1.0);
        let rows = book.sequences().iter().map(|s| s.symbols().iter().map(|&v| f64::from(v) / top).collect()).collect();
        let (x0, y0) = (margin_m, margin_m);
        let mut rect_marks = Vec::new();
        if marks && margin_m > 0.0 {
            let reach = margin_m * 0.7;
            let gap = margin_m * 0.2;
            for &x in &[x0, x0 + length] {
                // Seam marks: vertical ticks above and below each end of the code.
                rect_marks.push(Rect { x: x - MARK_WIDTH_M / 2.0, y: y0 - gap - reach * 0.6, w: MARK_WIDTH_M, h: reach * 0.6 });
                rect_marks.push(Rect { x: x - MARK_WIDTH_M / 2.0, y: y0 + width_m + gap, w: MARK_WIDTH_M, h: reach * 0.6 });
                // Crop marks: horizontal ticks beside each corner, outward.
                let dir = if x == x0 { -1.0 } else { 1.0 };
                for &y in &[y0, y0 + width_m] {
                    let start = if dir < 0.0 { x - gap - reach * 0.6 } else { x + gap };
                    rect_marks.push(Rect { x: start, y: y - MARK_WIDTH_M / 2.0, w: reach * 0.6, h: MARK_WIDTH_M });
                }
            }
        }
        let spec = format!(
            "codewheel  {}x({},{}) K={} d={}  R={:.1} mm  w={:.1} mm  s=0 at the left, strip 0 on top",
            book.strips(),
            book.window(),
            book.per_sequence_min_distance().iter().min().copied().unwrap_or(0),
            book.length(),
            book.min_distance(),
            radius_m * 1e3,
            width_m * 1e3
        );
        let caption = (margin_m >= 2.0 * CAPTION_M).then(|| spec.clone());
        Ok(Artwork {
            page_w: length + 2.0 * margin_m,
            page_h: width_m + 2.0 * margin_m,
            origin: (x0, y0),
            length,
            width: width_m,
            rows,
            marks: rect_marks,
            caption,
            spec,
        })
    }

    /// Page size in metres (width, height).
    pub fn page_size_m(&self) -> (f64, f64) {
        (self.page_w, self.page_h)
    }

    /// Rectangle of code bit `i` of strip `l` in page metres (x, y, w, h).
    pub fn bit_rect(&self, l: usize, i: usize) -> (f64, f64, f64, f64) {
        let k = self.rows[0].len() as f64;
        let m = self.rows.len() as f64;
        let bw = self.length / k;
        let bh = self.width / m;
        (self.origin.0 + i as f64 * bw, self.origin.1 + l as f64 * bh, bw, bh)
    }

    /// Runs of equal, non-white bits per strip: (strip, first bit, count, grey).
    fn runs(&self) -> Vec<(usize, usize, usize, f64)> {
        let mut out = Vec::new();
        for (l, row) in self.rows.iter().enumerate() {
            let mut i = 0;
            while i < row.len() {
                let g = row[i];
                let mut j = i + 1;
                while j < row.len() && row[j] == g {
                    j += 1;
                }
                if g < 1.0 {
                    out.push((l, i, j - i, g));
                }
                i = j;
            }
        }
        out
    }

    /// The artwork as SVG, sized in millimetres (true scale when printed at 100%).
    pub fn to_svg(&self) -> String {
        svg_document(self.page_w, self.page_h, &self.svg_body())
    }

    /// The SVG elements of [`Artwork::to_svg`], in millimetres.
    fn svg_body(&self) -> String {
        let mm = |v: f64| v * 1e3;
        let mut s = String::new();
        let _ = writeln!(s, r#"<g shape-rendering="crispEdges">"#);
        for (l, i, count, g) in self.runs() {
            let (x, y, bw, bh) = self.bit_rect(l, i);
            let v = (g * 255.0).round() as u8;
            let _ = writeln!(
                s,
                r#"<rect x="{:.4}" y="{:.4}" width="{:.4}" height="{:.4}" fill="rgb({v},{v},{v})"/>"#,
                mm(x),
                mm(y),
                mm(bw * count as f64),
                mm(bh)
            );
        }
        let _ = writeln!(s, "</g>");
        for r in &self.marks {
            let _ =
                writeln!(s, r#"<rect x="{:.4}" y="{:.4}" width="{:.4}" height="{:.4}" fill="black"/>"#, mm(r.x), mm(r.y), mm(r.w), mm(r.h));
        }
        if let Some(text) = &self.caption {
            let _ = writeln!(
                s,
                r#"<text x="{:.4}" y="{:.4}" font-family="Helvetica, Arial, sans-serif" font-size="{:.3}">{}</text>"#,
                mm(self.origin.0 + self.page_w * 0.05),
                mm(self.page_h - (self.origin.1 - CAPTION_M) / 2.0),
                mm(CAPTION_M * 0.8),
                xml_escape(text)
            );
        }
        s
    }

    /// The artwork as a one-page PDF at true scale (vector, Helvetica caption).
    pub fn to_pdf(&self) -> Vec<u8> {
        let pt = |v: f64| v / METRES_PER_INCH * 72.0;
        vector_pdf(pt(self.page_w), pt(self.page_h), &self.pdf_body())
    }

    /// The PDF operators of [`Artwork::to_pdf`], in points.
    fn pdf_body(&self) -> String {
        let pt = |v: f64| v / METRES_PER_INCH * 72.0;
        let h = pt(self.page_h);
        let mut content = String::new();
        let rect = |c: &mut String, x: f64, y: f64, rw: f64, rh: f64, g: f64| {
            let _ = writeln!(c, "{g:.3} g {:.3} {:.3} {:.3} {:.3} re f", pt(x), h - pt(y + rh), pt(rw), pt(rh));
        };
        for (l, i, count, g) in self.runs() {
            let (x, y, bw, bh) = self.bit_rect(l, i);
            rect(&mut content, x, y, bw * count as f64, bh, g);
        }
        for r in &self.marks {
            rect(&mut content, r.x, r.y, r.w, r.h, 0.0);
        }
        if let Some(text) = &self.caption {
            let _ = writeln!(
                content,
                "0 g BT /F1 {:.2} Tf {:.3} {:.3} Td ({}) Tj ET",
                pt(CAPTION_M * 0.8),
                pt(self.origin.0 + self.page_w * 0.05),
                pt((self.origin.1 - CAPTION_M) / 2.0),
                pdf_escape(text)
            );
        }
        content
    }

    /// The artwork rasterised at `dpi`: each pixel is the exact area average
    /// of the code cells it covers (so a bit edge inside a pixel gives the
    /// mixed grey), the marks drawn over it.
    ///
    /// # Errors
    /// When `dpi` is not positive or the image would exceed 30000 pixels a side.
    pub fn to_png(&self, dpi: f64) -> Result<GrayImage> {
        if !(dpi > 0.0 && dpi.is_finite()) {
            return Err(Error::InvalidParameter(format!("dpi {dpi} must be positive")));
        }
        let px = dpi / METRES_PER_INCH;
        let (wp, hp) = ((self.page_w * px).ceil(), (self.page_h * px).ceil());
        if wp > 30000.0 || hp > 30000.0 {
            return Err(Error::InvalidParameter(format!("{wp}x{hp} pixels at {dpi} dpi is too large")));
        }
        let (wp, hp) = (wp as u32, hp as u32);
        let k = self.rows[0].len();
        let m = self.rows.len();
        let bw = self.length / k as f64 * px;
        let bh = self.width / m as f64 * px;
        let (ox, oy) = (self.origin.0 * px, self.origin.1 * px);
        let overlap = |a0: f64, a1: f64, b0: f64, b1: f64| (a1.min(b1) - a0.max(b0)).max(0.0);
        let mut img = GrayImage::new(wp, hp);
        for y in 0..hp {
            let (y0, y1) = (f64::from(y), f64::from(y) + 1.0);
            let l_lo = (((y0 - oy) / bh).floor().max(0.0) as usize).min(m);
            let l_hi = (((y1 - oy) / bh).ceil().max(0.0) as usize).min(m);
            for x in 0..wp {
                let (x0, x1) = (f64::from(x), f64::from(x) + 1.0);
                let i_lo = (((x0 - ox) / bw).floor().max(0.0) as usize).min(k);
                let i_hi = (((x1 - ox) / bw).ceil().max(0.0) as usize).min(k);
                let mut covered = 0.0;
                let mut value = 0.0;
                for l in l_lo..l_hi {
                    let cy = overlap(y0, y1, oy + l as f64 * bh, oy + (l + 1) as f64 * bh);
                    for i in i_lo..i_hi {
                        let a = cy * overlap(x0, x1, ox + i as f64 * bw, ox + (i + 1) as f64 * bw);
                        covered += a;
                        value += a * self.rows[l][i];
                    }
                }
                let v = value + (1.0 - covered).max(0.0);
                img.put_pixel(x, y, Luma([(v * 255.0).round().clamp(0.0, 255.0) as u8]));
            }
        }
        for r in &self.marks {
            let (x0, x1, y0, y1) = (r.x * px, (r.x + r.w) * px, r.y * px, (r.y + r.h) * px);
            for y in (y0.floor().max(0.0) as u32)..(y1.ceil() as u32).min(hp) {
                for x in (x0.floor().max(0.0) as u32)..(x1.ceil() as u32).min(wp) {
                    let a = overlap(f64::from(x), f64::from(x) + 1.0, x0, x1) * overlap(f64::from(y), f64::from(y) + 1.0, y0, y1);
                    let p = img.get_pixel_mut(x, y);
                    p.0[0] = (f64::from(p.0[0]) * (1.0 - a)).round() as u8;
                }
            }
        }
        Ok(img)
    }

    /// Writes the artwork to `path` in the format its extension names
    /// (`.svg`, `.pdf` or `.png`; `dpi` applies to PNG).
    ///
    /// # Errors
    /// On an unknown extension or a failed write.
    pub fn save(&self, path: &Path, dpi: f64) -> Result<()> {
        save_printable(self, path, dpi)
    }
}

impl Printable for Artwork {
    fn page_m(&self) -> (f64, f64) {
        self.page_size_m()
    }
    fn svg_elements(&self) -> Result<String> {
        Ok(self.svg_body())
    }
    fn pdf_content(&self, _dpi: f64) -> Result<(String, Option<GrayImage>)> {
        Ok((self.pdf_body(), None))
    }
    fn raster(&self, dpi: f64) -> Result<GrayImage> {
        self.to_png(dpi)
    }
    fn spec(&self) -> String {
        self.spec.clone()
    }
    fn splittable(&self) -> bool {
        true
    }
}

/// An SVG document of `w x h` metres, sized in millimetres (true scale at
/// 100%), white, holding `elements` (drawn in millimetres).
pub(crate) fn svg_document(w: f64, h: f64, elements: &str) -> String {
    let (w, h) = (w * 1e3, h * 1e3);
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.3}mm\" height=\"{h:.3}mm\" viewBox=\"0 0 {w:.4} {h:.4}\">\n\
         <rect x=\"0\" y=\"0\" width=\"{w:.4}\" height=\"{h:.4}\" fill=\"white\"/>\n{elements}</svg>\n"
    )
}

/// Draws black text onto a grey `img` at `px` pixels a metre: each
/// `(x, y, size, text)` with its baseline's left end at `(x, y)` metres
/// (the compiled-in DejaVu font, sized by its em).
///
/// # Errors
/// When plotters fails to draw.
pub(crate) fn draw_texts(img: &mut GrayImage, px: f64, texts: &[(f64, f64, f64, &str)]) -> Result<()> {
    use plotters::prelude::*;
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    if texts.is_empty() {
        return Ok(());
    }
    crate::analysis::plot::register_font();
    let failed = |e: &dyn std::fmt::Display| Error::InvalidParameter(format!("drawing the page's text failed: {e}"));
    let (w, h) = img.dimensions();
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        for &(x, y, size, text) in texts {
            // The font size is the em; Helvetica's and DejaVu's caps are about 0.72 of it.
            let style = ("sans-serif", size * px).into_font().color(&BLACK).pos(Pos::new(HPos::Left, VPos::Bottom));
            root.draw(&plotters::element::Text::new(text, ((x * px).round() as i32, (y * px + size * px * 0.2).round() as i32), style))
                .map_err(|e| failed(&e))?;
        }
        root.present().map_err(|e| failed(&e))?;
    }
    for (p, c) in img.pixels_mut().zip(rgb.chunks_exact(3)) {
        p.0[0] = ((u16::from(p.0[0]) * u16::from(c[1])) / 255) as u8;
    }
    Ok(())
}

/// Writes a page of artwork at its own size to `path` in the format its
/// extension names (`.svg`, `.pdf`, or `.png` at `dpi`): the same drawing
/// that [`Layout`] puts on sheets of paper.
///
/// # Errors
/// On an unknown extension, a page that cannot be drawn, or a failed write.
pub fn save_printable(art: &(impl Printable + ?Sized), path: &Path, dpi: f64) -> Result<()> {
    let pt = |v: f64| v / METRES_PER_INCH * 72.0;
    let (w, h) = art.page_m();
    save_page(
        path,
        dpi,
        || Ok(svg_document(w, h, &art.svg_elements()?)),
        || {
            let (content, image) = art.pdf_content(dpi)?;
            Ok(pdf_document(&[PdfPage { width_pt: pt(w), height_pt: pt(h), content }], image.as_ref()))
        },
        || art.raster(dpi),
    )
}

/// Writes a page to `path` in the format its extension names: `.svg`,
/// `.pdf`, or `.png` at `dpi` (with its resolution), drawn by the matching
/// closure.
///
/// # Errors
/// On an unknown extension, a page that cannot be drawn, or a failed write.
pub(crate) fn save_page(
    path: &Path,
    dpi: f64,
    svg: impl FnOnce() -> Result<String>,
    pdf: impl FnOnce() -> Result<Vec<u8>>,
    png: impl FnOnce() -> Result<GrayImage>,
) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let write = |bytes: &[u8]| std::fs::write(path, bytes).map_err(|e| Error::io(path, e));
    match ext.as_deref() {
        Some("svg") => write(svg()?.as_bytes()),
        Some("pdf") => write(&pdf()?),
        Some("png") => save_page_png(path, &png()?, dpi),
        _ => Err(Error::InvalidParameter(format!("{}: unknown format (use .svg, .pdf or .png)", path.display()))),
    }
}

/// Writes a grey page as PNG with its resolution (`pHYs`, pixels a metre),
/// so that image and print tools size it true at 100%.
///
/// # Errors
/// When the file cannot be written.
pub fn save_page_png(path: &Path, image: &GrayImage, dpi: f64) -> Result<()> {
    let bad = |e: png::EncodingError| Error::io(path, std::io::Error::other(e));
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), image.width(), image.height());
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Eight);
    let per_metre = (dpi / METRES_PER_INCH).round() as u32;
    encoder.set_pixel_dims(Some(png::PixelDimensions { xppu: per_metre, yppu: per_metre, unit: png::Unit::Meter }));
    let mut writer = encoder.write_header().map_err(bad)?;
    writer.write_image_data(image.as_raw()).map_err(bad)?;
    writer.finish().map_err(bad)
}

/// A one-page PDF of `w x h` points whose page is drawn by `content` (PDF
/// operators; `/F1` is Helvetica).
pub(crate) fn vector_pdf(w: f64, h: f64, content: &str) -> Vec<u8> {
    pdf_document(&[PdfPage { width_pt: w, height_pt: h, content: content.into() }], None)
}

/// One page of [`pdf_document`]: its size in points and its operators.
pub(crate) struct PdfPage {
    pub(crate) width_pt: f64,
    pub(crate) height_pt: f64,
    pub(crate) content: String,
}

/// A PDF of `pages`, which share Helvetica as `/F1` and, when given,
/// `image` (grey, deflate-compressed) as `/Im1`.
pub(crate) fn pdf_document(pages: &[PdfPage], image: Option<&GrayImage>) -> Vec<u8> {
    use std::io::Write as _;
    // Catalogue, pages, font, the image when there is one, then each page and its content.
    let first_page = if image.is_some() { 5 } else { 4 };
    let kids: Vec<String> = (0..pages.len()).map(|i| format!("{} 0 R", first_page + 2 * i)).collect();
    let mut objects = vec![
        b"<< /Type /Catalog /Pages 2 0 R >>".to_vec(),
        format!("<< /Type /Pages /Kids [{}] /Count {} >>", kids.join(" "), pages.len()).into_bytes(),
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica >>".to_vec(),
    ];
    if let Some(image) = image {
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
        // Writing into a Vec cannot fail.
        let _ = z.write_all(image.as_raw());
        let data = z.finish().unwrap_or_default();
        let mut obj = format!(
            "<< /Type /XObject /Subtype /Image /Width {} /Height {} /ColorSpace /DeviceGray /BitsPerComponent 8 /Filter /FlateDecode /Length {} >>\nstream\n",
            image.width(),
            image.height(),
            data.len()
        )
        .into_bytes();
        obj.extend_from_slice(&data);
        obj.extend_from_slice(b"\nendstream");
        objects.push(obj);
    }
    let xobjects = if image.is_some() { " /XObject << /Im1 4 0 R >>" } else { "" };
    for (i, page) in pages.iter().enumerate() {
        objects.push(
            format!(
                "<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {:.3} {:.3}] /Contents {} 0 R /Resources << /Font << /F1 3 0 R >>{xobjects} >> >>",
                page.width_pt,
                page.height_pt,
                first_page + 2 * i + 1
            )
            .into_bytes(),
        );
        objects.push(format!("<< /Length {} >>\nstream\n{}endstream", page.content.len(), page.content).into_bytes());
    }
    pdf_file(&objects)
}

/// A PDF file of `objects` (numbered from 1; object 1 the catalogue), with
/// its cross-reference table.
pub(crate) fn pdf_file(objects: &[Vec<u8>]) -> Vec<u8> {
    let mut out = b"%PDF-1.4\n".to_vec();
    let mut offsets = Vec::new();
    for (i, body) in objects.iter().enumerate() {
        offsets.push(out.len());
        out.extend_from_slice(format!("{} 0 obj\n", i + 1).as_bytes());
        out.extend_from_slice(body);
        out.extend_from_slice(b"\nendobj\n");
    }
    let xref = out.len();
    let mut tail = format!("xref\n0 {}\n0000000000 65535 f \n", objects.len() + 1);
    for o in offsets {
        let _ = writeln!(tail, "{o:010} 00000 n ");
    }
    let _ = write!(tail, "trailer\n<< /Size {} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n", objects.len() + 1);
    out.extend_from_slice(tail.as_bytes());
    out
}

/// The operators that draw `/Im1` over a `w x h` point page.
pub(crate) fn image_pdf_content(w: f64, h: f64) -> String {
    format!("q {w:.3} 0 0 {h:.3} 0 0 cm /Im1 Do Q\n")
}

fn q_max(book: &Codebook) -> u8 {
    book.alphabet_size() - 1
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn pdf_escape(s: &str) -> String {
    s.replace('\\', "\\\\").replace('(', "\\(").replace(')', "\\)")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sequence::heuristic::random_sequence;

    fn book() -> Codebook {
        let a = random_sequence(2, 8, 170, 3).unwrap();
        let b = random_sequence(2, 8, 170, 4).unwrap();
        Codebook::phased(vec![a, b], 8, None).unwrap().0
    }

    fn config() -> ArtworkConfig {
        ArtworkConfig { radius_m: 0.055, width_m: 0.012, margin_m: DEFAULT_MARGIN_M, marks: true }
    }

    #[test]
    fn page_is_true_scale() {
        let art = Artwork::new(&book(), &config()).unwrap();
        let (w, h) = art.page_size_m();
        assert!((w - (2.0 * PI * 0.055 + 0.012)).abs() < 1e-12);
        assert!((h - 0.024).abs() < 1e-12);
        let svg = art.to_svg();
        assert!(svg.contains(&format!("width=\"{:.3}mm\"", w * 1e3)));
        let pdf = art.to_pdf();
        assert!(pdf.starts_with(b"%PDF-1.4") && pdf.ends_with(b"%%EOF\n"));
        let text = String::from_utf8_lossy(&pdf);
        assert!(text.contains(&format!("/MediaBox [0 0 {:.3}", w / METRES_PER_INCH * 72.0)));
    }

    #[test]
    fn bad_geometry_is_refused() {
        let mut c = config();
        c.radius_m = 0.0;
        assert!(Artwork::new(&book(), &c).is_err());
        c.radius_m = 0.05;
        c.margin_m = f64::NAN;
        assert!(Artwork::new(&book(), &c).is_err());
    }
}
