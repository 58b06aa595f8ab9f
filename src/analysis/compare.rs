//! Readings against truth: the fraction of wheels read correctly within a
//! tolerance (by default one bit, the paper's `+-2 pi / K`), and the median
//! and 95th percentile of the angle error. Frames are matched by index,
//! robots and wheels by name; only wheels the truth marks `ok` count.

use crate::readings::{FrameReadings, WheelKey, WheelStatus};
use serde::Serialize;
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};

/// The comparison of one wheel (or of all, under the name `all`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct WheelScore {
    /// `robot/wheel`, or `all`.
    pub name: String,
    /// The wheel (`None` for `all`).
    #[serde(skip)]
    pub key: Option<WheelKey>,
    /// Wheels the truth says are visible.
    pub compared: usize,
    /// Of those, read with an angle (ok or low confidence).
    pub read: usize,
    /// Of those, within the tolerance.
    pub correct: usize,
    /// `correct / compared`.
    pub fraction_correct: f64,
    /// Median absolute error of the read ones, in bits.
    pub median_error_bits: f64,
    /// 95th percentile, in bits.
    pub p95_error_bits: f64,
    /// Median absolute error, degrees.
    pub median_error_deg: f64,
}

/// One wheel's error: (bits, degrees).
type ErrorPair = (f64, f64);

/// Signed difference `a - b` in `(-pi, pi]`.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    (a - b + PI).rem_euclid(TAU) - PI
}

/// The `q` quantile (nearest rank) of sorted values; NaN when empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[(((sorted.len() - 1) as f64) * q).round() as usize]
}

/// One frame of one wheel that the truth marks `ok`: the frame, and the
/// signed error of the reading in bits when the wheel was read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameError {
    /// Frame index.
    pub frame: u64,
    /// `reading - truth` in bits (`K / 2 pi` per radian), in `(-K/2, K/2]`; `None` when not read.
    pub bits: Option<f64>,
    /// The same in degrees.
    pub degrees: Option<f64>,
}

/// Every wheel's errors against `truth`, in the order the truth first names
/// them; `bits_of(robot, wheel)` gives each wheel's `K`. A wheel the truth
/// marks `ok` in a frame where the readings lack its robot (or its angle)
/// counts as not read.
pub fn wheel_errors(
    truth: &[FrameReadings],
    readings: &[FrameReadings],
    bits_of: impl Fn(&str, &str) -> usize,
) -> Vec<(WheelKey, Vec<FrameError>)> {
    let by_frame: HashMap<u64, &FrameReadings> = readings.iter().map(|f| (f.frame, f)).collect();
    let mut per: Vec<(WheelKey, Vec<FrameError>)> = Vec::new();
    for tf in truth {
        let rf = by_frame.get(&tf.frame);
        for tr in &tf.robots {
            let rr = rf.and_then(|f| f.robots.iter().find(|r| r.name == tr.name));
            for tw in tr.wheels.iter().filter(|w| w.status == WheelStatus::Ok) {
                let k = bits_of(&tr.name, &tw.name) as f64;
                let diff = rr
                    .and_then(|r| r.wheels.iter().find(|w| w.name == tw.name))
                    .and_then(|w| w.angle_rad.zip(tw.angle_rad))
                    .map(|(a, b)| angle_diff(a, b));
                let e = FrameError { frame: tf.frame, bits: diff.map(|d| d * k / TAU), degrees: diff.map(f64::to_degrees) };
                let key = WheelKey::new(&tr.name, &tw.name);
                match per.iter_mut().find(|(n, _)| *n == key) {
                    Some((_, v)) => v.push(e),
                    None => per.push((key, vec![e])),
                }
            }
        }
    }
    per
}

/// Compares `readings` with `truth`; `bits_of(robot, wheel)` gives each
/// wheel's `K` (for the tolerance and the errors in bits), `tolerance_bits`
/// the tolerance. The last score is `all`.
pub fn compare(
    truth: &[FrameReadings],
    readings: &[FrameReadings],
    bits_of: impl Fn(&str, &str) -> usize,
    tolerance_bits: f64,
) -> Vec<WheelScore> {
    let per = wheel_errors(truth, readings, bits_of);
    let mut scored: Vec<(Option<WheelKey>, Vec<Option<ErrorPair>>)> = per
        .into_iter()
        .map(|(k, v)| (Some(k), v.iter().map(|e| e.bits.zip(e.degrees).map(|(b, d)| (b.abs(), d.abs()))).collect()))
        .collect();
    let all: Vec<Option<ErrorPair>> = scored.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    scored.push((None, all));
    scored
        .into_iter()
        .map(|(key, v)| {
            let mut bits: Vec<f64> = v.iter().flatten().map(|e| e.0).collect();
            let mut deg: Vec<f64> = v.iter().flatten().map(|e| e.1).collect();
            bits.sort_by(f64::total_cmp);
            deg.sort_by(f64::total_cmp);
            let correct = bits.iter().filter(|&&e| e <= tolerance_bits).count();
            WheelScore {
                name: key.as_ref().map_or_else(|| "all".to_string(), WheelKey::to_string),
                key,
                compared: v.len(),
                read: bits.len(),
                correct,
                fraction_correct: if v.is_empty() { f64::NAN } else { correct as f64 / v.len() as f64 },
                median_error_bits: percentile(&bits, 0.5),
                p95_error_bits: percentile(&bits, 0.95),
                median_error_deg: percentile(&deg, 0.5),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readings::{RobotReading, WheelReading};

    fn frame(i: u64, angle: f64, status: WheelStatus) -> FrameReadings {
        FrameReadings {
            frame: i,
            time_s: 0.0,
            robots: vec![RobotReading::posed("r", 0, [0.0; 3], [0.0; 3], vec![WheelReading::with_angle("w", status, angle, 1.0)])],
            ..FrameReadings::default()
        }
    }

    #[test]
    fn names_with_a_slash_stay_apart() {
        // Robot "a/b" wheel "c" and robot "a" wheel "b/c" both print as a/b/c.
        let mut f = frame(0, 0.5, WheelStatus::Ok);
        f.robots[0].name = "a/b".into();
        f.robots[0].wheels[0].name = "c".into();
        let mut g = f.robots[0].clone();
        g.name = "a".into();
        g.wheels[0] = WheelReading::with_angle("b/c", WheelStatus::Ok, 2.0, 1.0);
        f.robots.push(g);
        let mut read = f.clone();
        read.robots[1].wheels[0] = WheelReading::with_angle("b/c", WheelStatus::Ok, 1.0, 1.0);
        let s = compare(&[f], &[read], |_, _| 170, 1.0);
        assert_eq!(s.len(), 3, "{s:?}");
        assert_eq!((s[0].key.as_ref().unwrap().robot.as_str(), s[0].correct), ("a/b", 1));
        assert_eq!((s[1].key.as_ref().unwrap().wheel.as_str(), s[1].correct), ("b/c", 0));
    }

    #[test]
    fn counts_within_a_bit_across_the_wrap() {
        let k = 170;
        let bit = TAU / k as f64;
        let truth: Vec<_> = (0..4).map(|i| frame(i, 0.01, WheelStatus::Ok)).collect();
        let read = vec![
            frame(0, 0.01 + 0.5 * bit, WheelStatus::Ok),
            frame(1, TAU - 0.3 * bit + 0.01, WheelStatus::Ok),
            frame(2, 0.01 + 3.0 * bit, WheelStatus::Ok),
        ];
        let s = compare(&truth, &read, |_, _| k, 1.0);
        let all = s.last().unwrap();
        assert_eq!((all.compared, all.read, all.correct), (4, 3, 2));
        assert!((all.fraction_correct - 0.5).abs() < 1e-12);
        assert!((all.median_error_bits - 0.5).abs() < 1e-9);
    }
}
