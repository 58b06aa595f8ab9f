//! `codewheel compare`: readings scored against a truth.

use super::numbers::{number, TOLERANCE_BITS};
use super::paths::same_file;
use anyhow::{bail, Result};
use clap::Args;
use codewheel::analysis::compare::{compare, WheelScore};
use codewheel::output::read_json_lines_cut;
use codewheel::readings::{FrameReadings, WheelStatus};
use codewheel::rig::Rig;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Truth (the simulator's truth.jsonl).
    truth: PathBuf,
    /// Readings (codewheel read's output).
    readings: PathBuf,
    /// Rig, for each wheel's K (default: K = 170 for every wheel).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Tolerance in bits (1 = the paper's +-2 pi / K).
    #[arg(long, default_value_t = 1.0, value_parser = number(TOLERANCE_BITS))]
    tolerance_bits: f64,
    /// Print the scores as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: CompareArgs) -> Result<()> {
    if same_file(&a.truth, &a.readings) {
        bail!("{} is given as both the truth and the readings: it would score itself", a.truth.display());
    }
    let truth = load_truth(&a.truth)?;
    let readings = load_frames(&a.readings)?;
    let rig = a.rig.as_ref().map(Rig::load).transpose()?;
    let scores = score(&a.truth, &truth, &readings, |r, w| rig.as_ref().map_or(170, |rig| rig.bits_of(r, w)), a.tolerance_bits)?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&scores)?);
    } else {
        outln!("{:<16} {:>8} {:>8} {:>9} {:>12} {:>10}", "wheel", "compared", "read", "correct", "median bit", "p95 bit");
        for s in &scores {
            outln!(
                "{:<16} {:>8} {:>8} {:>8.2}% {:>12.3} {:>10.3}",
                s.name,
                s.compared,
                s.read,
                100.0 * s.fraction_correct,
                s.median_error_bits,
                s.p95_error_bits
            );
        }
    }
    Ok(())
}

/// A truth file as `compare` and `read --truth` take it ([`load_frames`]),
/// refused when it holds no frame or marks no wheel `ok` in any.
pub(super) fn load_truth(path: &Path) -> Result<Vec<FrameReadings>> {
    let truth = load_frames(path)?;
    if truth.is_empty() {
        bail!("{}: the truth holds no frames: nothing to compare with", path.display());
    }
    refuse_nothing_to_score(path, &truth)?;
    Ok(truth)
}

fn refuse_nothing_to_score(path: &Path, truth: &[FrameReadings]) -> Result<()> {
    if !truth.iter().flat_map(|f| &f.robots).flat_map(|r| &r.wheels).any(|w| w.status == WheelStatus::Ok) {
        bail!("{}: the truth marks no wheel ok in any of its {} frames: nothing to score", path.display(), truth.len());
    }
    Ok(())
}

/// `readings` scored against `truth` (read from `path`, by [`load_truth`]),
/// the one scoring of `compare` and `read --truth`; `bits_of(robot, wheel)`
/// gives each wheel's `K`. Refused when no frame of `truth` marks a wheel
/// `ok` (a fraction of nothing).
pub(super) fn score(
    path: &Path,
    truth: &[FrameReadings],
    readings: &[FrameReadings],
    bits_of: impl Fn(&str, &str) -> usize,
    tolerance_bits: f64,
) -> Result<Vec<WheelScore>> {
    refuse_nothing_to_score(path, truth)?;
    Ok(compare(truth, readings, bits_of, tolerance_bits))
}

/// A readings or truth file for `compare` and `report`: a last line cut
/// short (a run stopped while writing it) is left out with a warning, and
/// a frame that appears more than once (a run appended twice, two runs in
/// one file) is counted once, by its first line, with a warning.
pub(super) fn load_frames(path: &Path) -> Result<Vec<FrameReadings>> {
    let lines = read_json_lines_cut(path)?;
    if let Some(n) = lines.cut_line {
        eprintln!("warning: {}: line {n}, the last, is cut short (a run stopped while writing it?) and left out", path.display());
    }
    let total = lines.frames.len();
    let mut seen = HashSet::new();
    let frames: Vec<FrameReadings> = lines.frames.into_iter().filter(|f| seen.insert(f.frame)).collect();
    if frames.len() < total {
        eprintln!(
            "warning: {}: {} lines repeat a frame of an earlier line (the same run twice in one file?); each frame is counted once, by its first line",
            path.display(),
            total - frames.len()
        );
    }
    Ok(frames)
}
