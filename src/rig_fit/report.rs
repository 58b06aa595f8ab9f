//! What a fit did, for the terminal, `--json` and `--report fit.html`: each
//! wheel's accuracy on the recording with the rough rig and the fitted one
//! (the decoder's own confidence, and against a truth when there is one),
//! and a self-contained HTML page with the changes, their uncertainty and
//! the per-frame confidence and error before and after.

use super::{axle_error_deg, WheelFit, PARAMETERS};
use crate::analysis::compare::{compare, wheel_errors};
use crate::analysis::plot::{self, Chart, Series};
use crate::analysis::report::{escape, page};
use crate::error::Result;
use crate::readings::{FrameReadings, WheelKey, WheelStatus};
use crate::rig::Rig;

/// One wheel's readings of a recording, summed up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accuracy {
    /// Readings that are `ok`.
    pub ok: usize,
    /// Frames with the wheel's robot.
    pub read: usize,
    /// Mean confidence.
    pub confidence: f64,
    /// Share within one bit of the truth, when a truth is given.
    pub within_bit: Option<f64>,
}

impl Accuracy {
    /// The accuracy of `robot/wheel` in `readings` (made with `rig`).
    pub fn of(readings: &[FrameReadings], truth: Option<&[FrameReadings]>, rig: &Rig, robot: &str, wheel: &str) -> Accuracy {
        let wheels: Vec<_> = readings
            .iter()
            .flat_map(|f| f.robots.iter().filter(|r| r.name == robot))
            .flat_map(|r| r.wheels.iter().filter(|w| w.name == wheel))
            .collect();
        let ok = wheels.iter().filter(|w| w.status == WheelStatus::Ok).count();
        let confidence = wheels.iter().map(|w| w.confidence).sum::<f64>() / wheels.len().max(1) as f64;
        let within_bit = truth.and_then(|t| {
            let scores = compare(t, readings, |r, w| rig.bits_of(r, w), 1.0);
            scores.iter().find(|s| s.name == format!("{robot}/{wheel}")).map(|s| s.fraction_correct)
        });
        Accuracy { ok, read: wheels.len(), confidence, within_bit }
    }
}

/// A fit's results for the report: the wheels fitted, the rough rig and
/// the recording read with each rig.
pub struct FitReport<'a> {
    /// The recording, as given.
    pub input: &'a str,
    /// The rough rig.
    pub rough: &'a Rig,
    /// The fitted rig.
    pub fitted: &'a Rig,
    /// The fits.
    pub fits: &'a [WheelFit],
    /// Each fit's wheel's accuracy on the recording with the rough rig and the fitted one.
    pub accuracy: &'a [(Accuracy, Accuracy)],
    /// The recording read with the rough rig.
    pub before: &'a [FrameReadings],
    /// The recording read with the fitted rig.
    pub after: &'a [FrameReadings],
    /// The truth, when given.
    pub truth: Option<&'a [FrameReadings]>,
}

/// The series of one wheel's confidence per frame.
fn confidence(readings: &[FrameReadings], key: &WheelKey) -> Vec<(f64, f64)> {
    readings
        .iter()
        .filter_map(|f| {
            let r = f.robots.iter().find(|r| r.name == key.robot)?;
            let w = r.wheels.iter().find(|w| w.name == key.wheel)?;
            Some((f.frame as f64, w.confidence))
        })
        .collect()
}

impl FitReport<'_> {
    /// The HTML page.
    ///
    /// # Errors
    /// When a chart cannot be drawn.
    pub fn html(&self) -> Result<String> {
        let frames = |r: &[FrameReadings]| (r.first().map_or(0, |f| f.frame), r.last().map_or(0, |f| f.frame));
        let (f0, f1) = frames(self.before);
        let mut body = format!(
            "<h1>rig fit: {}</h1>\n<p>{} frames ({f0} to {f1}), {} wheels fitted.{}</p>\n",
            escape(self.input),
            self.before.len(),
            self.fits.len(),
            if self.truth.is_some() { " Compared with a truth file: a reading is correct within one bit (2 pi / K)." } else { "" }
        );
        for (f, (b, a)) in self.fits.iter().zip(self.accuracy) {
            let (robot, rough) = (&self.rough.robots[f.robot], &self.rough.robots[f.robot].wheels[f.wheel]);
            let key = WheelKey { robot: robot.name.clone(), wheel: rough.name.clone() };
            body += &format!(
                "<section id=\"{0}\">\n<h2>{0}</h2>\n<p>{1} frames in the fit, the wheel turning over {2:.0} degrees; {3} evaluations; \
                 mean decoder fit {4:.3} with the rough rig, {5:.3} fitted.</p>\n",
                escape(&f.name),
                f.frames,
                f.turn_deg,
                f.evaluations,
                f.objective.0,
                f.objective.1
            );
            body += "<table><tr><th>parameter</th><th>change</th><th>uncertainty (1 sigma)</th></tr>\n";
            for (i, (p, unit)) in PARAMETERS.iter().enumerate().filter(|(i, _)| f.fitted_mask[*i]) {
                body += &format!("<tr><td>{p}</td><td>{:+.2} {unit}</td><td>{:.2} {unit}</td></tr>\n", f.change[i], f.sigma[i]);
            }
            body += "</table>\n";
            let v = |x: &nalgebra::Vector3<f64>, scale: f64, digits: usize| {
                format!("[{:.*}, {:.*}, {:.*}]", digits, x.x * scale, digits, x.y * scale, digits, x.z * scale)
            };
            let w = &f.fitted;
            body += &format!(
                "<table><tr><th></th><th>rough</th><th>fitted</th></tr>\n\
                 <tr><td>center (mm)</td><td>{}</td><td>{}</td></tr>\n\
                 <tr><td>axle</td><td>{}</td><td>{} ({:.2} deg from the rough)</td></tr>\n\
                 <tr><td>radius (mm)</td><td>{:.2}</td><td>{:.2}</td></tr>\n\
                 <tr><td>zero_offset (rad)</td><td>{:.4}</td><td>{:.4}</td></tr></table>\n",
                v(&rough.center, 1e3, 2),
                v(&w.center, 1e3, 2),
                v(&rough.axle.into_inner(), 1.0, 5),
                v(&w.axle.into_inner(), 1.0, 5),
                axle_error_deg(&w.axle, &rough.axle),
                rough.radius * 1e3,
                w.radius * 1e3,
                rough.zero_offset,
                w.zero_offset
            );
            let within = |x: &Accuracy| x.within_bit.map_or("-".to_string(), |v| format!("{:.1}%", 100.0 * v));
            body += &format!(
                "<table><tr><th>the recording read with</th><th>ok</th><th>mean confidence</th><th>within one bit of the truth</th></tr>\n\
                 <tr><td>the rough rig</td><td>{}/{}</td><td>{:.3}</td><td>{}</td></tr>\n\
                 <tr><td>the fitted rig</td><td>{}/{}</td><td>{:.3}</td><td>{}</td></tr></table>\n",
                b.ok,
                b.read,
                b.confidence,
                within(b),
                a.ok,
                a.read,
                a.confidence,
                within(a)
            );
            let x_range = (f0 as f64, (f1 as f64).max(f0 as f64 + 1.0));
            body += &plot::svg(&Chart {
                title: format!("{}: confidence", f.name),
                x_label: "frame".into(),
                y_label: "confidence".into(),
                x_range,
                y_range: (0.0, 1.0),
                series: vec![
                    Series { label: "rough rig".into(), points: confidence(self.before, &key), colour: 1, dashed: true },
                    Series { label: "fitted rig".into(), points: confidence(self.after, &key), colour: 0, dashed: false },
                ],
            })?;
            if let Some(truth) = self.truth {
                let errors = |readings: &[FrameReadings], rig: &Rig| -> Vec<(f64, f64)> {
                    wheel_errors(truth, readings, |r, w| rig.bits_of(r, w))
                        .into_iter()
                        .filter(|(k, _)| *k == key)
                        .flat_map(|(_, v)| v.into_iter().filter_map(|e| e.bits.map(|b| (e.frame as f64, b))))
                        .collect()
                };
                let (eb, ea) = (errors(self.before, self.rough), errors(self.after, self.fitted));
                let top = eb.iter().chain(&ea).map(|p| p.1.abs()).fold(0.5, f64::max).min(3.0) * 1.1;
                body += &plot::svg(&Chart {
                    title: format!("{}: error against the truth", f.name),
                    x_label: "frame".into(),
                    y_label: "error (bits)".into(),
                    x_range,
                    y_range: (-top, top),
                    series: vec![
                        Series { label: "rough rig".into(), points: eb, colour: 1, dashed: true },
                        Series { label: "fitted rig".into(), points: ea, colour: 0, dashed: false },
                    ],
                })?;
            }
            body += "</section>\n";
        }
        Ok(page(&format!("rig fit: {}", self.input), &body))
    }
}
