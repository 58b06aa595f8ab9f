//! Where the strips meet, measured in the image: the evidence for a wheel's
//! position along its axle and the axle's direction.
//!
//! The decoder's correlation barely changes as the sample lines slide
//! across their strips: each line still sees its own strip's code, only
//! the outer lines mix in a little of the neighbour or the wheel's side.
//! That weak evidence is also biased (the side faces and the strips'
//! codes differ in contrast), and fits from it came out 0.6 mm along the
//! axle and 1.4 degrees off in roll on clean frames. Between two strips
//! the evidence is strong: a line on one side correlates with that strip's
//! code, a line on the other with the other's, and where the two
//! correlations cross is the boundary. With a symmetric blur the crossing
//! sits at the boundary whatever the blur, so its offset from where the
//! candidate geometry puts the boundary is an unbiased measurement.
//!
//! Per frame the window is cut into [`SECTIONS`] runs of bits along the
//! tread, so the crossing is measured at several body angles: an axial
//! offset moves it the same everywhere, a roll of the axle (about forward)
//! most at the window's centre, a yaw (about up) most towards its ends.

use crate::camera::Camera;
use crate::geometry::CameraFromTag;
use crate::projection::{Window, MIN_FACING_COS};
use crate::rig::Wheel;
use crate::sampling::bilinear;
use image::GrayImage;
use nalgebra::{Point3, Vector3};
use std::f64::consts::TAU;

/// Runs of the window along the tread, each measured on its own.
pub const SECTIONS: usize = 3;
/// Lines either side of a boundary, spread over half a strip's width.
const HALF_LINES: usize = 8;
/// Least correlation of a line with its own strip's code, on the side
/// where it should be highest, for a crossing to count (a frame decoded at
/// the wrong angle, or a section in shadow, shows none).
const MIN_CORRELATION: f64 = 0.4;
/// Least usable samples of a section, as a fraction of its bits' samples.
const MIN_SECTION_VALID: f64 = 0.6;

/// The crossings of one frame: per boundary and section where one is
/// found, the crossing's offset (metres along the candidate axle) from the
/// candidate boundary.
/// `win` is the wheel's reading window at `pose` as laid out (not sampled:
/// its mask is the layout's), `theta` the angle decoded there.
pub fn crossings(camera: &Camera, wheel: &Wheel, pose: &CameraFromTag, image: &GrayImage, win: &Window, theta: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let book = &wheel.codebook;
    let m = book.strips();
    if m < 2 {
        return out;
    }
    if win.facing < MIN_FACING_COS {
        return out;
    }
    let k = book.length() as f64;
    let step = TAU / (k * win.per_bit as f64);
    let eye = pose.inverse().apply(&Point3::origin());
    let strip_width = wheel.width / m as f64;
    let offsets: Vec<f64> =
        (0..2 * HALF_LINES + 1).map(|i| (i as f64 - HALF_LINES as f64) / HALF_LINES as f64 * 0.5 * strip_width).collect();
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let section_len = win.len / SECTIONS;
    // The bit under each sample at the decoded angle (the same for every strip).
    let bits: Vec<usize> = (0..win.len)
        .map(|j| {
            let s = wheel.code_coordinate(win.alpha_start + (j as f64 + 0.5) * step, theta);
            (s as usize).min(book.length() - 1)
        })
        .collect();
    // values[i * len + j]: line i, sample j.
    let mut values = vec![f32::NAN; offsets.len() * win.len];
    for b in 0..m - 1 {
        let boundary = -wheel.width / 2.0 + (b + 1) as f64 * strip_width;
        values.iter_mut().for_each(|v| *v = f32::NAN);
        for j in 0..win.len {
            // The reader's own mask: both strips usable at this sample.
            let usable =
                (0..win.lines).all(|i| win.valid[(b * win.len + j) * win.lines + i] && win.valid[((b + 1) * win.len + j) * win.lines + i]);
            if !usable {
                continue;
            }
            let alpha = win.alpha_start + (j as f64 + 0.5) * step;
            let normal: Vector3<f64> = alpha.cos() * wheel.up.into_inner() + alpha.sin() * wheel.forward.into_inner();
            for (i, &dx) in offsets.iter().enumerate() {
                let p = wheel.point_on(&normal, boundary + dx);
                let to_eye = eye - p;
                if normal.dot(&to_eye) < MIN_FACING_COS * to_eye.norm() {
                    continue;
                }
                let Some(q) = camera.project(&pose.apply(&p).coords) else { continue };
                if q.x < 0.0 || q.y < 0.0 || q.x > w - 1.0 || q.y > h - 1.0 {
                    continue;
                }
                if let Some(v) = bilinear(image, q.x, q.y) {
                    values[i * win.len + j] = v;
                }
            }
        }
        let code = |l: usize, j: usize| f64::from(book.sequences()[l].symbols()[bits[j]]);
        for sec in 0..SECTIONS {
            let js = sec * section_len..(sec + 1) * section_len;
            // Per line: the correlation with the lower strip's code minus the upper's.
            let mut diff = Vec::with_capacity(offsets.len());
            let mut own = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            for i in 0..offsets.len() {
                let pairs: Vec<(f64, f64, f64)> = js
                    .clone()
                    .filter_map(|j| {
                        let v = values[i * win.len + j];
                        (!v.is_nan()).then(|| (f64::from(v), code(b, j), code(b + 1, j)))
                    })
                    .collect();
                if (pairs.len() as f64) < MIN_SECTION_VALID * section_len as f64 {
                    diff.clear();
                    break;
                }
                let (c0, c1) = (correlation(&pairs, |p| p.1), correlation(&pairs, |p| p.2));
                if i == 0 {
                    own.0 = c0;
                }
                if i == offsets.len() - 1 {
                    own.1 = c1;
                }
                diff.push(c0 - c1);
            }
            if diff.len() != offsets.len() || own.0 < MIN_CORRELATION || own.1 < MIN_CORRELATION {
                continue;
            }
            // The sign change nearest the candidate boundary (the middle line).
            let mid = HALF_LINES;
            let crossing = (0..HALF_LINES)
                .flat_map(|d| [mid - d - 1, mid + d])
                .filter(|&i| i + 1 < offsets.len())
                .find(|&i| diff[i] > 0.0 && diff[i + 1] <= 0.0)
                .map(|i| offsets[i] + (offsets[i + 1] - offsets[i]) * diff[i] / (diff[i] - diff[i + 1]));
            if let Some(x) = crossing {
                out.push(x);
            }
        }
    }
    out
}

/// Pearson correlation of the samples (first) with `code` of each.
fn correlation(pairs: &[(f64, f64, f64)], code: impl Fn(&(f64, f64, f64)) -> f64) -> f64 {
    let n = pairs.len() as f64;
    let (mv, mc) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(&code).sum::<f64>() / n);
    let (mut cov, mut vv, mut cc) = (0.0, 0.0, 0.0);
    for p in pairs {
        let (a, b) = (p.0 - mv, code(p) - mc);
        cov += a * b;
        vv += a * a;
        cc += b * b;
    }
    if vv <= 0.0 || cc <= 0.0 {
        return 0.0;
    }
    cov / (vv * cc).sqrt()
}
