//! The photometric alignment's passes over its grid, four grid points at a
//! time: the normal equations of the fit at a pose ([`normal_equations`])
//! and the image's values at the grid ([`values`], for the photometry).
//!
//! The passes are most of a followed tag's cost (each iteration is one),
//! and most of a pass is arithmetic the points do alike: the
//! projection through the camera model, the bilinear value and gradient,
//! the Huber weight and the 44 products of the normal equations. Each pass
//! is written twice: lane by lane over [`LANES`] points in plain Rust (any
//! target), and in AVX2 intrinsics operation for operation, picked when the
//! CPU has AVX2. Neither uses fused multiply-adds and both sum the lanes in
//! one order, so both give the same bits, which the tests check.

use crate::camera::Camera;
use nalgebra::{Matrix3, Vector3};

/// Grid points a step of the pass takes.
pub const LANES: usize = 4;

/// The normal equations' upper triangle (row by row) and right-hand side,
/// the sum of Huber losses and the points inside the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sums {
    /// `J^T W J`, the upper triangle of the 8 x 8 row by row (36 entries).
    pub h: [f64; 36],
    /// `J^T W r`.
    pub g: [f64; 8],
    /// Sum of Huber losses.
    pub cost: f64,
    /// Grid points that fell inside the image.
    pub points: usize,
}

/// The camera and the pose, as the pass reads them.
#[derive(Clone, Copy, Debug)]
pub struct Projector {
    /// The rotation, row-major.
    rot: [[f64; 3]; 3],
    t: [f64; 3],
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    /// `k1 k2 p1 p2 k3` and the rational denominator `k4 k5 k6` (zero for plumb_bob).
    dist: [f64; 5],
    rational: [f64; 3],
}

impl Projector {
    /// The camera with the pose `(rot, t)` (camera from tag).
    pub fn new(camera: &Camera, rot: &Matrix3<f64>, t: &Vector3<f64>) -> Self {
        Projector {
            rot: std::array::from_fn(|r| std::array::from_fn(|c| rot[(r, c)])),
            t: [t.x, t.y, t.z],
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            dist: camera.dist,
            rational: camera.dist_rational,
        }
    }
}

/// The residual at a grid point: the image's value less `gain` times the
/// pattern and `offset`, weighted by Huber's function of threshold `huber_k`
/// (grey levels); past `reject` (infinite: never) a point is an outlier,
/// weight 0 and a constant loss, Huber's at `reject`.
#[derive(Clone, Copy, Debug)]
pub struct Residual {
    pub gain: f64,
    pub offset: f64,
    pub huber_k: f64,
    pub reject: f64,
}

impl Residual {
    /// Huber's weight and loss of the absolute residual `a`, outliers past `reject` weightless.
    #[inline(always)]
    pub fn weight_loss(&self, a: f64) -> (f64, f64) {
        let k = self.huber_k;
        let a_loss = a.min(self.reject);
        let loss = if a_loss <= k { 0.5 * a_loss * a_loss } else { k * (a_loss - 0.5 * k) };
        let weight = if a > self.reject {
            0.0
        } else if a <= k {
            1.0
        } else {
            k / a
        };
        (weight, loss)
    }
}

/// The grey image the pass samples.
#[derive(Clone, Copy)]
pub struct Image<'a> {
    /// Row-major pixels, `w * h` of them.
    pub raw: &'a [u8],
    pub w: usize,
    pub h: usize,
}

/// A window of the frame turned back into linear light through the
/// camera's response: the light the lens mixed, which the passes
/// interpolate and the pattern's model is compared with as a linear
/// camera's values are.
#[derive(Clone, Copy)]
pub struct Light<'a> {
    /// Row-major light (0-255), `w * h` of it.
    pub px: &'a [f32],
    pub w: usize,
    pub h: usize,
    /// The frame's column and row of the window's first pixel.
    pub x0: usize,
    pub y0: usize,
}

/// What the passes sample: a linear camera's frame, or a window's light.
#[derive(Clone, Copy)]
pub enum Source<'a> {
    Values(Image<'a>),
    Light(Light<'a>),
}

impl Source<'_> {
    /// Its width and height (pixels).
    fn size(&self) -> (usize, usize) {
        match self {
            Source::Values(i) => (i.w, i.h),
            Source::Light(l) => (l.w, l.h),
        }
    }

    /// The frame's pixel of its first pixel.
    fn origin(&self) -> (f64, f64) {
        match self {
            Source::Values(_) => (0.0, 0.0),
            Source::Light(l) => (l.x0 as f64, l.y0 as f64),
        }
    }

    /// Whether it holds all its pixels.
    fn is_whole(&self) -> bool {
        match self {
            Source::Values(i) => i.raw.len() >= i.w * i.h,
            Source::Light(l) => l.px.len() >= l.w * l.h,
        }
    }

    /// The 4 x 4 pixels from column `xi - 1` and row `yi - 1` (its own
    /// pixels, a pixel in from its edge): `[row][column]`.
    #[inline(always)]
    fn neighbourhood(&self, xi: usize, yi: usize) -> [[f64; 4]; 4] {
        match self {
            Source::Values(image) => around(image.raw, image.w, xi, yi),
            Source::Light(light) => around(light.px, light.w, xi, yi),
        }
    }
}

/// The 4 x 4 of row-major `px` (rows `w` long) from column `xi - 1` and row `yi - 1`.
#[inline(always)]
fn around<T: Copy + Into<f64>>(px: &[T], w: usize, xi: usize, yi: usize) -> [[f64; 4]; 4] {
    let first = (yi - 1) * w + xi - 1;
    // A row at a time, each one bounds check, written out: closures
    // (`array::from_fn`) were left uninlined in the AVX2 build and took a
    // third of its pass.
    let mut out = [[0.0; 4]; 4];
    for (m, o) in out.iter_mut().enumerate() {
        let row = &px[first + m * w..first + m * w + 4];
        *o = [row[0].into(), row[1].into(), row[2].into(), row[3].into()];
    }
    out
}

/// The sums of one pass over the grid points `(x[i], y[i])` (the tag's
/// plane, metres) with the blurred pattern `pattern[i]` and the photometry
/// residual `model`, sampling `image`. Points outside the image (a pixel
/// in from its edge) or behind the camera are left out.
///
/// # Panics
/// When the three slices differ in length or the image is smaller than
/// 4 x 4 or than `w * h`.
pub fn normal_equations(x: &[f64], y: &[f64], pattern: &[f64], image: Source<'_>, p: &Projector, model: Residual) -> Sums {
    pass(x, y, pattern, image, p, model, true)
}

/// The cost and points of [`normal_equations`] alone (its `h` and `g`
/// zero), the same bits, at about half the work: the step that ends a fit
/// needs only its cost.
///
/// # Panics
/// As [`normal_equations`].
pub fn cost(x: &[f64], y: &[f64], pattern: &[f64], image: Source<'_>, p: &Projector, model: Residual) -> Sums {
    pass(x, y, pattern, image, p, model, false)
}

/// [`normal_equations`], or with `jacobian` false [`cost`].
fn pass(x: &[f64], y: &[f64], pattern: &[f64], image: Source<'_>, p: &Projector, model: Residual, jacobian: bool) -> Sums {
    assert!(x.len() == y.len() && x.len() == pattern.len(), "grid and pattern differ in length");
    let (w, h) = image.size();
    assert!(w >= 4 && h >= 4 && image.is_whole(), "image smaller than 4 x 4 or than its size");
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: this CPU has AVX2 (checked just above).
        return unsafe { normal_equations_avx2(x, y, pattern, image, p, model, jacobian) };
    }
    normal_equations_lanes(x, y, pattern, image, p, model, jacobian)
}

/// The bilinear grey value at each grid point `(x[i], y[i])` (pixel-centre
/// convention) into `out`, NaN where the point is behind the camera or its
/// 2 x 2 pixels are not all in the image. Saturated pixels are used as
/// they are (white paper often clips).
///
/// # Panics
/// When the two slices differ in length or the image is smaller than 2 x 2
/// or than `w * h`.
pub fn values(x: &[f64], y: &[f64], image: Source<'_>, p: &Projector, out: &mut Vec<f64>) {
    assert_eq!(x.len(), y.len(), "grid coordinates differ in length");
    let (w, h) = image.size();
    assert!(w >= 2 && h >= 2 && image.is_whole(), "image smaller than 2 x 2 or than its size");
    out.clear();
    #[cfg(target_arch = "x86_64")]
    if let Source::Values(image) = image {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: this CPU has AVX2 (checked just above).
            return unsafe { values_avx2(x, y, image, p, out) };
        }
    }
    values_lanes(x, y, image, p, out);
}

/// [`values_lanes`] in AVX2 registers, operation for operation.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn values_avx2(x: &[f64], y: &[f64], image: Image<'_>, p: &Projector, out: &mut Vec<f64>) {
    use std::arch::x86_64::*;
    let set = |v: f64| _mm256_set1_pd(v);
    let (w, raw) = (image.w, image.raw);
    let (right, bottom) = ((image.w - 1) as f64, (image.h - 1) as f64);
    // Whole steps of LANES values, the extra ones cut off at the end.
    out.resize(x.len().div_ceil(LANES) * LANES, 0.0);
    for (c, slot) in (0..x.len()).step_by(LANES).zip(out.chunks_exact_mut(LANES)) {
        let q = project_avx2(load_avx2(x, c), load_avx2(y, c), p);
        let inside = in_bounds_avx2(q.xc[2], q.u, q.v, 0.0, right, bottom);
        // The pixel at or below and left of each point (0, 0 off the image).
        let (xf, yf) = (_mm256_and_pd(_mm256_floor_pd(q.u), inside), _mm256_and_pd(_mm256_floor_pd(q.v), inside));
        let (fx, fy) = (_mm256_sub_pd(q.u, xf), _mm256_sub_pd(q.v, yf));
        let (mut xa, mut ya) = ([0.0; LANES], [0.0; LANES]);
        _mm256_storeu_pd(xa.as_mut_ptr(), xf);
        _mm256_storeu_pd(ya.as_mut_ptr(), yf);
        let (mut top, mut bottom_row) = ([0i32; LANES], [0i32; LANES]);
        for l in 0..LANES {
            let i = ya[l] as usize * w + xa[l] as usize;
            let pair = |k: usize| i32::from(u16::from_le_bytes([raw[k], raw[k + 1]]));
            (top[l], bottom_row[l]) = (pair(i), pair(i + w));
        }
        let (top, bottom_row) = (_mm_loadu_si128(top.as_ptr().cast()), _mm_loadu_si128(bottom_row.as_ptr().cast()));
        let byte = |v: __m128i, n: i32| _mm256_cvtepi32_pd(_mm_and_si128(_mm_srlv_epi32(v, _mm_set1_epi32(8 * n)), _mm_set1_epi32(0xff)));
        let (a, b, c, d) = (byte(top, 0), byte(top, 1), byte(bottom_row, 0), byte(bottom_row, 1));
        let t = _mm256_add_pd(a, _mm256_mul_pd(_mm256_sub_pd(b, a), fx));
        let bl = _mm256_add_pd(c, _mm256_mul_pd(_mm256_sub_pd(d, c), fx));
        let value = _mm256_add_pd(t, _mm256_mul_pd(_mm256_sub_pd(bl, t), fy));
        _mm256_storeu_pd(slot.as_mut_ptr(), _mm256_blendv_pd(set(f64::NAN), value, inside));
    }
    out.truncate(x.len());
}

/// The values without the CPU check.
#[inline(always)]
fn values_lanes(x: &[f64], y: &[f64], image: Source<'_>, p: &Projector, out: &mut Vec<f64>) {
    for c in (0..x.len()).step_by(LANES) {
        let live = (x.len() - c).min(LANES);
        let lanes = |v: &[f64]| each(|l| if l < live { v[c + l] } else { 0.0 });
        let q = project_lanes(lanes(x), lanes(y), p);
        out.extend((0..live).map(|l| match image {
            Source::Values(image) => bilinear(image, q.xc[2][l], q.u[l], q.v[l]),
            Source::Light(light) => {
                let (u, v) = (q.u[l] - light.x0 as f64, q.v[l] - light.y0 as f64);
                bilinear_with((light.w, light.h), q.xc[2][l], u, v, |k| f64::from(light.px[k]))
            }
        }));
    }
}

/// The bilinear value at pixel `(u, v)` of a point at depth `z`, NaN off the image or behind the camera.
#[inline(always)]
pub(super) fn bilinear(image: Image<'_>, z: f64, u: f64, v: f64) -> f64 {
    bilinear_of(image, z, u, v, f64::from)
}

/// [`bilinear`] of each pixel's `value` (its light, say) instead of the pixel.
#[inline(always)]
pub(super) fn bilinear_of(image: Image<'_>, z: f64, u: f64, v: f64, value: impl Fn(u8) -> f64) -> f64 {
    bilinear_with((image.w, image.h), z, u, v, |k| value(image.raw[k]))
}

/// The bilinear mix at `(u, v)` of the values `px(k)` of an image of
/// size `(w, h)` (`k` row-major), NaN off it or behind the camera.
#[inline(always)]
fn bilinear_with((w, h): (usize, usize), z: f64, u: f64, v: f64, px: impl Fn(usize) -> f64) -> f64 {
    if !in_bounds(z, u, v, 0.0, (w - 1) as f64, (h - 1) as f64) {
        return f64::NAN;
    }
    let (xi, yi) = (u as usize, v as usize);
    let (fx, fy) = (u - xi as f64, v - yi as f64);
    let i = yi * w + xi;
    let (a, b, c, d) = (px(i), px(i + 1), px(i + w), px(i + w + 1));
    let top = a + (b - a) * fx;
    top + (c + (d - c) * fx - top) * fy
}

/// [`normal_equations_lanes`] in AVX2 registers, operation for operation.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn normal_equations_avx2(
    x: &[f64],
    y: &[f64],
    pattern: &[f64],
    image: Source<'_>,
    p: &Projector,
    model: Residual,
    jacobian: bool,
) -> Sums {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_pd();
    let (mut hs, mut gs, mut cost, mut points) = ([zero; 36], [zero; 8], zero, 0usize);
    let set = |v: f64| _mm256_set1_pd(v);
    let (add, sub, mul, div) = (
        |a: __m256d, b: __m256d| _mm256_add_pd(a, b),
        |a: __m256d, b: __m256d| _mm256_sub_pd(a, b),
        |a: __m256d, b: __m256d| _mm256_mul_pd(a, b),
        |a: __m256d, b: __m256d| _mm256_div_pd(a, b),
    );
    let (one, half) = (set(1.0), set(0.5));
    let (w, h) = image.size();
    let (right, bottom) = ((w - 2) as f64, (h - 2) as f64);
    let (ox, oy) = image.origin();
    let (kv, gainv, offsetv, rejectv) = (set(model.huber_k), set(model.gain), set(model.offset), set(model.reject));
    let sign = set(-0.0);
    for c in (0..x.len()).step_by(LANES) {
        let live = (x.len() - c).min(LANES);
        let (px, py, tp) = (load_avx2(x, c), load_avx2(y, c), load_avx2(pattern, c));
        let Projected { y: [y0, y1, y2], xc: [x0, x1, x2], u, v } = project_avx2(px, py, p);
        // In the image's own pixels.
        let (u, v) = (sub(u, set(ox)), sub(v, set(oy)));
        let live_mask = _mm256_castsi256_pd(_mm256_cmpgt_epi64(_mm256_set1_epi64x(live as i64), _mm256_setr_epi64x(0, 1, 2, 3)));
        let inside = _mm256_and_pd(live_mask, in_bounds_avx2(x2, u, v, 1.0, right, bottom));
        let bits = _mm256_movemask_pd(inside);
        if bits == 0 {
            // Nothing to add: every lane would add zeros.
            continue;
        }
        // The whole pixel below and left of each point (1, 1 for the lanes left out).
        let (xf, yf) = (_mm256_blendv_pd(one, _mm256_floor_pd(u), inside), _mm256_blendv_pd(one, _mm256_floor_pd(v), inside));
        let (fx, fy) = (_mm256_and_pd(sub(u, xf), inside), _mm256_and_pd(sub(v, yf), inside));
        let (mut xa, mut ya) = ([0.0; LANES], [0.0; LANES]);
        _mm256_storeu_pd(xa.as_mut_ptr(), xf);
        _mm256_storeu_pd(ya.as_mut_ptr(), yf);
        // pixels[m][n]: the pixel of row yi - 1 + m, column xi - 1 + n, in each lane.
        let pixels: [[__m256d; 4]; 4] = match image {
            Source::Values(image) => {
                // rows[m][l]: 4 pixels of row yi - 1 + m from column xi - 1, lane l.
                let mut rows = [[0i32; LANES]; 4];
                for l in 0..LANES {
                    let i = ya[l] as usize * w + xa[l] as usize;
                    for (m, start) in [i - w - 1, i - 1, i + w - 1, i + 2 * w - 1].into_iter().enumerate() {
                        let b: [u8; 4] = image.raw[start..start + 4].try_into().unwrap_or([0; 4]);
                        rows[m][l] = i32::from_le_bytes(b);
                    }
                }
                // Each byte n of the rows' words, widened: written out, as
                // closures (`array::from_fn`) are not inlined here.
                let mut out = [[_mm256_setzero_pd(); 4]; 4];
                for (o, r) in out.iter_mut().zip(&rows) {
                    let (r, low) = (_mm_loadu_si128(r.as_ptr().cast()), _mm_set1_epi32(0xff));
                    *o = [
                        _mm256_cvtepi32_pd(_mm_and_si128(r, low)),
                        _mm256_cvtepi32_pd(_mm_and_si128(_mm_srli_epi32::<8>(r), low)),
                        _mm256_cvtepi32_pd(_mm_and_si128(_mm_srli_epi32::<16>(r), low)),
                        _mm256_cvtepi32_pd(_mm_srli_epi32::<24>(r)),
                    ];
                }
                out
            }
            Source::Light(_) => {
                let mut each_lane = [[[0.0; 4]; 4]; LANES];
                for (e, (&xl, &yl)) in each_lane.iter_mut().zip(xa.iter().zip(&ya)) {
                    *e = image.neighbourhood(xl as usize, yl as usize);
                }
                let mut out = [[_mm256_setzero_pd(); 4]; 4];
                for (m, o) in out.iter_mut().enumerate() {
                    for (n, v) in o.iter_mut().enumerate() {
                        *v = _mm256_setr_pd(each_lane[0][m][n], each_lane[1][m][n], each_lane[2][m][n], each_lane[3][m][n]);
                    }
                }
                out
            }
        };
        let px_at = |m: usize, n: usize| pixels[m][n];
        let lerp = |a: __m256d, b: __m256d, c: __m256d, d: __m256d| {
            let t = add(a, mul(sub(b, a), fx));
            add(t, mul(sub(add(c, mul(sub(d, c), fx)), t), fy))
        };
        let d = |a: __m256d, b: __m256d| mul(half, sub(a, b));
        let value = lerp(px_at(1, 1), px_at(1, 2), px_at(2, 1), px_at(2, 2));
        let res = sub(sub(value, mul(gainv, tp)), offsetv);
        let a = _mm256_andnot_pd(sign, res);
        // Outliers past `reject`: no weight, the loss held at reject's.
        let kept = _mm256_cmp_pd::<_CMP_LE_OQ>(a, rejectv);
        let al = _mm256_min_pd(a, rejectv);
        let small = _mm256_cmp_pd::<_CMP_LE_OQ>(al, kv);
        let loss = _mm256_and_pd(_mm256_blendv_pd(mul(kv, sub(al, mul(half, kv))), mul(mul(half, al), al), small), inside);
        cost = add(cost, loss);
        points += bits.count_ones() as usize;
        if !jacobian {
            continue;
        }
        let gx = lerp(d(px_at(1, 2), px_at(1, 0)), d(px_at(1, 3), px_at(1, 1)), d(px_at(2, 2), px_at(2, 0)), d(px_at(2, 3), px_at(2, 1)));
        let gy = lerp(d(px_at(2, 1), px_at(0, 1)), d(px_at(2, 2), px_at(0, 2)), d(px_at(3, 1), px_at(1, 1)), d(px_at(3, 2), px_at(1, 2)));
        let weight = _mm256_and_pd(_mm256_and_pd(_mm256_blendv_pd(div(kv, al), one, small), inside), kept);
        let iz = div(one, x2);
        let gu = mul(mul(gx, set(p.fx)), iz);
        let gv = mul(mul(gy, set(p.fy)), iz);
        let dp2 = mul(_mm256_xor_pd(add(mul(gu, x0), mul(gv, x1)), sign), iz);
        let masked = |j: __m256d| _mm256_and_pd(j, inside);
        let j = [
            masked(sub(mul(y1, dp2), mul(y2, gv))),
            masked(sub(mul(y2, gu), mul(y0, dp2))),
            masked(sub(mul(y0, gv), mul(y1, gu))),
            masked(gu),
            masked(gv),
            masked(dp2),
            masked(_mm256_xor_pd(tp, sign)),
            masked(set(-1.0)),
        ];
        let res = masked(res);
        let mut m = 0;
        for a in 0..8 {
            let wa = mul(weight, j[a]);
            gs[a] = add(gs[a], mul(wa, res));
            for jb in &j[a..] {
                hs[m] = add(hs[m], mul(wa, *jb));
                m += 1;
            }
        }
    }
    let total = |v: __m256d| {
        let mut l = [0.0; LANES];
        _mm256_storeu_pd(l.as_mut_ptr(), v);
        (l[0] + l[1]) + (l[2] + l[3])
    };
    Sums { h: hs.map(total), g: gs.map(total), cost: total(cost), points }
}

/// Whether a point at depth `z` (metres) projected to pixel `(u, v)` is in
/// front of the camera and inside `[lo, right) x [lo, bottom)`; not when
/// any is NaN.
#[inline(always)]
fn in_bounds(z: f64, u: f64, v: f64, lo: f64, right: f64, bottom: f64) -> bool {
    z > 1e-9 && u >= lo && v >= lo && u < right && v < bottom
}

/// [`in_bounds`] of four points, as a lane mask.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn in_bounds_avx2(
    z: std::arch::x86_64::__m256d,
    u: std::arch::x86_64::__m256d,
    v: std::arch::x86_64::__m256d,
    lo: f64,
    right: f64,
    bottom: f64,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let lo = _mm256_set1_pd(lo);
    let front = _mm256_cmp_pd::<_CMP_GT_OQ>(z, _mm256_set1_pd(1e-9));
    let low = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(u, lo), _mm256_cmp_pd::<_CMP_GE_OQ>(v, lo));
    let high = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(u, _mm256_set1_pd(right)), _mm256_cmp_pd::<_CMP_LT_OQ>(v, _mm256_set1_pd(bottom)));
    _mm256_and_pd(front, _mm256_and_pd(low, high))
}

/// The [`LANES`] values of `v` from `c`, zeros past its end.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load_avx2(v: &[f64], c: usize) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    match v.get(c..c + LANES) {
        Some(whole) => _mm256_loadu_pd(whole.as_ptr()),
        None => {
            let mut l = [0.0; LANES];
            let live = v.len() - c;
            l[..live].copy_from_slice(&v[c..]);
            _mm256_loadu_pd(l.as_ptr())
        }
    }
}

/// The grid points `(px, py)` in the camera frame and in pixels.
struct Projected<T> {
    /// `R (px, py, 0)`.
    y: [T; 3],
    /// `y + t`.
    xc: [T; 3],
    /// Pixel coordinates ([`Camera::project`], term for term; meaningless behind the camera).
    u: T,
    v: T,
}

/// [`project_lanes`] in AVX2 registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn project_avx2(
    px: std::arch::x86_64::__m256d,
    py: std::arch::x86_64::__m256d,
    p: &Projector,
) -> Projected<std::arch::x86_64::__m256d> {
    use std::arch::x86_64::*;
    let set = |v: f64| _mm256_set1_pd(v);
    let (add, mul, div) = (
        |a: __m256d, b: __m256d| _mm256_add_pd(a, b),
        |a: __m256d, b: __m256d| _mm256_mul_pd(a, b),
        |a: __m256d, b: __m256d| _mm256_div_pd(a, b),
    );
    let r = &p.rot;
    let [k1, k2, p1, p2, k3] = p.dist.map(set);
    let [k4, k5, k6] = p.rational.map(set);
    let (one, two) = (set(1.0), set(2.0));
    let y0 = add(mul(set(r[0][0]), px), mul(set(r[0][1]), py));
    let y1 = add(mul(set(r[1][0]), px), mul(set(r[1][1]), py));
    let y2 = add(mul(set(r[2][0]), px), mul(set(r[2][1]), py));
    let (x0, x1, x2) = (add(y0, set(p.t[0])), add(y1, set(p.t[1])), add(y2, set(p.t[2])));
    let (xn, yn) = (div(x0, x2), div(x1, x2));
    let r2 = add(mul(xn, xn), mul(yn, yn));
    let num = add(one, mul(r2, add(k1, mul(r2, add(k2, mul(r2, k3))))));
    let den = add(one, mul(r2, add(k4, mul(r2, add(k5, mul(r2, k6))))));
    let radial = div(num, den);
    let xd = add(add(mul(xn, radial), mul(mul(mul(two, p1), xn), yn)), mul(p2, add(r2, mul(mul(two, xn), xn))));
    let yd = add(add(mul(yn, radial), mul(p1, add(r2, mul(mul(two, yn), yn)))), mul(mul(mul(two, p2), xn), yn));
    let u = add(mul(set(p.fx), xd), set(p.cx));
    let v = add(mul(set(p.fy), yd), set(p.cy));
    Projected { y: [y0, y1, y2], xc: [x0, x1, x2], u, v }
}

/// The grid points `(px, py)` projected, lane by lane.
#[inline(always)]
fn project_lanes(px: [f64; LANES], py: [f64; LANES], p: &Projector) -> Projected<[f64; LANES]> {
    let r = &p.rot;
    // The point in the camera frame: y = R (px, py, 0), xc = y + t.
    let y0 = each(|l| r[0][0] * px[l] + r[0][1] * py[l]);
    let y1 = each(|l| r[1][0] * px[l] + r[1][1] * py[l]);
    let y2 = each(|l| r[2][0] * px[l] + r[2][1] * py[l]);
    let (x0, x1, x2) = (each(|l| y0[l] + p.t[0]), each(|l| y1[l] + p.t[1]), each(|l| y2[l] + p.t[2]));
    // Camera::project, term for term.
    let [k1, k2, p1, p2, k3] = p.dist;
    let [k4, k5, k6] = p.rational;
    let xn = each(|l| x0[l] / x2[l]);
    let yn = each(|l| x1[l] / x2[l]);
    let r2 = each(|l| xn[l] * xn[l] + yn[l] * yn[l]);
    let radial = each(|l| (1.0 + r2[l] * (k1 + r2[l] * (k2 + r2[l] * k3))) / (1.0 + r2[l] * (k4 + r2[l] * (k5 + r2[l] * k6))));
    let xd = each(|l| xn[l] * radial[l] + 2.0 * p1 * xn[l] * yn[l] + p2 * (r2[l] + 2.0 * xn[l] * xn[l]));
    let yd = each(|l| yn[l] * radial[l] + p1 * (r2[l] + 2.0 * yn[l] * yn[l]) + 2.0 * p2 * xn[l] * yn[l]);
    let u = each(|l| p.fx * xd[l] + p.cx);
    let v = each(|l| p.fy * yd[l] + p.cy);
    Projected { y: [y0, y1, y2], xc: [x0, x1, x2], u, v }
}

/// The pass without the CPU check (the reference the AVX2 build is tested against).
#[inline(always)]
fn normal_equations_lanes(
    x: &[f64],
    y: &[f64],
    pattern: &[f64],
    image: Source<'_>,
    p: &Projector,
    model: Residual,
    jacobian: bool,
) -> Sums {
    let mut acc = Acc { h: [[0.0; LANES]; 36], g: [[0.0; LANES]; 8], cost: [0.0; LANES], points: 0 };
    let full = x.len() / LANES * LANES;
    for c in (0..full).step_by(LANES) {
        let lanes = |v: &[f64]| -> [f64; LANES] { std::array::from_fn(|l| v[c + l]) };
        step(&mut acc, [lanes(x), lanes(y), lanes(pattern)], LANES, image, p, model, jacobian);
    }
    if full < x.len() {
        let live = x.len() - full;
        let lanes = |v: &[f64]| -> [f64; LANES] { std::array::from_fn(|l| if l < live { v[full + l] } else { 0.0 }) };
        step(&mut acc, [lanes(x), lanes(y), lanes(pattern)], live, image, p, model, jacobian);
    }
    // The lanes summed in one fixed order.
    let total = |v: &[f64; LANES]| (v[0] + v[1]) + (v[2] + v[3]);
    Sums { h: acc.h.map(|v| total(&v)), g: acc.g.map(|v| total(&v)), cost: total(&acc.cost), points: acc.points }
}

/// The sums per lane.
struct Acc {
    h: [[f64; LANES]; 36],
    g: [[f64; LANES]; 8],
    cost: [f64; LANES],
    points: usize,
}

/// `f` of each lane.
#[inline(always)]
fn each(f: impl Fn(usize) -> f64) -> [f64; LANES] {
    std::array::from_fn(f)
}

/// One step of the pass: the first `live` of the points `(px, py)` with pattern `tp`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step(acc: &mut Acc, [px, py, tp]: [[f64; LANES]; 3], live: usize, image: Source<'_>, p: &Projector, model: Residual, jacobian: bool) {
    let Residual { gain, offset, .. } = model;
    let Projected { y: [y0, y1, y2], xc: [x0, x1, x2], u, v } = project_lanes(px, py, p);
    let (w, h) = image.size();
    let (right, bottom) = ((w - 2) as f64, (h - 2) as f64);
    // In the image's own pixels.
    let (ox, oy) = image.origin();
    let (u, v) = (each(|l| u[l] - ox), each(|l| v[l] - oy));
    let inside: [bool; LANES] = std::array::from_fn(|l| l < live && in_bounds(x2[l], u[l], v[l], 1.0, right, bottom));
    // The 4 x 4 pixels around each point (a pixel in from the image's
    // edge, so every row read is inside it), the left-out lanes reading
    // the top-left ones.
    let mut rows = [[[0.0; 4]; 4]; LANES];
    let (mut fx, mut fy) = ([0.0; LANES], [0.0; LANES]);
    for l in 0..LANES {
        let (xi, yi) = if inside[l] { (u[l] as usize, v[l] as usize) } else { (1, 1) };
        fx[l] = if inside[l] { u[l] - xi as f64 } else { 0.0 };
        fy[l] = if inside[l] { v[l] - yi as f64 } else { 0.0 };
        rows[l] = image.neighbourhood(xi, yi);
    }
    // rows[l][m][n]: the pixel at row yi - 1 + m, column xi - 1 + n.
    let px_at = |l: usize, m: usize, n: usize| rows[l][m][n];
    let lerp = |l: usize, a: f64, b: f64, c: f64, d: f64| {
        let t = a + (b - a) * fx[l];
        t + (c + (d - c) * fx[l] - t) * fy[l]
    };
    // The value from the middle 2 x 2, the gradient from central
    // differences interpolated alike (as the scalar sample does).
    let value = each(|l| lerp(l, px_at(l, 1, 1), px_at(l, 1, 2), px_at(l, 2, 1), px_at(l, 2, 2)));
    let res = each(|l| value[l] - gain * tp[l] - offset);
    let a = each(|l| res[l].abs());
    // Huber's loss, zero for the lanes left out.
    let loss = each(|l| if inside[l] { model.weight_loss(a[l]).1 } else { 0.0 });
    for (c, l) in acc.cost.iter_mut().zip(loss) {
        *c += l;
    }
    acc.points += inside.iter().filter(|&&i| i).count();
    if !jacobian {
        return;
    }
    let gx = each(|l| {
        lerp(
            l,
            0.5 * (px_at(l, 1, 2) - px_at(l, 1, 0)),
            0.5 * (px_at(l, 1, 3) - px_at(l, 1, 1)),
            0.5 * (px_at(l, 2, 2) - px_at(l, 2, 0)),
            0.5 * (px_at(l, 2, 3) - px_at(l, 2, 1)),
        )
    });
    let gy = each(|l| {
        lerp(
            l,
            0.5 * (px_at(l, 2, 1) - px_at(l, 0, 1)),
            0.5 * (px_at(l, 2, 2) - px_at(l, 0, 2)),
            0.5 * (px_at(l, 3, 1) - px_at(l, 1, 1)),
            0.5 * (px_at(l, 3, 2) - px_at(l, 1, 2)),
        )
    });
    // Huber's weight, zero for the lanes left out.
    let weight = each(|l| if inside[l] { model.weight_loss(a[l]).0 } else { 0.0 });
    // d pixel / d camera point (pinhole; the distortion's own derivative
    // is left out: it changes the step, not the optimum), then d value /
    // d camera point, and a rotation w about the tag centre moving the
    // point by w x y.
    let iz = each(|l| 1.0 / x2[l]);
    let gu = each(|l| gx[l] * p.fx * iz[l]);
    let gv = each(|l| gy[l] * p.fy * iz[l]);
    let dp2 = each(|l| -(gu[l] * x0[l] + gv[l] * x1[l]) * iz[l]);
    let masked = |j: [f64; LANES]| each(|l| if inside[l] { j[l] } else { 0.0 });
    let j = [
        masked(each(|l| y1[l] * dp2[l] - y2[l] * gv[l])),
        masked(each(|l| y2[l] * gu[l] - y0[l] * dp2[l])),
        masked(each(|l| y0[l] * gv[l] - y1[l] * gu[l])),
        masked(gu),
        masked(gv),
        masked(dp2),
        masked(each(|l| -tp[l])),
        masked([-1.0; LANES]),
    ];
    let res = masked(res);
    let mut m = 0;
    for a in 0..8 {
        let wa = each(|l| weight[l] * j[a][l]);
        for l in 0..LANES {
            acc.g[a][l] += wa[l] * res[l];
        }
        for jb in &j[a..] {
            for l in 0..LANES {
                acc.h[m][l] += wa[l] * jb[l];
            }
            m += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A random image, grid, pattern, camera and pose.
    type Case = (Vec<u8>, Vec<f64>, Vec<f64>, Vec<f64>, Camera, Matrix3<f64>, Vector3<f64>);

    /// A random case: the tag 0.4 m in front of a distorted camera, part
    /// of the grid off the image's edge.
    fn case(seed: u64, points: usize) -> Case {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (64u32, 48u32);
        let raw: Vec<u8> = (0..w * h).map(|_| rng.gen()).collect();
        let x: Vec<f64> = (0..points).map(|_| rng.gen_range(-0.2..0.2)).collect();
        let y: Vec<f64> = (0..points).map(|_| rng.gen_range(-0.2..0.2)).collect();
        let pattern: Vec<f64> = (0..points).map(|_| rng.gen_range(0.0..1.0)).collect();
        let camera = Camera::centred(w, h, 70.0, [-0.2, 0.05, 0.001, -0.002, 0.01]);
        let rot =
            *nalgebra::Rotation3::from_euler_angles(rng.gen_range(2.8..3.4), rng.gen_range(-0.3..0.3), rng.gen_range(0.0..6.3)).matrix();
        let t = Vector3::new(rng.gen_range(-0.05..0.05), rng.gen_range(-0.05..0.05), 0.4);
        (raw, x, y, pattern, camera, rot, t)
    }

    /// The light of the image `raw` (64 x 48) through sRGB in the window
    /// `(x0, y0, w, h)`.
    fn light_of(raw: &[u8], (x0, y0, w, h): (usize, usize, usize, usize)) -> Vec<f32> {
        let light = crate::camera::Response::Srgb.curve().expect("sRGB has a curve").light();
        (y0..y0 + h).flat_map(|r| (x0..x0 + w).map(move |c| light[usize::from(raw[r * 64 + c])])).collect()
    }

    #[test]
    fn the_avx2_build_gives_the_same_bits_as_the_baseline_build() {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let window = (9, 5, 40, 36);
            for (seed, points) in [(1, 400), (2, 401), (3, 402), (4, 403), (5, 3)] {
                let (raw, x, y, pattern, camera, rot, t) = case(seed, points);
                let light = light_of(&raw, window);
                // A linear camera's frame, and a window's light.
                let image = if seed % 2 == 0 {
                    Source::Values(Image { raw: &raw, w: 64, h: 48 })
                } else {
                    Source::Light(Light { px: &light, w: window.2, h: window.3, x0: window.0, y0: window.1 })
                };
                let p = Projector::new(&camera, &rot, &t);
                let reject = if seed % 2 == 0 { f64::INFINITY } else { 25.0 };
                let model = Residual { gain: 180.0, offset: 30.0, huber_k: 9.0, reject };
                let lanes = normal_equations_lanes(&x, &y, &pattern, image, &p, model, true);
                // SAFETY: this CPU has AVX2 (checked above).
                let avx2 = unsafe { normal_equations_avx2(&x, &y, &pattern, image, &p, model, true) };
                assert!(points < 100 || (lanes.points > 0 && lanes.points < points), "some points inside, some outside ({})", lanes.points);
                assert_eq!(lanes, avx2, "seed {seed}");
                // The cost alone: the same cost and points, in both builds.
                let lanes_cost = normal_equations_lanes(&x, &y, &pattern, image, &p, model, false);
                // SAFETY: as above.
                let avx2_cost = unsafe { normal_equations_avx2(&x, &y, &pattern, image, &p, model, false) };
                assert_eq!(lanes_cost, avx2_cost, "seed {seed}, the cost alone");
                assert_eq!((lanes_cost.cost.to_bits(), lanes_cost.points), (lanes.cost.to_bits(), lanes.points), "seed {seed}");
                assert!(lanes_cost.h.iter().chain(&lanes_cost.g).all(|&v| v == 0.0));
                assert_eq!(cost(&x, &y, &pattern, image, &p, model), avx2_cost);
            }
        }
    }

    #[test]
    fn the_pass_sums_what_each_point_adds_alone() {
        let (raw, x, y, pattern, camera, rot, t) = case(7, 301);
        let (w, h) = (64usize, 48usize);
        let model = Residual { gain: 150.0, offset: 40.0, huber_k: 12.0, reject: 30.0 };
        let sums = |image: Source<'_>| normal_equations(&x, &y, &pattern, image, &Projector::new(&camera, &rot, &t), model);
        let pix = |c: usize, r: usize| f64::from(raw[r * w + c]);
        let values = sums(Source::Values(Image { raw: &raw, w, h }));
        let points = each_point_alone(&values, (&x, &y, &pattern), model, (&camera, &rot, &t), (0, 0, w, h), &pix);
        assert!(points > 100 && points < 301, "some points inside, some outside ({points})");
        // A window of the image's light, off its corner: sampled in the
        // window's own pixels, points outside it left out.
        let window = (9, 5, 40, 36);
        let light = light_of(&raw, window);
        let lit = |c: usize, r: usize| f64::from(light[(r - window.1) * window.2 + c - window.0]);
        let of_light = sums(Source::Light(Light { px: &light, w: window.2, h: window.3, x0: window.0, y0: window.1 }));
        let inside = each_point_alone(&of_light, (&x, &y, &pattern), model, (&camera, &rot, &t), window, &lit);
        assert!(inside > 30 && inside < points, "some points inside the window, some outside ({inside})");
    }

    /// Checks `sums` against every point's terms computed alone, one at a
    /// time, through `Camera::project` and a scalar bilinear sample of `pix`
    /// (the frame's column and row) inside `window` (first column and row,
    /// width, height): they agree to rounding. Returns the points inside.
    fn each_point_alone(
        sums: &Sums,
        (x, y, pattern): (&[f64], &[f64], &[f64]),
        model: Residual,
        (camera, rot, t): (&Camera, &Matrix3<f64>, &Vector3<f64>),
        (x0, y0, w, h): (usize, usize, usize, usize),
        pix: &dyn Fn(usize, usize) -> f64,
    ) -> usize {
        let Residual { gain, offset, huber_k: k, reject } = model;
        let (mut hs, mut g, mut cost, mut points) = ([0.0; 36], [0.0; 8], 0.0, 0);
        for ((&px, &py), &tp) in x.iter().zip(y).zip(pattern) {
            let yv = rot * Vector3::new(px, py, 0.0);
            let xc = yv + t;
            let Some(mut uv) = camera.project(&xc) else { continue };
            uv -= nalgebra::Vector2::new(x0 as f64, y0 as f64);
            if !(uv.x >= 1.0 && uv.y >= 1.0 && uv.x < (w - 2) as f64 && uv.y < (h - 2) as f64) {
                continue;
            }
            let pix = |c: usize, r: usize| pix(c + x0, r + y0);
            let (xi, yi) = (uv.x.floor() as usize, uv.y.floor() as usize);
            let (fx, fy) = (uv.x - xi as f64, uv.y - yi as f64);
            let bil = |f: &dyn Fn(usize, usize) -> f64| {
                let top = f(xi, yi) + (f(xi + 1, yi) - f(xi, yi)) * fx;
                let bottom = f(xi, yi + 1) + (f(xi + 1, yi + 1) - f(xi, yi + 1)) * fx;
                top + (bottom - top) * fy
            };
            let value = bil(&|c, r| pix(c, r));
            let gx = bil(&|c, r| 0.5 * (pix(c + 1, r) - pix(c - 1, r)));
            let gy = bil(&|c, r| 0.5 * (pix(c, r + 1) - pix(c, r - 1)));
            let r = value - gain * tp - offset;
            // Huber's, and past `reject` no weight and the loss held.
            let (a, held) = (r.abs(), r.abs().min(reject));
            let loss = if held <= k { 0.5 * held * held } else { k * (held - 0.5 * k) };
            let weight = if a > reject {
                0.0
            } else if a <= k {
                1.0
            } else {
                k / a
            };
            let iz = 1.0 / xc.z;
            let dp =
                Vector3::new(gx * camera.fx * iz, gy * camera.fy * iz, -(gx * camera.fx * iz * xc.x + gy * camera.fy * iz * xc.y) * iz);
            let dw = yv.cross(&dp);
            let j = [dw.x, dw.y, dw.z, dp.x, dp.y, dp.z, -tp, -1.0];
            let mut m = 0;
            for a in 0..8 {
                g[a] += weight * j[a] * r;
                for b in a..8 {
                    hs[m] += weight * j[a] * j[b];
                    m += 1;
                }
            }
            cost += loss;
            points += 1;
        }
        assert_eq!(sums.points, points);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()));
        assert!(close(sums.cost, cost), "cost {} against {cost}", sums.cost);
        for (a, b) in sums.g.iter().zip(&g).chain(sums.h.iter().zip(&hs)) {
            assert!(close(*a, *b), "{a} against {b}");
        }
        points
    }

    #[test]
    fn the_values_are_camera_project_and_a_bilinear_sample() {
        let (raw, x, y, _, camera, rot, t) = case(9, 203);
        let (w, h) = (64usize, 48usize);
        let mut out = vec![];
        values(&x, &y, Source::Values(Image { raw: &raw, w, h }), &Projector::new(&camera, &rot, &t), &mut out);
        assert_eq!(out.len(), x.len());
        let mut lanes = vec![];
        values_lanes(&x, &y, Source::Values(Image { raw: &raw, w, h }), &Projector::new(&camera, &rot, &t), &mut lanes);
        for (i, (a, b)) in out.iter().zip(&lanes).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "point {i}: the AVX2 and baseline builds differ");
        }
        let pix = |c: usize, r: usize| f64::from(raw[r * w + c]);
        let inside = each_value_alone(&out, (&x, &y), (&camera, &rot, &t), (0, 0, w, h), &pix);
        assert!(inside > 50 && inside < x.len(), "some points inside, some outside ({inside})");
    }

    /// Checks `out` against each point's bilinear mix of `at` (the
    /// window's column and row) after `Camera::project`, inside `window`
    /// (first column and row, width, height), NaN outside it; returns the
    /// points inside.
    fn each_value_alone(
        out: &[f64],
        (x, y): (&[f64], &[f64]),
        (camera, rot, t): (&Camera, &Matrix3<f64>, &Vector3<f64>),
        (x0, y0, w, h): (usize, usize, usize, usize),
        at: &dyn Fn(usize, usize) -> f64,
    ) -> usize {
        assert_eq!(out.len(), x.len());
        let mut inside = 0;
        for (i, (&px, &py)) in x.iter().zip(y).enumerate() {
            let uv = camera.project(&(rot * Vector3::new(px, py, 0.0) + t)).unwrap();
            let (u, v) = (uv.x - x0 as f64, uv.y - y0 as f64);
            if !(u >= 0.0 && v >= 0.0 && u < (w - 1) as f64 && v < (h - 1) as f64) {
                assert!(out[i].is_nan(), "point {i} off the image has a value");
                continue;
            }
            inside += 1;
            let (xi, yi) = (u.floor() as usize, v.floor() as usize);
            let (fx, fy) = (u - xi as f64, v - yi as f64);
            let want = at(xi, yi) * (1.0 - fx) * (1.0 - fy)
                + at(xi + 1, yi) * fx * (1.0 - fy)
                + at(xi, yi + 1) * (1.0 - fx) * fy
                + at(xi + 1, yi + 1) * fx * fy;
            assert!((out[i] - want).abs() < 1e-9, "point {i}: {} against {want}", out[i]);
        }
        inside
    }

    #[test]
    fn the_values_of_a_window_of_light_are_its_bilinear_light() {
        let (raw, x, y, _, camera, rot, t) = case(11, 203);
        let window = (9, 5, 40, 36);
        let light = light_of(&raw, window);
        let mut out = vec![];
        let image = Source::Light(Light { px: &light, w: window.2, h: window.3, x0: window.0, y0: window.1 });
        values(&x, &y, image, &Projector::new(&camera, &rot, &t), &mut out);
        let at = |c: usize, r: usize| f64::from(light[r * window.2 + c]);
        let inside = each_value_alone(&out, (&x, &y), (&camera, &rot, &t), window, &at);
        assert!(inside > 30 && inside < x.len(), "some points inside, some outside ({inside})");
    }
}
