//! Where to read each wheel: from the tag pose and the wheel's geometry,
//! the reading window (n bits of every strip, centred where the tread faces
//! the camera best) and its `p n` sample points per strip on the 3D tread,
//! projected with the calibrated camera (distortion included). Samples that
//! fall outside the image, face away at a grazing angle or lie behind the
//! robot's own body or another of its wheels are masked.

use crate::camera::Camera;
use crate::geometry::CameraFromTag;
use crate::rig::{Robot, Wheel};
use nalgebra::{Point2, Point3, Vector3};
use std::f64::consts::TAU;

/// Cosine of the viewing angle below which the tread is too oblique to read
/// (about 73 degrees from the tread normal).
pub const MIN_FACING_COS: f64 = 0.3;

/// The sample points of one wheel's reading window.
#[derive(Clone, Debug)]
pub struct Window {
    /// Body angle of the window's start (radians): sample `j` sits at
    /// `alpha_start + (j + 1/2) 2 pi / (p K)`.
    pub alpha_start: f64,
    /// Samples per bit `p`.
    pub per_bit: usize,
    /// Samples per strip (`p n`).
    pub len: usize,
    /// Pixel positions, strip-major: `points[l * len + j]`.
    pub points: Vec<Point2<f64>>,
    /// Whether each sample can be used.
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
/// cylinder before reaching `p` (a coarse test: the wheel's bounding box).
fn hidden_by_wheel(o: &Point3<f64>, p: &Point3<f64>, others: &[&Wheel]) -> bool {
    let d = p - o;
    others.iter().any(|w| {
        let ext = w.half_extent();
        ray_box(o, &d, &(w.center - ext), &(w.center + ext)).is_some_and(|t| t < 1.0 - 1e-6)
    })
}

/// The reading window of `wheel` on `robot` posed at `pose`: `n` bits of
/// each strip (the codebook's window) centred on the body angle that faces
/// the camera best, `per_bit` samples a bit.
pub fn reading_window(camera: &Camera, pose: &CameraFromTag, robot: &Robot, wheel: &Wheel, per_bit: usize) -> Window {
    let book = &wheel.codebook;
    let (k, n, m) = (book.length() as f64, book.window(), book.strips());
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
    let others: Vec<&Wheel> = robot.wheels.iter().filter(|w| !std::ptr::eq(*w, wheel)).collect();
    let mut points = Vec::with_capacity(len * m);
    let mut valid = Vec::with_capacity(len * m);
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    for l in 0..m {
        let x = wheel.strip_center(l);
        for j in 0..len {
            let alpha = alpha_start + (j as f64 + 0.5) * step;
            let p = wheel.point(alpha, x);
            let normal = alpha.cos() * wheel.up.into_inner() + alpha.sin() * wheel.forward.into_inner();
            let to_eye = eye - p;
            let cos = normal.dot(&to_eye) / to_eye.norm().max(1e-12);
            let px = camera.project(&pose.apply(&p).coords);
            let inside = px.is_some_and(|q| q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0);
            let body = ray_box(&eye, &(p - eye), &robot.body.min, &robot.body.max).is_some_and(|t| t < 1.0 - 1e-6);
            let ok = inside && cos >= MIN_FACING_COS && !body && !hidden_by_wheel(&eye, &p, &others);
            points.push(px.unwrap_or(Point2::new(f64::NAN, f64::NAN)));
            valid.push(ok);
        }
    }
    Window { alpha_start, per_bit, len, points, valid, facing }
}
