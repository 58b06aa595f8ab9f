//! A self-contained HTML report of a readings file: per wheel, the
//! unwrapped angle over time, the confidence over time, the status counts,
//! the frames where unwrapping may have aliased, and against a truth file
//! the error histogram. Charts are inline SVG from [`crate::analysis::plot`]; the page
//! needs nothing from the network.

use crate::analysis::compare::{wheel_errors, FrameError};
use crate::analysis::plot::{self, Chart, Series};
use crate::error::Result;
use crate::output::unwrap::series;
use crate::readings::{FrameReadings, WheelKey, WheelStatus};
use std::collections::HashMap;

/// Width of a histogram bin, bits.
const BIN_BITS: f64 = 0.1;
/// Errors beyond this many bits go into the histogram's outer bins.
const HIST_RANGE_BITS: f64 = 3.0;

/// `s` with the characters HTML gives meaning to escaped.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi - lo < 1e-9 {
        (lo - 0.5, hi + 0.5)
    } else {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

/// The report of `frames` (titled `title`), with `truth` when given;
/// `bits_of(robot, wheel)` gives each wheel's `K` for errors in bits.
///
/// # Errors
/// When a chart cannot be drawn.
pub fn html(
    title: &str,
    frames: &[FrameReadings],
    truth: Option<&[FrameReadings]>,
    bits_of: impl Fn(&str, &str) -> usize,
) -> Result<String> {
    let all = series(frames);
    // Against the truth: the same scoring as `codewheel compare`.
    let errors_of: HashMap<WheelKey, Vec<FrameError>> =
        truth.map(|t| wheel_errors(t, frames, &bits_of)).unwrap_or_default().into_iter().collect();
    let skipped = frames.iter().filter(|f| f.error.is_some()).count();
    let (t0, t1) = range(frames.iter().map(|f| f.time_s));
    let mut body = format!(
        "<h1>{}</h1>\n<p>{} frames ({:.2} s to {:.2} s), {} skipped with an error, {} wheels.{}</p>\n<ul>\n",
        escape(title),
        frames.len(),
        frames.first().map_or(0.0, |f| f.time_s),
        frames.last().map_or(0.0, |f| f.time_s),
        skipped,
        all.len(),
        if truth.is_some() { " Compared with a truth file: a reading is correct within one bit (2 pi / K)." } else { "" }
    );
    for key in all.keys() {
        body += &format!("<li><a href=\"#{0}\">{0}</a></li>\n", escape(&key.to_string()));
    }
    body += "</ul>\n";
    for (key, points) in &all {
        let count = |s: WheelStatus| points.iter().filter(|p| p.status == s).count();
        let aliased: Vec<u64> = points.iter().filter(|p| p.reading.is_some_and(|(_, u)| u.maybe_aliased)).map(|p| p.frame).collect();
        body += &format!("<section id=\"{0}\">\n<h2>{0}</h2>\n", escape(&key.to_string()));
        body += &format!(
            "<table><tr><th>frames with the robot</th><th>ok</th><th>low confidence</th><th>not visible</th><th>turns (last - first)</th><th>steps that may have aliased</th></tr>\n<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr></table>\n",
            points.len(),
            count(WheelStatus::Ok),
            count(WheelStatus::LowConfidence),
            count(WheelStatus::NotVisible),
            {
                let read: Vec<f64> = points.iter().filter_map(|p| p.reading.map(|(_, u)| u.position)).collect();
                read.last().zip(read.first()).map_or("none read".to_string(), |(l, f)| format!("{:.3}", (l - f) / std::f64::consts::TAU))
            },
            if aliased.is_empty() { "none".to_string() } else { format!("{} (frames {})", aliased.len(), aliased.iter().take(20).map(|f| f.to_string()).collect::<Vec<_>>().join(", ")) }
        );
        let angle: Vec<(f64, f64)> = points.iter().filter_map(|p| p.reading.map(|(_, u)| (p.time_s, u.position))).collect();
        let chart = Chart {
            title: format!("{key}: angle, unwrapped"),
            x_label: "time (s)".into(),
            y_label: "angle (rad)".into(),
            x_range: (t0, t1),
            y_range: range(angle.iter().map(|p| p.1)),
            series: vec![Series { label: "reading".into(), points: angle, colour: 0, dashed: false }],
        };
        body += &plot::svg(&chart)?;
        let conf: Vec<(f64, f64)> = points.iter().map(|p| (p.time_s, p.confidence)).collect();
        let chart = Chart {
            title: format!("{key}: confidence"),
            x_label: "time (s)".into(),
            y_label: "confidence".into(),
            x_range: (t0, t1),
            y_range: (0.0, 1.0),
            series: vec![Series { label: "confidence".into(), points: conf, colour: 1, dashed: false }],
        };
        body += &plot::svg(&chart)?;
        if truth.is_some() {
            let errors: Vec<Option<f64>> = errors_of.get(key).map(|v| v.iter().map(|e| e.bits).collect()).unwrap_or_default();
            let read: Vec<f64> = errors.iter().flatten().copied().collect();
            let correct = read.iter().filter(|e| e.abs() <= 1.0).count();
            let mut sorted: Vec<f64> = read.iter().map(|e| e.abs()).collect();
            sorted.sort_by(f64::total_cmp);
            body += &format!(
                "<p>Against truth: {} frames compared, {} read, {} within one bit ({:.2}%), median |error| {:.3} bit.</p>\n",
                errors.len(),
                read.len(),
                correct,
                100.0 * correct as f64 / errors.len().max(1) as f64,
                crate::analysis::compare::percentile(&sorted, 0.5)
            );
            let bins = (2.0 * HIST_RANGE_BITS / BIN_BITS).round() as usize;
            let mut hist = vec![0usize; bins];
            for e in &read {
                let i = ((e.clamp(-HIST_RANGE_BITS, HIST_RANGE_BITS - 1e-9) + HIST_RANGE_BITS) / BIN_BITS).floor() as usize;
                hist[i.min(bins - 1)] += 1;
            }
            // A step outline of the histogram.
            let mut steps = Vec::new();
            for (i, &c) in hist.iter().enumerate() {
                let x = -HIST_RANGE_BITS + i as f64 * BIN_BITS;
                steps.push((x, c as f64));
                steps.push((x + BIN_BITS, c as f64));
            }
            let top = hist.iter().copied().max().unwrap_or(1).max(1) as f64;
            let chart = Chart {
                title: format!("{key}: error against truth (outer bins hold everything beyond +-{HIST_RANGE_BITS} bits)"),
                x_label: "error (bits)".into(),
                y_label: "frames".into(),
                x_range: (-HIST_RANGE_BITS, HIST_RANGE_BITS),
                y_range: (0.0, top * 1.1),
                series: vec![Series { label: format!("{BIN_BITS}-bit bins"), points: steps, colour: 2, dashed: false }],
            };
            body += &plot::svg(&chart)?;
        }
        body += "</section>\n";
    }
    Ok(page(title, &body))
}

/// A self-contained HTML page titled `title` around `body` (the style of
/// every report).
pub fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\n<style>body{{font-family:sans-serif;max-width:960px;margin:auto}}table{{border-collapse:collapse;margin:8px 0}}td,th{{border:1px solid #aaa;padding:2px 8px}}svg{{display:block;margin:8px 0}}</style>\n</head><body>\n{body}</body></html>\n",
        escape(title)
    )
}
