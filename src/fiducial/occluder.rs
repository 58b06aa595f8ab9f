//! An occluder seen over a hidden tag (issue 36): a cable across the arena
//! lies over the tag and, beside it, over a tread. Where the tag is
//! followed under it ([`super::PoseEstimator::follow_hidden`]), the
//! alignment tells which of the tag's points the occluder covers (they fit
//! no pattern: [`super::photometric::Aligner::covered_band`]). When those
//! points form a long, narrow band across the tag, the band is a straight
//! occluder (a cable strung level is a straight line in the image) and it
//! goes on past the tag: the wheels' samples under it are left out before
//! the treads are decoded. A blob (a hand, a gripper) is not taken for one.
//!
//! The band is fitted and tested in ideal pixels ([`ideal_pixel`]): the
//! image a pinhole camera of the same focal length and centre would see,
//! where a straight cable stays straight past the tag.

use crate::camera::Camera;
use nalgebra::{Point2, Vector2, Vector3};

/// Pixel `p` of `camera`'s image with the lens's distortion taken out: where
/// a pinhole camera of the same focal length and centre sees its ray.
pub fn ideal_pixel(camera: &Camera, p: &Point2<f64>) -> Point2<f64> {
    let ray = camera.ray(p.x, p.y);
    pinhole(camera, ray.x, ray.y)
}

/// Where `camera`'s pinhole (its focal length and centre, no distortion)
/// sees the point `p` of the camera frame, in ideal pixels
/// ([`ideal_pixel`]); `None` when it is not in front of the camera.
pub fn ideal_projection(camera: &Camera, p: &Vector3<f64>) -> Option<Point2<f64>> {
    (p.z > 1e-9).then(|| pinhole(camera, p.x / p.z, p.y / p.z))
}

/// The pixel of `camera`'s pinhole at normalised coordinates `(x, y)`.
fn pinhole(camera: &Camera, x: f64, y: f64) -> Point2<f64> {
    Point2::new(camera.cx + camera.fx * x, camera.cy + camera.fy * y)
}

/// Least covered points for a band.
pub const MIN_POINTS: usize = 8;
/// Least length of the covered points along the band (5th to 95th
/// percentile), in the tag's pixel widths: a cable crosses the tag.
pub const MIN_LENGTH_TAGS: f64 = 0.5;
/// Most half-width of a band for its length: narrower than a third of it.
pub const MAX_HALF_WIDTH_FOR_LENGTH: f64 = 1.0 / 6.0;
/// Pixels added to a band's half-width either side: the blur of its edges
/// and the grid's spacing.
pub const MARGIN_PX: f64 = 2.0;

/// A straight band of the image covered by an occluder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// A point on its centre line, ideal pixels ([`ideal_pixel`]).
    pub centre: Point2<f64>,
    /// The unit normal to its centre line.
    pub across: Vector2<f64>,
    /// Half its width, pixels, [`MARGIN_PX`] included.
    pub half_width: f64,
}

impl Band {
    /// The band through `points` (ideal pixels), the covered points of a tag
    /// `tag_px` pixels wide, when they lie along a line across it: their
    /// principal axis, at least [`MIN_LENGTH_TAGS`] of the tag long, and a
    /// half-width (the 95th percentile of their distances from the line)
    /// under [`MAX_HALF_WIDTH_FOR_LENGTH`] of that length. `None` otherwise.
    pub fn fit(points: &[Point2<f64>], tag_px: f64) -> Option<Band> {
        if points.len() < MIN_POINTS || tag_px.is_nan() || tag_px <= 0.0 {
            return None;
        }
        let n = points.len() as f64;
        let centre = Point2::from(points.iter().map(|p| p.coords).sum::<Vector2<f64>>() / n);
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in points {
            let d = p - centre;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        // The principal axis of the 2 x 2 scatter.
        let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let along = Vector2::new(angle.cos(), angle.sin());
        let across = Vector2::new(-along.y, along.x);
        let mut on: Vec<f64> = points.iter().map(|p| (p - centre).dot(&along)).collect();
        let mut off: Vec<f64> = points.iter().map(|p| (p - centre).dot(&across).abs()).collect();
        on.sort_by(f64::total_cmp);
        off.sort_by(f64::total_cmp);
        let at = |v: &[f64], q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        let length = at(&on, 0.95) - at(&on, 0.05);
        let half_width = at(&off, 0.95);
        (length >= MIN_LENGTH_TAGS * tag_px && half_width <= MAX_HALF_WIDTH_FOR_LENGTH * length).then_some(Band {
            centre,
            across,
            half_width: half_width + MARGIN_PX,
        })
    }

    /// Whether the band covers ideal pixel `p` ([`ideal_pixel`]).
    pub fn covers(&self, p: &Point2<f64>) -> bool {
        (p - self.centre).dot(&self.across).abs() <= self.half_width
    }

    /// Whether the band covers pixel `p` of `camera`'s image.
    pub fn covers_pixel(&self, camera: &Camera, p: &Point2<f64>) -> bool {
        self.covers(&ideal_pixel(camera, p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a grid of `step` pixels over a 40-pixel tag at (100, 100) where `keep` holds.
    fn grid(step: f64, keep: impl Fn(f64, f64) -> bool) -> Vec<Point2<f64>> {
        let mut out = Vec::new();
        let mut y = 80.0;
        while y <= 120.0 {
            let mut x = 80.0;
            while x <= 120.0 {
                if keep(x, y) {
                    out.push(Point2::new(x, y));
                }
                x += step;
            }
            y += step;
        }
        out
    }

    #[test]
    fn a_strip_across_the_tag_is_a_band_that_goes_on_past_it() {
        // A strip 8 px wide along y = x / 2 + 50 (through the tag's centre),
        // every other point of it covered (the cable over the white cells only).
        let on_strip = |x: f64, y: f64| ((y - (0.5 * x + 50.0)) / 1.25f64.sqrt()).abs() <= 4.0;
        let points = grid(2.0, |x, y| on_strip(x, y) && ((x + y) / 2.0) as i64 % 2 == 0);
        let band = Band::fit(&points, 40.0).expect("a band");
        assert!(band.half_width >= 4.0 && band.half_width <= 4.0 + MARGIN_PX + 0.5, "{band:?}");
        // Far along the line, past the tag: covered; beside it: not.
        assert!(band.covers(&Point2::new(200.0, 150.0)));
        assert!(band.covers(&Point2::new(20.0, 60.0)));
        assert!(!band.covers(&Point2::new(200.0, 165.0)));
        assert!(!band.covers(&Point2::new(100.0, 115.0)));
    }

    #[test]
    fn a_straight_line_through_a_distorting_lens_is_straight_in_ideal_pixels() {
        // A line in the camera frame, seen through barrel distortion: its
        // pixels bend, its ideal pixels do not.
        let camera = Camera::centred(640, 480, 500.0, [-0.3, 0.1, 0.0, 0.0, 0.0]);
        let points: Vec<Point2<f64>> =
            (0..=20).map(|i| camera.project(&nalgebra::Vector3::new(-0.5 + 0.05 * f64::from(i), 0.3, 1.0)).unwrap()).collect();
        let bend = |p: &[Point2<f64>]| {
            let (a, b) = (p[0], p[p.len() - 1]);
            let n = Vector2::new(a.y - b.y, b.x - a.x).normalize();
            p.iter().map(|q| (q - a).dot(&n).abs()).fold(0.0f64, f64::max)
        };
        let ideal: Vec<Point2<f64>> = points.iter().map(|p| ideal_pixel(&camera, p)).collect();
        assert!(bend(&points) > 5.0, "the lens bends the line by {:.2} px", bend(&points));
        assert!(bend(&ideal) < 1e-6, "ideal pixels bend it by {:.2e} px", bend(&ideal));
        let band = Band::fit(&ideal[8..13], 10.0).map(|b| b.covers_pixel(&camera, &points[0]));
        assert_eq!(band, None, "five points are too few");
        let band = Band::fit(&ideal[6..15], 40.0).expect("a band");
        assert!(band.covers_pixel(&camera, &points[0]) && band.covers_pixel(&camera, &points[20]));
    }

    #[test]
    fn a_blob_or_a_few_points_are_no_band() {
        // A hand over a corner of the tag.
        let blob = grid(2.0, |x, y| (x - 90.0).hypot(y - 90.0) <= 9.0);
        assert!(blob.len() >= MIN_POINTS);
        assert_eq!(Band::fit(&blob, 40.0), None);
        // A short scratch, a few points.
        assert_eq!(Band::fit(&[Point2::new(1.0, 1.0), Point2::new(2.0, 2.0), Point2::new(3.0, 3.0)], 40.0), None);
        // A strip along only a fifth of the tag.
        let short = grid(1.0, |x, y| (y - 100.0).abs() <= 1.0 && (96.0..=104.0).contains(&x));
        assert_eq!(Band::fit(&short, 40.0), None);
    }
}
