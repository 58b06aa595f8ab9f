//! Motion during the exposure (issue 20): how far each sample of a wheel's
//! reading window slides over the code while the shutter is open, from the
//! robot's motion between frames and the wheel's own rate, and the
//! exposure that the frames show.
//!
//! A sample sits at a fixed pixel. During the exposure the robot moves, so
//! the pixel's ray meets the tread at a changing body angle `alpha(t)`, and
//! the wheel turns, so the code passes the tread at `theta'`. The code
//! coordinate the sample sees changes at `s' = (alpha' + theta') K / 2 pi`
//! bits a second ([`code_rates`]), and over an exposure `T` the sample is
//! the code averaged over `|s'| T` bits ([`crate::decode::smear`]).
//!
//! - `alpha'` comes from the tag's poses in this frame and the last: the
//!   ray of the sample's pixel, met with the wheel's cylinder in the last
//!   frame's tag frame, gives the body angle it saw then.
//! - `theta'` is the wheel's rate: the temporal filter's when it has one,
//!   otherwise the rate of a wheel rolling without slip on the floor (the
//!   wheel's `up` taken as the floor's normal) at the speed of its centre.
//! - The exposure is given (`read --exposure`), or found from the frames
//!   ([`Exposure::Auto`]): the first [`EXPOSURE_FRAMES`] frames in which the
//!   wheel moves enough are decoded with exposures from 0 to the frame
//!   interval, and the one whose templates fit the samples best over those
//!   frames is kept.

use crate::geometry::CameraFromTag;
use crate::projection::Window;
use crate::rig::Wheel;
use nalgebra::Point3;
use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

/// Frames with motion over which [`Exposure::Auto`] compares exposures before keeping one.
pub const EXPOSURE_FRAMES: usize = 20;
/// Exposures [`Exposure::Auto`] tries, as fractions of the frame interval: `0, 1/N, ... 1`.
pub const EXPOSURE_STEPS: usize = 10;
/// Least smear (bits, at the window's centre, over a whole frame interval)
/// of a frame that counts towards [`Exposure::Auto`]: with less, every
/// exposure fits alike.
pub const EXPOSURE_MIN_SMEAR_BITS: f64 = 3.0;
/// Longest gap between frames (seconds) over which the motion is taken as
/// steady (the tag's alignment uses the same); after a longer one the
/// motion is unknown until the next frame.
pub use crate::fiducial::estimator::MAX_MOTION_GAP_S;
/// Smear (bits, at the window's centre) past which a reading is never
/// `ok`: the code's detail is averaged away, and what is left matches too
/// many shifts.
pub const MAX_READABLE_SMEAR_BITS: f64 = 16.0;
/// Knots along the window at which the rates are computed (every this many
/// bits; linear between).
const KNOT_BITS: usize = 4;

/// How long the shutter is open.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Exposure {
    /// Found from the frames.
    Auto,
    /// Given, seconds (0: no motion blur is modelled).
    Given(f64),
}

impl FromStr for Exposure {
    type Err = crate::error::Error;
    /// `auto`, or milliseconds (`20`, `12.5`).
    fn from_str(s: &str) -> crate::error::Result<Self> {
        if s == "auto" {
            return Ok(Exposure::Auto);
        }
        match s.parse::<f64>() {
            Ok(ms) if ms.is_finite() && (0.0..=10_000.0).contains(&ms) => Ok(Exposure::Given(ms / 1000.0)),
            _ => Err(crate::error::Error::InvalidParameter(format!("exposure {s:?} is neither \"auto\" nor milliseconds in [0, 10000]"))),
        }
    }
}

impl fmt::Display for Exposure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Exposure::Auto => write!(f, "auto"),
            Exposure::Given(s) => write!(f, "{} ms", s * 1000.0),
        }
    }
}

/// The first intersection of the ray `o + t d` (`t > 0`) with the infinite
/// cylinder of `wheel`'s tread, as a body angle.
fn body_angle_on_ray(wheel: &Wheel, o: &Point3<f64>, d: &nalgebra::Vector3<f64>) -> Option<f64> {
    let a = wheel.axle.into_inner();
    let rel = o.coords - wheel.center;
    let rp = rel - a * rel.dot(&a);
    let dp = d - a * d.dot(&a);
    let qa = dp.dot(&dp);
    if qa < 1e-18 {
        return None;
    }
    let qb = 2.0 * rp.dot(&dp);
    let qc = rp.dot(&rp) - wheel.radius * wheel.radius;
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    let t = (-qb - disc.sqrt()) / (2.0 * qa);
    if t <= 0.0 {
        return None;
    }
    let hit = rp + dp * t;
    Some(hit.dot(&wheel.forward).atan2(hit.dot(&wheel.up)))
}

/// The rate (rad/s) of `wheel` rolling without slip on the floor, from its
/// centre's motion between the poses `last` and `now`, `dt` seconds apart.
pub fn rolling_rate(wheel: &Wheel, last: &CameraFromTag, now: &CameraFromTag, dt: f64) -> f64 {
    let c = Point3::from(wheel.center);
    let v_camera = (now.apply(&c) - last.apply(&c)) / dt;
    let v_tag = now.inverse().apply_vector(&v_camera);
    // theta is right-handed about the axle and f = u x a: a forward roll
    // turns the top towards f, which is theta decreasing.
    -v_tag.dot(&wheel.forward) / wheel.radius
}

/// Fraction of the way from this frame's pose back to the last one at
/// which the slide is measured: a step short enough that rays near the
/// window's ends still meet the tread, long enough to be far above the
/// rounding of the poses.
const SLIDE_STEP: f64 = 0.1;

/// The code coordinate's rate (bits/s) at each sample of a strip of
/// `window`: the slide of the sample's ray over the tread with the tag
/// moving from the pose `last` to `now` (`dt` seconds apart, the motion
/// taken as steady) plus the wheel's rate `wheel_rate` (rad/s). `None`
/// when a ray misses the tread or the poses are turned half a turn apart
/// (a jump, not a motion).
pub fn code_rates(wheel: &Wheel, window: &Window, last: &CameraFromTag, now: &CameraFromTag, dt: f64, wheel_rate: f64) -> Option<Vec<f32>> {
    let k = wheel.codebook.length() as f64;
    let step = TAU / (k * window.per_bit as f64);
    let before = CameraFromTag::from_isometry(now.isometry().try_lerp_slerp(last.isometry(), SLIDE_STEP, 1e-9)?);
    let before_from_camera = before.inverse();
    let eye = before_from_camera.apply(&Point3::origin());
    let len = window.len;
    if len == 0 {
        return Some(Vec::new());
    }
    let knot_step = (KNOT_BITS * window.per_bit).max(1);
    let knots: Vec<usize> = (0..len).step_by(knot_step).chain(std::iter::once(len - 1)).collect();
    let mut rates = Vec::with_capacity(knots.len());
    for &j in &knots {
        let alpha = window.alpha_start + (j as f64 + 0.5) * step;
        let p_camera = now.apply(&wheel.point(alpha, 0.0));
        let d = before_from_camera.apply_vector(&p_camera.coords);
        let seen = body_angle_on_ray(wheel, &eye, &d)?;
        let slide = (alpha - seen + TAU / 2.0).rem_euclid(TAU) - TAU / 2.0;
        rates.push((slide / (SLIDE_STEP * dt) + wheel_rate) * k / TAU);
    }
    let mut out = Vec::with_capacity(len);
    let mut i = 0;
    for j in 0..len {
        while i + 2 < knots.len() && knots[i + 1] <= j {
            i += 1;
        }
        let (j0, j1) = (knots[i], knots[(i + 1).min(knots.len() - 1)]);
        let t = if j1 > j0 { (j - j0) as f64 / (j1 - j0) as f64 } else { 0.0 };
        let (r0, r1) = (rates[i], rates[(i + 1).min(rates.len() - 1)]);
        out.push((r0 + (r1 - r0) * t) as f32);
    }
    Some(out)
}

/// Wheels of a camera that search for its exposure at once
/// ([`exposure_searchers`]): decoding every exposure of the search is most
/// of a wheel's cost while it lasts, and the camera has one exposure.
pub const EXPOSURE_SEARCHERS: usize = 4;
/// What a frame of a wheel's motion still weighs a frame later, for the
/// choice of the wheels that search ([`WheelMotion::moved`]): after 10
/// frames about a third, so a wheel that parks is outranked by one still
/// driving within a few frames.
pub const MOVED_MEMORY: f64 = 0.9;

/// Which of `wheels` (each wheel's motion, or `None` for a wheel not read
/// in the frame to come) search for the camera's exposure in that frame:
/// the [`EXPOSURE_SEARCHERS`] that have moved most lately in the frames
/// that tell it ([`WheelMotion::moved`]), the first in order among equals
/// (a wheel that parks gives its place up within a few frames). The
/// others decode with the exposure leading the search. Decided from the
/// frames before, so it is the same for any number of threads.
pub fn exposure_searchers(wheels: &[Option<&WheelMotion>]) -> Vec<bool> {
    let mut order: Vec<(usize, f64)> = wheels.iter().enumerate().filter_map(|(i, m)| Some((i, m.as_ref()?.moved()))).collect();
    order.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut searches = vec![false; wheels.len()];
    order.iter().take(EXPOSURE_SEARCHERS).for_each(|&(i, _)| searches[i] = true);
    searches
}

/// What one wheel keeps about motion between frames.
#[derive(Clone, Debug)]
pub struct WheelMotion {
    exposure: Exposure,
    last: Option<(f64, CameraFromTag)>,
    /// Auto exposure: the exposures tried (seconds), the summed fit of each,
    /// and each counted frame's fits.
    trials: Vec<(f64, f64)>,
    fits: Vec<Vec<f64>>,
    /// Summed smear (bits over a frame interval, at the window's centre) of
    /// the counted frames: how much the exposure found rests on.
    evidence: f64,
    /// Auto exposure once found (seconds).
    found: Option<f64>,
    /// Auto exposure found on another wheel of the camera (seconds).
    adopted: Option<f64>,
    /// The smear (bits over a frame interval, at the window's centre) of
    /// the frames that would count, searched or not, summed with a
    /// memory of [`MOVED_MEMORY`] a frame: how well this wheel tells the
    /// exposure lately ([`exposure_searchers`]).
    moved: f64,
    /// While the exposure is being found on other wheels, this one decodes
    /// with the exposure leading there (`Some(None)`: none leads yet, so
    /// none) instead of searching itself.
    following: Option<Option<f64>>,
}

/// The motion of one frame: each sample's code rate (bits/s) and the
/// exposures to decode with (seconds; several while [`Exposure::Auto`] is
/// still comparing them).
#[derive(Clone, Debug)]
pub struct FrameMotion {
    /// Code rate at each sample of a strip, bits/s.
    pub rates: Vec<f32>,
    /// Exposures to try.
    pub exposures: Vec<f64>,
    /// Whether the fits of this frame count towards the auto exposure.
    pub counts: bool,
}

impl WheelMotion {
    /// Motion of a wheel seen with `exposure`.
    pub fn new(exposure: Exposure) -> Self {
        WheelMotion {
            exposure,
            last: None,
            trials: Vec::new(),
            fits: Vec::new(),
            evidence: 0.0,
            found: None,
            adopted: None,
            moved: 0.0,
            following: None,
        }
    }

    /// The exposure in use (seconds): the given one, the one found on
    /// this wheel or adopted from another ([`WheelMotion::adopt`]), or
    /// `None` while it is being found.
    pub fn exposure_s(&self) -> Option<f64> {
        self.found_s().or(self.adopted)
    }

    /// The exposure given or found on this wheel itself (seconds).
    pub fn found_s(&self) -> Option<f64> {
        match self.exposure {
            Exposure::Given(s) => Some(s),
            Exposure::Auto => self.found,
        }
    }

    /// The exposure found on another wheel of the camera (one camera, one
    /// exposure): while this wheel has found none itself, it decodes with
    /// that one and stops trying every exposure of its search.
    pub fn adopt(&mut self, exposure_s: Option<f64>) {
        self.adopted = exposure_s;
    }

    /// How much motion the exposure found (or being found) rests on: the
    /// summed smear of its frames over a frame interval, bits. The wheel
    /// that moved most tells the camera's exposure best.
    pub fn evidence(&self) -> f64 {
        self.evidence
    }

    /// How much this wheel has moved lately in the frames that tell an
    /// exposure, whether it searched in them or not: the smear of those
    /// frames over a frame interval (bits), summed with a memory of
    /// [`MOVED_MEMORY`] a frame.
    pub fn moved(&self) -> f64 {
        self.moved
    }

    /// While the exposure is being found, whether this wheel searches
    /// (`None`) or decodes with `Some(leading)`, the exposure leading the
    /// search on other wheels ([`WheelMotion::leading_s`]; `None`: no
    /// smear) and leaves its own search as it stands.
    pub fn follow(&mut self, leading: Option<Option<f64>>) {
        self.following = leading;
    }

    /// While the exposure is being found: the exposure whose fits lead on
    /// this wheel so far (seconds); `None` before its first counted frame
    /// or once the search is over.
    pub fn leading_s(&self) -> Option<f64> {
        if self.found_s().is_some() || self.fits.is_empty() {
            return None;
        }
        self.trials.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map(|t| t.0)
    }

    /// Forgets the last pose (the robot was lost); the exposure found is kept.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// The motion of the frame at `time_s` posed at `now`, with the wheel's
    /// movement since the last frame from the temporal filter when it has
    /// one (radians); `None` when
    /// there is no motion to model (the first frame, a long gap, no
    /// exposure). Remembers `now` for the next frame.
    pub fn frame(
        &mut self,
        wheel: &Wheel,
        window: &Window,
        time_s: f64,
        now: &CameraFromTag,
        filter_step: Option<f64>,
    ) -> Option<FrameMotion> {
        let last = self.last.replace((time_s, *now));
        let (t0, before) = last?;
        let dt = time_s - t0;
        if !(dt > 1e-6 && dt <= MAX_MOTION_GAP_S) {
            return None;
        }
        if self.exposure_s() == Some(0.0) {
            return None;
        }
        let wheel_rate = filter_step.map_or_else(|| rolling_rate(wheel, &before, now, dt), |step| step / dt);
        let rates = code_rates(wheel, window, &before, now, dt, wheel_rate)?;
        if let Some(s) = self.exposure_s() {
            return Some(FrameMotion { rates, exposures: vec![s], counts: false });
        }
        let centre = f64::from(rates.get(rates.len() / 2).copied().unwrap_or(0.0)).abs() * dt;
        let counts = centre >= EXPOSURE_MIN_SMEAR_BITS;
        self.moved = MOVED_MEMORY * self.moved + if counts { centre } else { 0.0 };
        if let Some(leading) = self.following {
            return Some(FrameMotion { rates, exposures: vec![leading.unwrap_or(0.0)], counts: false });
        }
        if self.trials.is_empty() {
            self.trials = (0..=EXPOSURE_STEPS).map(|i| (dt * i as f64 / EXPOSURE_STEPS as f64, 0.0)).collect();
        }
        if counts {
            self.evidence += centre;
        }
        Some(FrameMotion { rates, exposures: self.trials.iter().map(|t| t.0).collect(), counts })
    }

    /// Adds the fit of each exposure of a counted frame (in the order of
    /// [`FrameMotion::exposures`]); after [`EXPOSURE_FRAMES`] frames one is
    /// kept: the shortest whose fit is not worse than the best's by more
    /// than one standard error of their difference over the frames (other
    /// blur along the tread, the pixels' own size or the video's
    /// compression, fits a little smear too, and must not pass for an
    /// exposure), refined between its neighbours when it is the best.
    pub fn add_fits(&mut self, fits: &[f64]) {
        if self.found.is_some() || fits.len() != self.trials.len() {
            return;
        }
        let fits: Vec<f64> = fits.iter().map(|&f| if f.is_finite() { f } else { 0.0 }).collect();
        for (t, &f) in self.trials.iter_mut().zip(&fits) {
            t.1 += f;
        }
        self.fits.push(fits);
        if self.fits.len() < EXPOSURE_FRAMES {
            return;
        }
        let (best, _) = self.trials.iter().enumerate().max_by(|a, b| a.1 .1.total_cmp(&b.1 .1)).unwrap_or((0, &(0.0, 0.0)));
        let n = self.fits.len() as f64;
        let worse_by = |i: usize| {
            let d: Vec<f64> = self.fits.iter().map(|f| f[best] - f[i]).collect();
            let mean = d.iter().sum::<f64>() / n;
            let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
            (mean, (var / n).sqrt())
        };
        let chosen = (0..best).find(|&i| {
            let (mean, se) = worse_by(i);
            mean <= se
        });
        let mut s = self.trials[chosen.unwrap_or(best)].0;
        if chosen.is_none() && best > 0 && best + 1 < self.trials.len() {
            let (l, c, r) = (self.trials[best - 1].1, self.trials[best].1, self.trials[best + 1].1);
            let denom = l - 2.0 * c + r;
            if denom < 0.0 {
                let step = self.trials[1].0 - self.trials[0].0;
                s += (0.5 * (l - r) / denom).clamp(-0.5, 0.5) * step;
            }
        }
        self.found = Some(s.max(0.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::projection::{reading_window_with, WindowOptions};
    use crate::rig::Rig;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    /// The demo's rig seen from above, and the reading window of its first wheel there.
    fn setup() -> (Rig, CameraFromTag, Window) {
        let camera = Camera::centred(640, 480, 700.0, [0.0; 5]);
        let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/demo/rig.json")).unwrap();
        // Looking straight down at the tag 0.7 m below (tag z towards the camera).
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let pose = CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.7), rotation));
        let window = reading_window_with(
            &camera,
            &pose,
            &rig.robots[0],
            &rig.robots[0].wheels[0],
            &WindowOptions { per_bit: 3, bits: 40, lines: 7, fixed_lines: false },
        );
        (rig, pose, window)
    }

    /// The pose `dx` metres along the tag's x (the wheels' forward) from `pose`.
    fn moved(pose: &CameraFromTag, dx: f64) -> CameraFromTag {
        let iso = pose.isometry();
        let step = iso.rotation * Vector3::new(dx, 0.0, 0.0);
        CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::from(iso.translation.vector + step), iso.rotation))
    }

    #[test]
    fn a_rolling_wheel_seen_from_above_slides_two_radii_a_radian() {
        // Driving forward at 0.3 m/s: the tread's top passes under the camera
        // at twice the speed (rolling, and the robot's own move), so the code
        // at the window's centre changes at 2 v / (2 pi R / K) bits a second.
        let (rig, now, window) = setup();
        let wheel = &rig.robots[0].wheels[0];
        assert!((wheel.forward.x.abs() - 1.0).abs() < 1e-9, "the demo's wheels roll along x");
        let v = 0.3 * wheel.forward.x;
        let dt = 1.0 / 30.0;
        let last = moved(&now, -v * dt);
        let rate = rolling_rate(wheel, &last, &now, dt);
        assert!((rate + 0.3 / wheel.radius).abs() < 1e-6, "rolling rate {rate}");
        let rates = code_rates(wheel, &window, &last, &now, dt, rate).unwrap();
        let bit = TAU * wheel.radius / wheel.codebook.length() as f64;
        let centre = f64::from(rates[rates.len() / 2]);
        assert!((centre.abs() - 2.0 * 0.3 / bit).abs() / (0.6 / bit) < 0.03, "centre {centre} bits/s, want {}", 0.6 / bit);
        // Away from the top the robot's move slides the ray over more code.
        assert!(f64::from(rates[0]).abs() > centre.abs() && f64::from(rates[rates.len() - 1]).abs() > centre.abs());
        // Standing still nothing slides.
        let still = code_rates(wheel, &window, &now, &now, dt, 0.0).unwrap();
        assert!(still.iter().all(|r| r.abs() < 1e-6));
    }

    #[test]
    fn auto_exposure_keeps_the_best_fitting_one() {
        let (rig, now, window) = setup();
        let wheel = &rig.robots[0].wheels[0];
        let mut motion = WheelMotion::new(Exposure::Auto);
        let dt = 1.0 / 30.0;
        assert!(motion.frame(wheel, &window, 0.0, &now, None).is_none(), "no motion in the first frame");
        let mut pose = now;
        for f in 1..=EXPOSURE_FRAMES {
            pose = moved(&pose, 0.3 * dt);
            let m = motion.frame(wheel, &window, f as f64 * dt, &pose, None).unwrap();
            assert!(m.counts);
            assert_eq!(m.exposures.len(), EXPOSURE_STEPS + 1);
            // Fits peaked at 0.6 of the frame interval.
            let fits: Vec<f64> = m.exposures.iter().map(|&e| 1.0 - (e / dt - 0.6).powi(2)).collect();
            motion.add_fits(&fits);
        }
        let found = motion.exposure_s().unwrap();
        assert!((found / dt - 0.6).abs() < 0.02, "found {} of the interval", found / dt);
        // A long gap: the motion is unknown for a frame.
        assert!(motion.frame(wheel, &window, 10.0, &pose, None).is_none());
    }

    #[test]
    fn an_exposure_found_on_another_wheel_ends_the_search() {
        let (rig, now, window) = setup();
        let wheel = &rig.robots[0].wheels[0];
        let mut motion = WheelMotion::new(Exposure::Auto);
        let dt = 1.0 / 30.0;
        motion.frame(wheel, &window, 0.0, &now, None);
        let pose = moved(&now, 0.3 * dt);
        assert_eq!(motion.frame(wheel, &window, dt, &pose, None).unwrap().exposures.len(), EXPOSURE_STEPS + 1, "searching");
        motion.adopt(Some(0.012));
        let m = motion.frame(wheel, &window, 2.0 * dt, &moved(&pose, 0.3 * dt), None).unwrap();
        assert_eq!((m.exposures, m.counts), (vec![0.012], false), "the adopted exposure alone, not counted");
        assert_eq!((motion.exposure_s(), motion.found_s()), (Some(0.012), None), "adopted, not found here");
        // Adopting none goes back to the search.
        motion.adopt(None);
        let m = motion.frame(wheel, &window, 3.0 * dt, &moved(&pose, 0.6 * dt), None).unwrap();
        assert_eq!(m.exposures.len(), EXPOSURE_STEPS + 1);
    }

    #[test]
    fn the_wheels_that_moved_most_search_and_the_others_follow_the_lead() {
        let (rig, now, window) = setup();
        let wheel = &rig.robots[0].wheels[0];
        let dt = 1.0 / 30.0;
        // Six wheels, the k-th driving at 0.25 + 0.05 k m/s but the first, which stands still.
        let mut wheels: Vec<WheelMotion> = (0..6).map(|_| WheelMotion::new(Exposure::Auto)).collect();
        wheels.iter_mut().for_each(|m| assert!(m.frame(wheel, &window, 0.0, &now, None).is_none()));
        let searchers = |wheels: &[WheelMotion], read: &[bool]| {
            exposure_searchers(&wheels.iter().zip(read).map(|(m, &r)| r.then_some(m)).collect::<Vec<_>>())
        };
        // Before anything moved: the first in order.
        assert_eq!(searchers(&wheels, &[true; 6]), [true, true, true, true, false, false]);
        for (k, m) in wheels.iter_mut().enumerate() {
            let speed = if k == 0 { 0.0 } else { 0.25 + 0.05 * k as f64 };
            let f = m.frame(wheel, &window, dt, &moved(&now, speed * dt), None).unwrap();
            assert_eq!(f.exposures.len(), EXPOSURE_STEPS + 1, "all search while none follows");
        }
        assert!(wheels[0].moved() == 0.0 && wheels[1].moved() > 0.0 && wheels[5].moved() > wheels[4].moved());
        // Now the four that moved most, the wheels not read left out.
        assert_eq!(searchers(&wheels, &[true; 6]), [false, false, true, true, true, true]);
        assert_eq!(searchers(&wheels, &[true, true, true, false, true, true]), [false, true, true, false, true, true]);
        // The fastest parks: within a few frames it gives its place up to
        // the slowest that still drives.
        let mut parked = wheels.clone();
        for f in 2..8 {
            for (k, m) in parked.iter_mut().enumerate().skip(1) {
                let at = if k == 5 { 1.0 } else { f as f64 };
                m.frame(wheel, &window, f as f64 * dt, &moved(&now, (0.25 + 0.05 * k as f64) * at * dt), None);
            }
        }
        assert_eq!(searchers(&parked, &[true; 6]), [false, true, true, true, true, false], "wheel 5 parked");
        // A follower decodes with the lead (none yet: no smear), counts
        // nothing towards its own search, and still adds up its motion.
        let m = &mut wheels[1];
        let before = (m.moved(), m.evidence());
        m.follow(Some(None));
        let f = m.frame(wheel, &window, 2.0 * dt, &moved(&now, 0.6 * dt), None).unwrap();
        assert_eq!((f.exposures, f.counts), (vec![0.0], false));
        m.follow(Some(Some(0.004)));
        let f = m.frame(wheel, &window, 3.0 * dt, &moved(&now, 0.9 * dt), None).unwrap();
        assert_eq!((f.exposures, f.counts), (vec![0.004], false));
        assert!(m.moved() > before.0 && m.evidence() == before.1);
        // Searching again, it tries every exposure; the lead is its best so far.
        m.follow(None);
        let f = m.frame(wheel, &window, 4.0 * dt, &moved(&now, 1.2 * dt), None).unwrap();
        assert_eq!(f.exposures.len(), EXPOSURE_STEPS + 1);
        assert_eq!(m.leading_s(), None, "no fits added yet");
        let fits: Vec<f64> = f.exposures.iter().map(|&e| 1.0 - (e / dt - 0.3).powi(2)).collect();
        m.add_fits(&fits);
        assert!((m.leading_s().unwrap() / dt - 0.3).abs() < 1e-9);
    }

    #[test]
    fn fits_that_no_exposure_improves_keep_none() {
        // Noise alone makes some exposure best; it is not better than none
        // by more than its standard error, so none is kept.
        let (rig, now, window) = setup();
        let wheel = &rig.robots[0].wheels[0];
        let mut motion = WheelMotion::new(Exposure::Auto);
        let dt = 1.0 / 30.0;
        motion.frame(wheel, &window, 0.0, &now, None);
        let mut pose = now;
        let mut state = 12345u64;
        for f in 1..=EXPOSURE_FRAMES {
            pose = moved(&pose, 0.3 * dt);
            let m = motion.frame(wheel, &window, f as f64 * dt, &pose, None).unwrap();
            let fits: Vec<f64> = m
                .exposures
                .iter()
                .map(|_| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    0.8 + 0.01 * ((state >> 33) as f64 / (1u64 << 31) as f64 - 0.5)
                })
                .collect();
            motion.add_fits(&fits);
        }
        assert_eq!(motion.exposure_s(), Some(0.0));
        assert!(motion.evidence() > 3.0 * EXPOSURE_FRAMES as f64);
    }

    #[test]
    fn exposures_parse_as_milliseconds_or_auto() {
        assert_eq!("auto".parse::<Exposure>().unwrap(), Exposure::Auto);
        assert_eq!("20".parse::<Exposure>().unwrap(), Exposure::Given(0.02));
        for bad in ["-1", "fast", "nan", "1e9"] {
            assert!(bad.parse::<Exposure>().is_err(), "{bad}");
        }
    }
}
