//! `codewheel print`: true-scale tread strips, tags and calibration boards.

use super::numbers::{number, DPI, MARGIN_M};
use anyhow::{bail, Result};
use clap::Args;
use codewheel::artwork::{Artwork, ArtworkConfig, Layout, Paper, Printable, DEFAULT_DPI, DEFAULT_MARGIN_M};
use codewheel::codebook::Codebook;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PrintArgs {
    /// Codebook file (a tread strip; needs --radius and --width).
    #[arg(long, required_unless_present_any = ["board", "tag", "world"], conflicts_with_all = ["board", "tag", "world"])]
    codebook: Option<PathBuf>,
    /// Every floor tag of a world file (codewheel-world/1) instead, each at
    /// its size on a page of its own that says where it goes (its centre in
    /// the world, and which way its printed top points). Each output NAME.EXT
    /// becomes NAME-tagID.EXT.
    #[arg(long, conflicts_with_all = ["board", "tag"])]
    world: Option<PathBuf>,
    /// An AprilTag instead: the tag36h11 id (0-586), drawn from AprilTag's own
    /// image with its white ring; needs --size. The margin gives the id, the
    /// size and the tag frame (origin at the centre, x right, y up) that rig
    /// files are written in.
    #[arg(long, conflicts_with = "board", requires = "size")]
    tag: Option<i32>,
    /// The tag's size in metres: the edge of its outer black square (a rig's `tag_size`).
    #[arg(long, requires = "tag", value_parser = number(codewheel::rig::TAG_SIZE_M))]
    size: Option<f64>,
    /// A calibration board instead: chessboard:COLSxROWS:SQUARE_M (inner
    /// corners) or charuco:COLSxROWS:SQUARE_M:MARKER_M, at true scale with a
    /// white border of one square.
    #[arg(long)]
    board: Option<String>,
    /// Wheel radius in metres.
    #[arg(long, required_unless_present_any = ["board", "tag", "world"], value_parser = number(codewheel::rig::RADIUS_M))]
    radius: Option<f64>,
    /// Tread width in metres.
    #[arg(long, required_unless_present_any = ["board", "tag", "world"], value_parser = number(codewheel::rig::WIDTH_M))]
    width: Option<f64>,
    /// Margin around the strip in metres (marks and caption live there).
    #[arg(long, default_value_t = DEFAULT_MARGIN_M, value_parser = number(MARGIN_M))]
    margin: f64,
    /// Leave out the seam and crop marks.
    #[arg(long)]
    no_marks: bool,
    /// Resolution of PNG output.
    #[arg(long, default_value_t = DEFAULT_DPI, value_parser = number(DPI))]
    dpi: f64,
    /// Print on sheets of this paper: a3, a4, a5, letter, legal, tabloid or
    /// WIDTHxHEIGHT in mm. A page that fits is centred on one sheet; a tread
    /// strip longer than the sheet is cut into overlapping pieces with
    /// numbered joint marks; a tag or board that does not fit is refused.
    /// Every sheet has a 100 mm scale bar and the spec. PDF writes one file
    /// of all sheets; SVG and PNG a file a sheet (NAME-1.svg, ...). Without
    /// it, the page is the artwork's own size (for roll printers and plotters).
    #[arg(long)]
    paper: Option<Paper>,
    /// With --paper: shrink a board's squares (to a tenth of a millimetre)
    /// until it fits; the new square size is printed and written on the sheet.
    #[arg(long, requires = "paper", requires = "board")]
    shrink: bool,
    /// Output files; the extension picks the format (.svg, .pdf, .png). Repeatable.
    #[arg(long, required = true)]
    out: Vec<PathBuf>,
}

/// The papers a bare page is checked against, so that the user hears when
/// it will not print on an office printer.
const OFFICE_PAPERS: [&str; 2] = ["a4", "letter"];

/// Writes `art` to every output, on `paper` when given (else at the
/// artwork's own size), and says what was written and at what size;
/// `misfit_hint` follows the error of a page that does not fit the paper.
fn write_all(art: &dyn Printable, paper: Option<&Paper>, outs: &[PathBuf], dpi: f64, misfit_hint: &str) -> Result<()> {
    let (w, h) = art.page_m();
    let Some(paper) = paper else {
        for out in outs {
            codewheel::artwork::save_printable(art, out, dpi)?;
            outln!("wrote {} ({}; page {:.1} x {:.1} mm; print at 100%, no fitting)", out.display(), art.spec(), w * 1e3, h * 1e3);
        }
        let misfits: Vec<Paper> = OFFICE_PAPERS.iter().filter_map(|p| p.parse::<Paper>().ok()).filter(|p| !p.fits(w, h)).collect();
        if !misfits.is_empty() {
            let names: Vec<&str> = misfits.iter().map(|p| p.name.as_str()).collect();
            outln!(
                "note: the page does not fit the printable area of {}: use --paper {} to print it on such sheets",
                names.join(" or "),
                OFFICE_PAPERS.join("|")
            );
        }
        return Ok(());
    };
    let layout = Layout::new(art, paper).map_err(|e| anyhow::anyhow!("{e}{misfit_hint}"))?;
    for out in outs {
        let files = layout.save(out, dpi)?;
        let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
        outln!(
            "wrote {} ({} sheet{} of {}, {} piece{}; print at 100%, no fitting, and check the 100 mm scale bar)",
            names.join(", "),
            layout.sheets.len(),
            if layout.sheets.len() == 1 { "" } else { "s" },
            paper.name,
            layout.pieces,
            if layout.pieces == 1 { "" } else { "s" }
        );
    }
    Ok(())
}

pub fn run(a: PrintArgs) -> Result<()> {
    let outputs: Vec<&std::path::Path> = a.out.iter().map(PathBuf::as_path).collect();
    let inputs: Vec<&std::path::Path> = a.codebook.iter().chain(&a.world).map(PathBuf::as_path).collect();
    super::refuse_overwrite(&inputs, &outputs)?;
    let paper = a.paper.as_ref();
    if let Some(path) = &a.world {
        return print_world(path, &a);
    }
    if let (Some(id), Some(size)) = (a.tag, a.size) {
        let art = codewheel::artwork::TagArtwork::new(id, size)?;
        return write_all(&art, paper, &a.out, a.dpi, "");
    }
    if let Some(spec) = &a.board {
        let mut board: codewheel::calibration::Board = spec.parse()?;
        if let (true, Some(paper)) = (a.shrink, paper) {
            let shrunk = board.shrunk_to_fit(paper)?;
            if shrunk != board {
                outln!(
                    "shrunk the squares from {:.1} mm to {:.1} mm to fit {}: calibrate with --board {}",
                    board.square() * 1e3,
                    shrunk.square() * 1e3,
                    paper.name,
                    shrunk.spec()
                );
                board = shrunk;
            }
        }
        return write_all(&board, paper, &a.out, a.dpi, "; --shrink shrinks the squares to fit");
    }
    let (Some(codebook), Some(radius), Some(width)) = (&a.codebook, a.radius, a.width) else {
        bail!("a tread strip needs --codebook, --radius and --width")
    };
    let book = Codebook::load(codebook)?;
    let config = ArtworkConfig { radius_m: radius, width_m: width, margin_m: a.margin, marks: !a.no_marks };
    let art = Artwork::new(&book, &config)?;
    write_all(&art, paper, &a.out, a.dpi, "")
}

/// Each output's file for floor tag `id`: `NAME-tagID.EXT`.
fn tag_path(out: &std::path::Path, id: i32) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = out.extension().map(|s| format!(".{}", s.to_string_lossy())).unwrap_or_default();
    out.with_file_name(format!("{stem}-tag{id}{ext}"))
}

/// `print --world`: a page for every floor tag, saying where it goes.
fn print_world(path: &std::path::Path, a: &PrintArgs) -> Result<()> {
    let world = codewheel::world::World::load(path)?;
    let outs: Vec<Vec<PathBuf>> = world.tags.keys().map(|id| a.out.iter().map(|o| tag_path(o, *id)).collect()).collect();
    let all: Vec<&std::path::Path> = outs.iter().flatten().map(PathBuf::as_path).collect();
    super::refuse_overwrite(&[path], &all)?;
    for (tag, outs) in world.tags.values().zip(&outs) {
        let c = tag.centre();
        // Where the printed top (the tag's +y) points, as a heading in the floor's plane.
        let up = tag.world_from_tag.apply_vector(&nalgebra::Vector3::y());
        let heading = up.y.atan2(up.x).to_degrees() - 90.0;
        let face = tag.world_from_tag.apply_vector(&nalgebra::Vector3::z());
        let lying = if face.z > 0.99 { "face up" } else { "tilted: see the world file's rotation" };
        let note = format!(
            "floor tag: centre at x {:.3}, y {:.3}, z {:.3} m (world); printed top towards +y turned {:.1} deg about z; {lying}",
            c.x,
            c.y,
            c.z,
            if heading.abs() < 0.05 { 0.0 } else { heading }
        );
        let art = codewheel::artwork::TagArtwork::new(tag.id, tag.size)?.with_note(&note);
        write_all(&art, a.paper.as_ref(), outs, a.dpi, "")?;
    }
    Ok(())
}
