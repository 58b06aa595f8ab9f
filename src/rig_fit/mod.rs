//! Fitting a rig to a recording (`codewheel rig fit`): each wheel's centre,
//! axle direction and optionally radius, measured by the decoder's own
//! evidence instead of a ruler. It sits after the pose stage of the
//! [`crate::pipeline`]: each frame's tag pose is found once with the rough
//! rig and held fixed; for a candidate geometry the wheel's reading window
//! is projected ([`crate::projection`]), sampled ([`crate::sampling`]) and
//! decoded ([`crate::decode`]), and the objective is the decoder's
//! correlation at its peak (`fit`, refined by a parabola through the
//! neighbouring shifts), averaged over the frames. The wheel angle of each
//! frame is a nuisance parameter: the decoder maximises over it. At the true
//! geometry the sampled pattern is sharpest and the peak highest.
//!
//! Parameters, in the rough wheel's own frame (`a` axle, `u` up, `f`
//! forward): the centre moved along `a` (the strip's axial offset on the
//! tread: with a strip glued off centre the same as the wheel sitting
//! there), along `u` and along `f` (mm); the axle turned about `u` (yaw)
//! and about `f` (roll, which tilts `up` with it; degrees); the radius
//! (percent). The search: two rounds of scans along each parameter over
//! the rough rig's likely errors, then Nelder-Mead, restarted once; all of
//! it deterministic. With two or more strips, the axial offset, yaw and
//! roll are then fitted again from where the strips meet in the image
//! ([`boundary`]: the decoder's correlation hardly sees them, and is
//! biased there), and the others refitted by the correlation with those held. The uncertainty is the spread of the fits on four
//! interleaved quarters of the frames (each from the coarse search's best), over 2
//! (the full set has four times the frames). A wheel is refused when it
//! is seen in too few frames, does not turn, or when the objective is flat
//! along a parameter or the quarters disagree by more than
//! [`MAX_SPREAD`] units.

pub mod boundary;
pub mod report;
pub mod search;
pub mod write;

use crate::camera::{Camera, Response};
use crate::decode::{DecodeOptions, Decoder};
use crate::error::{Error, Result};
use crate::geometry::CameraFromTag;
use crate::pipeline::{ReaderOptions, MIN_FIT, MIN_VALID_FRACTION};
use crate::projection::{reading_window_with, Window, WindowOptions, MIN_FACING_COS};
use crate::rig::{Rig, Robot, Wheel};
use crate::sampling::sample;
use image::GrayImage;
use nalgebra::{Rotation3, Unit, Vector3};
use rayon::prelude::*;
use std::f64::consts::TAU;

/// The fitted parameters' names, in order, with their units.
pub const PARAMETERS: [(&str, &str); 6] =
    [("axial", "mm"), ("up", "mm"), ("forward", "mm"), ("yaw", "deg"), ("roll", "deg"), ("radius", "%")];
/// Coarse scans: the half range and the step of each parameter (its units):
/// twice the errors of a careful ruler measurement (3 mm, 3 degrees, 2%).
const COARSE: [(f64, f64); 6] = [(6.0, 1.0), (5.0, 1.0), (5.0, 1.0), (5.0, 1.0), (5.0, 1.0), (4.0, 1.0)];
/// Nelder-Mead: the initial step (units), the evaluations allowed, and the tolerances.
const NM_STEP: f64 = 0.6;
const NM_EVALS: usize = 500;
const NM_F_TOL: f64 = 1e-7;
const NM_X_TOL: f64 = 0.01;
/// The quarters' refits start from the coarse search's best, as the full fit does.
const QUARTER_EVALS: usize = 300;
/// Step (units) of the curvature's second differences at the optimum.
const CURVATURE_STEP: f64 = 0.5;
/// Least drop of the mean fit over `CURVATURE_STEP` either side for a
/// parameter to count as constrained.
pub const MIN_CURVATURE_DROP: f64 = 2e-5;
/// Most spread (units) of the quarters' fits for a parameter to count as constrained.
pub const MAX_SPREAD: f64 = 1.5;
/// Least frames showing a wheel.
pub const MIN_FRAMES: usize = 8;
/// Least span of the angles a wheel is read at over the frames (those
/// whose fit passes [`MIN_FIT`]), in bits: a wheel that turns less shows
/// the same few bits in every frame, the read angles scattered by a bit or
/// so of noise.
pub const MIN_TURN_BITS: f64 = 5.0;

/// One frame of the recording: its image and the poses of the robots seen.
#[derive(Clone, Debug)]
pub struct PosedFrame {
    /// Frame index in the recording.
    pub index: u64,
    /// The grey image.
    pub image: GrayImage,
    /// Robot (rig index) and its tag's pose.
    pub poses: Vec<(usize, CameraFromTag)>,
}

/// Fit settings.
#[derive(Clone, Debug)]
pub struct FitConfig {
    /// Window of the objective.
    pub window: WindowOptions,
    /// Decoder of the objective (NCC: its `fit` is the correlation).
    pub decode: DecodeOptions,
    /// Fit the radius too.
    pub radius: bool,
    /// Most frames per wheel in the objective (spread evenly over those that show it).
    pub max_frames: usize,
    /// Set `zero_offset` so the wheel reads 0 in this frame (its index).
    pub zero_frame: Option<u64>,
}

/// Bits of the objective's window: longer than the reader's 40 (about 63
/// degrees either side of the reading point on a wheel of K = 170), so that
/// the tread's curvature (radius, roll of the axle against its axial offset)
/// shows more.
pub const FIT_WINDOW_BITS: usize = 60;

impl Default for FitConfig {
    fn default() -> Self {
        // The lines fixed: a count that followed the strip's width in the
        // image would make the objective jump as the geometry moves.
        let window = WindowOptions { bits: FIT_WINDOW_BITS, fixed_lines: true, ..ReaderOptions::BEST.window };
        FitConfig { window, decode: ReaderOptions::BEST.decode, radius: true, max_frames: 48, zero_frame: None }
    }
}

/// One wheel's fit.
#[derive(Clone, Debug)]
pub struct WheelFit {
    /// Robot (rig index).
    pub robot: usize,
    /// Wheel (the robot's index).
    pub wheel: usize,
    /// `robot/wheel`.
    pub name: String,
    /// The fitted wheel.
    pub fitted: Wheel,
    /// The parameters ([`PARAMETERS`] order and units) from the rough wheel.
    pub change: [f64; 6],
    /// Their uncertainty (one sigma, same units; 0 for a parameter not fitted).
    pub sigma: [f64; 6],
    /// Which parameters were fitted.
    pub fitted_mask: [bool; 6],
    /// Mean decoder fit over the frames: the rough wheel's and the fitted one's.
    pub objective: (f64, f64),
    /// Frames used.
    pub frames: usize,
    /// Span of the angles read over those frames, degrees.
    pub turn_deg: f64,
    /// Objective evaluations.
    pub evaluations: usize,
}

/// What the fit reports while it runs: a wheel, a stage, and the
/// evaluations so far for that wheel.
pub type Progress<'a> = &'a (dyn Fn(&str, &str, usize) + Sync);

/// The wheel of `rough` moved by `x` ([`PARAMETERS`] order and units).
pub fn moved_wheel(rough: &Wheel, x: &[f64]) -> Wheel {
    let p = |i: usize| x.get(i).copied().unwrap_or(0.0);
    let (a0, u0, f0) = (rough.axle.into_inner(), rough.up.into_inner(), rough.forward.into_inner());
    let turn = Rotation3::from_axis_angle(&rough.up, p(3).to_radians()) * Rotation3::from_axis_angle(&rough.forward, p(4).to_radians());
    let axle = Unit::new_normalize(turn * a0);
    let up = Unit::new_normalize(turn * u0);
    let forward = Unit::new_normalize(up.cross(&axle));
    Wheel {
        center: rough.center + 1e-3 * (p(0) * a0 + p(1) * u0 + p(2) * f0),
        axle,
        up,
        forward,
        radius: rough.radius * (1.0 + p(5) / 100.0),
        ..rough.clone()
    }
}

/// The objective's evaluation of one frame: the refined peak correlation
/// and the wheel angle there (radians, before `zero_offset`).
fn frame_score(
    camera: &Camera,
    robot: &Robot,
    wheel: usize,
    pose: &CameraFromTag,
    image: &GrayImage,
    window: &WindowOptions,
    work: &mut Work,
) -> Option<(f64, f64)> {
    let mut win = reading_window_with(camera, pose, robot, &robot.wheels[wheel], window);
    window_score(&mut win, image, camera.response, work)
}

/// [`frame_score`] of a laid-out window (its points masked as sampled).
fn window_score(win: &mut Window, image: &GrayImage, response: Response, work: &mut Work) -> Option<(f64, f64)> {
    if win.facing < MIN_FACING_COS {
        return None;
    }
    sample(image, win, &mut work.values, &mut work.mask, response);
    let usable = work.mask.iter().filter(|&&v| v).count() as f64 / work.mask.len().max(1) as f64;
    if usable < MIN_VALID_FRACTION {
        return None;
    }
    let d = work.decoder.decode(&work.values, &work.mask)?;
    if !d.fit.is_finite() {
        return None;
    }
    // The peak's value refined by the parabola through its neighbours, so
    // the objective moves smoothly with the geometry between shifts.
    let s = work.decoder.scores();
    let pk = s.len();
    let (b, &c1) = s.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    let (l, r) = (f64::from(s[(b + pk - 1) % pk]), f64::from(s[(b + 1) % pk]));
    let c1 = f64::from(c1);
    let denom = l - 2.0 * c1 + r;
    let vertex = if denom < 0.0 { c1 - (l - r) * (l - r) / (8.0 * denom) } else { c1 };
    let fit = if c1 > 0.0 { d.fit * vertex / c1 } else { d.fit };
    Some((fit, work.decoder.angle(&d, win.alpha_start)))
}

/// A worker's decoder and buffers.
#[derive(Clone)]
struct Work {
    decoder: Decoder,
    values: Vec<f32>,
    mask: Vec<bool>,
}

/// One wheel's problem: the frames that show it, with their poses.
struct Problem<'a> {
    camera: &'a Camera,
    robot: &'a Robot,
    wheel: usize,
    frames: Vec<(&'a GrayImage, CameraFromTag, u64)>,
    window: WindowOptions,
    work: Work,
    mask: [bool; 6],
    /// The values of the parameters that are not free.
    base: [f64; 6],
}

impl Problem<'_> {
    /// The full parameter vector from the free ones.
    fn expand(&self, free: &[f64]) -> [f64; 6] {
        let mut x = self.base;
        let mut it = free.iter();
        for (xi, &m) in x.iter_mut().zip(&self.mask) {
            if m {
                *xi = *it.next().unwrap_or(&0.0);
            }
        }
        x
    }

    /// The free parameters of the full vector `x` (the inverse of [`Problem::expand`]).
    fn free_of(&self, x: &[f64; 6]) -> Vec<f64> {
        x.iter().zip(&self.mask).filter(|(_, &m)| m).map(|(v, _)| *v).collect()
    }

    /// Per frame of `subset` (indices into the frames): the score and angle at `x`.
    fn scores(&self, x: &[f64; 6], subset: &[usize]) -> Vec<Option<(f64, f64)>> {
        let mut robot = self.robot.clone();
        robot.wheels[self.wheel] = moved_wheel(&self.robot.wheels[self.wheel], x);
        subset
            .par_iter()
            .map_init(
                || self.work.clone(),
                |work, &i| {
                    let (image, pose, _) = &self.frames[i];
                    frame_score(self.camera, &robot, self.wheel, pose, image, &self.window, work)
                },
            )
            .collect()
    }

    /// The mean refined fit over `subset` at `x` (a frame not read counts 0).
    fn objective(&self, x: &[f64; 6], subset: &[usize]) -> f64 {
        let s = self.scores(x, subset);
        s.iter().map(|v| v.map_or(0.0, |(f, _)| f.max(0.0))).sum::<f64>() / subset.len().max(1) as f64
    }

    /// How well the strips' boundaries sit where `x` puts them, over
    /// `subset`: minus the mean robust loss of each crossing's offset
    /// ([`boundary::crossings`]), a boundary section not measured (the
    /// frame not decoded, or no crossing) counting the loss's ceiling, 1.
    fn boundary_objective(&self, x: &[f64; 6], subset: &[usize]) -> f64 {
        let mut robot = self.robot.clone();
        robot.wheels[self.wheel] = moved_wheel(&self.robot.wheels[self.wheel], x);
        let slots = (robot.wheels[self.wheel].codebook.strips().max(1) - 1) * boundary::SECTIONS;
        let loss: f64 = subset
            .par_iter()
            .map_init(
                || self.work.clone(),
                |work, &i| {
                    let (image, pose, _) = &self.frames[i];
                    let wheel = &robot.wheels[self.wheel];
                    // One layout for both: the decoder samples (and masks) a copy.
                    let win = reading_window_with(self.camera, pose, &robot, wheel, &self.window);
                    let found = match window_score(&mut win.clone(), image, self.camera.response, work) {
                        Some((fit, theta)) if fit >= MIN_FIT => boundary::crossings(self.camera, wheel, pose, image, &win, theta),
                        _ => Vec::new(),
                    };
                    let c2 = BOUNDARY_SCALE * BOUNDARY_SCALE;
                    found.iter().map(|r| r * r / (r * r + c2)).sum::<f64>() + slots.saturating_sub(found.len()) as f64
                },
            )
            .sum();
        -loss / (subset.len() * slots).max(1) as f64
    }
}

/// Scale (metres) of the boundary crossings' robust loss
/// (`r^2 / (r^2 + c^2)`): offsets well under it count as squares, a wild
/// one (a misdecoded frame) at most 1.
const BOUNDARY_SCALE: f64 = 1e-3;

/// Fits the wheels `which` (robot and wheel indices of `rig`) to `frames`
/// seen by `camera`, one after the other (each evaluation runs its frames
/// in parallel).
///
/// # Errors
/// [`Error::RigFit`] when the recording does not determine a wheel: too few
/// frames show it, it does not turn, or a parameter is not constrained.
pub fn fit_wheels(
    camera: &Camera,
    rig: &Rig,
    frames: &[PosedFrame],
    which: &[(usize, usize)],
    config: &FitConfig,
    progress: Progress<'_>,
) -> Result<Vec<WheelFit>> {
    which.iter().map(|&(r, w)| fit_wheel(camera, rig, frames, r, w, config, progress)).collect()
}

/// Fits wheel `w` of robot `r`; see [`fit_wheels`].
///
/// # Errors
/// As [`fit_wheels`].
pub fn fit_wheel(
    camera: &Camera,
    rig: &Rig,
    frames: &[PosedFrame],
    r: usize,
    w: usize,
    config: &FitConfig,
    progress: Progress<'_>,
) -> Result<WheelFit> {
    let robot = rig.robots.get(r).ok_or_else(|| Error::InvalidParameter(format!("the rig has no robot {r}")))?;
    let rough = robot.wheels.get(w).ok_or_else(|| Error::InvalidParameter(format!("robot {:?} has no wheel {w}", robot.name)))?;
    let name = format!("{}/{}", robot.name, rough.name);
    let refuse = |reason: String| Error::RigFit { wheel: name.clone(), reason };
    let mut decode = config.decode;
    decode.ncc = true;
    let work = Work {
        decoder: Decoder::with_options(&rough.codebook, config.window.per_bit, config.window.bits_for(&rough.codebook), decode),
        values: Vec::new(),
        mask: Vec::new(),
    };
    let shown = showing_the_tread(camera, frames, r, rough, robot, config);
    if shown.len() < MIN_FRAMES {
        return Err(refuse(format!(
            "only {} frames show its tread (its tag seen, the tread facing the camera); at least {MIN_FRAMES} are needed: \
             record longer, with the wheel in view",
            shown.len()
        )));
    }
    let take = config.max_frames.max(MIN_FRAMES).min(shown.len());
    let chosen: Vec<_> = (0..take).map(|i| shown[i * shown.len() / take]).collect();
    let mask = [true, true, true, true, true, config.radius];
    let mut problem = Problem { camera, robot, wheel: w, frames: chosen, window: config.window, work, mask, base: [0.0; 6] };
    let all: Vec<usize> = (0..problem.frames.len()).collect();
    let free = mask.iter().filter(|&&m| m).count();
    let evals = std::sync::atomic::AtomicUsize::new(0);
    let eval = |p: &Problem, x: &[f64], subset: &[usize]| {
        let n = evals.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if n.is_multiple_of(16) {
            progress(&name, "searching", n);
        }
        p.objective(&p.expand(x), subset)
    };
    // Coarse: scans along each parameter, strongest first, twice.
    let mut x = vec![0.0; free];
    let start = eval(&problem, &x, &all);
    let mut fx = start;
    progress(&name, "coarse search", 0);
    for _ in 0..2 {
        let mut j = 0;
        for (i, &(half, step)) in COARSE.iter().enumerate() {
            if !mask[i] {
                continue;
            }
            fx = search::scan(&mut |v: &[f64]| eval(&problem, v, &all), &mut x, fx, j, half, step);
            j += 1;
        }
    }
    // Does it turn? The angles read at the coarse geometry.
    let k = rough.codebook.length() as f64;
    let angles: Vec<f64> =
        problem.scores(&problem.expand(&x), &all).iter().flatten().filter(|(fit, _)| *fit >= MIN_FIT).map(|&(_, a)| a).collect();
    let turn = angle_span(&angles);
    if turn * k / TAU < MIN_TURN_BITS {
        return Err(refuse(format!(
            "it does not turn: over {} frames its angle stays within {:.1} degrees ({:.1} bits); the fit needs at least {MIN_TURN_BITS} bits \
             ({:.0} degrees): record the robot driving so that every wheel turns",
            angles.len(),
            turn.to_degrees(),
            turn * k / TAU,
            MIN_TURN_BITS * 360.0 / k
        )));
    }
    progress(&name, "local search", evals.load(std::sync::atomic::Ordering::Relaxed));
    let mut f = |v: &[f64]| eval(&problem, v, &all);
    let (x1, _, _) = search::nelder_mead(&mut f, &x, NM_STEP, NM_EVALS, NM_F_TOL, NM_X_TOL);
    let (x2, best, _) = search::nelder_mead(&mut f, &x1, NM_STEP / 2.0, NM_EVALS, NM_F_TOL, NM_X_TOL);
    // Curvature along each parameter: a flat objective does not constrain it.
    progress(&name, "uncertainty", evals.load(std::sync::atomic::Ordering::Relaxed));
    check_curvature(&mask, &x2, best, |xs| eval(&problem, xs, &all)).map_err(refuse)?;
    // The spread over four interleaved quarters, each refitted from the full fit.
    let quarters: Vec<Vec<f64>> = quarter_subsets(&all)
        .iter()
        .map(|subset| search::nelder_mead(&mut |v: &[f64]| eval(&problem, v, subset), &x, NM_STEP, QUARTER_EVALS, NM_F_TOL, NM_X_TOL).0)
        .collect();
    let mut full = problem.expand(&x2);
    let mut best = best;
    let mut sigma = [0.0; 6];
    quarter_sigma(&quarters, &mask, &mut sigma).map_err(|(i, sd)| refuse(spread_reason(i, sd)))?;
    if rough.codebook.strips() >= 2 {
        // The axial offset and the axle's direction from where the strips
        // meet ([`boundary`]); then the others again from the decoder's fit,
        // with those held.
        progress(&name, "strip boundaries", evals.load(std::sync::atomic::Ordering::Relaxed));
        let along = [true, false, false, true, true, false];
        (problem.mask, problem.base) = (along, full);
        let start = problem.free_of(&full);
        let beval = |p: &Problem, v: &[f64], subset: &[usize]| {
            evals.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            p.boundary_objective(&p.expand(v), subset)
        };
        let (xb, _, _) = search::nelder_mead(&mut |v: &[f64]| beval(&problem, v, &all), &start, NM_STEP, NM_EVALS, NM_F_TOL, NM_X_TOL);
        let quarters: Vec<Vec<f64>> = quarter_subsets(&all)
            .iter()
            .map(|subset| {
                search::nelder_mead(&mut |v: &[f64]| beval(&problem, v, subset), &xb, NM_STEP, QUARTER_EVALS, NM_F_TOL, NM_X_TOL).0
            })
            .collect();
        quarter_sigma(&quarters, &along, &mut sigma).map_err(|(i, sd)| refuse(spread_reason(i, sd)))?;
        full = problem.expand(&xb);
        progress(&name, "local search", evals.load(std::sync::atomic::Ordering::Relaxed));
        let across = [false, true, true, false, false, config.radius];
        (problem.mask, problem.base) = (across, full);
        let start = problem.free_of(&full);
        let (xc, fc, _) =
            search::nelder_mead(&mut |v: &[f64]| eval(&problem, v, &all), &start, NM_STEP / 2.0, NM_EVALS, NM_F_TOL, NM_X_TOL);
        full = problem.expand(&xc);
        best = fc;
        (problem.mask, problem.base) = (mask, [0.0; 6]);
    }
    let mut fitted = moved_wheel(rough, &full);
    if let Some(zf) = config.zero_frame {
        fitted.zero_offset = zero_offset(&mut problem, &full, &shown, frames, zf).map_err(refuse)?;
    }
    progress(&name, "done", evals.load(std::sync::atomic::Ordering::Relaxed));
    Ok(WheelFit {
        robot: r,
        wheel: w,
        name: name.clone(),
        fitted,
        change: full,
        sigma,
        fitted_mask: mask,
        objective: (start, best),
        frames: problem.frames.len(),
        turn_deg: turn.to_degrees(),
        evaluations: evals.load(std::sync::atomic::Ordering::Relaxed),
    })
}

/// The frames whose pose puts the rough wheel's tread in view: each frame's
/// image, the robot's pose and the frame's index.
fn showing_the_tread<'f>(
    camera: &Camera,
    frames: &'f [PosedFrame],
    r: usize,
    rough: &Wheel,
    robot: &Robot,
    config: &FitConfig,
) -> Vec<(&'f GrayImage, CameraFromTag, u64)> {
    let mut shown = Vec::new();
    for f in frames {
        let Some((_, pose)) = f.poses.iter().find(|(k, _)| *k == r) else { continue };
        let win = reading_window_with(camera, pose, robot, rough, &config.window);
        if win.facing >= MIN_FACING_COS && win.valid_fraction() >= MIN_VALID_FRACTION {
            shown.push((&f.image, *pose, f.index));
        }
    }
    shown
}

/// Refuses a fit at `x` (free parameters of `mask`, objective `best`)
/// along whose parameters the objective `eval` is flat: the recording does
/// not constrain them.
fn check_curvature(mask: &[bool; 6], x: &[f64], best: f64, mut eval: impl FnMut(&[f64]) -> f64) -> std::result::Result<(), String> {
    let mut j = 0;
    for (i, &m) in mask.iter().enumerate() {
        if !m {
            continue;
        }
        let mut xs = x.to_vec();
        xs[j] += CURVATURE_STEP;
        let up = eval(&xs);
        xs[j] -= 2.0 * CURVATURE_STEP;
        let down = eval(&xs);
        let drop = best - 0.5 * (up + down);
        if drop < MIN_CURVATURE_DROP {
            return Err(format!(
                "the recording does not constrain its {} ({}): the decoder's fit changes by {drop:.1e} over {CURVATURE_STEP} {} either side \
                 (at least {MIN_CURVATURE_DROP:.0e} is needed); record a drive that shows the wheel from more directions{}",
                PARAMETERS[i].0,
                PARAMETERS[i].1,
                PARAMETERS[i].1,
                if i == 5 { ", or leave the radius out" } else { "" }
            ));
        }
        j += 1;
    }
    Ok(())
}

/// The wheel's angle at frame `zf` (`--zero-frame`) read with the fitted
/// geometry `full`: the zero frame need not be one of the frames the fit
/// used, any frame of `shown` (those that show the tread) will do.
fn zero_offset<'a>(
    problem: &mut Problem<'a>,
    full: &[f64; 6],
    shown: &[(&'a GrayImage, CameraFromTag, u64)],
    frames: &[PosedFrame],
    zf: u64,
) -> std::result::Result<f64, String> {
    let Some(zero) = shown.iter().find(|f| f.2 == zf) else {
        let reason = if frames.iter().any(|f| f.index == zf) {
            "does not show its tread (its tag not seen, or the tread not facing the camera)"
        } else {
            "is not in the recording"
        };
        return Err(format!("frame {zf} (--zero-frame) {reason}; pick a frame that shows the wheel"));
    };
    problem.frames.push(*zero);
    let theta = problem.scores(full, &[problem.frames.len() - 1])[0].map(|(_, a)| a);
    problem.frames.pop();
    let Some(theta) = theta else { return Err(format!("frame {zf} (--zero-frame) cannot be decoded")) };
    Ok(theta.rem_euclid(TAU))
}

/// The four interleaved quarters of the frames `all` (every fourth, from each of the first four).
fn quarter_subsets(all: &[usize]) -> [Vec<usize>; 4] {
    std::array::from_fn(|q| all.iter().copied().filter(|i| i % 4 == q).collect())
}

/// The spread of the quarters' fits (free parameters of `mask`, in order)
/// into `sigma`: half their standard deviation (the full set has four times
/// the frames). `Err((parameter, spread))` for the first parameter whose
/// spread exceeds [`MAX_SPREAD`].
fn quarter_sigma(quarters: &[Vec<f64>], mask: &[bool; 6], sigma: &mut [f64; 6]) -> std::result::Result<(), (usize, f64)> {
    let n = quarters.len() as f64;
    for (j, i) in (0..6).filter(|&i| mask[i]).enumerate() {
        let mean = quarters.iter().map(|q| q[j]).sum::<f64>() / n;
        let sd = (quarters.iter().map(|q| (q[j] - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        if sd > MAX_SPREAD {
            return Err((i, sd));
        }
        sigma[i] = sd / 2.0;
    }
    Ok(())
}

fn spread_reason(i: usize, sd: f64) -> String {
    format!(
        "the recording does not constrain its {}: fits on quarters of the frames spread by {sd:.2} {} (at most {MAX_SPREAD} is trusted); \
         record longer, with the wheel turning and the robot moving about the image",
        PARAMETERS[i].0, PARAMETERS[i].1
    )
}

/// The span (radians) of angles on the circle: `2 pi` minus the largest gap.
pub fn angle_span(angles: &[f64]) -> f64 {
    if angles.len() < 2 {
        return 0.0;
    }
    let mut a: Vec<f64> = angles.iter().map(|v| v.rem_euclid(TAU)).collect();
    a.sort_by(f64::total_cmp);
    let mut gap = a[0] + TAU - a[a.len() - 1];
    for p in a.windows(2) {
        gap = gap.max(p[1] - p[0]);
    }
    TAU - gap
}

/// The rig with each fit's wheel replaced by its fitted one.
pub fn fitted_rig(rig: &Rig, fits: &[WheelFit]) -> Rig {
    let mut out = rig.clone();
    for f in fits {
        out.robots[f.robot].wheels[f.wheel] = f.fitted.clone();
    }
    out
}

/// The updates [`write::write_rig`] takes for every wheel of `rig`, in rig order.
pub fn updates(rig: &Rig) -> Vec<write::WheelUpdate> {
    rig.robots
        .iter()
        .flat_map(|r| r.wheels.iter())
        .map(|w| write::WheelUpdate {
            center: w.center,
            axle: w.axle.into_inner(),
            up: w.up.into_inner(),
            radius: w.radius,
            zero_offset: w.zero_offset,
        })
        .collect()
}

/// The angle between two axles, degrees.
pub fn axle_error_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.normalize().dot(&b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_span_is_the_circle_less_the_largest_gap() {
        assert_eq!(angle_span(&[1.0]), 0.0);
        assert!((angle_span(&[0.1, 0.3, 0.2]) - 0.2).abs() < 1e-12);
        // Across zero.
        assert!((angle_span(&[TAU - 0.1, 0.1]) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_moved_wheel_keeps_its_frame_orthonormal_and_moves_as_asked() {
        let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/demo/rig.json")).unwrap();
        let rough = &rig.robots[0].wheels[0];
        let m = moved_wheel(rough, &[1.0, -2.0, 0.5, 2.0, -1.0, 1.0]);
        assert!(m.axle.dot(&m.up).abs() < 1e-12 && (m.forward.into_inner() - m.up.cross(&m.axle)).norm() < 1e-12);
        assert!((axle_error_deg(&m.axle, &rough.axle) - (2.0f64.powi(2) + 1.0).sqrt()).abs() < 0.01);
        let d = m.center - rough.center;
        assert!((d.dot(&rough.axle) - 1e-3).abs() < 1e-12 && (d.dot(&rough.up) + 2e-3).abs() < 1e-12);
        assert!((m.radius / rough.radius - 1.01).abs() < 1e-12);
    }
}
