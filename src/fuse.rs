//! Several cameras' readings fused into one stream for the arena
//! (`codewheel fuse`): the cameras' lines matched by their wall-clock
//! stamps, each robot given one pose in the world and each wheel one angle,
//! combined by the readings' confidences, one track per wheel across the
//! views.
//!
//! [`Fuser`] holds no clock and no network: lines go in with
//! [`Fuser::push`], fused frames come out of [`Fuser::ready`], which is told
//! which cameras have gone silent.

use crate::analysis::compare::angle_diff;
use crate::output::unwrap::Unwrapper;
use crate::readings::{FrameReadings, RobotReading, WheelKey, WheelReading, WheelStatus};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Two wheels' readings within this of each other are one reading (radians;
/// about a bit of the paper's 2 x (10,2) codebook).
pub const AGREE_RAD: f64 = 0.1;
/// Lines of one camera held, at most (the oldest are fused without it).
pub const MAX_PENDING: usize = 256;
/// Robots seen by two cameras at once needed before their clocks are judged.
const CLOCK_SAMPLES: usize = 15;

/// Fusion settings.
#[derive(Clone, Debug)]
pub struct FuseOptions {
    /// The cameras, by name.
    pub cameras: Vec<String>,
    /// Lines whose stamps are this close are one moment, seconds (half a
    /// frame interval of the cameras).
    pub tolerance_s: f64,
}

/// What the fuser tells its user.
#[derive(Clone, Debug, PartialEq)]
pub enum Note {
    /// A line from a camera not in the list (ignored; said once).
    Unknown(String),
    /// A camera's line without a world pose (said once per camera).
    NoPose(String),
    /// A camera's line older than what was already fused (dropped).
    Late(String),
    /// Two cameras' clocks disagree: `behind` runs `offset_s` behind `ahead`.
    Clock { behind: String, ahead: String, offset_s: f64 },
}

impl std::fmt::Display for Note {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Note::Unknown(c) => write!(f, "readings from camera {c:?}, which --cameras does not list, are left out"),
            Note::NoPose(c) => {
                write!(f, "camera {c}'s robots have no world pose (run its `read` with --camera-pose): they are left out")
            }
            Note::Late(c) => write!(f, "camera {c}: a line older than the frames already fused is dropped (it lagged by more than --silence, or its clock runs behind)"),
            Note::Clock { behind, ahead, offset_s } => write!(
                f,
                "camera {behind}'s clock is {:.1} ms behind {ahead}'s (from the robots both see): synchronise them (NTP, PTP)",
                offset_s * 1e3
            ),
        }
    }
}

/// Clock offsets seen between two cameras.
#[derive(Clone, Debug, Default)]
struct Offsets {
    sum: f64,
    count: usize,
    said: bool,
}

/// The fusion's state.
#[derive(Debug)]
pub struct Fuser {
    options: FuseOptions,
    pending: BTreeMap<String, VecDeque<FrameReadings>>,
    said: BTreeSet<(u8, String)>,
    unwrappers: BTreeMap<WheelKey, Unwrapper>,
    last_positions: BTreeMap<String, (f64, Vector3<f64>)>,
    offsets: BTreeMap<(String, String), Offsets>,
    fused_until: f64,
    first_stamp: Option<f64>,
    frames: u64,
    late: u64,
    notes: Vec<Note>,
}

/// The stamp a line is matched by: its `stamp_s`, else its `time_s`.
fn stamp(f: &FrameReadings) -> f64 {
    f.stamp_s.unwrap_or(f.time_s)
}

fn rank(s: WheelStatus) -> u8 {
    match s {
        WheelStatus::Ok => 2,
        WheelStatus::LowConfidence => 1,
        WheelStatus::NotVisible => 0,
    }
}

impl Fuser {
    /// A fuser of `options.cameras`.
    pub fn new(options: FuseOptions) -> Self {
        let pending = options.cameras.iter().map(|c| (c.clone(), VecDeque::new())).collect();
        Fuser {
            options,
            pending,
            said: BTreeSet::new(),
            unwrappers: BTreeMap::new(),
            last_positions: BTreeMap::new(),
            offsets: BTreeMap::new(),
            fused_until: f64::NEG_INFINITY,
            first_stamp: None,
            frames: 0,
            late: 0,
            notes: Vec::new(),
        }
    }

    /// Lines dropped because their moment was already fused.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// What there is to say since the last call.
    pub fn take_notes(&mut self) -> Vec<Note> {
        std::mem::take(&mut self.notes)
    }

    fn note_once(&mut self, kind: u8, camera: &str, note: Note) {
        if self.said.insert((kind, camera.to_string())) {
            self.notes.push(note);
        }
    }

    /// Takes one camera's line (its `camera` names it).
    pub fn push(&mut self, line: FrameReadings) {
        let Some(camera) = line.camera.clone() else {
            self.note_once(0, "", Note::Unknown("(none)".into()));
            return;
        };
        if !self.pending.contains_key(&camera) {
            self.note_once(0, &camera, Note::Unknown(camera.clone()));
            return;
        }
        if stamp(&line) <= self.fused_until {
            self.late += 1;
            self.note_once(2, &camera, Note::Late(camera.clone()));
            return;
        }
        if line.robots.iter().any(|r| r.position.is_none()) {
            self.note_once(1, &camera, Note::NoPose(camera.clone()));
        }
        let queue = self.pending.entry(camera).or_default();
        queue.push_back(line);
        if queue.len() > MAX_PENDING {
            queue.pop_front();
        }
    }

    /// The fused frames that are complete: every camera not in `silent` has
    /// given its line for the moment, or a later one. With `flush`, every
    /// moment held is fused (the end of the run).
    pub fn ready(&mut self, silent: &BTreeSet<String>, flush: bool) -> Vec<FrameReadings> {
        let mut out = Vec::new();
        while let Some(t0) = self.pending.values().filter_map(|q| q.front().map(stamp)).min_by(f64::total_cmp) {
            let until = t0 + self.options.tolerance_s;
            let waiting = self.pending.iter().any(|(c, q)| q.is_empty() && !silent.contains(c));
            let overflowing = self.pending.values().any(|q| q.len() >= MAX_PENDING);
            if waiting && !flush && !overflowing {
                break;
            }
            let mut views: Vec<(String, FrameReadings)> = Vec::new();
            for (c, q) in &mut self.pending {
                if q.front().is_some_and(|f| stamp(f) <= until) {
                    if let Some(f) = q.pop_front() {
                        views.push((c.clone(), f));
                    }
                }
            }
            self.fused_until = until;
            out.push(self.fuse(views));
        }
        out
    }

    /// One moment's lines, one from each of some cameras, fused.
    fn fuse(&mut self, views: Vec<(String, FrameReadings)>) -> FrameReadings {
        let stamp_s = views.iter().map(|(_, f)| stamp(f)).sum::<f64>() / views.len().max(1) as f64;
        let first = *self.first_stamp.get_or_insert(stamp_s);
        let time_s = stamp_s - first;
        let frame = self.frames;
        self.frames += 1;
        let mut names: Vec<String> = Vec::new();
        for (_, f) in &views {
            for r in f.robots.iter().filter(|r| r.position.is_some()) {
                if !names.contains(&r.name) {
                    names.push(r.name.clone());
                }
            }
        }
        let robots = names
            .iter()
            .map(|name| {
                let seen: Vec<(&str, &RobotReading)> = views
                    .iter()
                    .filter_map(|(c, f)| f.robots.iter().find(|r| &r.name == name && r.position.is_some()).map(|r| (c.as_str(), r)))
                    .collect();
                self.check_clocks(name, &seen, stamp_s);
                let robot = self.fuse_robot(&seen, frame, time_s);
                if let Some(p) = robot.position {
                    self.last_positions.insert(name.clone(), (stamp_s, Vector3::from(p)));
                }
                robot
            })
            .collect();
        FrameReadings {
            frame,
            time_s,
            robots,
            stamp_s: Some(stamp_s),
            views: Some(views.iter().map(|(c, _)| c.clone()).collect()),
            ..FrameReadings::default()
        }
    }

    /// Where two cameras see a moving robot apart along its motion, their
    /// clocks differ by that distance over its speed.
    fn check_clocks(&mut self, name: &str, seen: &[(&str, &RobotReading)], stamp_s: f64) {
        let Some(&(t_last, p_last)) = self.last_positions.get(name) else { return };
        if seen.len() < 2 || stamp_s <= t_last {
            return;
        }
        let p = |r: &RobotReading| Vector3::from(r.position.unwrap_or_default());
        // The fused track's velocity: the views' mean now against the last fused position.
        let now = seen.iter().fold(Vector3::zeros(), |acc, (_, r)| acc + p(r)) / seen.len() as f64;
        let v = (now - p_last) / (stamp_s - t_last);
        if v.norm() < 0.05 {
            return;
        }
        for i in 0..seen.len() {
            for j in i + 1..seen.len() {
                let (a, b) = (seen[i], seen[j]);
                // b's position minus a's, along the motion: b's picture is newer by d / v.
                let offset = (p(b.1) - p(a.1)).dot(&v) / v.norm_squared();
                let key = (a.0.to_string(), b.0.to_string());
                let e = self.offsets.entry(key.clone()).or_default();
                e.sum += offset;
                e.count += 1;
                let mean = e.sum / e.count as f64;
                if e.count >= CLOCK_SAMPLES && !e.said && mean.abs() > self.options.tolerance_s / 2.0 {
                    e.said = true;
                    // b saw the robot where a sees it later: b's stamps run behind.
                    let (behind, ahead) = if mean > 0.0 { (key.1, key.0) } else { (key.0, key.1) };
                    self.notes.push(Note::Clock { behind, ahead, offset_s: mean.abs() });
                }
            }
        }
    }

    fn fuse_robot(&mut self, seen: &[(&str, &RobotReading)], frame: u64, time_s: f64) -> RobotReading {
        let (_, first) = seen[0];
        let n = seen.len() as f64;
        let position = seen.iter().fold(Vector3::zeros(), |acc, (_, r)| acc + Vector3::from(r.position.unwrap_or_default())) / n;
        let q0 = UnitQuaternion::from_scaled_axis(Vector3::from(first.rotation.unwrap_or_default()));
        let sum = seen.iter().fold(nalgebra::Vector4::zeros(), |acc, (_, r)| {
            let q = UnitQuaternion::from_scaled_axis(Vector3::from(r.rotation.unwrap_or_default()));
            let c = if q.coords.dot(&q0.coords) < 0.0 { -q.coords } else { q.coords };
            acc + c
        });
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(sum));
        let rotation = q.scaled_axis();
        let mut wheel_names: Vec<&str> = Vec::new();
        for (_, r) in seen {
            for w in &r.wheels {
                if !wheel_names.contains(&w.name.as_str()) {
                    wheel_names.push(&w.name);
                }
            }
        }
        let wheels = wheel_names
            .iter()
            .map(|wn| {
                let candidates: Vec<(&str, &WheelReading)> =
                    seen.iter().filter_map(|(c, r)| r.wheels.iter().find(|w| w.name == *wn).map(|w| (*c, w))).collect();
                let mut w = fuse_wheel(&candidates);
                if let Some(a) = w.read_angle() {
                    let u = self.unwrappers.entry(WheelKey::new(&first.name, wn)).or_default().push(frame, time_s, a);
                    w.rate_rad_s = u.velocity;
                }
                w
            })
            .collect();
        let p = [position.x, position.y, position.z];
        let r = [rotation.x, rotation.y, rotation.z];
        RobotReading {
            reprojection_error_px: seen.iter().map(|(_, r)| r.reprojection_error_px).fold(f64::INFINITY, f64::min),
            tag_fit: seen.iter().filter_map(|(_, r)| r.tag_fit).reduce(f64::max),
            position: Some(p),
            rotation: Some(r),
            views: Some(seen.iter().map(|(c, _)| c.to_string()).collect()),
            ..RobotReading::posed(&first.name, first.tag_id, r, p, wheels)
        }
    }
}

/// One wheel's readings from several cameras as one: the best status; of
/// those, the most confident reading and every other within [`AGREE_RAD`]
/// of it, averaged on the circle by confidence. A reading that disagrees is
/// left out, so two views are never worse than the better one.
pub fn fuse_wheel(candidates: &[(&str, &WheelReading)]) -> WheelReading {
    let best = candidates.iter().map(|(_, w)| rank(w.status)).max().unwrap_or(0);
    let top: Vec<&(&str, &WheelReading)> = candidates.iter().filter(|(_, w)| rank(w.status) == best).collect();
    let name = candidates.first().map_or("", |(_, w)| w.name.as_str());
    let Some(lead) = top.iter().filter(|(_, w)| w.angle_rad.is_some()).max_by(|a, b| a.1.confidence.total_cmp(&b.1.confidence)) else {
        let mut w = WheelReading::not_visible(name);
        w.views = Some(top.iter().map(|(c, _)| c.to_string()).collect());
        return w;
    };
    let a0 = lead.1.angle_rad.unwrap_or(0.0);
    let diff = |a: f64| angle_diff(a, a0);
    let agreeing: Vec<&&(&str, &WheelReading)> =
        top.iter().filter(|(_, w)| w.angle_rad.is_some_and(|a| diff(a).abs() <= AGREE_RAD)).collect();
    let weight = |w: &WheelReading| w.confidence.max(1e-6);
    let total: f64 = agreeing.iter().map(|(_, w)| weight(w)).sum();
    let mean = a0 + agreeing.iter().map(|(_, w)| weight(w) * diff(w.angle_rad.unwrap_or(a0))).sum::<f64>() / total;
    let confidence = agreeing.iter().map(|(_, w)| w.confidence).fold(0.0, f64::max);
    let mut w = WheelReading::with_angle(name, lead.1.status, mean, confidence);
    w.views = Some(agreeing.iter().map(|(c, _)| c.to_string()).collect());
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wheel(angle: f64, status: WheelStatus, confidence: f64) -> WheelReading {
        WheelReading::with_angle("left", status, angle, confidence)
    }

    fn line(camera: &str, stamp: f64, x: f64, angle: Option<f64>) -> FrameReadings {
        let wheels = vec![angle.map_or_else(|| WheelReading::not_visible("left"), |a| wheel(a, WheelStatus::Ok, 0.9))];
        FrameReadings {
            frame: 0,
            time_s: stamp,
            stamp_s: Some(stamp),
            camera: Some(camera.into()),
            robots: vec![RobotReading {
                reprojection_error_px: 0.1,
                position: Some([x, 0.0, 0.08]),
                rotation: Some([0.0, 0.0, 0.5]),
                ..RobotReading::posed("r", 0, [0.0; 3], [0.0; 3], wheels)
            }],
            ..FrameReadings::default()
        }
    }

    #[test]
    fn agreeing_views_average_and_a_disagreeing_one_is_left_out() {
        let a = wheel(1.00, WheelStatus::Ok, 0.9);
        let b = wheel(1.04, WheelStatus::Ok, 0.9);
        let f = fuse_wheel(&[("a", &a), ("b", &b)]);
        assert!((f.angle_rad.unwrap() - 1.02).abs() < 1e-12);
        assert_eq!(f.views.as_deref(), Some(&["a".to_string(), "b".to_string()][..]));
        let wrong = wheel(2.5, WheelStatus::Ok, 0.5);
        let f = fuse_wheel(&[("a", &a), ("c", &wrong)]);
        assert_eq!(f.angle_rad, Some(1.0));
        let low = wheel(3.0, WheelStatus::LowConfidence, 1.0);
        assert_eq!(fuse_wheel(&[("c", &low), ("a", &a)]).angle_rad, Some(1.0));
        // Across zero.
        let (x, y) = (wheel(6.25, WheelStatus::Ok, 1.0), wheel(0.02, WheelStatus::Ok, 1.0));
        let m = fuse_wheel(&[("a", &x), ("b", &y)]).angle_rad.unwrap();
        assert!((m - (6.25 + (0.02 + std::f64::consts::TAU - 6.25) / 2.0).rem_euclid(std::f64::consts::TAU)).abs() < 1e-9, "{m}");
    }

    #[test]
    fn waits_for_every_camera_unless_silent_and_keeps_one_track() {
        let mut f = Fuser::new(FuseOptions { cameras: vec!["a".into(), "b".into()], tolerance_s: 0.015 });
        f.push(line("a", 10.0, 0.0, Some(6.2)));
        assert!(f.ready(&BTreeSet::new(), false).is_empty(), "b has not spoken");
        f.push(line("b", 10.001, 0.002, Some(6.2)));
        let out = f.ready(&BTreeSet::new(), false);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].views.as_ref().unwrap().len(), 2);
        assert!((out[0].robots[0].position.unwrap()[0] - 0.001).abs() < 1e-12);
        // b goes silent: a alone is fused; the angle crosses zero and the track goes on.
        f.push(line("a", 10.033, 0.0, Some(0.1)));
        assert!(f.ready(&BTreeSet::new(), false).is_empty());
        let silent: BTreeSet<String> = ["b".to_string()].into();
        let out = f.ready(&silent, false);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].views.as_deref(), Some(&["a".to_string()][..]));
        let rate = out[0].robots[0].wheels[0].rate_rad_s.unwrap();
        assert!((rate - (0.1 + std::f64::consts::TAU - 6.2) / 0.0325).abs() < 0.5, "{rate}");
        // A line older than what is fused is dropped and said.
        f.push(line("b", 10.002, 0.0, Some(6.2)));
        assert!(matches!(f.take_notes().as_slice(), [Note::Late(c)] if c == "b"));
    }

    #[test]
    fn a_camera_whose_clock_lags_is_named() {
        let mut f = Fuser::new(FuseOptions { cameras: vec!["a".into(), "b".into()], tolerance_s: 0.02 });
        // The robot drives at 0.5 m/s; b's stamps run 40 ms behind, so at one stamp it shows the robot 20 mm on.
        for k in 0..40 {
            let t = k as f64 / 30.0;
            f.push(line("a", t, 0.5 * t, Some(1.0)));
            f.push(line("b", t + 0.001, 0.5 * (t + 0.04), Some(1.0)));
            f.ready(&BTreeSet::new(), false);
        }
        let notes = f.take_notes();
        let clock = notes.iter().find_map(|n| match n {
            Note::Clock { behind, ahead, offset_s } => Some((behind.clone(), ahead.clone(), *offset_s)),
            _ => None,
        });
        let (behind, ahead, offset) = clock.expect("a clock note");
        assert_eq!((behind.as_str(), ahead.as_str()), ("b", "a"));
        assert!((offset - 0.04).abs() < 0.01, "{offset}");
    }
}
