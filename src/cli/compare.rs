//! `codewheel compare`: readings scored against a truth.

use super::read::wheel_bits;
use anyhow::{bail, Result};
use clap::Args;
use codewheel::analysis::compare::compare;
use codewheel::output::read_json_lines;
use codewheel::rig::Rig;
use std::path::PathBuf;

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
    #[arg(long, default_value_t = 1.0)]
    tolerance_bits: f64,
    /// Print the scores as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: CompareArgs) -> Result<()> {
    if !(a.tolerance_bits >= 0.0 && a.tolerance_bits.is_finite()) {
        bail!("--tolerance-bits {} must be a finite number of bits >= 0", a.tolerance_bits);
    }
    let truth = read_json_lines(&a.truth)?;
    let readings = read_json_lines(&a.readings)?;
    let rig = a.rig.as_ref().map(Rig::load).transpose()?;
    let scores = compare(&truth, &readings, |r, w| rig.as_ref().map_or(170, |rig| wheel_bits(rig, r, w)), a.tolerance_bits);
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
