//! A calibration board's printed page ([`crate::calibration::Board`]):
//! the board and a white quiet zone of one square around it, as SVG
//! (chessboards), PDF or PNG.

use super::{image_pdf_content, save_printable, svg_document, Paper, Printable};
use crate::calibration::Board;
use crate::error::{Error, Result};

/// Largest side of a board page rasterised for PNG or PDF (pixels), as a
/// tag page's: the page, the board drawing and OpenCV's copy of it are a
/// byte a pixel each, so this keeps a page under 1 GB. 600 dpi fits a page
/// of 0.67 m; larger pages print at lower dpi (the error says which).
pub const MAX_BOARD_PAGE_PX: f64 = 16000.0;

impl Board {
    /// The page rasterised at `dpi`.
    ///
    /// # Errors
    /// When `dpi` is unusable, the page would exceed [`MAX_BOARD_PAGE_PX`]
    /// a side (the error gives the dpi that fits), or OpenCV cannot draw the board.
    pub fn page_image(&self, dpi: f64) -> Result<image::GrayImage> {
        if !(dpi > 0.0 && dpi <= 2400.0) {
            return Err(Error::InvalidParameter(format!("dpi {dpi} must be in (0, 2400]")));
        }
        let px_per_m = dpi / 0.0254;
        let (pw, ph) = self.page_m();
        let (wf, hf) = ((pw * px_per_m).round(), (ph * px_per_m).round());
        if wf.max(hf) > MAX_BOARD_PAGE_PX {
            let most = (MAX_BOARD_PAGE_PX / pw.max(ph) * 0.0254).floor();
            return Err(Error::InvalidParameter(format!(
                "a board page of {wf}x{hf} pixels at {dpi} dpi is too large for a PNG or PDF (at most {MAX_BOARD_PAGE_PX} a side: \
                 {most} dpi or less for this page, or SVG for a chessboard)"
            )));
        }
        let board = self.draw(px_per_m)?;
        let (wp, hp) = (wf as u32, hf as u32);
        let q = (self.square() * px_per_m).round() as i64;
        let mut page = image::GrayImage::from_pixel(wp, hp, image::Luma([255]));
        image::imageops::overlay(&mut page, &board, q, q);
        Ok(page)
    }

    /// The page as SVG in millimetres (chessboards: their squares as rectangles).
    ///
    /// # Errors
    /// For a ChArUco board (print it as PDF or PNG).
    pub fn page_svg(&self) -> Result<String> {
        let (pw, ph) = self.page_m();
        Ok(svg_document(pw, ph, &Printable::svg_elements(self)?))
    }

    /// A chessboard's black squares as SVG rectangles, in millimetres.
    fn svg_squares(&self, cols: usize, rows: usize, square: f64) -> String {
        let mm = |v: f64| v * 1e3;
        let mut svg = "<g shape-rendering=\"crispEdges\" fill=\"black\">\n".to_string();
        for j in 0..=rows {
            for i in 0..=cols {
                if (i + j) % 2 == 0 {
                    svg += &format!(
                        "<rect x=\"{:.4}\" y=\"{:.4}\" width=\"{:.4}\" height=\"{:.4}\"/>\n",
                        mm((i + 1) as f64 * square),
                        mm((j + 1) as f64 * square),
                        mm(square),
                        mm(square)
                    );
                }
            }
        }
        svg += "</g>\n";
        svg
    }

    /// Writes the page to `path` in the format its extension names (`.svg`
    /// for chessboards, `.pdf`, `.png`; `dpi` for the raster ones).
    ///
    /// # Errors
    /// On an unknown extension or a failed write.
    pub fn save_page(&self, path: &std::path::Path, dpi: f64) -> Result<()> {
        save_printable(self, path, dpi)
    }

    /// The board with its squares (and markers) shrunk so that its page fits
    /// `paper`, the square rounded down to a tenth of a millimetre; the board
    /// itself when it fits already.
    ///
    /// # Errors
    /// When even a 2 mm square would not fit.
    pub fn shrunk_to_fit(&self, paper: &Paper) -> Result<Board> {
        let (w, h) = self.page_m();
        if paper.fits(w, h) {
            return Ok(self.clone());
        }
        let square = ((self.square() * paper.fit_scale(w, h)) * 1e4).floor() / 1e4;
        if square < 0.002 {
            return Err(Error::InvalidParameter(format!(
                "board {}: its squares would be under 2 mm to fit {}",
                self.spec(),
                paper.describe_area()
            )));
        }
        let scale = square / self.square();
        Ok(match *self {
            Board::Chessboard { cols, rows, .. } => Board::Chessboard { cols, rows, square },
            Board::Charuco { cols, rows, marker, .. } => {
                Board::Charuco { cols, rows, square, marker: (marker * scale * 1e5).floor() / 1e5 }
            }
        })
    }
}

impl Printable for Board {
    fn page_m(&self) -> (f64, f64) {
        Board::page_m(self)
    }
    fn svg_elements(&self) -> Result<String> {
        let Board::Chessboard { cols, rows, square } = *self else {
            return Err(Error::InvalidParameter("a ChArUco board prints as PDF or PNG, not SVG".into()));
        };
        Ok(self.svg_squares(cols, rows, square))
    }
    fn pdf_content(&self, dpi: f64) -> Result<(String, Option<image::GrayImage>)> {
        let pt = |v: f64| v / 0.0254 * 72.0;
        let (pw, ph) = Board::page_m(self);
        Ok((image_pdf_content(pt(pw), pt(ph)), Some(self.page_image(dpi)?)))
    }
    fn raster(&self, dpi: f64) -> Result<image::GrayImage> {
        self.page_image(dpi)
    }
    fn spec(&self) -> String {
        format!("calibration board {} (calibrate --board {})", self.spec(), self.spec())
    }
}
