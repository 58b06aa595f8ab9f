//! Where each reader keeps up with motion (issue 20): video-mode sweeps
//! over the robot's speed and the camera's exposure, the frames rendered
//! with motion blur (every pixel's samples spread over the exposure, the
//! robot driving and its wheels rolling during it), every reader on the
//! same frames. The map marks the speeds and exposures at which a reader is
//! within one bit on at least [`BREAKDOWN_FRACTION`] of the wheels; its
//! area is the number of such grid points.

use super::evaluate::{self, Cell, EvalConfig, Mode, BREAKDOWN_FRACTION, VIDEO_FPS};
use crate::error::{Error, Result};
use std::fmt::Write;

/// One reader (encoder, level) at one speed and exposure.
#[derive(Clone, Debug, PartialEq)]
pub struct MapCell {
    /// Robot speed, m/s.
    pub speed_m_s: f64,
    /// Exposure, milliseconds.
    pub exposure_ms: f64,
    /// The result there.
    pub cell: Cell,
}

/// Most grid points one map takes.
pub const MAX_POINTS: usize = 400;

/// Runs the video-mode evaluation `config` at every speed (m/s) and
/// exposure (ms); `progress` is called once per finished trial.
///
/// # Errors
/// When the grid is empty or too large, a speed or exposure is out of
/// range, or a run fails.
pub fn run(config: &EvalConfig, speeds: &[f64], exposures_ms: &[f64], progress: &(dyn Fn() + Sync)) -> Result<Vec<MapCell>> {
    if config.mode != Mode::Video {
        return Err(Error::InvalidParameter("a speed x exposure map needs video mode".into()));
    }
    if speeds.is_empty() || exposures_ms.is_empty() || speeds.len() * exposures_ms.len() > MAX_POINTS {
        return Err(Error::InvalidParameter(format!(
            "a map needs 1 to {MAX_POINTS} points (got {} speeds x {} exposures)",
            speeds.len(),
            exposures_ms.len()
        )));
    }
    let mut out = Vec::new();
    for &speed in speeds {
        for &ms in exposures_ms {
            let c = EvalConfig { speed_m_s: speed, exposure_s: ms / 1000.0, ..config.clone() };
            for cell in evaluate::run(&c, progress)? {
                out.push(MapCell { speed_m_s: speed, exposure_ms: ms, cell });
            }
        }
    }
    Ok(out)
}

/// The grid points (speed, exposure) at which `reader` reads `encoder` at
/// noise `level` within one bit on at least [`BREAKDOWN_FRACTION`] of the wheels.
pub fn area(cells: &[MapCell], encoder: &str, level: f64, reader: &str) -> usize {
    cells
        .iter()
        .filter(|m| m.cell.encoder == encoder && m.cell.noise == level && m.cell.reader == reader)
        .filter(|m| m.cell.fraction() >= BREAKDOWN_FRACTION)
        .count()
}

fn axes(cells: &[MapCell]) -> (Vec<f64>, Vec<f64>) {
    let mut speeds: Vec<f64> = cells.iter().map(|m| m.speed_m_s).collect();
    let mut exposures: Vec<f64> = cells.iter().map(|m| m.exposure_ms).collect();
    for v in [&mut speeds, &mut exposures] {
        v.sort_by(f64::total_cmp);
        v.dedup();
    }
    (speeds, exposures)
}

fn find<'a>(cells: &'a [MapCell], e: &str, l: f64, r: &str, speed: f64, ms: f64) -> Option<&'a MapCell> {
    cells.iter().find(|m| m.cell.encoder == e && m.cell.noise == l && m.cell.reader == r && m.speed_m_s == speed && m.exposure_ms == ms)
}

/// `motion.csv`: a row per reader, encoder, level, speed and exposure.
pub fn to_csv(cells: &[MapCell]) -> String {
    let mut s = String::from("encoder,reader,noise,speed_m_s,exposure_ms,trials,read,correct,fraction,ok,ok_correct,ok_precision\n");
    for m in cells {
        let c = &m.cell;
        let _ = writeln!(
            s,
            "{},{},{:.3},{:.3},{:.2},{},{},{},{:.4},{},{},{:.4}",
            c.encoder,
            c.reader,
            c.noise,
            m.speed_m_s,
            m.exposure_ms,
            c.trials,
            c.read,
            c.correct,
            c.fraction(),
            c.ok,
            c.ok_correct,
            c.ok_precision()
        );
    }
    s
}

/// `motion.md`: per encoder and level, a grid per reader (rows speeds,
/// columns exposures; percent within one bit, bold at 95% and over) and
/// the area of each reader against the first.
pub fn to_markdown(cells: &[MapCell]) -> String {
    let (speeds, exposures) = axes(cells);
    let mut s = String::new();
    let keys = evaluate::distinct(&cells.iter().map(|m| m.cell.clone()).collect::<Vec<_>>(), |c| (c.encoder.clone(), c.noise));
    let readers = evaluate::distinct(&cells.iter().map(|m| m.cell.clone()).collect::<Vec<_>>(), |c| c.reader.clone());
    for (e, l) in keys {
        let _ = writeln!(s, "## {e}, noise {l:.2}\n");
        for r in &readers {
            let _ = writeln!(s, "`{r}`: within one bit (%), `ok` precision (%) in brackets; bold where at least 95% are within one bit\n");
            s += "| m/s \\ ms |";
            for ms in &exposures {
                let _ = write!(s, " {ms:.1} |");
            }
            s += "\n|---|";
            s += &"---:|".repeat(exposures.len());
            s += "\n";
            for &speed in &speeds {
                let _ = write!(s, "| {speed:.2} |");
                for &ms in &exposures {
                    match find(cells, &e, l, r, speed, ms) {
                        Some(m) if m.cell.fraction() >= BREAKDOWN_FRACTION => {
                            let _ = write!(s, " **{:.1}** ({:.0}) |", 100.0 * m.cell.fraction(), 100.0 * m.cell.ok_precision());
                        }
                        Some(m) => {
                            let _ = write!(s, " {:.1} ({:.0}) |", 100.0 * m.cell.fraction(), 100.0 * m.cell.ok_precision());
                        }
                        None => s += " |",
                    }
                }
                s += "\n";
            }
            s += "\n";
        }
        let base = area(cells, &e, l, &readers[0]);
        s += "Area (grid points at 95% and over):";
        for r in &readers {
            let a = area(cells, &e, l, r);
            let _ = write!(s, " `{r}` {a}");
            if r != &readers[0] {
                if base > 0 {
                    let _ = write!(s, " ({:.2}x `{}`)", a as f64 / base as f64, readers[0]);
                } else {
                    let _ = write!(s, " (`{}` has none)", readers[0]);
                }
            }
            s += ";";
        }
        s.pop();
        s += ".\n\n";
    }
    s
}

/// `motion.svg`: per reader a panel of the grid of the first encoder and
/// level, each point coloured by its fraction within one bit (red 0% to
/// green 100%), outlined where it is at least 95%.
pub fn svg(cells: &[MapCell]) -> String {
    let (speeds, exposures) = axes(cells);
    let Some(first) = cells.first() else { return String::new() };
    let (e, l) = (first.cell.encoder.clone(), first.cell.noise);
    let readers = evaluate::distinct(&cells.iter().map(|m| m.cell.clone()).collect::<Vec<_>>(), |c| c.reader.clone());
    let (cw, ch, left, top, gap) = (44.0, 26.0, 60.0, 50.0, 40.0);
    let panel_w = cw * exposures.len() as f64;
    let width = left + (panel_w + gap) * readers.len() as f64;
    let height = top + ch * speeds.len() as f64 + 50.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" font-family=\"sans-serif\" font-size=\"11\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"18\" font-size=\"13\">Within one bit against speed (rows, m/s) and exposure (columns, ms): {e}, noise {l:.2}, {VIDEO_FPS} frames/s</text>\n"
    );
    for (i, r) in readers.iter().enumerate() {
        let x0 = left + i as f64 * (panel_w + gap);
        let _ = writeln!(s, "<text x=\"{x0}\" y=\"{:.0}\" font-size=\"12\">{r}: area {}</text>", top - 8.0, area(cells, &e, l, r));
        for (yi, &speed) in speeds.iter().enumerate() {
            let y = top + yi as f64 * ch;
            if i == 0 {
                let _ = writeln!(s, "<text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"end\">{speed:.2}</text>", left - 6.0, y + ch * 0.65);
            }
            for (xi, &ms) in exposures.iter().enumerate() {
                let x = x0 + xi as f64 * cw;
                let Some(m) = find(cells, &e, l, r, speed, ms) else { continue };
                let f = m.cell.fraction();
                let (red, green) = ((255.0 * (1.0 - f)).round(), (200.0 * f).round());
                let stroke = if f >= BREAKDOWN_FRACTION { "stroke=\"black\" stroke-width=\"2\"" } else { "stroke=\"white\"" };
                let _ = writeln!(
                    s,
                    "<rect x=\"{x:.0}\" y=\"{y:.0}\" width=\"{cw}\" height=\"{ch}\" fill=\"rgb({red},{green},60)\" {stroke}/>\
                     <text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"middle\" fill=\"white\">{:.0}</text>",
                    x + cw / 2.0,
                    y + ch * 0.65,
                    100.0 * f
                );
            }
        }
        for (xi, &ms) in exposures.iter().enumerate() {
            let _ = writeln!(
                s,
                "<text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"middle\">{ms:.0}</text>",
                x0 + xi as f64 * cw + cw / 2.0,
                top + ch * speeds.len() as f64 + 16.0
            );
        }
    }
    s += "</svg>\n";
    s
}
