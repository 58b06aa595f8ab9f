//! `codewheel report`: a self-contained HTML page of a readings file.

use super::compare::load_frames;
use super::paths::same_file;
use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::rig::Rig;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Readings (codewheel read's output, JSON Lines).
    readings: PathBuf,
    /// Truth to compare with (the simulator's truth.jsonl): adds the error histograms.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Rig, for each wheel's K (default: K = 170 for every wheel).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// The HTML page to write (self-contained: charts inline as SVG).
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: ReportArgs) -> Result<()> {
    let inputs: Vec<&std::path::Path> =
        [Some(&a.readings), a.truth.as_ref(), a.rig.as_ref()].into_iter().flatten().map(PathBuf::as_path).collect();
    super::refuse_overwrite(&inputs, &[&a.out])?;
    if let Some(t) = a.truth.as_ref().filter(|t| same_file(t, &a.readings)) {
        bail!("{} is given as both the readings and the truth: it would score itself", t.display());
    }
    let readings = load_frames(&a.readings)?;
    if readings.is_empty() {
        bail!("{}: no readings lines", a.readings.display());
    }
    let truth = a.truth.as_deref().map(load_frames).transpose()?;
    let rig = a.rig.as_ref().map(Rig::load).transpose()?;
    let title = format!("codewheel report: {}", a.readings.display());
    let page =
        codewheel::analysis::report::html(&title, &readings, truth.as_deref(), |r, w| rig.as_ref().map_or(170, |rig| rig.bits_of(r, w)))?;
    std::fs::write(&a.out, page).with_context(|| format!("cannot write {}", a.out.display()))?;
    outln!("wrote {}", a.out.display());
    Ok(())
}
