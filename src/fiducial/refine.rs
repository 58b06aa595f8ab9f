//! Sub-pixel refinement of a detected tag's corners on the full-resolution
//! frame: the native detector's step after AprilTag's own decode, in place
//! of AprilTag's `refine_edges` (docs/accuracy.md, "Tag detection on
//! AprilTag's test photos").
//!
//! AprilTag refines a quad's edges before it decodes the quad, and looks
//! for each edge a fixed `quad_decimate + 1` pixels either way of it,
//! comparing pixels a pixel either side: 3 pixels in all at full
//! resolution, whatever the tag's size. On a tag of 12 pixels (cells of
//! 1.5 pixels) that reaches the data cells; where the ring outside the tag
//! is dim, a data cell's edge outweighs the border's, the fitted side tilts,
//! a corner moves by most of a cell, the bits are sampled a cell off and the
//! tag is not decoded at all. Here the tag is decoded first (AprilTag
//! without its refinement), and then each side is fitted to the edge found
//! within a reach that scales with the tag's cell (and is AprilTag's for a
//! tag of 27 pixels or more). The refined corners are kept only when the
//! sides fit the image's edges better than the decoded corners' do, so a
//! refinement never costs a tag and never makes its corners worse by its
//! own measure. The edges are found in the light the camera saw (its
//! response undone): in sRGB values a blurred edge's steepest step lies on
//! its dark side, a quarter of a pixel inside the black square on
//! Blender's renders.

use super::grid_pass::Image;
use super::Corners;
use crate::response::Response;

/// Farthest (pixels) the edge search looks from a side, the span of its
/// brightness step included: AprilTag's at full resolution (a search of 2
/// pixels either way, with steps between pixels a pixel either side).
pub const EDGE_REACH_PX: f64 = 3.0;

/// The same as a fraction of the tag's cell: the search stays inside the
/// black border (one cell inwards) and the white ring (one cell outwards),
/// off the data cells and off whatever surrounds the tag.
pub const EDGE_REACH_CELLS: f64 = 0.9;

/// Step (pixels) of the search along a side's normal (AprilTag's).
const SEARCH_STEP_PX: f64 = 0.25;

/// Most search steps either way of a side, the brightness step's span
/// included, whose light is taken once a position ([`edge_offset`]).
const MAX_PROFILE_STEPS: i32 = 16;

/// Least points of a side whose edge was found for the side to be fitted.
const MIN_SIDE_POINTS: usize = 4;

/// Farthest a refined corner may move from the decoded one, in cells: half
/// a cell keeps every bit of the decode inside its cell.
pub const MAX_CORNER_MOVE_CELLS: f64 = 0.5;

/// `corners` (pixel-centre coordinates, any winding) refined on the grey
/// image `raw` of `w x h` pixels from a camera of response `response`, or `None` when the refinement does not fit
/// the image's edges better than `corners` do (the caller keeps them): too
/// few edge points on a side, a corner moved by more than
/// [`MAX_CORNER_MOVE_CELLS`], or no smaller edge-fit residual (the RMS
/// distance from the sides to the edge points found around them). The
/// sides are fitted again around the refined corners while the residual
/// falls, up to [`REFINE_PASSES`] times.
pub fn refine_corners(raw: &[u8], w: usize, h: usize, corners: &Corners, response: Response) -> Option<Corners> {
    let (image, cell, reach) = edge_search(raw, w, h, corners, response)?;
    let mut fit = EdgeFit::of(&image, corners, reach, false)?;
    let (mut best, mut residual) = (None, fit.residual());
    for _ in 0..REFINE_PASSES {
        let Some(next) = fit.corners() else { break };
        let moved = next.largest_gap_px(corners);
        if moved.is_nan() || moved > MAX_CORNER_MOVE_CELLS * cell {
            break;
        }
        match EdgeFit::of(&image, &next, reach, false) {
            Some(f) if f.residual() < residual => {
                (best, residual, fit) = (Some(next), f.residual(), f);
            }
            _ => break,
        }
    }
    best
}

/// The light of the image `raw` (`w x h`, a camera of response
/// `response`) that the sides of a quad at `corners` are searched in, the
/// quad's cell (pixels) and the search's reach around each side: `None`
/// when the image is too small, or the corners are not finite or make no
/// quad.
fn edge_search<'a>(raw: &'a [u8], w: usize, h: usize, corners: &Corners, response: Response) -> Option<(Light<'a>, f64, f64)> {
    if !corners.is_finite() {
        return None;
    }
    let cell = corners.shortest_edge_px() / 8.0;
    if cell.is_nan() || cell <= 0.0 {
        return None;
    }
    Some((Light::new(raw, w, h, response)?, cell, EDGE_REACH_PX.min(EDGE_REACH_CELLS * cell)))
}

/// Most fits of the sides, each around the last one's corners: the
/// search's weighting pulls an edge towards the middle of the reach, so a
/// corner some tenths of a pixel off comes back in two or three.
const REFINE_PASSES: usize = 3;

/// Least share of a followed tag's search points on a side whose edge is
/// found and lies on the side's line: under it the side is taken as
/// covered, and the tag is left to AprilTag's search.
pub const FOLLOW_MIN_SIDE_SHARE: f64 = 0.75;

/// Farthest (pixels) a followed tag's edge point may lie from its side's
/// first line and be kept for the second.
pub const FOLLOW_MAX_POINT_PX: f64 = 0.5;

/// Most fits of a followed tag's sides, each around the last one's corners.
const FOLLOW_PASSES: usize = 4;

/// A followed tag's corners are settled when a fit moves none of them
/// by more than this (pixels).
pub const FOLLOW_SETTLED_PX: f64 = 0.05;

/// The corners of a tag followed from frame to frame, found from where its
/// motion puts them (`predicted`, pixel-centre coordinates, the printed
/// order) by its sides' edges in `raw` (`w x h` grey pixels from a camera
/// of response `response`): each side fitted to the edge found within
/// [`refine_corners`]'s reach around it, again around the corners found,
/// until they settle ([`FOLLOW_SETTLED_PX`], at most [`FOLLOW_PASSES`]
/// fits). `None` when a side's edge is not found along
/// [`FOLLOW_MIN_SIDE_SHARE`] of it, when after any fit a corner is more
/// than [`MAX_CORNER_MOVE_CELLS`] from the prediction, or when they do not
/// settle: the prediction was not good enough, or the tag is covered.
/// The tag's identity is not checked here ([`bitmap_mismatches`]).
pub fn follow_corners(raw: &[u8], w: usize, h: usize, predicted: &Corners, response: Response) -> Option<Corners> {
    let (image, cell, reach) = edge_search(raw, w, h, predicted, response)?;
    let mut corners = *predicted;
    for _ in 0..FOLLOW_PASSES {
        let next = EdgeFit::of(&image, &corners, reach, true)?.corners()?;
        let (from_prediction, moved) = (next.largest_gap_px(predicted), next.largest_gap_px(&corners));
        if from_prediction.is_nan() || from_prediction > MAX_CORNER_MOVE_CELLS * cell {
            return None;
        }
        corners = next;
        if moved <= FOLLOW_SETTLED_PX {
            return Some(corners);
        }
    }
    None
}

/// How many of the 64 cells of tag `bitmap` (8 x 8, the black border and
/// the data, 0 black, as [`super::tag_bitmap`]) the image at `corners`
/// shows the other way, and the contrast (light) between the cells shown
/// white and black: each cell's centre taken through the corners'
/// homography, against the half-way level between the mean light of the
/// cells meant black and of those meant white. `None` when a cell's centre
/// is off the image or the light is no brighter where the tag is white.
pub fn bitmap_mismatches(raw: &[u8], w: usize, h: usize, corners: &Corners, bitmap: &[u8], response: Response) -> Option<(usize, f64)> {
    if bitmap.len() != 64 {
        return None;
    }
    let image = Light::new(raw, w, h, response)?;
    let square = [[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]];
    let hm = super::pose::homography(&square, corners)?;
    let mut light = [0.0f64; 64];
    for (i, l) in light.iter_mut().enumerate() {
        let (x, y) = ((i % 8) as f64 + 0.5, (i / 8) as f64 + 0.5);
        let d = hm[6] * x + hm[7] * y + hm[8];
        *l = image.at((hm[0] * x + hm[1] * y + hm[2]) / d, (hm[3] * x + hm[4] * y + hm[5]) / d);
        if !l.is_finite() {
            return None;
        }
    }
    let mean = |white: bool| {
        let (sum, n) = light.iter().zip(bitmap).filter(|(_, &b)| (b > 127) == white).fold((0.0, 0), |(s, n), (l, _)| (s + l, n + 1));
        sum / f64::from(n.max(1))
    };
    let (black, white) = (mean(false), mean(true));
    if white <= black {
        return None;
    }
    let level = (black + white) / 2.0;
    Some((light.iter().zip(bitmap).filter(|(&l, &b)| (l > level) != (b > 127)).count(), white - black))
}

/// The edge points found around a quad's four sides, and the lines fitted
/// through them.
struct EdgeFit {
    /// Per side: the line's mean point and unit normal.
    lines: [([f64; 2], [f64; 2]); 4],
    /// Sum of squared distances from the sides searched to the edge points.
    sum_sq: f64,
    points: usize,
}

/// The image as light: its values through the light of each.
#[derive(Clone, Copy)]
struct Light<'a> {
    image: Image<'a>,
    /// The light of each value (the value itself for a linear camera).
    light: [f64; 256],
}

impl<'a> Light<'a> {
    /// The `w x h` grey pixels `raw` of a camera of response `response`;
    /// `None` when the image is under 2 x 2 pixels, a side is past a
    /// `u32`, or `raw` holds fewer than `w x h`.
    fn new(raw: &'a [u8], w: usize, h: usize, response: Response) -> Option<Self> {
        if w < 2 || h < 2 || u32::try_from(w).is_err() || u32::try_from(h).is_err() || w.checked_mul(h).is_none_or(|n| raw.len() < n) {
            return None;
        }
        let curve = response.curve().map(|c| c.light());
        Some(Light { image: Image { raw, w, h }, light: std::array::from_fn(|p| curve.map_or(p as f64, |l| f64::from(l[p]))) })
    }

    /// The bilinear light at pixel `(u, v)`, NaN off the image (as
    /// `grid_pass`'s bilinear of the light, bit for bit).
    #[inline(always)]
    fn at(&self, u: f64, v: f64) -> f64 {
        let Image { raw, w, h } = self.image;
        if !(u >= 0.0 && v >= 0.0 && u < (w - 1) as f64 && v < (h - 1) as f64) {
            return f64::NAN;
        }
        // SAFETY: u and v are in [0, w - 1) and [0, h - 1) (checked just
        // above, NaN and infinities excluded), so their floors are
        // xi <= w - 2 and yi <= h - 2, which fit a u32 (`Light::new`; the
        // conversion to a u32 is one instruction, to a usize several); the four pixels
        // from i = yi w + xi end at (yi + 1) w + xi + 1 < w h <= raw.len()
        // (checked in `Light::new`, the only way to make one).
        let (xi, yi) = unsafe { (u.to_int_unchecked::<u32>() as usize, v.to_int_unchecked::<u32>() as usize) };
        let (fx, fy) = (u - xi as f64, v - yi as f64);
        let i = yi * w + xi;
        // SAFETY: k is one of the four pixels above.
        let px = |k: usize| self.light[usize::from(unsafe { *raw.get_unchecked(k) })];
        let (a, b, c, d) = (px(i), px(i + 1), px(i + w), px(i + w + 1));
        let top = a + (b - a) * fx;
        top + (c + (d - c) * fx - top) * fy
    }
}

impl EdgeFit {
    /// The edges found within `reach` of each side of `corners`, `None` when
    /// a side has too few. `robust`: each side's line is fitted again
    /// through the points within [`FOLLOW_MAX_POINT_PX`] of the first fit,
    /// and a side whose found and kept points are under
    /// [`FOLLOW_MIN_SIDE_SHARE`] of those searched gives `None` (a cable or
    /// a hand over it).
    fn of(image: &Light<'_>, corners: &Corners, reach: f64, robust: bool) -> Option<Self> {
        let centre = [corners.iter().map(|c| c[0]).sum::<f64>() / 4.0, corners.iter().map(|c| c[1]).sum::<f64>() / 4.0];
        // The brightness step is taken `half` either side of each position
        // searched, the positions `reach - half` either way of the side.
        let half = (reach / 2.0).min(1.0);
        let range = reach - half;
        let mut lines = [([0.0; 2], [0.0; 2]); 4];
        let (mut sum_sq, mut points) = (0.0, 0);
        let mut found = Vec::with_capacity(64);
        for (side, line) in lines.iter_mut().enumerate() {
            let (a, b) = (corners[side], corners[(side + 1) % 4]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = dx.hypot(dy);
            // The normal outwards: the ring outside the tag is the bright side.
            let mut n = [dy / len, -dx / len];
            let mid = [(a[0] + b[0]) / 2.0 - centre[0], (a[1] + b[1]) / 2.0 - centre[1]];
            if n[0] * mid[0] + n[1] * mid[1] < 0.0 {
                n = [-n[0], -n[1]];
            }
            // AprilTag's count of points, kept a search's reach off the corners,
            // where the other side's edge crosses the search.
            let count = ((len / 8.0) as usize).max(16);
            let margin = (reach / len).min(0.25);
            found.clear();
            for s in 0..count {
                let t = margin + (1.0 - 2.0 * margin) * (s as f64 + 0.5) / count as f64;
                let p = [a[0] + t * dx, a[1] + t * dy];
                if let Some(offset) = edge_offset(image, p, n, range, half) {
                    found.push([p[0] + offset * n[0], p[1] + offset * n[1]]);
                    sum_sq += offset * offset;
                    points += 1;
                }
            }
            if found.len() < MIN_SIDE_POINTS {
                return None;
            }
            *line = fit_line(&found)?;
            if robust {
                let (m, n) = *line;
                found.retain(|p| ((p[0] - m[0]) * n[0] + (p[1] - m[1]) * n[1]).abs() <= FOLLOW_MAX_POINT_PX);
                if (found.len() as f64) < FOLLOW_MIN_SIDE_SHARE * count as f64 {
                    return None;
                }
                *line = fit_line(&found)?;
            }
        }
        Some(EdgeFit { lines, sum_sq, points })
    }

    /// The RMS distance (pixels) from the sides searched to the edges found.
    fn residual(&self) -> f64 {
        (self.sum_sq / self.points.max(1) as f64).sqrt()
    }

    /// The corners where the fitted lines meet, in the order of the sides
    /// (corner `k` between sides `k - 1` and `k`), `None` when two are
    /// parallel.
    fn corners(&self) -> Option<Corners> {
        let mut out = [[0.0; 2]; 4];
        for (k, c) in out.iter_mut().enumerate() {
            let (p, n) = self.lines[(k + 3) % 4];
            let (q, m) = self.lines[k];
            // n . x = n . p and m . x = m . q.
            let det = n[0] * m[1] - n[1] * m[0];
            if det.abs() < 1e-3 {
                return None;
            }
            let (u, v) = (n[0] * p[0] + n[1] * p[1], m[0] * q[0] + m[1] * q[1]);
            *c = [(u * m[1] - v * n[1]) / det, (v * n[0] - u * m[0]) / det];
        }
        Some(Corners(out))
    }
}

/// Where (pixels along `n` from `p`, within `range`) the image brightens
/// across the edge at `p`: the mean position weighted by the squared
/// brightness step between `half` either side (AprilTag's weighting),
/// steps that darken outwards left out. `None` when nothing brightens or
/// the search leaves the image.
fn edge_offset(image: &Light<'_>, p: [f64; 2], n: [f64; 2], range: f64, half: f64) -> Option<f64> {
    let at = |k: f64| image.at(p[0] + k * n[0], p[1] + k * n[1]);
    let (mut sum, mut weight) = (0.0, 0.0);
    let steps = (range / SEARCH_STEP_PX).floor() as i32;
    let shift = half / SEARCH_STEP_PX;
    if shift.fract() == 0.0 && shift > 0.0 && steps + shift as i32 <= MAX_PROFILE_STEPS {
        // The positions either side of each are on the search's own grid:
        // each light is taken once (the same values as below).
        let shift = shift as i32;
        let reach = steps + shift;
        let mut profile = [0.0f64; 2 * MAX_PROFILE_STEPS as usize + 1];
        for (j, l) in (-reach..=reach).zip(profile.iter_mut()) {
            *l = at(f64::from(j) * SEARCH_STEP_PX);
            if l.is_nan() {
                return None;
            }
        }
        for i in -steps..=steps {
            let step = profile[(i + shift + reach) as usize] - profile[(i - shift + reach) as usize];
            if step > 0.0 {
                let k = f64::from(i) * SEARCH_STEP_PX;
                sum += step * step * k;
                weight += step * step;
            }
        }
        return (weight > 0.0).then(|| sum / weight);
    }
    edge_offset_each(image, p, n, range, half)
}

/// [`edge_offset`] taking the light either side of each position afresh.
fn edge_offset_each(image: &Light<'_>, p: [f64; 2], n: [f64; 2], range: f64, half: f64) -> Option<f64> {
    let at = |k: f64| image.at(p[0] + k * n[0], p[1] + k * n[1]);
    let (mut sum, mut weight) = (0.0, 0.0);
    let steps = (range / SEARCH_STEP_PX).floor() as i32;
    for i in -steps..=steps {
        let k = f64::from(i) * SEARCH_STEP_PX;
        let step = at(k + half) - at(k - half);
        if step.is_nan() {
            return None;
        }
        if step > 0.0 {
            sum += step * step * k;
            weight += step * step;
        }
    }
    (weight > 0.0).then(|| sum / weight)
}

/// The total-least-squares line through `points`: its mean point and unit
/// normal, `None` when the points do not fix a direction.
fn fit_line(points: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2])> {
    let n = points.len() as f64;
    let mean = [points.iter().map(|p| p[0]).sum::<f64>() / n, points.iter().map(|p| p[1]).sum::<f64>() / n];
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (x, y) = (p[0] - mean[0], p[1] - mean[1]);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
    }
    if sxx + syy <= 0.0 {
        return None;
    }
    // The normal is the direction of least spread.
    let theta = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
    Some((mean, [theta.cos(), theta.sin()]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A black square of `side` pixels with its top-left outer corner at
    /// `(x0, y0)` (pixel-centre coordinates of the corner: `x0 - 0.5`) in a
    /// white ring of a cell and on mid-grey, each pixel the area average of
    /// 8 x 8 sub-samples; the square's corners in pixel-centre coordinates.
    fn square(side: f64, x0: f64, y0: f64) -> (Vec<u8>, usize, usize, Corners) {
        let (w, h) = (96usize, 80usize);
        let cell = side / 8.0;
        let value = |x: f64, y: f64| {
            let (u, v) = (x - x0, y - y0);
            if (0.0..side).contains(&u) && (0.0..side).contains(&v) {
                // A data cell of white inside the border, to tempt the search.
                if (cell..2.0 * cell).contains(&v) && u > cell && u < side - cell {
                    230.0
                } else {
                    20.0
                }
            } else if (-cell..side + cell).contains(&u) && (-cell..side + cell).contains(&v) {
                230.0
            } else {
                120.0
            }
        };
        let mut raw = vec![0u8; w * h];
        for (i, px) in raw.iter_mut().enumerate() {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let mut s = 0.0f64;
            for k in 0..64 {
                s += value(x + (f64::from(k % 8) + 0.5) / 8.0, y + (f64::from(k / 8) + 0.5) / 8.0);
            }
            *px = (s / 64.0).round() as u8;
        }
        let (a, b) = (x0 - 0.5, x0 + side - 0.5);
        let (c, d) = (y0 - 0.5, y0 + side - 0.5);
        (raw, w, h, Corners([[a, c], [b, c], [b, d], [a, d]]))
    }

    fn worst(a: &Corners, b: &Corners) -> f64 {
        a.iter().zip(b).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).fold(0.0, f64::max)
    }

    #[test]
    fn corners_a_few_tenths_off_come_back_towards_the_square() {
        // A black square at a fractional position: bilinear values of
        // area-sampled edges put the edges up to about a tenth of a pixel
        // off, whatever the search. Tags of 16 pixels and more come within
        // 0.2 px; a 12-pixel one (cells of 1.5 px, its ring inside the
        // search's reach) still comes nearer.
        for side in [12.0, 16.0, 20.0, 24.0, 40.0] {
            let (raw, w, h, truth) = square(side, 20.3, 17.6);
            let off = [[0.3, -0.2], [-0.25, 0.3], [0.2, 0.25], [-0.3, -0.3]];
            let start = Corners(std::array::from_fn(|k| [truth[k][0] + off[k][0], truth[k][1] + off[k][1]]));
            let refined = refine_corners(&raw, w, h, &start, Response::Linear).expect("refined");
            let (e0, e1) = (worst(&start, &truth), worst(&refined, &truth));
            let bound = if side >= 16.0 { 0.2 } else { 0.7 * e0 };
            assert!(e1 < bound, "side {side}: {e0:.3} px -> {e1:.3} px");
        }
    }

    #[test]
    fn a_refinement_that_fits_no_better_is_not_kept() {
        // The corners already on the square: nothing to gain, kept as they are
        // or refined to within a hundredth of a pixel.
        let (raw, w, h, truth) = square(24.0, 30.0, 20.0);
        if let Some(r) = refine_corners(&raw, w, h, &truth, Response::Linear) {
            assert!(worst(&r, &truth) < 0.02);
        }
        // A flat image has no edges.
        let flat = vec![128u8; w * h];
        assert_eq!(refine_corners(&flat, w, h, &truth, Response::Linear), None);
    }

    #[test]
    fn bad_corners_and_images_give_none_and_never_panic() {
        let (raw, w, h, truth) = square(24.0, 30.0, 20.0);
        let nan = [[f64::NAN, 0.0], truth[1], truth[2], truth[3]];
        let off = truth.map(|c| [c[0] + 500.0, c[1] - 900.0]);
        let point = [[40.0, 30.0]; 4];
        let line = [[10.0, 10.0], [20.0, 20.0], [30.0, 30.0], [40.0, 40.0]];
        for corners in [nan, off, point, line] {
            assert_eq!(refine_corners(&raw, w, h, &Corners(corners), Response::Linear), None, "{corners:?}");
        }
        assert_eq!(refine_corners(&raw[..10], w, h, &truth, Response::Linear), None);
        assert_eq!(refine_corners(&[], 0, 0, &truth, Response::Linear), None);
    }

    #[test]
    fn a_followed_square_is_found_from_a_pixel_off_and_not_where_a_side_is_covered() {
        for side in [20.0, 27.0, 40.0] {
            let (raw, w, h, truth) = square(side, 20.3, 17.6);
            let predicted = Corners(truth.map(|c| [c[0] + 0.9, c[1] - 0.6]));
            let found = follow_corners(&raw, w, h, &predicted, Response::Linear).expect("followed");
            assert!(worst(&found, &truth) < 0.2, "side {side}: {} px from the truth", worst(&found, &truth));
            // A dark bar (a cable) across the top side, a third of it.
            let mut covered = raw.clone();
            let x0 = (20.3 + side / 3.0) as usize;
            for y in 12..22 {
                for x in x0..x0 + (side / 3.0) as usize {
                    covered[y * w + x] = 15;
                }
            }
            assert_eq!(follow_corners(&covered, w, h, &predicted, Response::Linear), None, "side {side}: a covered side followed");
        }
        // Too far off (over half a cell after the fit), or nothing there.
        let (raw, w, h, truth) = square(24.0, 30.0, 20.0);
        assert_eq!(follow_corners(&raw, w, h, &Corners(truth.map(|c| [c[0] + 2.5, c[1]])), Response::Linear), None);
        assert_eq!(follow_corners(&vec![128u8; w * h], w, h, &truth, Response::Linear), None);
        assert_eq!(follow_corners(&raw[..10], w, h, &truth, Response::Linear), None);
    }

    #[test]
    fn the_edge_profile_taken_once_is_the_edge_taken_afresh() {
        // The light taken once a position and taken twice per position:
        // the same offsets, bit for bit, off the grid and at the image's edge.
        let (raw, w, h, _) = square(27.0, 20.3, 17.6);
        let image = Light::new(&raw, w, h, Response::Srgb).unwrap();
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut compared = 0;
        for _ in 0..2000 {
            let p = [next() * w as f64, next() * h as f64];
            let a = next() * std::f64::consts::TAU;
            let n = [a.cos(), a.sin()];
            for (range, half) in [(2.0, 1.0), (1.0, 0.5), (2.25, 0.75)] {
                let (once, each) = (edge_offset(&image, p, n, range, half), edge_offset_each(&image, p, n, range, half));
                assert_eq!(once.map(f64::to_bits), each.map(f64::to_bits), "{p:?} {n:?} {range} {half}");
                compared += usize::from(once.is_some());
            }
        }
        assert!(compared > 200, "only {compared} offsets found");
    }

    #[test]
    fn an_image_too_small_or_short_has_no_light() {
        assert!(Light::new(&[0; 4], 2, 2, Response::Linear).is_some());
        assert!(Light::new(&[0; 4], 1, 4, Response::Linear).is_none());
        assert!(Light::new(&[0; 3], 2, 2, Response::Linear).is_none());
        assert!(Light::new(&[0; 4], usize::MAX, 2, Response::Linear).is_none());
        assert!(Light::new(&[0; 8], 2, 1 << 32, Response::Linear).is_none());
        let (raw, w, h, truth) = square(24.0, 30.0, 20.0);
        let bitmap = vec![0u8; 64];
        assert_eq!(bitmap_mismatches(&raw, 0, h, &truth, &bitmap, Response::Linear), None);
        assert_eq!(bitmap_mismatches(&raw[..w], w, h, &truth, &bitmap, Response::Linear), None);
        assert_eq!(bitmap_mismatches(&raw, w, h, &truth, &bitmap[..63], Response::Linear), None);
    }
}
