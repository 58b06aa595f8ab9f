//! What `read` tells the user as it goes (the progress bar) and at the end
//! (the summary, the warnings, the scores against a truth).

use super::open::SourceInfo;
use super::plan::ReadPlan;
use anyhow::{bail, Result};
use codewheel::analysis::compare::WheelScore;
use codewheel::fiducial::{Floor, PoseMethod};
use codewheel::pipeline::motion::Exposure;
use codewheel::pipeline::Pipeline;
use codewheel::read::{Progress, Summary};
use codewheel::readings::FrameReadings;
use codewheel::source::live::LiveReport;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// Robots named one by one in the warning of tags never seen.
const UNSEEN_LISTED: usize = 5;

/// The progress bar of a file's frames (hidden for live input and stdout),
/// and the tags seen in the run.
pub struct Bar {
    pub bar: ProgressBar,
    seen: std::collections::HashSet<i32>,
}

impl Bar {
    /// A bar of `len` frames, or a hidden one.
    pub fn new(len: Option<u64>) -> Self {
        let bar = match len {
            Some(n) => {
                let b = ProgressBar::new(n);
                b.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {per_sec}").unwrap_or(ProgressStyle::default_bar()));
                b
            }
            None => ProgressBar::hidden(),
        };
        Bar { bar, seen: Default::default() }
    }
}

impl Progress for Bar {
    fn frame(&mut self, readings: &FrameReadings) {
        self.seen.extend(readings.robots.iter().map(|r| r.tag_id));
        self.bar.inc(1);
    }
    fn warn(&mut self, message: &str) {
        self.bar.suspend(|| eprintln!("warning: {message}"));
    }
}

/// Prints the summary of a finished run, its warnings and, with a truth,
/// the scores (of `collected`, the run's readings); an error when the run
/// was interrupted or read nothing.
pub fn report(
    plan: &ReadPlan<'_>,
    pipe: &Pipeline,
    info: &SourceInfo,
    summary: &Summary,
    progress: &Bar,
    collected: &[FrameReadings],
) -> Result<()> {
    let a = plan.args;
    for note in &summary.notes {
        eprintln!("{note}");
    }
    if a.mcap.is_some() {
        eprintln!("MCAP {}", info.timebase.describe());
    }
    eprintln!(
        "{} frames in {:.2} s ({:.1} frames/s): wheels ok {}, low confidence {}, not visible {}; {} frames skipped",
        summary.frames,
        summary.elapsed.as_secs_f64(),
        summary.frames_per_second(),
        summary.ok,
        summary.low_confidence,
        summary.not_visible,
        summary.skipped
    );
    eprintln!(
        "reader {}, pose {}{}{}, camera response {}",
        plan.reader_name,
        pipe.config().pose,
        floor_note(pipe),
        exposure_note(pipe),
        pipe.camera().response.name()
    );
    if summary.looked_back > 0 {
        let s = if summary.looked_back == 1 { "" } else { "s" };
        eprintln!("{} robot-frame{s} added by following robots back from where they were found again (--lookback)", summary.looked_back);
    }
    if let Some(counts) = &info.live_counts {
        for line in live_summary(&counts.report(), summary) {
            eprintln!("{line}");
        }
    }
    if !plan.live {
        let notes = [summary.missing_note(), summary.damaged_note(), summary.short_stream_note(info.stated_frames, a.max_frames)];
        for note in notes.into_iter().flatten() {
            eprintln!("warning: {note}");
        }
    }
    let unseen: Vec<_> =
        pipe.rig().robots.iter().filter(|r| summary.frames > summary.skipped && !progress.seen.contains(&r.tag_id)).collect();
    for r in unseen.iter().take(UNSEEN_LISTED) {
        eprintln!(
            "warning: robot {:?}: its tag {} was not seen in any of the {} frames (is the tag id in the rig right, is the tag in view?)",
            r.name, r.tag_id, summary.frames
        );
    }
    if unseen.len() > UNSEEN_LISTED {
        eprintln!("warning: and {} more robots whose tags were not seen", unseen.len() - UNSEEN_LISTED);
    }
    if let Some(sig) = summary.interrupted {
        return Err(crate::cli::Interrupted(sig).into());
    }
    if summary.frames == 0 {
        bail!("{}: no frames", plan.input_spec);
    }
    if summary.skipped == summary.frames {
        bail!("{}: no frame could be read", plan.input_spec);
    }
    if let Some((path, truth)) = &plan.truth {
        // Every truth frame the run was asked to read (--max-frames stops
        // early): a frame skipped or missing counts as not read, as in
        // `codewheel compare`.
        let stopped = a.max_frames.is_some_and(|m| summary.frames >= m);
        let asked = if stopped { summary.last_frame.unwrap_or(0) } else { u64::MAX };
        let truth: Vec<FrameReadings> = truth.iter().filter(|f| f.frame <= asked).cloned().collect();
        let scores = crate::cli::compare::score(path, &truth, collected, |r, w| pipe.rig().bits_of(r, w), 1.0)?;
        print_scores(&scores, path);
    }
    Ok(())
}

/// The floor of the summary's reader line.
fn floor_note(pipe: &Pipeline) -> String {
    match (pipe.config().pose, pipe.floor_prior()) {
        (PoseMethod::Floor, Some(f)) => {
            let n = f.normal;
            let how = if matches!(pipe.config().floor, Floor::Auto) { "estimated" } else { "given" };
            format!(", floor {how} ({:.3}, {:.3}, {:.3})", n.x, n.y, n.z)
        }
        (PoseMethod::Floor, None) => ", floor not found (too few confident poses, or they disagree)".into(),
        _ => String::new(),
    }
}

/// The exposure of the summary's reader line.
fn exposure_note(pipe: &Pipeline) -> String {
    match (pipe.config().reader.motion, pipe.config().exposure, pipe.exposure_s()) {
        (false, _, _) => String::new(),
        (true, Exposure::Given(_), Some(e)) => format!(", exposure {:.1} ms (given)", e * 1000.0),
        (true, _, Some(e)) => format!(", exposure {:.1} ms (found)", e * 1000.0),
        (true, _, None) => ", exposure not found (the wheels moved too little to tell)".into(),
    }
}

/// The live part of the summary: frames taken and dropped, the latency,
/// each loss of the source and why it ended.
fn live_summary(report: &LiveReport, summary: &Summary) -> Vec<String> {
    let seconds = summary.elapsed.as_secs_f64();
    let mut out = vec![format!(
        "live: {} frames taken from the source, {} read, {} dropped while the pipeline was busy ({:.1} a second, at most {} in one second)",
        report.taken,
        summary.frames,
        report.dropped,
        report.dropped_rate(seconds),
        report.max_dropped_in_a_second()
    )];
    if report.before_start > 0 {
        out.push(format!(
            "live: {} frames came before the first was asked for (the run starting), not counted as dropped",
            report.before_start
        ));
    }
    if let Some(l) = summary.latency.describe() {
        out.push(format!("latency from capture to readings line: {l} ({} frames)", summary.latency.count()));
    }
    for g in &report.gaps {
        let after = g.after_frame.map_or("before its first frame".to_string(), |f| format!("after frame {f} at {:.2} s", g.after_s));
        let resumed = match g.resumed_s {
            Some(t) => format!("frames again at {t:.2} s ({:.2} s later, {} attempts)", t - g.after_s, g.attempts),
            None => "no frame after it".to_string(),
        };
        out.push(format!("gap: source lost {after} ({}); {resumed}", g.why));
    }
    if let Some(why) = &report.ended {
        if summary.interrupted.is_none() {
            out.push(format!("the source ended: {why}"));
        }
    }
    out
}

fn print_scores(scores: &[WheelScore], truth: &Path) {
    eprintln!("against {}:", truth.display());
    for s in scores {
        eprintln!(
            "  {:<16} {:>5} compared, {:>5} read, {:>6.2}% within one bit, median {:.3} bit ({:.2} deg), p95 {:.3} bit",
            s.name,
            s.compared,
            s.read,
            100.0 * s.fraction_correct,
            s.median_error_bits,
            s.median_error_deg,
            s.p95_error_bits
        );
    }
}
