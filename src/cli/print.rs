//! `codewheel print`: true-scale tread strips, tags and calibration boards.

use anyhow::{bail, Result};
use clap::Args;
use codewheel::artwork::{Artwork, ArtworkConfig, DEFAULT_DPI, DEFAULT_MARGIN_M};
use codewheel::codebook::Codebook;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PrintArgs {
    /// Codebook file (a tread strip; needs --radius and --width).
    #[arg(long, required_unless_present_any = ["board", "tag"], conflicts_with_all = ["board", "tag"])]
    codebook: Option<PathBuf>,
    /// An AprilTag instead: the tag36h11 id (0-586), drawn from AprilTag's own
    /// image with its white ring; needs --size. The margin gives the id, the
    /// size and the tag frame (origin at the centre, x right, y up) that rig
    /// files are written in.
    #[arg(long, conflicts_with = "board", requires = "size")]
    tag: Option<i32>,
    /// The tag's size in metres: the edge of its outer black square (a rig's `tag_size`).
    #[arg(long, requires = "tag")]
    size: Option<f64>,
    /// A calibration board instead: chessboard:COLSxROWS:SQUARE_M (inner
    /// corners) or charuco:COLSxROWS:SQUARE_M:MARKER_M, at true scale with a
    /// white border of one square.
    #[arg(long)]
    board: Option<String>,
    /// Wheel radius in metres.
    #[arg(long, required_unless_present_any = ["board", "tag"])]
    radius: Option<f64>,
    /// Tread width in metres.
    #[arg(long, required_unless_present_any = ["board", "tag"])]
    width: Option<f64>,
    /// Margin around the strip in metres (marks and caption live there).
    #[arg(long, default_value_t = DEFAULT_MARGIN_M)]
    margin: f64,
    /// Leave out the seam and crop marks.
    #[arg(long)]
    no_marks: bool,
    /// Resolution of PNG output.
    #[arg(long, default_value_t = DEFAULT_DPI)]
    dpi: f64,
    /// Output files; the extension picks the format (.svg, .pdf, .png). Repeatable.
    #[arg(long, required = true)]
    out: Vec<PathBuf>,
}

pub fn run(a: PrintArgs) -> Result<()> {
    let outputs: Vec<&std::path::Path> = a.out.iter().map(PathBuf::as_path).collect();
    super::refuse_overwrite(&a.codebook.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &outputs)?;
    if let (Some(id), Some(size)) = (a.tag, a.size) {
        let art = codewheel::artwork::TagArtwork::new(id, size)?;
        let (w, h) = art.page_size_m();
        for out in &a.out {
            art.save(out, a.dpi)?;
            outln!(
                "wrote {} (tag {id}, {:.1} mm; page {:.1} x {:.1} mm; print at 100%, no fitting)",
                out.display(),
                size * 1e3,
                w * 1e3,
                h * 1e3
            );
        }
        return Ok(());
    }
    if let Some(spec) = &a.board {
        let board: codewheel::calibration::Board = spec.parse()?;
        for out in &a.out {
            board.save_page(out, a.dpi)?;
            let (w, h) = board.page_m();
            outln!("wrote {} ({:.0} x {:.0} mm; print at 100%, no fitting)", out.display(), w * 1e3, h * 1e3);
        }
        return Ok(());
    }
    let (Some(codebook), Some(radius), Some(width)) = (&a.codebook, a.radius, a.width) else {
        bail!("a tread strip needs --codebook, --radius and --width")
    };
    let book = Codebook::load(codebook)?;
    let config = ArtworkConfig { radius_m: radius, width_m: width, margin_m: a.margin, marks: !a.no_marks };
    let art = Artwork::new(&book, &config)?;
    for out in &a.out {
        art.save(out, a.dpi)?;
        outln!("wrote {}", out.display());
    }
    Ok(())
}
