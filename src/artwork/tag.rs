//! A printable AprilTag: AprilTag's own image of a tag36h11 tag
//! ([`crate::fiducial::tag_image`], the same as the AprilRobotics/apriltag-imgs
//! PNGs) at true scale, inside its white ring, on a page whose margin says
//! what the reader assumes of it (`docs/design.md`, "Tag frame"): the id,
//! the size (the edge of the outer black square), and the tag frame, with
//! its origin at the centre (ticks on the four sides mark the centre lines),
//! x to the printed right, y to the printed top and z out of the page.
//!
//! The same layout is drawn by three back ends: SVG and PDF as vector art,
//! PNG rasterised with exact area coverage (the caption's text with the
//! compiled-in DejaVu font).

use super::{pdf_escape, xml_escape, METRES_PER_INCH};
use crate::error::{Error, Result};
use crate::fiducial::{tag_image, TAG_IMAGE_SIDE};
use image::{GrayImage, Luma};
use std::fmt::Write as _;
use std::path::Path;

/// Least tag size (metres): below 8 mm a printer's dot gain eats the cells.
pub const MIN_TAG_SIZE_M: f64 = 0.008;
/// Largest tag size (metres): an A0 sheet's short side, less the margins.
pub const MAX_TAG_SIZE_M: f64 = 0.6;
/// Blank margin around the white ring, holding the centre ticks.
const MARGIN_M: f64 = 0.008;
/// The centre ticks: this long, this far outside the white ring.
const TICK_LEN_M: f64 = 0.003;
const TICK_GAP_M: f64 = 0.0015;
/// Line width of ticks and arrows.
const LINE_M: f64 = 0.0003;
/// The caption band below the tag: its height and its text size.
const BAND_M: f64 = 0.016;
const TEXT_M: f64 = 0.0026;
/// Length of the tag-frame arrows drawn in the caption band.
const ARROW_M: f64 = 0.009;
/// Largest side of a tag page's PNG (pixels): a 60 cm tag at about 500 dpi.
/// The raster, its coverage and its caption layer take about 12 bytes a
/// pixel, so this keeps a page under 3 GB.
const MAX_PNG_SIDE_PX: f64 = 16000.0;
/// The page is at least this wide so that the caption fits beside a small tag.
const MIN_PAGE_W_M: f64 = 0.1;

/// One thing drawn on the page (metres, origin top-left, y down).
#[derive(Clone, Debug)]
enum Shape {
    /// A filled black rectangle.
    Rect { x: f64, y: f64, w: f64, h: f64 },
    /// A filled black triangle.
    Triangle([(f64, f64); 3]),
    /// Black text with its baseline's left end at `(x, y)`.
    Text { x: f64, y: f64, size: f64, text: String },
}

/// A tag laid out on its page.
#[derive(Clone, Debug)]
pub struct TagArtwork {
    page_w: f64,
    page_h: f64,
    shapes: Vec<Shape>,
    id: i32,
    size_m: f64,
}

impl TagArtwork {
    /// Lays out tag36h11 `id` with an outer black square of `size_m` metres.
    ///
    /// # Errors
    /// When `id` is not in the family or the size is outside
    /// [`MIN_TAG_SIZE_M`]..=[`MAX_TAG_SIZE_M`].
    pub fn new(id: i32, size_m: f64) -> Result<Self> {
        if !(MIN_TAG_SIZE_M..=MAX_TAG_SIZE_M).contains(&size_m) {
            return Err(Error::InvalidParameter(format!(
                "tag size {size_m} m is outside {MIN_TAG_SIZE_M}..={MAX_TAG_SIZE_M} m (the edge of the outer black square)"
            )));
        }
        let image = tag_image(id)?;
        let cell = size_m / 8.0;
        let ring = cell * f64::from(TAG_IMAGE_SIDE);
        let page_w = (ring + 2.0 * MARGIN_M).max(MIN_PAGE_W_M);
        let page_h = MARGIN_M + ring + BAND_M + MARGIN_M / 2.0;
        let (x0, y0) = ((page_w - ring) / 2.0, MARGIN_M);
        let mut shapes = Vec::new();
        // The tag, one rectangle per black cell (the ring and white cells are the paper).
        for (x, y, p) in image.enumerate_pixels() {
            if p[0] < 128 {
                shapes.push(Shape::Rect { x: x0 + f64::from(x) * cell, y: y0 + f64::from(y) * cell, w: cell, h: cell });
            }
        }
        // Ticks on the centre lines, outside the ring.
        let (cx, cy) = (x0 + ring / 2.0, y0 + ring / 2.0);
        let (near, far) = (ring / 2.0 + TICK_GAP_M, ring / 2.0 + TICK_GAP_M + TICK_LEN_M);
        for side in [-1.0, 1.0] {
            let (a, b) = if side < 0.0 { (-far, -near) } else { (near, far) };
            shapes.push(Shape::Rect { x: cx - LINE_M / 2.0, y: cy + a, w: LINE_M, h: b - a });
            shapes.push(Shape::Rect { x: cx + a, y: cy - LINE_M / 2.0, w: b - a, h: LINE_M });
        }
        // The caption band: the frame's axes, then two lines of text.
        let band = y0 + ring + TICK_GAP_M + TICK_LEN_M + 0.002;
        let (ox, oy) = (x0.min(MARGIN_M) + 0.002, band + ARROW_M + 0.001);
        let head = 0.0018;
        shapes.push(Shape::Rect { x: ox - LINE_M / 2.0, y: oy - LINE_M / 2.0, w: ARROW_M - head, h: LINE_M });
        shapes.push(Shape::Triangle([(ox + ARROW_M, oy), (ox + ARROW_M - head, oy - head / 2.5), (ox + ARROW_M - head, oy + head / 2.5)]));
        shapes.push(Shape::Rect { x: ox - LINE_M / 2.0, y: oy - ARROW_M + head, w: LINE_M, h: ARROW_M - head + LINE_M / 2.0 });
        shapes.push(Shape::Triangle([(ox, oy - ARROW_M), (ox - head / 2.5, oy - ARROW_M + head), (ox + head / 2.5, oy - ARROW_M + head)]));
        shapes.push(Shape::Text { x: ox + ARROW_M + 0.0008, y: oy + TEXT_M * 0.35, size: TEXT_M, text: "x".into() });
        shapes.push(Shape::Text { x: ox - TEXT_M * 0.3, y: oy - ARROW_M - 0.0008, size: TEXT_M, text: "y".into() });
        let tx = ox + ARROW_M + 0.004;
        shapes.push(Shape::Text {
            x: tx,
            y: band + TEXT_M * 1.5,
            size: TEXT_M,
            text: format!("AprilTag tag36h11 id {id}, size {:.1} mm (outer black square)", size_m * 1e3),
        });
        shapes.push(Shape::Text {
            x: tx,
            y: band + TEXT_M * 3.3,
            size: TEXT_M * 0.85,
            text: "tag frame: origin at the centre (ticks), x right, y up, z out of the page".into(),
        });
        shapes.push(Shape::Text {
            x: tx,
            y: band + TEXT_M * 4.9,
            size: TEXT_M * 0.85,
            text: "print at 100% (no fitting); measure the black square".into(),
        });
        Ok(TagArtwork { page_w, page_h, shapes, id, size_m })
    }

    /// The same tag with one more line of caption below the others: where
    /// it goes (a floor tag of a world file).
    pub fn with_note(mut self, note: &str) -> Self {
        let y = self.page_h - MARGIN_M / 2.0 + TEXT_M * 1.1;
        let x = self
            .shapes
            .iter()
            .rev()
            .find_map(|s| match s {
                Shape::Text { x, .. } => Some(*x),
                _ => None,
            })
            .unwrap_or(MARGIN_M);
        self.shapes.push(Shape::Text { x, y, size: TEXT_M * 0.85, text: note.to_string() });
        self.page_h += TEXT_M * 1.8;
        self
    }

    /// The page size `(width, height)` in metres.
    pub fn page_size_m(&self) -> (f64, f64) {
        (self.page_w, self.page_h)
    }

    /// The page as SVG, sized in millimetres (true scale when printed at 100%).
    pub fn to_svg(&self) -> String {
        super::svg_document(self.page_w, self.page_h, &self.svg_body())
    }

    /// The SVG elements of [`TagArtwork::to_svg`], in millimetres.
    fn svg_body(&self) -> String {
        let mm = |v: f64| v * 1e3;
        let mut s = String::new();
        let _ = writeln!(s, r#"<g shape-rendering="crispEdges">"#);
        for shape in &self.shapes {
            match shape {
                Shape::Rect { x, y, w, h } => {
                    let _ = writeln!(
                        s,
                        r#"<rect x="{:.4}" y="{:.4}" width="{:.4}" height="{:.4}" fill="black"/>"#,
                        mm(*x),
                        mm(*y),
                        mm(*w),
                        mm(*h)
                    );
                }
                Shape::Triangle(p) => {
                    let _ = writeln!(
                        s,
                        r#"<polygon points="{:.4},{:.4} {:.4},{:.4} {:.4},{:.4}" fill="black"/>"#,
                        mm(p[0].0),
                        mm(p[0].1),
                        mm(p[1].0),
                        mm(p[1].1),
                        mm(p[2].0),
                        mm(p[2].1)
                    );
                }
                Shape::Text { x, y, size, text } => {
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
        s.push_str("</g>\n");
        s
    }

    /// The page as a one-page PDF at true scale (vector, Helvetica text).
    pub fn to_pdf(&self) -> Vec<u8> {
        let pt = |v: f64| v / METRES_PER_INCH * 72.0;
        super::vector_pdf(pt(self.page_w), pt(self.page_h), &self.pdf_body())
    }

    /// The PDF operators of [`TagArtwork::to_pdf`], in points.
    fn pdf_body(&self) -> String {
        let pt = |v: f64| v / METRES_PER_INCH * 72.0;
        let h = pt(self.page_h);
        // The rectangles (all black) as one path filled once: renderers that
        // anti-alias each fill apart would show hairlines between cells.
        let mut c = String::from("0 g\n");
        for shape in &self.shapes {
            if let Shape::Rect { x, y, w: rw, h: rh, .. } = shape {
                let _ = writeln!(c, "{:.3} {:.3} {:.3} {:.3} re", pt(*x), h - pt(y + rh), pt(*rw), pt(*rh));
            }
        }
        c.push_str("f\n");
        for shape in &self.shapes {
            match shape {
                Shape::Rect { .. } => {}
                Shape::Triangle(p) => {
                    let _ = writeln!(
                        c,
                        "0 g {:.3} {:.3} m {:.3} {:.3} l {:.3} {:.3} l h f",
                        pt(p[0].0),
                        h - pt(p[0].1),
                        pt(p[1].0),
                        h - pt(p[1].1),
                        pt(p[2].0),
                        h - pt(p[2].1)
                    );
                }
                Shape::Text { x, y, size, text } => {
                    let _ = writeln!(c, "0 g BT /F1 {:.2} Tf {:.3} {:.3} Td ({}) Tj ET", pt(*size), pt(*x), h - pt(*y), pdf_escape(text));
                }
            }
        }
        c
    }

    /// The page rasterised at `dpi`: rectangles with exact area coverage,
    /// triangles supersampled 4 x 4, text with the DejaVu font.
    ///
    /// # Errors
    /// When `dpi` is not in (0, 2400] or the text cannot be drawn.
    pub fn to_png(&self, dpi: f64) -> Result<GrayImage> {
        if !(dpi > 0.0 && dpi <= 2400.0) {
            return Err(Error::InvalidParameter(format!("dpi {dpi} must be in (0, 2400]")));
        }
        let px = dpi / METRES_PER_INCH;
        let (wf, hf) = ((self.page_w * px).ceil(), (self.page_h * px).ceil());
        if wf.max(hf) > MAX_PNG_SIDE_PX {
            let most = (MAX_PNG_SIDE_PX / self.page_w.max(self.page_h) * METRES_PER_INCH).floor();
            return Err(Error::InvalidParameter(format!(
                "{wf}x{hf} pixels at {dpi} dpi is too large for a PNG (at most {MAX_PNG_SIDE_PX} a side: {most} dpi or less for this page)"
            )));
        }
        let (wp, hp) = (wf as u32, hf as u32);
        let mut ink = vec![0.0f64; wp as usize * hp as usize];
        let overlap = |a0: f64, a1: f64, b0: f64, b1: f64| (a1.min(b1) - a0.max(b0)).max(0.0);
        for shape in &self.shapes {
            match shape {
                Shape::Rect { x, y, w, h } => {
                    let (x0, x1, y0, y1) = (x * px, (x + w) * px, y * px, (y + h) * px);
                    for yy in (y0.floor().max(0.0) as u32)..(y1.ceil() as u32).min(hp) {
                        for xx in (x0.floor().max(0.0) as u32)..(x1.ceil() as u32).min(wp) {
                            let a =
                                overlap(f64::from(xx), f64::from(xx) + 1.0, x0, x1) * overlap(f64::from(yy), f64::from(yy) + 1.0, y0, y1);
                            let i = yy as usize * wp as usize + xx as usize;
                            ink[i] = (ink[i] + a).min(1.0);
                        }
                    }
                }
                Shape::Triangle(p) => {
                    let q = p.map(|(x, y)| (x * px, y * px));
                    let (lo_x, hi_x) =
                        (q.iter().map(|v| v.0).fold(f64::INFINITY, f64::min), q.iter().map(|v| v.0).fold(f64::NEG_INFINITY, f64::max));
                    let (lo_y, hi_y) =
                        (q.iter().map(|v| v.1).fold(f64::INFINITY, f64::min), q.iter().map(|v| v.1).fold(f64::NEG_INFINITY, f64::max));
                    for yy in (lo_y.floor().max(0.0) as u32)..(hi_y.ceil() as u32).min(hp) {
                        for xx in (lo_x.floor().max(0.0) as u32)..(hi_x.ceil() as u32).min(wp) {
                            let hits = (0..16)
                                .filter(|k| {
                                    inside(
                                        &q,
                                        f64::from(xx) + (f64::from(k % 4) + 0.5) / 4.0,
                                        f64::from(yy) + (f64::from(k / 4) + 0.5) / 4.0,
                                    )
                                })
                                .count();
                            let i = yy as usize * wp as usize + xx as usize;
                            ink[i] = (ink[i] + hits as f64 / 16.0).min(1.0);
                        }
                    }
                }
                Shape::Text { .. } => {}
            }
        }
        let mut img = GrayImage::from_fn(wp, hp, |x, y| Luma([((1.0 - ink[y as usize * wp as usize + x as usize]) * 255.0).round() as u8]));
        self.draw_text(&mut img, px)?;
        Ok(img)
    }

    /// Draws the text shapes onto `img` (at `px` pixels a metre).
    fn draw_text(&self, img: &mut GrayImage, px: f64) -> Result<()> {
        let texts: Vec<(f64, f64, f64, &str)> = self
            .shapes
            .iter()
            .filter_map(|s| match s {
                Shape::Text { x, y, size, text } => Some((*x, *y, *size, text.as_str())),
                _ => None,
            })
            .collect();
        super::draw_texts(img, px, &texts)
    }

    /// Writes the page to `path` in the format its extension names
    /// (`.svg`, `.pdf` or `.png`; `dpi` applies to PNG).
    ///
    /// # Errors
    /// On an unknown extension or a failed write.
    pub fn save(&self, path: &Path, dpi: f64) -> Result<()> {
        super::save_printable(self, path, dpi)
    }
}

impl super::Printable for TagArtwork {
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
        format!("AprilTag tag36h11 id {}, {:.1} mm", self.id, self.size_m * 1e3)
    }
}

/// Whether `(x, y)` is inside the triangle `q` (either winding).
fn inside(q: &[(f64, f64); 3], x: f64, y: f64) -> bool {
    let side = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0);
    let (d0, d1, d2) = (side(q[0], q[1]), side(q[1], q[2]), side(q[2], q[0]));
    (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_holds_the_official_tag_at_true_scale() {
        let art = TagArtwork::new(7, 0.05).unwrap();
        let (w, h) = art.page_size_m();
        assert!(w >= 0.0625 + 2.0 * MARGIN_M && h > 0.0625 + BAND_M);
        // At 254 dpi a cell of 6.25 mm is 62.5 px: sample each cell's centre
        // and compare with AprilTag's image.
        let img = art.to_png(254.0).unwrap();
        let px = 254.0 / METRES_PER_INCH;
        let cell = 0.05 / 8.0;
        let official = tag_image(7).unwrap();
        let x0 = (w - 10.0 * cell) / 2.0;
        for j in 0..10 {
            for i in 0..10 {
                let (u, v) = (((x0 + (f64::from(i) + 0.5) * cell) * px) as u32, ((MARGIN_M + (f64::from(j) + 0.5) * cell) * px) as u32);
                assert_eq!(img.get_pixel(u, v)[0] > 127, official.get_pixel(i, j)[0] > 127, "cell ({i}, {j})");
            }
        }
        let svg = art.to_svg();
        assert!(svg.contains(&format!("width=\"{:.3}mm\"", w * 1e3)) && svg.contains("id 7, size 50.0 mm"));
        let pdf = art.to_pdf();
        assert!(pdf.starts_with(b"%PDF-1.4") && String::from_utf8_lossy(&pdf).contains("x right, y up"));
    }

    #[test]
    fn a_page_too_large_for_a_png_is_refused_with_the_dpi_that_fits() {
        let e = TagArtwork::new(0, MAX_TAG_SIZE_M).unwrap().to_png(2400.0).unwrap_err().to_string();
        assert!(e.contains("2400") && e.contains("dpi or less"), "{e}");
        assert!(TagArtwork::new(0, 0.05).unwrap().to_png(600.0).is_ok());
    }

    #[test]
    fn bad_ids_and_sizes_are_refused_with_the_value() {
        for (id, size) in [(587, 0.05), (-1, 0.05), (0, 0.001), (0, f64::NAN), (0, 2.0)] {
            let e = TagArtwork::new(id, size).unwrap_err().to_string();
            assert!(e.contains(&id.to_string()) || e.contains(&size.to_string()), "{e}");
        }
    }
}
