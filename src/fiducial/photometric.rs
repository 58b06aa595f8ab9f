//! Whole-tag photometric alignment: the tag's pose refined by matching its
//! known pattern, all 8 x 8 cells and most of the white ring, to the image.
//!
//! Four corners pin a small tag loosely: a tenth of a pixel of corner error
//! tilts a 50-pixel tag by degrees, and under blur and noise the corners are
//! off by more. The alignment instead makes every pixel of the tag vote. A
//! grid of points on the tag (about one per pixel) is projected through the
//! camera model; at each the image is compared with the tag's pattern
//! blurred by the estimated blur (the pattern is a union of squares, so the
//! blurred pattern is a sum of products of Gaussian CDFs, exactly), scaled
//! by a gain and an offset (the print's contrast and the lighting), in
//! light: the blur happens in light, before the camera's response (sRGB
//! for nearly every camera) encodes it, so a window of the frame around
//! the tag is turned back into light before it is interpolated. (Fitted
//! in the values instead, the response's steep dark end weighs the black
//! side of each edge many times the white, and a blur or smear the model
//! gets a little wrong then pulls every edge outwards: the tag reads near
//! by 0.1-0.2% on sRGB renders.) The six
//! pose parameters and the two photometric ones are found by
//! Levenberg-Marquardt on the Huber-weighted residuals, with the image
//! gradient at each point chained through the projection.
//!
//! The blur is picked from [`BLUR_CANDIDATES_PX`] by the fit itself, and the
//! start from each of the given poses (both IPPE solutions of the corners:
//! the flip a small or frontal tag allows) is fitted a little and the best
//! kept. The fit is reported ([`PhotometricFit::ncc`]) and a caller keeps
//! the result only when it fits the pixels better than where it started.
//! Where two starts end in two minima that fit about as well (the planar
//! flip), the other is reported too ([`PhotometricFit::rival`]) for
//! something off the tag's plane to pick between them.

use super::grid_pass;
use crate::camera::Camera;
use crate::geometry::CameraFromTag;
use crate::response::Curve;
use image::GrayImage;
use nalgebra::{Isometry3, Matrix3, Point2, Point3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};

/// The tag's cells from its centre to the edge of the sampled square: the
/// white ring ends 5 cells out, and its outer 0.4 cells, which the surface
/// around the tag blurs into, are left out.
pub const SAMPLE_HALF_CELLS: f64 = 4.6;
/// Least and largest grid points per side (the grid is about one point a pixel in between).
pub const MIN_GRID: usize = 20;
/// See [`MIN_GRID`].
pub const MAX_GRID: usize = 48;
/// The blurs (Gaussian sigma, pixels, the pixel's own area included) the fit picks from.
pub const BLUR_CANDIDATES_PX: [f64; 6] = [0.5, 0.75, 1.0, 1.35, 1.8, 2.4];
/// The blur of the first iterations, before the blur is picked.
const START_BLUR_PX: f64 = 1.35;
/// Least tag cell (pixels) the alignment works on.
pub const MIN_CELL_PX: f64 = 2.0;
/// Most steps a motion-smeared template averages.
const MAX_SMEAR_STEPS: usize = 24;
/// Huber threshold in robust standard deviations.
const HUBER_K: f64 = 1.5;

/// How far an alignment goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlignOptions {
    /// Iterations for each start before the best start is picked.
    pub start_iterations: usize,
    /// Iterations after the blur is picked.
    pub iterations: usize,
    /// Pick the blur from [`BLUR_CANDIDATES_PX`] (else keep `blur_px`).
    pub estimate_blur: bool,
    /// The blur to start from (pixels).
    pub blur_px: f64,
    /// The floor, when known: the tag's tilt held softly to it.
    pub floor: Option<FloorPrior>,
    /// Motion blur: how far the tag slides over a fixed pixel during the
    /// exposure, in the tag's plane (metres along its x and y); the
    /// template is the pattern averaged along it.
    pub smear_m: [f64; 2],
    /// Part of the tag may be covered (a cable, a hand): points whose
    /// residual passes [`OUTLIER_SIGMAS`] robust standard deviations are
    /// outliers, given no weight, and the gain and offset are fitted to
    /// the rest. Huber's weight alone still lets a covered stretch pull
    /// the pose by millimetres.
    pub covered: bool,
}

/// Residuals past this many robust standard deviations are outliers when
/// part of the tag may be covered ([`AlignOptions::covered`]).
pub const OUTLIER_SIGMAS: f64 = 3.5;

impl AlignOptions {
    /// Single frames: every start fitted, the blur estimated, up to 10 iterations after it, no floor.
    pub const FRAME: AlignOptions = AlignOptions {
        start_iterations: 3,
        iterations: 10,
        estimate_blur: true,
        blur_px: START_BLUR_PX,
        floor: None,
        smear_m: [0.0; 2],
        covered: false,
    };
}

/// Robots drive on a flat floor: a tag mounted face up has its z axis
/// along the floor's normal, give or take the robot's wobble. The prior
/// adds `|z x n|^2 / (2 sin^2 sigma)` to the fit's negative log-likelihood
/// (the photometric residuals counted as independent only once per blur
/// area), which holds the tilt a small tag leaves loose. With
/// [`FloorPrior::heavy_tail`] it is Cauchy's instead, `ln(1 + |z x n|^2 /
/// sin^2 sigma) / 2`: the same near the floor, growing
/// only with the log past `sigma`, so that a robot that really tilts (an
/// uneven floor, a ramp's edge) is pulled back far less, while the planar
/// flip, 15 degrees or more off, still costs several times a real tilt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorPrior {
    /// The floor's up direction in the camera frame (unit).
    pub normal: Vector3<f64>,
    /// The spread of the tags' tilt about it, radians.
    pub sigma_rad: f64,
    /// Cauchy's tail instead of the Gaussian's.
    pub heavy_tail: bool,
}

/// A tag's pattern: its 10 x 10 reflectance (AprilTag's own image, white
/// ring included) and its size.
#[derive(Clone, Debug)]
pub struct TagTemplate {
    /// Row-major, row 0 at the top as printed (+y of the tag frame), 0 black, 1 white.
    cells: [f64; 100],
    /// Edge of the black square, metres.
    tag_size: f64,
}

impl TagTemplate {
    /// The template of tag `id` of edge `tag_size` (metres).
    ///
    /// # Errors
    /// When `id` is not in tag36h11.
    pub fn new(id: i32, tag_size: f64) -> crate::error::Result<Self> {
        let image = super::tag_image(id)?;
        let mut cells = [0.0; 100];
        for (c, p) in cells.iter_mut().zip(image.as_raw()) {
            *c = f64::from(*p) / 255.0;
        }
        Ok(TagTemplate { cells, tag_size })
    }

    /// Edge of the black square, metres.
    pub fn tag_size(&self) -> f64 {
        self.tag_size
    }
}

/// The result of an alignment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhotometricFit {
    /// The pose.
    pub pose: CameraFromTag,
    /// Correlation of the image with the blurred pattern over the tag (1 = a perfect match).
    pub ncc: f64,
    /// Robust standard deviation of the residuals, grey levels of light
    /// (through a camera's response, of the light it decodes).
    pub sigma: f64,
    /// The robust cost (mean Huber loss over the points, in units of the start's residual scale).
    pub cost: f64,
    /// The same cost at the first start.
    pub start_cost: f64,
    /// The blur picked, pixels.
    pub blur_px: f64,
    /// The tag's contrast: grey levels of light from black to white.
    pub contrast: f64,
    /// Points used.
    pub points: usize,
    /// The Huber scale `cost` is measured in (grey levels of light).
    pub huber_scale: f64,
    /// Full alignments: the best fit of another start that ended turned
    /// more than [`RIVAL_MIN_DEG`] from `pose`, iterated as far, when its
    /// cost is within [`RIVAL_MAX_COST`] times this one's (a small tag's
    /// planar flip fits its pixels about as well; something off the tag's
    /// plane, the treads, tells the two apart). The fit's other figures
    /// are `pose`'s.
    pub rival: Option<CameraFromTag>,
}

/// Least angle (degrees) between two minima of an alignment for the second to be a rival.
pub const RIVAL_MIN_DEG: f64 = 5.0;
/// Largest cost of a rival minimum, as a multiple of the best one's.
pub const RIVAL_MAX_COST: f64 = 1.25;

/// Error function, Abramowitz and Stegun 7.1.26 (absolute error under 1.5e-7).
fn erf(x: f64) -> f64 {
    // From 5.93 on the formula rounds to 1 exactly (from 6 on, tested);
    // most of a blurred pattern's edges are that far from a grid point.
    if x.abs() >= ERF_ONE_FROM {
        return 1.0f64.copysign(x);
    }
    erf_formula(x)
}

/// From where [`erf`] returns 1 without its formula (which is 1 there to
/// the last bit).
const ERF_ONE_FROM: f64 = 6.0;

/// [`erf`]'s formula, everywhere.
#[inline(always)]
fn erf_formula(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y =
        1.0 - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t + 0.254_829_592) * t * (-x * x).exp();
    y.copysign(x)
}

/// Fraction of a unit Gaussian of sigma `s` centred at `x` that falls in
/// `[a, b]` (what [`Aligner::blur_pattern`] computes, edges shared).
#[cfg(test)]
fn cover(x: f64, a: f64, b: f64, s: f64) -> f64 {
    let k = std::f64::consts::FRAC_1_SQRT_2 / s;
    0.5 * (erf((b - x) * k) - erf((a - x) * k))
}

/// Aligns tags to images; holds its buffers between calls.
#[derive(Default)]
pub struct Aligner {
    /// The alignment under way takes covered points as outliers ([`AlignOptions::covered`]).
    covered: bool,
    /// The grid's coordinates along each axis (metres, ascending).
    axis: Vec<f64>,
    /// Grid points on the tag (tag frame, z = 0), row by row from the
    /// top: their x and their y.
    grid_x: Vec<f64>,
    grid_y: Vec<f64>,
    /// The blurred pattern at each grid point.
    pattern: Vec<f64>,
    /// The image's value at each grid point (NaN off the image).
    values: Vec<f64>,
    residuals: Vec<f64>,
    scratch: Vec<f64>,
    /// Scratch: absolute residuals for a robust scale.
    abs: Vec<f64>,
    /// The floor prior: the floor's normal, the prior's weight per squared
    /// grey level of residual scale, and the squared sine of its spread
    /// (infinite for the Gaussian: Cauchy's cost with an infinite spread).
    floor: Option<(Vector3<f64>, f64, f64)>,
    /// The motion smear of [`AlignOptions::smear_m`] and its steps.
    smear: ([f64; 2], usize),
    /// The camera's response (`None`: linear): the frame's values turned
    /// back into the light its lens mixed, which the pattern is fitted to.
    response: Option<&'static Curve>,
    /// Through a response: the light of the window of the frame around
    /// the tag that the passes read, and the window (first column and row,
    /// width and height).
    light: Vec<f32>,
    window: (usize, usize, usize, usize),
    /// After an alignment with covered points ([`AlignOptions::covered`]):
    /// the image positions of the points it took as covered, and the tag's
    /// size in pixels.
    covered_px: Vec<Point2<f64>>,
    tag_px: f64,
}

/// One evaluation of the fit at a pose.
struct Eval {
    /// Normal equations (pose 6, gain, offset).
    h: SMatrix<f64, 8, 8>,
    g: SVector<f64, 8>,
    /// Sum of Huber losses.
    cost: f64,
    points: usize,
}

impl Aligner {
    /// A new aligner.
    pub fn new() -> Self {
        Self::default()
    }

    /// The tag's size in pixels under `pose` (mean edge), `None` when a corner is behind the camera.
    fn tag_px(camera: &Camera, pose: &CameraFromTag, tag_size: f64) -> Option<f64> {
        let c = super::tag_corner_points(tag_size);
        let p: Vec<_> = c.iter().map(|x| camera.project(&pose.apply(x).coords)).collect::<Option<_>>()?;
        Some((0..4).map(|i| (p[i] - p[(i + 1) % 4]).norm()).sum::<f64>() / 4.0)
    }

    /// Lays the grid for a tag of `tag_px` pixels.
    fn lay_grid(&mut self, tag: &TagTemplate, tag_px: f64) {
        let half = SAMPLE_HALF_CELLS * tag.tag_size / 8.0;
        let n = ((tag_px * SAMPLE_HALF_CELLS / 4.0).round() as usize).clamp(MIN_GRID, MAX_GRID);
        self.axis.clear();
        self.axis.extend((0..n).map(|i| -half + (i as f64 + 0.5) * 2.0 * half / n as f64));
        self.grid_x.clear();
        self.grid_y.clear();
        for &y in self.axis.iter().rev() {
            self.grid_x.extend_from_slice(&self.axis);
            self.grid_y.extend(std::iter::repeat_n(y, n));
        }
    }

    /// The pattern at every grid point blurred by `sigma_m` (metres on the
    /// tag). The grid is a product of one axis with itself and the pattern a
    /// sum of squares, so the blur is separable: per column, each cell
    /// row's blurred sum across the columns; per point, a sum over rows.
    fn blur_pattern(&mut self, tag: &TagTemplate, sigma_m: f64) {
        // A motion smear: the mean of the pattern over steps along it, each
        // a whole grid shifted (still a product of two axes).
        let (smear, steps) = (self.smear.0, self.smear.1.max(1));
        let n = self.axis.len();
        let mut acc = vec![0.0; n * n];
        for k in 0..steps {
            let f = (k as f64 + 0.5) / steps as f64 - 0.5;
            self.blur_pattern_shifted(tag, sigma_m, [smear[0] * f, smear[1] * f]);
            acc.iter_mut().zip(&self.pattern).for_each(|(a, p)| *a += p / steps as f64);
        }
        self.pattern = acc;
    }

    /// [`Aligner::blur_pattern`] of one step: the pattern at every grid
    /// point moved by `shift` (metres on the tag).
    fn blur_pattern_shifted(&mut self, tag: &TagTemplate, sigma_m: f64, shift: [f64; 2]) {
        let cell = tag.tag_size / 8.0;
        let s = sigma_m.max(1e-6 * cell);
        let k = std::f64::consts::FRAC_1_SQRT_2 / s;
        let n = self.axis.len();
        // A cell's weight at a point is the Gaussian's mass between the
        // cell's edges ([`cover`]), a difference of erf at them: 11 edges
        // serve the 10 cells. Cell columns run left to right, column c
        // from (c - 5) to (c - 4) cells; cell rows top to bottom, row r
        // from (4 - r) to (5 - r) cells (the grid's rows run from the
        // top, y = axis reversed).
        fn erf_at(edge: impl Fn(f64) -> f64, v: f64, k: f64) -> [f64; 11] {
            std::array::from_fn(|m| erf((edge(m as f64) - v) * k))
        }
        let column_edge = |m: f64| (m - 5.0) * cell;
        let row_edge = |m: f64| (5.0 - m) * cell;
        // Per cell row r and grid column j: the sum over cell columns of
        // reflectance x weight (r-major, so that each grid row below is a
        // sum of 10 contiguous rows).
        let mut rows = vec![0.0; 10 * n];
        let mut wxs = vec![0.0; n];
        for (j, &x) in self.axis.iter().enumerate() {
            let e = erf_at(column_edge, x + shift[0], k);
            let w: [f64; 10] = std::array::from_fn(|c| 0.5 * (e[c + 1] - e[c]));
            for r in 0..10 {
                rows[r * n + j] = (0..10).map(|c| tag.cells[r * 10 + c] * w[c]).sum();
            }
            wxs[j] = w.iter().sum();
        }
        self.pattern.clear();
        let mut sum = vec![0.0; n];
        for &y in self.axis.iter().rev() {
            let e = erf_at(row_edge, y + shift[1], k);
            let wy: [f64; 10] = std::array::from_fn(|r| 0.5 * (e[r] - e[r + 1]));
            let wys: f64 = wy.iter().sum();
            sum.iter_mut().for_each(|v| *v = -0.0);
            for (r, &w) in wy.iter().enumerate() {
                sum.iter_mut().zip(&rows[r * n..(r + 1) * n]).for_each(|(v, &t)| *v += w * t);
            }
            for (&v, &wx) in sum.iter().zip(&wxs) {
                let weight = wys * wx;
                // Outside the ring's outer edge the surface is unknown: the
                // pattern is the mean of what the blur sees inside it.
                self.pattern.push(if weight > 1e-9 { v / weight } else { 1.0 });
            }
        }
    }

    /// Where the grid points lie that the photometry `ph` at `pose` (its
    /// values the last pass's) takes as covered, off the pattern by more
    /// than [`OUTLIER_SIGMAS`] Huber scales `scale`, in ideal pixels
    /// ([`super::occluder::ideal_projection`]).
    fn find_covered(&mut self, camera: &Camera, pose: &CameraFromTag, ph: &Photometry, scale: f64) {
        let bound = OUTLIER_SIGMAS * scale;
        for (((&v, &tp), &x), &y) in self.values.iter().zip(&self.pattern).zip(&self.grid_x).zip(&self.grid_y) {
            if v.is_nan() || (v - ph.gain * tp - ph.offset).abs() <= bound {
                continue;
            }
            if let Some(p) = super::occluder::ideal_projection(camera, &pose.apply(&Point3::new(x, y, 0.0)).coords) {
                self.covered_px.push(p);
            }
        }
    }

    /// The straight occluder over the tag of the last alignment with
    /// covered points, when its covered points lie along a band across the
    /// tag ([`super::occluder::Band::fit`]).
    pub fn covered_band(&self) -> Option<super::occluder::Band> {
        super::occluder::Band::fit(&self.covered_px, self.tag_px)
    }

    /// Gain and offset fitting the image to the pattern at `pose` (least
    /// squares), the residuals' robust scale, and the mean Huber cost (floor
    /// prior included) in Huber scale `scale` (the robust scale when `None`).
    fn photometry(&mut self, camera: &Camera, image: &GrayImage, pose: &CameraFromTag, scale: Option<f64>) -> Option<Photometry> {
        let (rot, t) = rotation_translation(pose);
        let (mut n, mut st, mut si, mut stt, mut sti, mut sii) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
        self.residuals.clear();
        self.scratch.clear();
        let mut values = std::mem::take(&mut self.values);
        grid_pass::values(&self.grid_x, &self.grid_y, self.source(image), &grid_pass::Projector::new(camera, &rot, &t), &mut values);
        for (&v, &tp) in values.iter().zip(&self.pattern) {
            if v.is_nan() {
                continue;
            }
            n += 1.0;
            st += tp;
            si += v;
            stt += tp * tp;
            sti += tp * v;
            sii += v * v;
            self.residuals.push(v);
            self.scratch.push(tp);
        }
        self.values = values;
        let var = stt - st * st / n.max(1.0);
        if n < 16.0 || var <= 1e-9 {
            return None;
        }
        let cov = sti - st * si / n;
        let gain = cov / var;
        let vi = sii - si * si / n;
        let ncc = if vi > 1e-12 { cov / (var * vi).sqrt() } else { 0.0 };
        let mut offset = (si - gain * st) / n;
        let mut gain = gain;
        if self.covered {
            // The gain and offset again from the points within the
            // outliers' bound of the first fit.
            let bound = OUTLIER_SIGMAS
                * scale.unwrap_or_else(|| {
                    self.abs.clear();
                    self.abs.extend(self.residuals.iter().zip(&self.scratch).map(|(v, t)| (v - gain * t - offset).abs()));
                    robust_scale(&mut self.abs)
                });
            let (mut m, mut st, mut si, mut stt, mut sti) = (0.0f64, 0.0, 0.0, 0.0, 0.0);
            for (&v, &tp) in self.residuals.iter().zip(&self.scratch) {
                if (v - gain * tp - offset).abs() <= bound {
                    m += 1.0;
                    st += tp;
                    si += v;
                    stt += tp * tp;
                    sti += tp * v;
                }
            }
            let var = stt - st * st / m.max(1.0);
            if m >= 16.0 && var > 1e-9 {
                gain = (sti - st * si / m) / var;
                offset = (si - gain * st) / m;
            }
        }
        for (r, t) in self.residuals.iter_mut().zip(&self.scratch) {
            *r = (*r - gain * t - offset).abs();
        }
        let covered = self.covered;
        let loss = |scale: f64, residuals: &[f64]| {
            let model = residual_model(covered, gain, offset, scale);
            residuals.iter().map(|&a| model.weight_loss(a).1).sum::<f64>()
        };
        let given = scale.map(|s| loss(s, &self.residuals));
        let robust = robust_scale(&mut self.residuals);
        let scale = scale.unwrap_or(robust);
        let cost = given.unwrap_or_else(|| loss(scale, &self.residuals));
        Some(Photometry { gain, offset, scale: robust, cost: (cost + self.prior_cost(pose, scale)) / n, ncc, points: n as usize })
    }

    /// The normal equations and mean cost at `pose` with photometry
    /// `(gain, offset)` and Huber scale `scale`; with `jacobian` false the
    /// cost alone (the normal equations zero: a fit's last step needs only
    /// its cost).
    #[allow(clippy::too_many_arguments)]
    fn evaluate(
        &self,
        camera: &Camera,
        image: &GrayImage,
        pose: &CameraFromTag,
        gain: f64,
        offset: f64,
        scale: f64,
        jacobian: bool,
    ) -> Eval {
        let (rot, t) = rotation_translation(pose);
        let pass = if jacobian { grid_pass::normal_equations } else { grid_pass::cost };
        let sums = pass(
            &self.grid_x,
            &self.grid_y,
            &self.pattern,
            self.source(image),
            &grid_pass::Projector::new(camera, &rot, &t),
            residual_model(self.covered, gain, offset, scale),
        );
        let hs = sums.h;
        let mut e = Eval { h: SMatrix::zeros(), g: SVector::from(sums.g), cost: sums.cost, points: sums.points };
        let mut m = 0;
        for a in 0..8 {
            for b in a..8 {
                e.h[(a, b)] = hs[m];
                e.h[(b, a)] = hs[m];
                m += 1;
            }
        }
        if let Some((n, w, sigma2)) = self.floor {
            let z = rot * Vector3::z();
            let a = z.cross(&n);
            // Cauchy's cost as iteratively reweighted least squares: the
            // Gaussian's normal equations weighted by 1 / (1 + |a|^2 / sigma^2).
            let wp = w * scale * scale / (1.0 + a.norm_squared() / sigma2);
            // a(w) = (z + w x z) x n: d a / d w = z n^T - (n . z) I.
            let j = z * n.transpose() - Matrix3::identity() * n.dot(&z);
            let jt = j.transpose();
            let hp = jt * j * wp;
            let gp = jt * a * wp;
            for r in 0..3 {
                e.g[r] += gp[r];
                for c in 0..3 {
                    e.h[(r, c)] += hp[(r, c)];
                }
            }
            e.cost += prior(w * scale * scale, sigma2, a.norm_squared());
        }
        e.cost /= e.points.max(1) as f64;
        e
    }

    /// What the passes read: the frame's values, or through a response the
    /// light of the window [`Aligner::take_light`] made.
    fn source<'a>(&'a self, image: &'a GrayImage) -> grid_pass::Source<'a> {
        match self.response {
            None => {
                grid_pass::Source::Values(grid_pass::Image { raw: image.as_raw(), w: image.width() as usize, h: image.height() as usize })
            }
            Some(_) => {
                let (x0, y0, w, h) = self.window;
                grid_pass::Source::Light(grid_pass::Light { px: &self.light, w, h, x0, y0 })
            }
        }
    }

    /// Through a response: the light of the window of `image` that the
    /// grid covers from any of `starts` (a tag of `tag_px` pixels; its
    /// corners and the middles of its sides, which a lens's distortion
    /// bows), with a quarter of the tag and 4 pixels to spare for the fit's
    /// steps; the whole image when a start puts any of them behind the
    /// camera (the grid's points in front of it may then project anywhere).
    /// `false` when the window is under 4 x 4 pixels (the tag is off the
    /// image).
    fn take_light(&mut self, camera: &Camera, image: &GrayImage, starts: &[CameraFromTag], tag_size: f64, tag_px: f64) -> bool {
        let Some(curve) = self.response else { return true };
        let half = SAMPLE_HALF_CELLS * tag_size / 8.0;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let rim = [(-1.0, -1.0), (0.0, -1.0), (1.0, -1.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (-1.0, 1.0), (-1.0, 0.0)];
        for start in starts {
            for (x, y) in rim {
                let Some(p) = camera.project(&start.apply(&nalgebra::Point3::new(x * half, y * half, 0.0)).coords) else {
                    (lo, hi) = ([f64::NEG_INFINITY; 2], [f64::INFINITY; 2]);
                    break;
                };
                for (a, v) in [p.x, p.y].into_iter().enumerate() {
                    lo[a] = lo[a].min(v);
                    hi[a] = hi[a].max(v);
                }
            }
        }
        let margin = 4.0 + 0.25 * tag_px;
        let (iw, ih) = (image.width() as f64, image.height() as f64);
        let clamp = |v: f64, size: f64| v.clamp(0.0, size) as usize;
        let (x0, x1) = (clamp((lo[0] - margin).floor(), iw), clamp((hi[0] + margin).ceil() + 1.0, iw));
        let (y0, y1) = (clamp((lo[1] - margin).floor(), ih), clamp((hi[1] + margin).ceil() + 1.0, ih));
        if x1 < x0 + 4 || y1 < y0 + 4 {
            return false;
        }
        let (w, h) = (x1 - x0, y1 - y0);
        let table = curve.light();
        self.light.clear();
        self.light.reserve(w * h);
        let raw = image.as_raw();
        let stride = image.width() as usize;
        for row in y0..y1 {
            self.light.extend(raw[row * stride + x0..row * stride + x1].iter().map(|&v| table[usize::from(v)]));
        }
        self.window = (x0, y0, w, h);
        true
    }

    /// The floor prior's cost at `pose` (grey-level units of Huber scale `scale`).
    fn prior_cost(&self, pose: &CameraFromTag, scale: f64) -> f64 {
        self.floor.map_or(0.0, |(n, w, sigma2)| {
            prior(w * scale * scale, sigma2, (pose.isometry().rotation * Vector3::z()).cross(&n).norm_squared())
        })
    }

    /// Up to `iterations` Levenberg-Marquardt steps from `state`, one pass over the grid each.
    fn iterate(&self, camera: &Camera, image: &GrayImage, state: &mut State, iterations: usize) {
        let mut lambda = 1e-3;
        let mut e = self.evaluate(camera, image, &state.pose, state.gain, state.offset, state.scale, iterations > 0);
        if e.points < 16 {
            return;
        }
        state.cost = e.cost;
        for it in 0..iterations {
            let mut a = e.h;
            for i in 0..8 {
                a[(i, i)] += lambda * e.h[(i, i)].max(1e-12);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let d = chol.solve(&(-e.g));
            let pose = apply_step(&state.pose, &d);
            let (gain, offset) = (state.gain + d[6], state.offset + d[7]);
            // The last step's normal equations would not be used.
            let next = self.evaluate(camera, image, &pose, gain, offset, state.scale, it + 1 < iterations);
            if next.points >= 16 && next.cost <= state.cost {
                // Converged: the step turns the tag by under 0.01 degrees and moves it by under 5 micrometres.
                let small = Vector3::new(d[0], d[1], d[2]).norm() < 2e-4 && Vector3::new(d[3], d[4], d[5]).norm() < 5e-6;
                *state = State { pose, gain, offset, cost: next.cost, ..*state };
                e = next;
                lambda = (lambda / 3.0).max(1e-7);
                if small {
                    return;
                }
            } else {
                lambda *= 10.0;
                if lambda > 1e4 {
                    return;
                }
            }
        }
    }

    /// Aligns tag `tag` to `image` from each pose of `starts` (the corners'
    /// IPPE solutions, or a prediction), returning the best fit. `None`
    /// when the tag is too small, behind the camera or mostly outside the image.
    pub fn align(
        &mut self,
        camera: &Camera,
        image: &GrayImage,
        tag: &TagTemplate,
        starts: &[CameraFromTag],
        options: &AlignOptions,
    ) -> Option<PhotometricFit> {
        self.covered_px.clear();
        let first = starts.first()?;
        self.covered = options.covered;
        self.response = camera.response.curve();
        // The gradient needs a pixel each side of a 2 x 2 neighbourhood.
        if image.width() < 4 || image.height() < 4 {
            return None;
        }
        let tag_px = Self::tag_px(camera, first, tag.tag_size)?;
        if tag_px / 8.0 < MIN_CELL_PX {
            return None;
        }
        let px_per_m = tag_px / tag.tag_size;
        self.lay_grid(tag, tag_px);
        if !self.take_light(camera, image, starts, tag.tag_size, tag_px) {
            return None;
        }
        // A step every third of a pixel of smear (at most 24).
        let smear_px = options.smear_m[0].hypot(options.smear_m[1]) * px_per_m;
        let steps = if smear_px.is_finite() { ((smear_px * 3.0).ceil() as usize).clamp(1, MAX_SMEAR_STEPS) } else { 1 };
        self.smear = (if steps > 1 { options.smear_m } else { [0.0; 2] }, steps);
        // Grid points per blur area: the residuals within one are not independent.
        let n = (self.grid_x.len() as f64).sqrt();
        let spacing_px = tag_px * 2.0 * SAMPLE_HALF_CELLS / 8.0 / n;
        let per_area = 1.0 + std::f64::consts::TAU * (options.blur_px / spacing_px).powi(2);
        self.floor = options.floor.filter(|f| f.sigma_rad > 0.0).map(|f| {
            let sigma2 = f.sigma_rad.sin().powi(2).max(1e-12);
            (f.normal.normalize(), per_area / sigma2, if f.heavy_tail { sigma2 } else { f64::INFINITY })
        });
        let mut blur = options.blur_px;
        self.blur_pattern(tag, blur / px_per_m);
        // Each start fitted a little, all in the first start's Huber scale; the best goes on.
        let mut best: Option<State> = None;
        // Every start's end, for a rival, when the alignment goes on from the best.
        let rivals = options.iterations > 0;
        let mut ends: Vec<State> = Vec::with_capacity(if rivals { starts.len() } else { 0 });
        let mut scale = None;
        let mut start_cost = None;
        for (i, start) in starts.iter().enumerate() {
            // A start next to an earlier one ends in the same place.
            let near = |a: &CameraFromTag, b: &CameraFromTag| {
                a.rotation_angle_to(b) < 0.5f64.to_radians() && (a.translation() - b.translation()).norm() < 1e-3 * tag.tag_size
            };
            if starts[..i].iter().any(|s| near(s, start)) {
                continue;
            }
            let Some(ph) = self.photometry(camera, image, start, scale) else { continue };
            let s = *scale.get_or_insert(ph.scale);
            if i == 0 {
                start_cost = Some(ph.cost);
            }
            let mut state = State { pose: *start, gain: ph.gain, offset: ph.offset, scale: s, cost: ph.cost };
            self.iterate(camera, image, &mut state, options.start_iterations);
            if best.as_ref().is_none_or(|b| state.cost < b.cost) {
                best = Some(state);
            }
            if rivals {
                ends.push(state);
            }
        }
        let mut state = best?;
        // The best other minimum.
        let rival = ends
            .into_iter()
            .filter(|e| e.pose.rotation_angle_to(&state.pose) > RIVAL_MIN_DEG.to_radians())
            .min_by(|a, b| a.cost.total_cmp(&b.cost));
        if options.estimate_blur {
            let mut pick = (f64::INFINITY, blur);
            for &b in &BLUR_CANDIDATES_PX {
                self.blur_pattern(tag, b / px_per_m);
                let Some(ph) = self.photometry(camera, image, &state.pose, Some(state.scale)) else { continue };
                if ph.cost < pick.0 {
                    pick = (ph.cost, b);
                }
            }
            blur = pick.1;
            self.blur_pattern(tag, blur / px_per_m);
            let ph = self.photometry(camera, image, &state.pose, Some(state.scale))?;
            state = State { gain: ph.gain, offset: ph.offset, cost: ph.cost, ..state };
        }
        if options.iterations > 0 {
            self.iterate(camera, image, &mut state, options.iterations);
        }
        // The rival in the blur picked for the best, iterated as far; the
        // cheaper of the two ends as the fit.
        let mut rival = rival.and_then(|r| {
            let ph = self.photometry(camera, image, &r.pose, Some(r.scale))?;
            let mut r = State { gain: ph.gain, offset: ph.offset, cost: ph.cost, ..r };
            self.iterate(camera, image, &mut r, options.iterations);
            Some(r)
        });
        if let Some(r) = rival.as_mut().filter(|r| r.cost < state.cost) {
            std::mem::swap(r, &mut state);
        }
        let end = self.photometry(camera, image, &state.pose, Some(state.scale))?;
        self.tag_px = tag_px;
        if self.covered {
            self.find_covered(camera, &state.pose, &end, state.scale);
        }
        // The first start's cost in the end's blur and scale, for the caller's test.
        let start_cost = match start_cost {
            Some(c) if blur == options.blur_px => c,
            _ => self.photometry(camera, image, first, Some(state.scale)).map_or(f64::INFINITY, |p| p.cost),
        };
        // A rival must fit about as well. (It may fit worse than the first
        // start, the junction pose, which is often the flip itself.)
        let rival = rival
            .filter(|r| r.cost <= RIVAL_MAX_COST * state.cost && r.pose.rotation_angle_to(&state.pose) > RIVAL_MIN_DEG.to_radians())
            .map(|r| r.pose);
        Some(PhotometricFit {
            pose: state.pose,
            ncc: end.ncc,
            sigma: end.scale,
            start_cost,
            points: end.points,
            cost: state.cost,
            blur_px: blur,
            contrast: state.gain,
            huber_scale: state.scale,
            rival,
        })
    }
}

/// The floor prior's cost of a tilt whose squared sine is `tilt2`, at
/// weight `w` per squared sine: Cauchy's of spread `sigma2` (a squared
/// sine), `w tilt2 / 2` near the floor and growing with the log past
/// `sigma2`; the Gaussian's, `w tilt2 / 2`, when `sigma2` is infinite.
fn prior(w: f64, sigma2: f64, tilt2: f64) -> f64 {
    if sigma2.is_infinite() {
        0.5 * w * tilt2
    } else {
        0.5 * w * sigma2 * (tilt2 / sigma2).ln_1p()
    }
}

/// The photometry at a pose.
struct Photometry {
    gain: f64,
    offset: f64,
    /// Robust standard deviation of the residuals.
    scale: f64,
    /// Mean Huber cost, floor prior included.
    cost: f64,
    /// Correlation of image and pattern.
    ncc: f64,
    /// Points inside the image.
    points: usize,
}

/// The pose's rotation matrix and translation.
fn rotation_translation(pose: &CameraFromTag) -> (nalgebra::Matrix3<f64>, Vector3<f64>) {
    let iso = pose.isometry();
    (*iso.rotation.to_rotation_matrix().matrix(), iso.translation.vector)
}

/// The fit's state between iterations.
#[derive(Clone, Copy)]
struct State {
    pose: CameraFromTag,
    gain: f64,
    offset: f64,
    /// Huber scale (grey levels), fixed for one start.
    scale: f64,
    /// Mean Huber loss.
    cost: f64,
}

/// The residuals' model of an alignment at photometry `(gain, offset)` and
/// Huber scale `scale`: past [`OUTLIER_SIGMAS`] scales outliers when part of
/// the tag may be `covered`.
fn residual_model(covered: bool, gain: f64, offset: f64, scale: f64) -> grid_pass::Residual {
    grid_pass::Residual { gain, offset, huber_k: HUBER_K * scale, reject: if covered { OUTLIER_SIGMAS * scale } else { f64::INFINITY } }
}

/// Robust standard deviation of absolute residuals (1.4826 x median), at least one grey level.
fn robust_scale(abs: &mut [f64]) -> f64 {
    if abs.is_empty() {
        return 1.0;
    }
    let mid = abs.len() / 2;
    let (_, m, _) = abs.select_nth_unstable_by(mid, f64::total_cmp);
    (1.4826 * *m).max(1.0)
}

/// The pose moved by step `d`: a rotation `d[0..3]` about the tag's centre
/// (camera axes) and a translation `d[3..6]`.
fn apply_step(pose: &CameraFromTag, d: &SVector<f64, 8>) -> CameraFromTag {
    let iso = pose.isometry();
    let w = Vector3::new(d[0], d[1], d[2]);
    let rot = UnitQuaternion::from_scaled_axis(w) * iso.rotation;
    let t = iso.translation.vector + Vector3::new(d[3], d[4], d[5]);
    CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::from(t), rot))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erf_is_its_formula_bit_for_bit_where_it_takes_one() {
        let mut state = 7u64;
        for i in 0..100_000 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            let x = ERF_ONE_FROM + if i % 2 == 0 { u * 50.0 } else { u * 1e-6 };
            assert_eq!(erf(x).to_bits(), erf_formula(x).to_bits(), "{x}");
            assert_eq!(erf(-x).to_bits(), erf_formula(-x).to_bits(), "{}", -x);
        }
        assert_eq!(erf(f64::INFINITY), erf_formula(f64::INFINITY));
        assert!(erf(f64::NAN).is_nan());
    }

    #[test]
    fn erf_matches_known_values() {
        for (x, v) in [(0.0, 0.0), (0.5, 0.520_499_877_8), (1.0, 0.842_700_792_9), (2.0, 0.995_322_265), (-1.0, -0.842_700_792_9)] {
            assert!((erf(x) - v).abs() < 2e-7, "erf({x}) = {} not {v}", erf(x));
        }
    }

    #[test]
    fn cauchys_floor_prior_is_the_gaussian_near_the_floor_and_its_weight_its_slope() {
        let (w, sigma2) = (2.0, 3f64.to_radians().sin().powi(2));
        // Near the floor the two agree; past the spread Cauchy's grows with the log.
        let t2 = (0.3f64).to_radians().sin().powi(2);
        assert!((prior(w, sigma2, t2) / prior(w, f64::INFINITY, t2) - 1.0).abs() < 0.01);
        let flip = (17f64).to_radians().sin().powi(2);
        let real = (5f64).to_radians().sin().powi(2);
        assert!(prior(w, sigma2, flip) < 0.25 * prior(w, f64::INFINITY, flip));
        assert!(prior(w, sigma2, flip) > 1.5 * prior(w, sigma2, real), "a flip still costs well above a real tilt");
        // The normal equations weight the Gaussian's by 1 / (1 + t^2 / sigma^2):
        // the slope of Cauchy's cost in t^2 over the Gaussian's.
        for deg in [1.0f64, 3.0, 6.0, 20.0] {
            let t2 = deg.to_radians().sin().powi(2);
            let h = 1e-7 * t2;
            let slope = (prior(w, sigma2, t2 + h) - prior(w, sigma2, t2 - h)) / (2.0 * h);
            let weight = 1.0 / (1.0 + t2 / sigma2);
            assert!((slope / (0.5 * w) - weight).abs() < 1e-5, "{deg} degrees: slope {slope}, weight {weight}");
        }
    }

    #[test]
    fn the_blurred_pattern_is_each_cell_covered_by_the_blur() {
        // Cell by cell, as the blur's mass over each cell's square: the
        // same bits as the shared-edge, row-major sums.
        let tag = TagTemplate::new(7, 0.05).unwrap();
        let cell = tag.tag_size / 8.0;
        let mut a = Aligner::new();
        for (tag_px, sigma_px, shift) in [(30.0, 0.5, [0.0, 0.0]), (55.0, 1.35, [1e-3, -2e-3]), (200.0, 2.4, [-4e-3, 5e-4])] {
            a.lay_grid(&tag, tag_px);
            let sigma_m = sigma_px * tag.tag_size / tag_px;
            a.blur_pattern_shifted(&tag, sigma_m, shift);
            let n = a.axis.len();
            assert_eq!(a.pattern.len(), n * n);
            for (i, &y) in a.axis.iter().rev().enumerate() {
                for (j, &x) in a.axis.iter().enumerate() {
                    let wx: [f64; 10] =
                        std::array::from_fn(|c| cover(x + shift[0], (c as f64 - 5.0) * cell, (c as f64 - 4.0) * cell, sigma_m));
                    let wy: [f64; 10] =
                        std::array::from_fn(|r| cover(y + shift[1], (4.0 - r as f64) * cell, (5.0 - r as f64) * cell, sigma_m));
                    let sum: f64 = (0..10).map(|r| wy[r] * (0..10).map(|c| tag.cells[r * 10 + c] * wx[c]).sum::<f64>()).sum();
                    let weight = wy.iter().sum::<f64>() * wx.iter().sum::<f64>();
                    let want = if weight > 1e-9 { sum / weight } else { 1.0 };
                    let got = a.pattern[i * n + j];
                    assert_eq!(got.to_bits(), want.to_bits(), "at ({x}, {y}), {tag_px} px, blur {sigma_px} px: {got} not {want}");
                }
            }
        }
    }

    #[test]
    fn cover_of_the_whole_line_is_one_and_of_half_is_half() {
        assert!((cover(0.3, -100.0, 100.0, 0.7) - 1.0).abs() < 1e-9);
        assert!((cover(0.0, 0.0, 100.0, 0.7) - 0.5).abs() < 1e-9);
    }
}
