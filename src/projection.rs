//! Where to read each wheel: from the tag pose and the wheel's geometry,
//! the reading window (n bits of every strip, centred where the tread faces
//! the camera best) and its `p n` sample points per strip on the 3D tread,
//! projected with the calibrated camera (distortion included). Samples that
//! fall outside the image, face away at a grazing angle or lie behind the
//! robot's own body or another of its wheels are masked.
//!
//! Beyond the paper ([`WindowOptions`]): a window longer than `n` bits (more
//! of the visible tread, so distinct positions differ in more bits than the
//! codebook's `d`), and several sample lines across each strip, averaged
//! (the paper samples the centre line only; the strip is several pixels
//! wide, and averaging them beats image noise down), a line a pixel up to
//! the number asked for.

use crate::camera::Camera;
use crate::geometry::CameraFromTag;
use crate::rig::{Robot, Wheel};
use nalgebra::{Point2, Point3, Vector3};
use std::f64::consts::TAU;

/// Cosine of the viewing angle below which the tread is too oblique to read
/// (about 73 degrees from the tread normal).
pub const MIN_FACING_COS: f64 = 0.3;

/// Part of a strip's width the sample lines spread over, centred: the very
/// edges are left alone, where blur mixes in the neighbouring strip and pose
/// error moves the lines across (0.85 measured best among 0.5, 0.7, 0.85, 1,
/// with 7 lines).
pub const LINE_SPREAD: f64 = 0.85;

/// How a reading window is laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowOptions {
    /// Samples per bit `p`.
    pub per_bit: usize,
    /// Bits per strip, at least the codebook's window `n` (0 = `n`, the paper).
    pub bits: usize,
    /// Sample lines across each strip, averaged into one sample (1 = the
    /// centre line, the paper): at most; fewer where a strip is narrow in
    /// the image, a line a pixel ([`MAX_LINE_SPACING_PX`]), unless
    /// `fixed_lines`.
    pub lines: usize,
    /// Always `lines` lines, however wide a strip is in the image: for an
    /// objective that must move smoothly with the wheel's geometry (the
    /// rig fit), where a count that changes with it would make it jump.
    pub fixed_lines: bool,
}

impl WindowOptions {
    /// The paper's window: `n` bits of the centre line at `per_bit` samples a bit.
    pub const fn paper(per_bit: usize) -> Self {
        WindowOptions { per_bit, bits: 0, lines: 1, fixed_lines: false }
    }

    /// Bits per strip for `book`: `bits`, at least `n` and at most `K`.
    pub fn bits_for(&self, book: &crate::codebook::Codebook) -> usize {
        self.bits.max(book.window()).min(book.length())
    }
}

/// The sample points of one wheel's reading window.
#[derive(Clone, Debug)]
pub struct Window {
    /// Body angle of the window's start (radians): sample `j` sits at
    /// `alpha_start + (j + 1/2) 2 pi / (p K)`.
    pub alpha_start: f64,
    /// Samples per bit `p`.
    pub per_bit: usize,
    /// Samples per strip (`p` times the window's bits).
    pub len: usize,
    /// Sample lines across each strip.
    pub lines: usize,
    /// Pixel positions, strip-major, then along the strip, then across:
    /// `points[(l * len + j) * lines + i]`.
    pub points: Vec<Point2<f64>>,
    /// Whether each point can be used.
    pub valid: Vec<bool>,
    /// Cosine between the tread normal at the window centre and the view ray.
    pub facing: f64,
}

impl Window {
    /// Fraction of usable samples.
    pub fn valid_fraction(&self) -> f64 {
        self.valid.iter().filter(|&&v| v).count() as f64 / self.valid.len().max(1) as f64
    }
}

/// Distance along the ray at which it is first inside the box (0 when it
/// starts inside), `None` when the box is missed or behind.
fn ray_box(o: &Point3<f64>, d: &Vector3<f64>, min: &Vector3<f64>, max: &Vector3<f64>) -> Option<f64> {
    crate::geometry::ray_box(o, d, min, max).filter(|&(_, t1, _)| t1 > 0.0).map(|(t0, _, _)| t0.max(0.0))
}

/// Whether the ray from `o` towards `p` (tag frame) meets another wheel's
/// cylinder before reaching `p` (a coarse test: the wheel's bounding box,
/// given as `(min, max)`).
fn hidden_by_wheel(o: &Point3<f64>, p: &Point3<f64>, others: &[(Vector3<f64>, Vector3<f64>)]) -> bool {
    let d = p - o;
    others.iter().any(|(min, max)| ray_box(o, &d, min, max).is_some_and(|t| t < 1.0 - 1e-6))
}

/// Widest spacing (pixels) of a window's sample lines across a strip, as
/// projected at the window's centre (elsewhere along the window, and on a
/// lens that bends the strip, it may be a little more). The code does not
/// change across a strip: the lines are there to average the image's
/// noise, and bilinear samples a pixel apart weigh the strip's pixels about
/// as evenly as denser ones (the standard deviation of their mean moves by
/// under 10% with where they fall on the pixel grid), at a fraction of the
/// cost where a strip is only a few pixels wide (docs/performance.md,
/// "Lines at the tread's resolution").
pub const MAX_LINE_SPACING_PX: f64 = 1.0;
/// Fewest lines a window of several keeps: the strip's centre and a line
/// either side, so that a strip a pixel or two wide is still averaged
/// across (and a pose error across it leaves lines on it).
pub const MIN_LINES: usize = 3;

/// Sample lines across each strip: `most`, or as few (down to
/// [`MIN_LINES`]) as keep them within [`MAX_LINE_SPACING_PX`] of each other
/// where the lines' spread across a strip of `strip_width` (metres) projects
/// at the window's centre (`at(x)`: the pixel of the tread point at axial
/// offset `x` there); `most` when that point does not project. The lines
/// sit `spread / lines` apart ([`reading_window_with`]).
fn lines_for(most: usize, at: impl Fn(f64) -> Point2<f64>, strip_width: f64) -> usize {
    if most <= MIN_LINES {
        return most;
    }
    let half = LINE_SPREAD * strip_width / 2.0;
    let spread_px = (at(half) - at(-half)).norm();
    if !spread_px.is_finite() {
        return most;
    }
    ((spread_px / MAX_LINE_SPACING_PX).ceil() as usize).clamp(MIN_LINES, most)
}

/// The paper's reading window of `wheel` on `robot` posed at `pose`: `n`
/// bits of each strip's centre line (the codebook's window) centred on the
/// body angle that faces the camera best, `per_bit` samples a bit.
pub fn reading_window(camera: &Camera, pose: &CameraFromTag, robot: &Robot, wheel: &Wheel, per_bit: usize) -> Window {
    reading_window_with(camera, pose, robot, wheel, &WindowOptions::paper(per_bit))
}

/// The reading window laid out by `options`, centred like [`reading_window`].
pub fn reading_window_with(camera: &Camera, pose: &CameraFromTag, robot: &Robot, wheel: &Wheel, options: &WindowOptions) -> Window {
    let book = &wheel.codebook;
    let (k, n, m) = (book.length() as f64, options.bits_for(book), book.strips());
    let per_bit = options.per_bit.max(1);
    let tag_from_camera = pose.inverse();
    let eye = tag_from_camera.apply(&Point3::origin());
    // The body angle whose tread normal points most towards the camera.
    let v = eye.coords - wheel.center;
    let (vu, vf) = (v.dot(&wheel.up), v.dot(&wheel.forward));
    let alpha_c = vf.atan2(vu);
    let facing = (vu * vu + vf * vf).sqrt() / v.norm().max(1e-12);
    let len = per_bit * n;
    let step = TAU / (k * per_bit as f64);
    let alpha_start = alpha_c - n as f64 / 2.0 * TAU / k;
    let others: Vec<(Vector3<f64>, Vector3<f64>)> = robot
        .wheels
        .iter()
        .filter(|w| !std::ptr::eq(*w, wheel))
        .map(|w| {
            let ext = w.half_extent();
            (w.center - ext, w.center + ext)
        })
        .collect();
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let strip_width = wheel.width / m as f64;
    // One tread point where the tread normal is `normal` (shared by the
    // points across the tread), `x` along the axle: its pixel and whether
    // it can be used.
    let point = |normal: &Vector3<f64>, x: f64| {
        let p = wheel.point_on(normal, x);
        let to_eye = eye - p;
        let cos = normal.dot(&to_eye) / to_eye.norm().max(1e-12);
        let px = camera.project(&pose.apply(&p).coords);
        let inside = px.is_some_and(|q| q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0);
        let body = ray_box(&eye, &(p - eye), &robot.body.min, &robot.body.max).is_some_and(|t| t < 1.0 - 1e-6);
        let ok = inside && cos >= MIN_FACING_COS && !body && !hidden_by_wheel(&eye, &p, &others);
        (px.unwrap_or(Point2::new(f64::NAN, f64::NAN)), ok)
    };
    let alpha_at = |j: f64| alpha_start + (j + 0.5) * step;
    let lines = if options.fixed_lines {
        options.lines.max(1)
    } else {
        lines_for(options.lines.max(1), |x| point(&wheel.normal(alpha_c), x).0, strip_width)
    };
    let mut points = Vec::with_capacity(len * m * lines);
    let mut valid = Vec::with_capacity(len * m * lines);
    for l in 0..m {
        let centre = wheel.strip_center(l);
        if lines == 1 {
            // The paper's centre line: every sample projected exactly.
            for j in 0..len {
                let (px, ok) = point(&wheel.normal(alpha_at(j as f64)), centre);
                points.push(px);
                valid.push(ok);
            }
            continue;
        }
        // Several lines: the two outer lines projected exactly once a bit
        // (and at the window's last sample), everything between interpolated
        // (over a bit the arc is straight to 0.01 mm, and across a tread the
        // projection is affine to 1e-4 px); an interpolated point is usable
        // when the exact points around it are.
        let offset = |i: usize| ((i as f64 + 0.5) / lines as f64 - 0.5) * LINE_SPREAD * strip_width;
        let knots: Vec<usize> = (0..len).step_by(per_bit).chain(std::iter::once(len - 1)).collect();
        let exact: Vec<[(Point2<f64>, bool); 2]> = knots
            .iter()
            .map(|&j| {
                let normal = wheel.normal(alpha_at(j as f64));
                [point(&normal, centre + offset(0)), point(&normal, centre + offset(lines - 1))]
            })
            .collect();
        let mut k = 0;
        for j in 0..len {
            while k + 2 < knots.len() && knots[k + 1] <= j {
                k += 1;
            }
            let (j0, j1) = (knots[k], knots[(k + 1).min(knots.len() - 1)]);
            let t = if j1 > j0 { (j - j0) as f64 / (j1 - j0) as f64 } else { 0.0 };
            let end = |e: usize| {
                let (p0, ok0) = exact[k][e];
                let (p1, ok1) = exact[(k + 1).min(knots.len() - 1)][e];
                (p0 + (p1 - p0) * t, ok0 && (t == 0.0 || ok1))
            };
            let ((a, a_ok), (b, b_ok)) = (end(0), end(1));
            for i in 0..lines {
                let f = i as f64 / (lines - 1) as f64;
                points.push(a + (b - a) * f);
                valid.push(match i {
                    0 => a_ok,
                    _ if i == lines - 1 => b_ok,
                    _ => a_ok && b_ok,
                });
            }
        }
    }
    Window { alpha_start, per_bit, len, lines, points, valid, facing }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Rig;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    fn setup() -> (Camera, Rig, CameraFromTag) {
        let camera = Camera::centred(640, 480, 700.0, [-0.05, 0.01, 0.0, 0.0, 0.0]);
        let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/demo/rig.json")).unwrap();
        // The tag 0.6 m in front of the camera, turned and tilted a little.
        let rotation = UnitQuaternion::from_euler_angles(std::f64::consts::PI + 0.1, 0.05, 0.7);
        let pose = CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::new(0.03, -0.02, 0.6), rotation));
        (camera, rig, pose)
    }

    #[test]
    fn interpolated_lines_match_exact_projection() {
        let (camera, rig, pose) = setup();
        let robot = &rig.robots[0];
        let wheel = &robot.wheels[0];
        // Seven lines, as asked; every count lays its lines alike.
        let options = WindowOptions { per_bit: 3, bits: 40, lines: 7, fixed_lines: true };
        let window = reading_window_with(&camera, &pose, robot, wheel, &options);
        let (k, m) = (wheel.codebook.length() as f64, wheel.codebook.strips());
        let lines = window.lines;
        assert_eq!(window.len, 120);
        assert_eq!(lines, 7);
        assert_eq!(window.points.len(), m * 120 * lines);
        let strip_width = wheel.width / m as f64;
        let mut worst: f64 = 0.0;
        for l in 0..m {
            for j in 0..window.len {
                let alpha = window.alpha_start + (j as f64 + 0.5) * TAU / (k * 3.0);
                for i in 0..lines {
                    let x = wheel.strip_center(l) + ((i as f64 + 0.5) / lines as f64 - 0.5) * LINE_SPREAD * strip_width;
                    let exact = camera.project(&pose.apply(&wheel.point(alpha, x)).coords).unwrap();
                    worst = worst.max((window.points[(l * window.len + j) * lines + i] - exact).norm());
                }
            }
        }
        assert!(worst < 0.01, "interpolation is {worst} px off");
        assert!(window.valid_fraction() > 0.9, "{}", window.valid_fraction());
    }

    /// The pixel distance between the first and last of a window's lines
    /// at its centre sample, in strip 0.
    fn line_spacing_px(window: &Window) -> f64 {
        let j = window.len / 2;
        let (a, b) = (window.points[j * window.lines], window.points[j * window.lines + window.lines - 1]);
        (b - a).norm() / (window.lines - 1) as f64
    }

    #[test]
    fn a_strip_gets_a_line_a_pixel_and_no_more_than_asked() {
        let (_, rig, pose) = setup();
        let robot = &rig.robots[0];
        let wheel = &robot.wheels[0];
        let options = WindowOptions { per_bit: 3, bits: 40, lines: 7, fixed_lines: false };
        // The same view at three focal lengths: the strip (6 mm at 0.6 m)
        // is about 3, 5 and 15 pixels wide.
        let lines_at = |f: f64| {
            let camera = Camera::centred(640, 480, f, [0.0; 5]);
            let window = reading_window_with(&camera, &pose, robot, wheel, &options);
            (window.lines, line_spacing_px(&window))
        };
        let (narrow, spacing) = lines_at(300.0);
        assert_eq!(narrow, MIN_LINES, "a narrow strip keeps the fewest lines");
        assert!(spacing < MAX_LINE_SPACING_PX, "{spacing}");
        let (middle, spacing) = lines_at(500.0);
        assert!((MIN_LINES + 1..7).contains(&middle), "{middle}");
        assert!(spacing <= MAX_LINE_SPACING_PX && spacing > 0.8 * MAX_LINE_SPACING_PX, "{spacing}");
        assert_eq!(lines_at(1400.0).0, 7, "a wide strip is held to the lines asked for");
        // One line asked, one line given; a strip behind the camera keeps all.
        let camera = Camera::centred(640, 480, 300.0, [0.0; 5]);
        assert_eq!(reading_window_with(&camera, &pose, robot, wheel, &WindowOptions { lines: 1, ..options }).lines, 1);
        assert_eq!(lines_for(7, |_| Point2::new(f64::NAN, f64::NAN), 0.006), 7);
        // Two or three asked for are given as asked, and fixed lines whatever the strip.
        for most in [2, 3] {
            assert_eq!(reading_window_with(&camera, &pose, robot, wheel, &WindowOptions { lines: most, ..options }).lines, most);
        }
        assert_eq!(reading_window_with(&camera, &pose, robot, wheel, &WindowOptions { fixed_lines: true, ..options }).lines, 7);
    }

    #[test]
    fn the_paper_window_is_n_bits_of_the_centre_line() {
        let (camera, rig, pose) = setup();
        let robot = &rig.robots[0];
        let wheel = &robot.wheels[0];
        let window = reading_window(&camera, &pose, robot, wheel, 5);
        assert_eq!((window.len, window.lines), (5 * wheel.codebook.window(), 1));
        // The window is centred on the best-facing body angle.
        let centre = window.alpha_start + wheel.codebook.window() as f64 / 2.0 * TAU / wheel.codebook.length() as f64;
        let eye = pose.inverse().apply(&Point3::origin());
        let v: Vector3<f64> = eye.coords - wheel.center;
        assert!((centre - v.dot(&wheel.forward).atan2(v.dot(&wheel.up))).abs() < 1e-12);
        // Bits shorter than n are raised to n, longer than K cut to K.
        assert_eq!(WindowOptions { per_bit: 5, bits: 3, lines: 1, fixed_lines: false }.bits_for(&wheel.codebook), wheel.codebook.window());
        assert_eq!(
            WindowOptions { per_bit: 5, bits: 10_000, lines: 1, fixed_lines: false }.bits_for(&wheel.codebook),
            wheel.codebook.length()
        );
    }
}
