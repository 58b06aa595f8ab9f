//! Camera calibration from views of a board: a chessboard (OpenCV's
//! `findChessboardCornersSB`, sub-pixel by construction) or a ChArUco board
//! (OpenCV's aruco: markers, then the chessboard corners between them),
//! `calibrateCamera` over every view, rejection of views whose reprojection
//! error is an outlier, and a recalibration without them.
//!
//! Board specs (also for `codewheel print --board`):
//! - `chessboard:COLSxROWS:SQUARE_M`: COLS x ROWS inner corners (OpenCV's
//!   pattern size), squares of SQUARE_M metres; the board has COLS+1 x
//!   ROWS+1 squares, the top-left one black;
//! - `charuco:COLSxROWS:SQUARE_M:MARKER_M`: COLS x ROWS squares (OpenCV's
//!   CharucoBoard), markers of MARKER_M metres from DICT_4X4_50.

pub mod board;

pub use board::{Board, BoardCorners, MAX_BOARD_CORNERS, MAX_BOARD_PAGE_M, MIN_CHARUCO_CORNERS};

use crate::camera::Camera;
use crate::error::{Error, Result};
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;

/// Fewest views with the board that a calibration accepts.
pub const MIN_VIEWS: usize = 6;
/// A view is rejected when its RMS reprojection error exceeds this many
/// times the median of the views, and [`REJECT_FLOOR_PX`].
pub const REJECT_FACTOR: f64 = 3.0;
/// Errors under this (pixels) are never outliers.
pub const REJECT_FLOOR_PX: f64 = 0.3;
/// The largest standard deviation of a focal length, as a fraction of it,
/// that a calibration is written with: views that barely differ in pose
/// (seven copies of one view) leave the focal lengths undetermined, with a
/// deviation of tens of percent, where a good set gives well under 1%.
pub const MAX_FOCAL_SD_FRACTION: f64 = 0.05;
/// Two views whose common corners lie within this many pixels of each
/// other on average are one view twice (the same image, a camera and a
/// board that did not move).
pub const SAME_VIEW_PX: f64 = 1.0;
/// The least spread of the board's orientation over the views, degrees:
/// boards that all face the camera the same way (parallel planes) do not
/// determine the focal lengths (Zhang's degenerate case).
pub const MIN_TILT_SPREAD_DEG: f64 = 5.0;
/// One view's detected corners.
#[derive(Clone, Debug)]
pub struct View {
    /// Where it came from (a file name, a frame number).
    pub name: String,
    /// (object point index, pixel).
    pub corners: BoardCorners,
}

/// A calibration's outcome.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The camera.
    pub camera: Camera,
    /// RMS reprojection error over the views used, pixels.
    pub rms_px: f64,
    /// Per view, in input order: how it fitted.
    pub views: Vec<ViewFit>,
    /// Image corners (top-left, top-right, bottom-right, bottom-left) that
    /// no view's board reached (the outer ninth of the image on both axes).
    pub uncovered: Vec<&'static str>,
}

/// How one view fitted the calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewFit {
    /// The view's name (its file, or its frame).
    pub name: String,
    /// Its RMS reprojection error in the first calibration, pixels.
    pub rms_px: f64,
    /// Whether it was kept for the final calibration.
    pub used: bool,
}

/// One run of OpenCV's calibration.
struct Fit {
    camera: Camera,
    /// RMS reprojection error, pixels.
    rms: f64,
    /// Each view's RMS reprojection error, pixels.
    per_view: Vec<f64>,
    /// The intrinsics' standard deviations (fx, fy, cx, cy, k1, ...).
    sd: Vec<f64>,
    /// Each view's board normal in the camera frame.
    normals: Vec<[f64; 3]>,
}

/// Calibrates a `width x height` camera from `views` of `board`; `fix_k3`
/// keeps k3 at 0 (the usual choice for lenses of moderate distortion).
///
/// # Errors
/// Too few views, or an OpenCV failure.
pub fn calibrate(board: &Board, views: &[View], width: u32, height: u32, fix_k3: bool, name: &str) -> Result<Calibration> {
    if views.len() < MIN_VIEWS {
        return Err(Error::InvalidParameter(format!(
            "only {} views with the board found; a calibration needs at least {MIN_VIEWS}",
            views.len()
        )));
    }
    refuse_repeated_views(views)?;
    let object = board.object_points()?;
    let run = |use_view: &[bool]| -> Result<Fit> {
        let mut obj = Vector::<Vector<Point3f>>::new();
        let mut img = Vector::<Vector<Point2f>>::new();
        for (v, _) in views.iter().zip(use_view).filter(|(_, &u)| u) {
            obj.push(v.corners.iter().map(|(i, _)| Point3f::new(object[*i][0] as f32, object[*i][1] as f32, 0.0)).collect());
            img.push(v.corners.iter().map(|(_, p)| Point2f::new(p[0] as f32, p[1] as f32)).collect());
        }
        let mut k = Mat::default();
        let mut dist = Mat::default();
        let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
        let (mut sd_i, mut sd_e, mut per_view) = (Mat::default(), Mat::default(), Mat::default());
        let flags = if fix_k3 { opencv::calib3d::CALIB_FIX_K3 } else { 0 };
        let criteria = TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 100, 1e-12)?;
        let rms = opencv::calib3d::calibrate_camera_extended(
            &obj,
            &img,
            Size::new(width as i32, height as i32),
            &mut k,
            &mut dist,
            &mut rvecs,
            &mut tvecs,
            &mut sd_i,
            &mut sd_e,
            &mut per_view,
            flags,
            criteria,
        )?;
        let kv = |r: i32, c: i32| -> Result<f64> { Ok(*k.at_2d::<f64>(r, c)?) };
        let d: Vec<f64> = dist.data_typed::<f64>()?.to_vec();
        let dist5 = [
            d.first().copied().unwrap_or(0.0),
            d.get(1).copied().unwrap_or(0.0),
            d.get(2).copied().unwrap_or(0.0),
            d.get(3).copied().unwrap_or(0.0),
            d.get(4).copied().unwrap_or(0.0),
        ];
        let camera = Camera {
            width,
            height,
            name: name.to_string(),
            fx: kv(0, 0)?,
            fy: kv(1, 1)?,
            cx: kv(0, 2)?,
            cy: kv(1, 2)?,
            dist: dist5,
            dist_rational: [0.0; 3],
            // A real camera's frames (calibrate's caller says otherwise).
            response: crate::camera::Response::Srgb,
        };
        let errs = per_view.data_typed::<f64>()?.to_vec();
        // Each view's board normal in the camera frame (the board's z axis).
        let mut normals = Vec::with_capacity(rvecs.len());
        for r in &rvecs {
            let r = r.data_typed::<f64>()?;
            let axis_angle = nalgebra::Vector3::new(
                r.first().copied().unwrap_or(0.0),
                r.get(1).copied().unwrap_or(0.0),
                r.get(2).copied().unwrap_or(0.0),
            );
            let n = nalgebra::Rotation3::new(axis_angle) * nalgebra::Vector3::z();
            normals.push([n.x, n.y, n.z]);
        }
        Ok(Fit { camera, rms, per_view: errs, sd: sd_i.data_typed::<f64>()?.to_vec(), normals })
    };
    let all = vec![true; views.len()];
    let Fit { mut camera, mut rms, per_view: first, mut sd, normals } = run(&all)?;
    refuse_parallel_boards(&normals)?;
    let mut sorted = first.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let keep: Vec<bool> = first.iter().map(|&e| e <= (REJECT_FACTOR * median).max(REJECT_FLOOR_PX)).collect();
    if keep.iter().any(|k| !k) && keep.iter().filter(|k| **k).count() >= MIN_VIEWS {
        Fit { camera, rms, sd, .. } = run(&keep)?;
    }
    refuse_undetermined(&camera, &sd)?;
    let used: Vec<bool> = if keep.iter().filter(|k| **k).count() >= MIN_VIEWS { keep } else { all };
    // Coverage: did any corner land in each outer corner region of the image?
    let (w, h) = (f64::from(width), f64::from(height));
    let region = |x: f64, y: f64| -> Option<usize> {
        let (left, right, top, bottom) = (x < w / 9.0 * 2.0, x > w * 7.0 / 9.0, y < h / 9.0 * 2.0, y > h * 7.0 / 9.0);
        match (left, right, top, bottom) {
            (true, _, true, _) => Some(0),
            (_, true, true, _) => Some(1),
            (_, true, _, true) => Some(2),
            (true, _, _, true) => Some(3),
            _ => None,
        }
    };
    let mut seen = [false; 4];
    for v in views {
        for (_, p) in &v.corners {
            if let Some(r) = region(p[0], p[1]) {
                seen[r] = true;
            }
        }
    }
    let names = ["top-left", "top-right", "bottom-right", "bottom-left"];
    let uncovered = names.iter().zip(seen).filter(|(_, s)| !s).map(|(n, _)| *n).collect();
    let views = views.iter().zip(first).zip(used).map(|((v, e), u)| ViewFit { name: v.name.clone(), rms_px: e, used: u }).collect();
    Ok(Calibration { camera, rms_px: rms, views, uncovered })
}

/// Refuses views of which fewer than [`MIN_VIEWS`] differ: a view whose
/// corners lie within [`SAME_VIEW_PX`] of an earlier one's repeats it.
fn refuse_repeated_views(views: &[View]) -> Result<()> {
    let same = |a: &BoardCorners, b: &BoardCorners| {
        let (mut sum, mut n) = (0.0, 0usize);
        for (i, p) in a {
            if let Some((_, q)) = b.iter().find(|(j, _)| j == i) {
                sum += (p[0] - q[0]).hypot(p[1] - q[1]);
                n += 1;
            }
        }
        n > 0 && sum / (n as f64) < SAME_VIEW_PX
    };
    let mut distinct: Vec<&View> = Vec::new();
    for v in views {
        if !distinct.iter().any(|d| same(&d.corners, &v.corners)) {
            distinct.push(v);
        }
    }
    if distinct.len() < MIN_VIEWS {
        return Err(Error::InvalidParameter(format!(
            "the views do not determine the camera: only {} of the {} views differ (the others repeat one, the board within \
             {SAME_VIEW_PX} px of where it was: the same image twice, or a board and a camera that did not move); \
             a calibration needs at least {MIN_VIEWS} views of different poses",
            distinct.len(),
            views.len()
        )));
    }
    Ok(())
}

/// Refuses views whose boards all face the same way: the largest angle
/// between two views' board normals below [`MIN_TILT_SPREAD_DEG`].
fn refuse_parallel_boards(normals: &[[f64; 3]]) -> Result<()> {
    let mut spread = 0.0_f64;
    for (i, a) in normals.iter().enumerate() {
        for b in &normals[i + 1..] {
            let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0);
            spread = spread.max(dot.acos().to_degrees());
        }
    }
    if spread < MIN_TILT_SPREAD_DEG {
        return Err(Error::InvalidParameter(format!(
            "the views do not determine the camera: the board faces the same way in every view (within {spread:.1} degrees, \
             at least {MIN_TILT_SPREAD_DEG} are needed); take views with the board tilted by different angles"
        )));
    }
    Ok(())
}

/// Refuses a calibration its views do not determine: OpenCV's standard
/// deviation of fx or fy (`sd`, in the order fx, fy, cx, cy, ...) above
/// [`MAX_FOCAL_SD_FRACTION`] of the value, or not finite.
fn refuse_undetermined(camera: &Camera, sd: &[f64]) -> Result<()> {
    for (i, (f, what)) in [(camera.fx, "fx"), (camera.fy, "fy")].into_iter().enumerate() {
        let s = sd.get(i).copied().unwrap_or(f64::NAN);
        if !(s.is_finite() && f.is_finite() && s <= MAX_FOCAL_SD_FRACTION * f.abs()) {
            return Err(Error::InvalidParameter(format!(
                "the views do not determine the camera: {what} = {f:.1} px with a standard deviation of {s:.1} px \
                 ({:.0}%, at most {:.0}% is taken); their poses do not differ enough (the same view more than once?): \
                 take views with the board tilted by different angles and in different parts of the image",
                100.0 * s / f.abs(),
                100.0 * MAX_FOCAL_SD_FRACTION
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_specs_parse_and_refuse() {
        assert_eq!("chessboard:9x6:0.025".parse::<Board>().unwrap(), Board::Chessboard { cols: 9, rows: 6, square: 0.025 });
        assert_eq!("charuco:5x7:0.04:0.03".parse::<Board>().unwrap(), Board::Charuco { cols: 5, rows: 7, square: 0.04, marker: 0.03 });
        for bad in [
            "chessboard:9x6",
            "chessboard:9:0.025",
            "chessboard:1x6:0.025",
            "chessboard:9x6:-1",
            "charuco:5x7:0.04:0.05",
            "hexagon:3x3:1",
            "charuco:20x20:0.01:0.005",
            "chessboard:200x200:0.025",
            "chessboard:9x6:0.5",
            "charuco:5x7:1:0.5",
        ] {
            let err = bad.parse::<Board>().unwrap_err().to_string();
            assert!(err.contains(bad), "{bad}: {err}");
        }
        let b: Board = "chessboard:4x3:0.02".parse().unwrap();
        let pts = b.object_points().unwrap();
        assert_eq!(pts.len(), 12);
        assert_eq!(pts[5], [0.02, 0.02, 0.0]);
        let (w, h) = b.size_m();
        assert!((w - 0.1).abs() < 1e-12 && (h - 0.08).abs() < 1e-12, "{w} {h}");
    }

    #[test]
    fn board_limits_are_refused_with_the_limit() {
        let e = "chessboard:200x200:0.025".parse::<Board>().unwrap_err().to_string();
        assert!(e.contains(&format!("at most {MAX_BOARD_CORNERS} x {MAX_BOARD_CORNERS}")), "{e}");
        let e = "chessboard:9x6:0.5".parse::<Board>().unwrap_err().to_string();
        assert!(e.contains("6.000 x 4.500 m") && e.contains(&format!("at most {MAX_BOARD_PAGE_M} m")), "{e}");
        // 0.825 x 0.575 m: 19488 pixels wide at 600 dpi, 492 dpi fits.
        let big: Board = "chessboard:30x20:0.025".parse().unwrap();
        let e = big.page_image(600.0).unwrap_err().to_string();
        assert!(e.contains("19488x13583") && e.contains("492 dpi or less"), "{e}");
        assert!(big.page_svg().is_ok());
        let small: Board = "chessboard:4x3:0.02".parse().unwrap();
        assert!(small.page_image(600.0).is_ok());
    }

    #[test]
    fn boards_facing_one_way_and_focal_lengths_of_large_deviation_are_refused() {
        let tilted = |deg: f64| [deg.to_radians().sin(), 0.0, deg.to_radians().cos()];
        let e = refuse_parallel_boards(&[tilted(0.0), tilted(1.0), tilted(2.0)]).unwrap_err().to_string();
        assert!(e.contains("faces the same way") && e.contains("within 2.0 degrees"), "{e}");
        assert!(refuse_parallel_boards(&[tilted(0.0), tilted(20.0)]).is_ok());
        let camera = Camera::load(concat!(env!("CARGO_MANIFEST_DIR"), "/calib/sim-640x480.yaml")).unwrap();
        let e = refuse_undetermined(&camera, &[1.0, 140.0, 1.0, 1.0]).unwrap_err().to_string();
        assert!(e.contains("fy = 700.0 px with a standard deviation of 140.0 px (20%"), "{e}");
        assert!(refuse_undetermined(&camera, &[f64::NAN, 1.0]).is_err());
        assert!(refuse_undetermined(&camera, &[3.0, 3.0, 1.0, 1.0]).is_ok());
    }

    #[test]
    fn charuco_corners_come_from_opencv() {
        let b: Board = "charuco:5x7:0.04:0.03".parse().unwrap();
        assert_eq!(b.object_points().unwrap().len(), 4 * 6);
        let img = b.draw(2000.0).unwrap();
        assert_eq!((img.width(), img.height()), (400, 560));
    }
}
