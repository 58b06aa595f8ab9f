//! Unwrapping wheel angles across frames and counting turns. A reading's
//! `angle_rad` stays in `[0, 2 pi)`; over a video the position of a turning
//! wheel is the running sum of each frame's step, taken as the shortest way
//! round (in `(-pi, pi]`).
//!
//! The limit: a wheel that turns more than half a turn between two read
//! frames aliases (a step of `pi + e` looks like `-(pi - e)`), and nothing in
//! one reading can tell. Steps above [`ALIAS_WARNING`] of a turn, and steps
//! across frames where the wheel was not read, are flagged as possibly
//! aliased.

use crate::readings::{FrameReadings, WheelKey, WheelStatus};
use std::collections::BTreeMap;
use std::f64::consts::{PI, TAU};

/// Fraction of a turn above which a step between two frames is flagged:
/// 0.4 turn, close enough to the half turn that a little more speed or a
/// dropped frame would alias.
pub const ALIAS_WARNING: f64 = 0.4;

/// Most frame numbers a velocity is taken across: the reading before may be
/// this many frames back (one frame the source dropped, as in a
/// variable-frame-rate video), the step being divided by the real time
/// between the two.
pub const VELOCITY_MAX_FRAMES: u64 = 2;

/// One unwrapped reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unwrapped {
    /// Position (radians), continuous across frames; `angle + 2 pi turns`.
    pub position: f64,
    /// Whole turns from the first reading (floor of position over 2 pi,
    /// counted from the first reading's angle in `[0, 2 pi)`).
    pub turns: i64,
    /// Angular velocity from the last reading (rad/s), when there is one
    /// at most [`VELOCITY_MAX_FRAMES`] frames before.
    pub velocity: Option<f64>,
    /// The step from the last reading may have aliased: it exceeds
    /// [`ALIAS_WARNING`] of a turn, or frames were missed in between.
    pub maybe_aliased: bool,
}

/// Unwraps one wheel's readings in frame order.
#[derive(Clone, Debug, Default)]
pub struct Unwrapper {
    /// (frame, time, position) of the last reading.
    last: Option<(u64, f64, f64)>,
}

impl Unwrapper {
    /// A fresh unwrapper.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds the reading of `frame` at `time_s` with `angle` (radians, any
    /// range; taken modulo 2 pi).
    pub fn push(&mut self, frame: u64, time_s: f64, angle: f64) -> Unwrapped {
        let angle = angle.rem_euclid(TAU);
        let (position, velocity, maybe_aliased) = match self.last {
            None => (angle, None, false),
            Some((last_frame, last_time, last_pos)) => {
                let step = (angle - last_pos.rem_euclid(TAU) + PI).rem_euclid(TAU) - PI;
                let consecutive = frame == last_frame + 1;
                let near = frame > last_frame && frame - last_frame <= VELOCITY_MAX_FRAMES;
                let dt = time_s - last_time;
                let velocity = (near && dt > 0.0).then(|| step / dt);
                (last_pos + step, velocity, step.abs() > ALIAS_WARNING * TAU || !consecutive)
            }
        };
        self.last = Some((frame, time_s, position));
        Unwrapped { position, turns: (position / TAU).floor() as i64, velocity, maybe_aliased }
    }
}

/// One wheel's reading in a series.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesPoint {
    /// Frame index.
    pub frame: u64,
    /// Frame time, seconds.
    pub time_s: f64,
    /// Status.
    pub status: WheelStatus,
    /// Confidence.
    pub confidence: f64,
    /// The angle in `[0, 2 pi)` and its unwrapping, when read.
    pub reading: Option<(f64, Unwrapped)>,
}

/// Every wheel's series over `frames`, keyed by its robot and name: a point per
/// frame in which the wheel's robot was seen.
pub fn series(frames: &[FrameReadings]) -> BTreeMap<WheelKey, Vec<SeriesPoint>> {
    let mut out: BTreeMap<WheelKey, Vec<SeriesPoint>> = BTreeMap::new();
    let mut unwrappers: BTreeMap<WheelKey, Unwrapper> = BTreeMap::new();
    for f in frames {
        for r in &f.robots {
            for w in &r.wheels {
                let key = WheelKey::new(&r.name, &w.name);
                let reading = w.read_angle().map(|a| (a, unwrappers.entry(key.clone()).or_default().push(f.frame, f.time_s, a)));
                out.entry(key).or_default().push(SeriesPoint {
                    frame: f.frame,
                    time_s: f.time_s,
                    status: w.status,
                    confidence: w.confidence,
                    reading,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turning_wheel_counts_its_turns() {
        let mut u = Unwrapper::new();
        let rate = 2.0; // rad/s, 30 frames/s
        let mut last = None;
        for f in 0..200u64 {
            let t = f as f64 / 30.0;
            let truth = 0.3 + rate * t;
            let r = u.push(f, t, truth);
            assert!((r.position - truth).abs() < 1e-9, "frame {f}");
            assert_eq!(r.turns, (truth / TAU).floor() as i64);
            assert!(!r.maybe_aliased);
            if f > 0 {
                assert!((r.velocity.unwrap() - rate).abs() < 1e-6);
            }
            last = Some(r);
        }
        assert_eq!(last.unwrap().turns, 2);
        // Backwards too.
        let mut u = Unwrapper::new();
        let r: Vec<_> = (0..100u64).map(|f| u.push(f, f as f64 * 0.1, -0.5 * f as f64)).collect();
        assert!((r[99].position + 49.5).abs() < 1e-9, "{}", r[99].position);
        assert!(r[99].turns < 0);
    }

    #[test]
    fn large_steps_and_gaps_are_flagged() {
        let mut u = Unwrapper::new();
        u.push(0, 0.0, 0.0);
        assert!(!u.push(1, 0.1, 1.0).maybe_aliased);
        // 0.45 turn in one frame: flagged.
        assert!(u.push(2, 0.2, 1.0 + 0.45 * TAU).maybe_aliased);
        // A missed frame: flagged, the velocity over the real time between.
        let r = u.push(4, 0.4, 3.0);
        assert!(r.maybe_aliased);
        assert!((r.velocity.unwrap() - (3.0 - (1.0 + 0.45 * TAU)) / 0.2).abs() < 1e-9, "{r:?}");
        // Two missed: no velocity.
        let r = u.push(7, 0.7, 3.5);
        assert!(r.maybe_aliased && r.velocity.is_none());
        // More than half a turn aliases backwards: the documented limit.
        let mut u = Unwrapper::new();
        u.push(0, 0.0, 0.0);
        let r = u.push(1, 0.1, 0.58 * TAU);
        assert!(r.position < 0.0 && r.maybe_aliased);
    }
}
