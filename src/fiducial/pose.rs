//! The tag's pose from its corners (`solvePnPGeneric` with
//! `SOLVEPNP_IPPE_SQUARE`; not 4.6's `estimatePoseSingleMarkers`, which
//! passes the flag into the wrong argument), both solutions kept and the one
//! with the smaller reprojection error chosen, and its refinement on the
//! tag's cross junctions.

use super::Corners;
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::geometry::CameraFromTag;
use opencv::core::{Mat, Point3d, Vector};
use opencv::prelude::*;

/// Ratio of the two IPPE solutions' reprojection errors above which the pose
/// is flagged ambiguous (the planar pose flip a small or frontal tag allows).
pub const AMBIGUITY_RATIO: f64 = 0.6;

/// A tag pose with its quality.
#[derive(Clone, Copy, Debug)]
pub struct TagPose {
    /// The pose.
    pub pose: CameraFromTag,
    /// RMS reprojection error of the corners (pixels).
    pub reprojection_error_px: f64,
    /// Whether the other IPPE solution is nearly as good.
    pub ambiguous: bool,
    /// The photometric alignment, when the pose came from one.
    pub fit: Option<super::photometric::PhotometricFit>,
}

/// The outer corners of a tag of edge `tag_size` (tag frame, metres), in
/// order of the printed tag: top-left, top-right, bottom-right, bottom-left.
pub fn tag_corner_points(tag_size: f64) -> [nalgebra::Point3<f64>; 4] {
    let h = tag_size / 2.0;
    [(-h, h), (h, h), (h, -h), (-h, -h)].map(|(x, y)| nalgebra::Point3::new(x, y, 0.0))
}

/// The points of a tag (tag frame, metres) where four of its 8 x 8 cells
/// meet as a checkerboard cross (two black cells on one diagonal, two
/// white on the other): corners the image pins down as sharply as the
/// tag's outer corners, and many more of them.
pub fn tag_junctions(bitmap: &[u8], tag_size: f64) -> Vec<[f64; 3]> {
    let cell = |r: usize, c: usize| bitmap[r * 8 + c] > 127;
    let mut out = Vec::new();
    for j in 1..8 {
        for i in 1..8 {
            let (tl, tr, bl, br) = (cell(j - 1, i - 1), cell(j - 1, i), cell(j, i - 1), cell(j, i));
            // Only crosses: an L corner (one or three white cells) moves
            // inward under blur, and with L corners the reading got worse.
            if tl == br && tr == bl && tl != tr {
                out.push([-tag_size / 2.0 + i as f64 * tag_size / 8.0, tag_size / 2.0 - j as f64 * tag_size / 8.0, 0.0]);
            }
        }
    }
    out
}

/// Largest RMS residual (pixels) of the points under a refined pose for
/// [`refine_pose`] to keep it.
pub const REFINE_MAX_RESIDUAL_PX: f64 = 0.2;

/// Least cell size (pixels) at which [`refine_pose`] looks for junctions.
pub const REFINE_MIN_CELL_PX: f64 = 4.0;

/// Refines `initial` (from the four corners) with the tag's cross
/// junctions ([`tag_junctions`]): each is found near where the pose puts it
/// (`cornerSubPix`), and the pose is re-solved (Levenberg-Marquardt) over
/// the corners and the junctions found. Four corners leave a small tag's
/// tilt loose (0.1 px of corner error can tilt a 50-pixel tag by 5
/// degrees); a dozen more points spread over the tag hold it. Returns
/// `initial` unchanged when the tag is too small in the image or too few
/// junctions are found.
///
/// # Errors
/// When an OpenCV call fails.
pub fn refine_pose(
    camera: &Camera,
    image: &image::GrayImage,
    junctions: &[[f64; 3]],
    corners: &Corners,
    tag_size: f64,
    initial: &TagPose,
) -> Result<TagPose> {
    let cell_px = corners.shortest_edge_px() / 8.0;
    if cell_px < REFINE_MIN_CELL_PX || junctions.len() < 4 {
        return Ok(*initial);
    }
    let (w, h) = (f64::from(image.width()), f64::from(image.height()));
    let predicted: Vec<_> = junctions
        .iter()
        .filter_map(|p| camera.project(&initial.pose.apply(&nalgebra::Point3::new(p[0], p[1], p[2])).coords).map(|q| (*p, q)))
        .collect();
    let margin = cell_px;
    let inside: Vec<_> =
        predicted.into_iter().filter(|(_, q)| q.x > margin && q.y > margin && q.x < w - margin && q.y < h - margin).collect();
    if inside.len() < 4 {
        return Ok(*initial);
    }
    let mat = Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.as_raw())?;
    let mut found: Vector<opencv::core::Point2f> = inside.iter().map(|(_, q)| opencv::core::Point2f::new(q.x as f32, q.y as f32)).collect();
    let win = (cell_px * 0.35).floor().max(2.0) as i32;
    let criteria = opencv::core::TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 12, 1e-2)?;
    opencv::imgproc::corner_sub_pix(&mat, &mut found, opencv::core::Size::new(win, win), opencv::core::Size::new(-1, -1), criteria)?;
    let frame = SolverFrame::for_corners(corners);
    let mut points: Vec<[f64; 3]> = tag_corner_points(tag_size).iter().map(|p| [p.x, p.y, p.z]).collect();
    let mut pixels: Vec<opencv::core::Point2d> = corners.iter().map(|c| opencv::core::Point2d::new(c[0], c[1])).collect();
    for ((p, q), f) in inside.iter().zip(found.iter()) {
        // A junction that wandered off was not one (blur, occlusion).
        if (f64::from(f.x) - q.x).hypot(f64::from(f.y) - q.y) < 0.3 * cell_px {
            points.push(*p);
            pixels.push(opencv::core::Point2d::new(f64::from(f.x), f64::from(f.y)));
        }
    }
    if points.len() < 6 {
        return Ok(*initial);
    }
    let (r, t) = frame.vectors(&initial.pose);
    // 3 x 1 columns: OpenCV 4.6's solvePnPRefineLM reads and writes them by
    // row and, given 1 x 3 rows, silently leaves them as they were.
    let mut rvec = Mat::from_slice(&r)?.reshape(1, 3)?.try_clone()?;
    let mut tvec = Mat::from_slice(&t)?.reshape(1, 3)?.try_clone()?;
    let object: Vector<Point3d> = points.iter().map(|p| frame.point(p)).collect();
    let pixels: Vector<opencv::core::Point2d> = pixels.into_iter().collect();
    let criteria = opencv::core::TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 4, 1e-8)?;
    opencv::calib3d::solve_pnp_refine_lm(&object, &pixels, &camera.k_mat()?, &camera.dist_mat()?, &mut rvec, &mut tvec, criteria)?;
    let v = |m: &Mat| -> Result<[f64; 3]> {
        let d = m.data_typed::<f64>()?;
        Ok([d[0], d[1], d[2]])
    };
    let pose = frame.tag_pose(v(&rvec)?, v(&tvec)?);
    // Every point's squared residual under the refined pose (the corners
    // first): junctions blurred or drowned in noise are found loosely, and
    // then four corners do better.
    let squared: Vec<f64> = points
        .iter()
        .zip(pixels.iter())
        .map(|(o, p)| {
            camera
                .project(&pose.apply(&nalgebra::Point3::new(o[0], o[1], o[2])).coords)
                .map_or(0.0, |q| (q.x - p.x).powi(2) + (q.y - p.y).powi(2))
        })
        .collect();
    let rms = |v: &[f64]| (v.iter().sum::<f64>() / v.len() as f64).sqrt();
    if rms(&squared) > REFINE_MAX_RESIDUAL_PX {
        return Ok(*initial);
    }
    // The corners' reprojection error, as reported for the initial pose.
    Ok(TagPose { pose, reprojection_error_px: rms(&squared[..4]), ambiguous: initial.ambiguous, fit: None })
}

/// The frame a tag's pose is solved in: the tag frame turned so that the
/// camera sees the solver frame near rotation 0 (facing the camera, its x
/// within 45 degrees of the image's right). OpenCV 4.6's IPPE turns its
/// rotation into a vector by dividing by the sine of the angle, which fails
/// at exactly 180 degrees, and in the tag frame itself that is every tag
/// seen exactly face-on (its z points at the camera, against the camera's
/// z). A seen tag's rotation in the solver frame stays far from 180 degrees.
struct SolverFrame {
    /// Rotation from the tag frame to the solver frame.
    solver_from_tag: nalgebra::UnitQuaternion<f64>,
    /// For each of IPPE_SQUARE's corners, (-s/2, s/2), (s/2, s/2), (s/2, -s/2),
    /// (-s/2, -s/2) in the solver frame, the index of that corner in ours.
    order: [usize; 4],
}

impl SolverFrame {
    /// The solver frame for a tag with these corners (pixels, our order).
    fn for_corners(corners: &Corners) -> Self {
        // The image direction of the tag's +x: the top and bottom edges, left to right.
        let dx = (corners[1][0] - corners[0][0]) + (corners[2][0] - corners[3][0]);
        let dy = (corners[1][1] - corners[0][1]) + (corners[2][1] - corners[3][1]);
        let quarter = ((dy.atan2(dx) / std::f64::consts::FRAC_PI_2).round() as i64).rem_euclid(4);
        // Face-on, the camera sees the tag at Rz(angle) Rx(180 degrees).
        let flip = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0));
        let solver_from_tag =
            nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), quarter as f64 * std::f64::consts::FRAC_PI_2) * flip;
        let square = tag_corner_points(1.0);
        let order = square.map(|layout| {
            (0..4)
                .min_by(|&a, &b| {
                    ((solver_from_tag * square[a]) - layout).norm().total_cmp(&((solver_from_tag * square[b]) - layout).norm())
                })
                .unwrap_or(0)
        });
        SolverFrame { solver_from_tag, order }
    }

    /// A tag-frame point in the solver frame.
    fn point(&self, p: &[f64; 3]) -> Point3d {
        let q = self.solver_from_tag * nalgebra::Point3::new(p[0], p[1], p[2]);
        Point3d::new(q.x, q.y, q.z)
    }

    /// The tag's pose from the solver frame's rotation and translation vectors.
    fn tag_pose(&self, rvec: [f64; 3], tvec: [f64; 3]) -> CameraFromTag {
        let rot = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(rvec)) * self.solver_from_tag;
        CameraFromTag::from_isometry(nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(nalgebra::Vector3::from(tvec)), rot))
    }

    /// The solver frame's rotation and translation vectors of a tag pose.
    fn vectors(&self, pose: &CameraFromTag) -> ([f64; 3], [f64; 3]) {
        let iso = pose.isometry();
        let r = (iso.rotation * self.solver_from_tag.inverse()).scaled_axis();
        let t = iso.translation.vector;
        ([r.x, r.y, r.z], [t.x, t.y, t.z])
    }
}

/// Pose of a tag of edge `tag_size` (metres) from its corners: the better
/// of IPPE's two solutions.
///
/// # Errors
/// When OpenCV's solver fails or returns no solution.
pub fn tag_pose(camera: &Camera, corners: &Corners, tag_size: f64) -> Result<TagPose> {
    Ok(best_solution(&tag_pose_solutions(camera, corners, tag_size)?))
}

/// The first of [`tag_pose_solutions`]' poses, `ambiguous` when the other
/// is within [`AMBIGUITY_RATIO`] of its reprojection error.
///
/// # Panics
/// When `solutions` is empty (`tag_pose_solutions` never returns it so).
pub(super) fn best_solution(solutions: &[(CameraFromTag, f64)]) -> TagPose {
    let (pose, err) = solutions[0];
    let ambiguous = solutions.get(1).is_some_and(|&(_, other)| err / other.max(1e-12) > AMBIGUITY_RATIO);
    TagPose { pose, reprojection_error_px: err, ambiguous, fit: None }
}

/// Both of IPPE's poses of a tag from its corners, each with its RMS
/// reprojection error (pixels), the better first; non-finite ones left out.
///
/// # Errors
/// When OpenCV's solver fails or returns no finite solution.
pub fn tag_pose_solutions(camera: &Camera, corners: &Corners, tag_size: f64) -> Result<Vec<(CameraFromTag, f64)>> {
    // IPPE_SQUARE's corner layout is the solver frame's.
    let frame = SolverFrame::for_corners(corners);
    let object: Vector<Point3d> = tag_corner_points(tag_size).iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let image: Vector<opencv::core::Point2d> =
        frame.order.iter().map(|&k| opencv::core::Point2d::new(corners[k][0], corners[k][1])).collect();
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let mut errors = Mat::default();
    let rvec = Mat::default();
    let tvec = Mat::default();
    let n = opencv::calib3d::solve_pnp_generic(
        &object,
        &image,
        &camera.k_mat()?,
        &camera.dist_mat()?,
        &mut rvecs,
        &mut tvecs,
        false,
        opencv::calib3d::SolvePnPMethod::SOLVEPNP_IPPE_SQUARE,
        &rvec,
        &tvec,
        &mut errors,
    )?;
    if n < 1 || rvecs.is_empty() {
        return Err(Error::Pose("solvePnP found no pose".into()));
    }
    let vec3 = |m: &Mat| -> Result<[f64; 3]> {
        let mut m64 = Mat::default();
        m.convert_to(&mut m64, opencv::core::CV_64F, 1.0, 0.0)?;
        let d = m64.data_typed::<f64>()?;
        if d.len() < 3 {
            return Err(Error::Pose("solvePnP returned a short vector".into()));
        }
        Ok([d[0], d[1], d[2]])
    };
    let mut solutions = Vec::new();
    for i in 0..(n as usize).min(rvecs.len()).min(tvecs.len()) {
        let (r, t) = (vec3(&rvecs.get(i)?)?, vec3(&tvecs.get(i)?)?);
        let e = errors.at::<f64>(i as i32).copied().unwrap_or(f64::INFINITY);
        if r.iter().chain(&t).all(|v| v.is_finite()) && e.is_finite() {
            solutions.push((frame.tag_pose(r, t), e));
        }
    }
    if solutions.is_empty() {
        return Err(Error::Pose("solvePnP found no finite pose".into()));
    }
    solutions.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(solutions)
}

/// RMS distance (pixels) between the corners and where `pose` puts them.
pub fn reprojection_error(camera: &Camera, pose: &CameraFromTag, corners: &Corners, tag_size: f64) -> f64 {
    let sum: f64 = tag_corner_points(tag_size)
        .iter()
        .zip(corners)
        .map(|(p, c)| camera.project(&pose.apply(p).coords).map_or(f64::INFINITY, |q| (q.x - c[0]).powi(2) + (q.y - c[1]).powi(2)))
        .sum();
    (sum / 4.0).sqrt()
}

/// AprilTag's own pose estimate of a tag from its corners (libapriltag's
/// `estimate_tag_pose`: the homography, orthogonal iteration, and the
/// better of the two minima), the baseline ours is compared with. The
/// corners are undistorted first (AprilTag assumes a pinhole camera) and
/// the result turned into our tag frame (AprilTag's has y down and z into
/// the tag: ours is it turned by 180 degrees about x).
///
/// # Errors
/// When the corners are degenerate or libapriltag finds no pose.
pub fn apriltag_tag_pose(camera: &Camera, corners: &Corners, tag_size: f64) -> Result<TagPose> {
    // AprilTag's p[k] is our corner 3 - k.
    let p: [[f64; 2]; 4] = std::array::from_fn(|k| {
        let c = corners[3 - k];
        let (x, y) = camera.undistort((c[0] - camera.cx) / camera.fx, (c[1] - camera.cy) / camera.fy);
        [camera.fx * x + camera.cx, camera.fy * y + camera.cy]
    });
    let tag = [[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]];
    let h = homography(&tag, &p).ok_or_else(|| Error::Pose("degenerate tag corners".into()))?;
    let (mut r, mut t) = ([0.0; 9], [0.0; 3]);
    let err = super::apriltag::estimate_tag_pose(&p, &h, tag_size, [camera.fx, camera.fy, camera.cx, camera.cy], &mut r, &mut t);
    if err.is_nan() || err < 0.0 || !r.iter().chain(&t).all(|v| v.is_finite()) {
        return Err(Error::Pose("AprilTag's estimator found no pose".into()));
    }
    let at = nalgebra::Matrix3::from_row_slice(&r);
    let ours = at * nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, -1.0, -1.0));
    let rot = nalgebra::Rotation3::from_matrix(&ours);
    let pose = CameraFromTag::from_rotation(rot, nalgebra::Vector3::from(t));
    Ok(TagPose { pose, reprojection_error_px: reprojection_error(camera, &pose, corners, tag_size), ambiguous: false, fit: None })
}

/// The homography (row-major, `h[8] = 1`) taking each `from` point to its `to` point (direct linear transform).
pub(super) fn homography(from: &[[f64; 2]; 4], to: &[[f64; 2]; 4]) -> Option<[f64; 9]> {
    let mut a = nalgebra::SMatrix::<f64, 8, 8>::zeros();
    let mut b = nalgebra::SVector::<f64, 8>::zeros();
    for i in 0..4 {
        let ([x, y], [u, v]) = (from[i], to[i]);
        let r = 2 * i;
        a.row_mut(r).copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1).copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        b[r] = u;
        b[r + 1] = v;
    }
    let h = a.lu().solve(&b)?;
    Some([h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0])
}
