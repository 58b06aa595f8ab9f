//! The camera model: OpenCV's pinhole with plumb_bob distortion
//! (k1 k2 p1 p2 k3) or rational_polynomial (k1 k2 p1 p2 k3 k4 k5 k6), loaded
//! from the ROS camera_info YAML of docs/design.md or an OpenCV FileStorage
//! file (YAML or XML, the output of OpenCV's calibration tutorial). Pixel (0,0) is the centre of the top-left pixel;
//! the camera frame has x right, y down, z forward. Used by the simulator to
//! cast rays and by the reader to project tread sample points.

use crate::error::{Error, Result};
pub use crate::response::Response;
use nalgebra::{Point2, Vector3};
use opencv::core::{FileStorage, FileStorage_MEMORY, FileStorage_READ, Mat};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Iterations of the fixed-point undistortion (OpenCV's undistortPoints uses 5;
/// more keep the round trip below 1e-9 px for the distortions we meet).
const UNDISTORT_ITERATIONS: usize = 20;
/// Focal lengths a calibration may give, pixels: from 1 px to ten million
/// (past a telescope's).
pub const FOCAL_PX: crate::number::Limits = crate::number::Limits::new(1.0, 1e7, "px");

/// A calibrated camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Name (ROS `camera_name`).
    pub name: String,
    /// Focal lengths in pixels.
    pub fx: f64,
    /// Focal length in y, pixels.
    pub fy: f64,
    /// Principal point in pixels (pixel-centre convention).
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Distortion `k1 k2 p1 p2 k3`.
    pub dist: [f64; 5],
    /// The denominator `k4 k5 k6` of rational_polynomial distortion
    /// (OpenCV's 8 coefficients); zero for plumb_bob.
    pub dist_rational: [f64; 3],
    /// How light becomes pixel values (the file's `camera_response`; sRGB when it says none).
    pub response: Response,
}

#[derive(Serialize, Deserialize)]
struct RosMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct RosCameraInfo {
    image_width: u32,
    image_height: u32,
    #[serde(default)]
    camera_name: String,
    camera_matrix: RosMatrix,
    #[serde(default = "plumb_bob")]
    distortion_model: String,
    distortion_coefficients: RosMatrix,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rectification_matrix: Option<RosMatrix>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    projection_matrix: Option<RosMatrix>,
    /// codewheel's own key (ROS's readers look keys up by name and pass
    /// over it): `linear` or `srgb`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera_response: Option<String>,
}

fn plumb_bob() -> String {
    "plumb_bob".into()
}

impl Camera {
    /// The camera of the `width x height` region of this one's image whose
    /// top-left pixel is `(x0, y0)`: the same rays, the principal point moved.
    pub fn crop(&self, x0: u32, y0: u32, width: u32, height: u32) -> Camera {
        Camera { width, height, cx: self.cx - f64::from(x0), cy: self.cy - f64::from(y0), ..self.clone() }
    }

    /// A camera of `width x height` with focal length `f` pixels, the
    /// principal point at the image centre, and distortion `dist`; its
    /// response linear, as the simulator renders.
    pub fn centred(width: u32, height: u32, f: f64, dist: [f64; 5]) -> Self {
        Camera {
            width,
            height,
            name: "codewheel".into(),
            fx: f,
            fy: f,
            cx: (f64::from(width) - 1.0) / 2.0,
            cy: (f64::from(height) - 1.0) / 2.0,
            dist,
            dist_rational: [0.0; 3],
            response: Response::Linear,
        }
    }

    /// Reads a calibration: ROS camera_info YAML, or OpenCV FileStorage
    /// (`%YAML:1.0` with `!!opencv-matrix` nodes, or XML `<opencv_storage>`;
    /// the keys of OpenCV's calibration tutorial, `camera_matrix` or
    /// `Camera_Matrix` and so on).
    ///
    /// # Errors
    /// When the file cannot be read or parsed, or its values are unusable
    /// (matrix sizes, a camera matrix with skew or a last row other than
    /// `0 0 1`, non-positive focal lengths or image size, a distortion
    /// model other than plumb_bob or rational_polynomial).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES, "calibration")?;
        let head = text.trim_start();
        let camera = if head.starts_with("%YAML") || head.starts_with("<?xml") || head.starts_with("<opencv_storage") {
            Self::from_opencv(path, &text)?
        } else {
            Self::from_ros_yaml(&text, path)?
        };
        camera.validate().map_err(|reason| Error::calibration(path, reason))?;
        Ok(camera)
    }

    /// What is odd about this calibration without making it unusable: a
    /// principal point outside the image (a calibration of another image
    /// size, or a crop).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if !(self.cx >= -0.5 && self.cx <= w - 0.5 && self.cy >= -0.5 && self.cy <= h - 0.5) {
            out.push(format!(
                "the principal point ({:.1}, {:.1}) lies outside the {}x{} image: is the calibration for this image size?",
                self.cx, self.cy, self.width, self.height
            ));
        }
        out
    }

    fn from_ros_yaml(text: &str, path: &Path) -> Result<Self> {
        let info: RosCameraInfo =
            serde_yaml_ng::from_str(text).map_err(|e| Error::calibration(path, format!("not camera_info YAML: {e}")))?;
        let rational = match info.distortion_model.as_str() {
            "plumb_bob" => false,
            "rational_polynomial" => true,
            other => {
                return Err(Error::calibration(
                    path,
                    format!("distortion_model {other:?} is not supported (only plumb_bob and rational_polynomial)"),
                ))
            }
        };
        let k = &info.camera_matrix;
        if k.rows != 3 || k.cols != 3 || k.data.len() != 9 {
            return Err(Error::calibration(
                path,
                format!("camera_matrix must be 3x3 with 9 values, got {}x{} with {}", k.rows, k.cols, k.data.len()),
            ));
        }
        let d = &info.distortion_coefficients;
        if d.rows.checked_mul(d.cols) != Some(d.data.len()) {
            return Err(Error::calibration(
                path,
                format!("distortion_coefficients says {}x{} but has {} values", d.rows, d.cols, d.data.len()),
            ));
        }
        let (dist, dist_rational) =
            if rational { eight(&d.data) } else { five(&d.data).map(|d| (d, [0.0; 3])) }.map_err(|r| Error::calibration(path, r))?;
        let (fx, fy, cx, cy) = intrinsics(&k.data).map_err(|r| Error::calibration(path, r))?;
        let response =
            info.camera_response.as_deref().map_or(Ok(Response::Srgb), Response::parse).map_err(|r| Error::calibration(path, r))?;
        Ok(Camera {
            width: info.image_width,
            height: info.image_height,
            name: info.camera_name,
            fx,
            fy,
            cx,
            cy,
            dist,
            dist_rational,
            response,
        })
    }

    fn from_opencv(path: &Path, text: &str) -> Result<Self> {
        let bad = |r: String| Error::calibration(path, r);
        // Read from memory (the text already read, capped): the format is
        // told by OpenCV from the text, not from the file's extension.
        let fs = FileStorage::new(text, FileStorage_READ | FileStorage_MEMORY, "")
            .map_err(|e| bad(format!("OpenCV cannot read it: {}", e.message.trim())))?;
        // The key as written, or as OpenCV's calibration tutorial writes it.
        let node = |keys: &[&str]| -> Result<Option<(String, opencv::core::FileNode)>> {
            for key in keys {
                let n = fs.get(key)?;
                if !n.empty()? {
                    return Ok(Some((key.to_string(), n)));
                }
            }
            Ok(None)
        };
        let size = |keys: &[&str]| -> Result<u32> {
            let (key, n) = node(keys)?.ok_or_else(|| bad(format!("no {}", keys[0])))?;
            if !n.is_int()? {
                let shown = if n.is_string()? { format!("{:?}", n.to_string()?) } else { "not a number".into() };
                return Err(bad(format!("{key} is {shown}, not a whole number of pixels")));
            }
            u32::try_from(n.to_i32()?).map_err(|_| bad(format!("{key} is negative")))
        };
        let mat = |keys: &[&str]| -> Result<Vec<f64>> {
            let (key, n) = node(keys)?.ok_or_else(|| bad(format!("no {}", keys[0])))?;
            let m: Mat = if n.is_map()? { n.mat().map_err(|e| bad(format!("{key}: {}", e.message.trim())))? } else { Mat::default() };
            if m.empty() {
                return Err(bad(format!("{key} is not an opencv-matrix")));
            }
            let mut m64 = Mat::default();
            m.convert_to(&mut m64, opencv::core::CV_64F, 1.0, 0.0)?;
            if m64.channels() != 1 || !m64.is_continuous() {
                return Err(bad(format!("{key} must be a matrix of single numbers")));
            }
            Ok(m64.data_typed::<f64>()?.to_vec())
        };
        let k = mat(&["camera_matrix", "Camera_Matrix"])?;
        if k.len() != 9 {
            return Err(bad(format!("camera_matrix must be 3x3, has {} values", k.len())));
        }
        let d = mat(&["distortion_coefficients", "Distortion_Coefficients"])?;
        let (dist, dist_rational) = match d.len() {
            4 | 5 => (five(&d).map_err(bad)?, [0.0; 3]),
            _ => eight(&d).map_err(bad)?,
        };
        let (fx, fy, cx, cy) = intrinsics(&k).map_err(bad)?;
        let response = match node(&["camera_response"])? {
            Some((_, n)) if n.is_string()? => Response::parse(&n.to_string()?).map_err(bad)?,
            Some(_) => return Err(bad("camera_response is not a name (linear or srgb)".into())),
            None => Response::Srgb,
        };
        Ok(Camera {
            width: size(&["image_width", "image_Width"])?,
            height: size(&["image_height", "image_Height"])?,
            name: path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
            fx,
            fy,
            cx,
            cy,
            dist,
            dist_rational,
            response,
        })
    }

    fn validate(&self) -> std::result::Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!("image size {}x{} is empty", self.width, self.height));
        }
        for (v, what) in [(self.fx, "fx"), (self.fy, "fy")] {
            FOCAL_PX.check(v).map_err(|e| format!("focal length {what} {e}"))?;
        }
        if !(self.cx.is_finite() && self.cy.is_finite() && self.dist.iter().chain(&self.dist_rational).all(|v| v.is_finite())) {
            return Err("principal point and distortion must be finite".into());
        }
        Ok(())
    }

    /// The calibration as ROS camera_info YAML.
    pub fn to_ros_yaml(&self) -> String {
        let info = RosCameraInfo {
            image_width: self.width,
            image_height: self.height,
            camera_name: self.name.clone(),
            camera_matrix: RosMatrix { rows: 3, cols: 3, data: self.k_row_major().to_vec() },
            distortion_model: if self.is_rational() { "rational_polynomial".into() } else { plumb_bob() },
            distortion_coefficients: RosMatrix { rows: 1, cols: self.coefficients().len(), data: self.coefficients() },
            rectification_matrix: Some(RosMatrix { rows: 3, cols: 3, data: vec![1., 0., 0., 0., 1., 0., 0., 0., 1.] }),
            projection_matrix: Some(RosMatrix {
                rows: 3,
                cols: 4,
                data: vec![self.fx, 0., self.cx, 0., 0., self.fy, self.cy, 0., 0., 0., 1., 0.],
            }),
            camera_response: Some(self.response.name().into()),
        };
        serde_yaml_ng::to_string(&info).unwrap_or_default()
    }

    /// Writes the calibration as ROS camera_info YAML.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_ros_yaml()).map_err(|e| Error::io(path, e))
    }

    /// The camera matrix, row major.
    pub fn k_row_major(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// The camera matrix as an OpenCV `Mat` (3x3, CV_64F).
    ///
    /// # Errors
    /// On an OpenCV allocation failure.
    pub fn k_mat(&self) -> Result<Mat> {
        let k = self.k_row_major();
        Ok(Mat::from_slice_2d(&[&k[0..3], &k[3..6], &k[6..9]])?)
    }

    /// Whether the distortion is rational_polynomial (a `k4 k5 k6` not all zero).
    pub fn is_rational(&self) -> bool {
        self.dist_rational != [0.0; 3]
    }

    /// The distortion coefficients in OpenCV's order: 5 for plumb_bob,
    /// 8 for rational_polynomial.
    pub fn coefficients(&self) -> Vec<f64> {
        let mut d = self.dist.to_vec();
        if self.is_rational() {
            d.extend(self.dist_rational);
        }
        d
    }

    /// The distortion coefficients as an OpenCV `Mat` (1x5, or 1x8 for
    /// rational_polynomial; CV_64F).
    ///
    /// # Errors
    /// On an OpenCV allocation failure.
    pub fn dist_mat(&self) -> Result<Mat> {
        Ok(Mat::from_slice_2d(&[&self.coefficients()[..]])?)
    }

    /// The radial factor at squared radius `r2`: `1 + k1 r2 + k2 r4 + k3 r6`,
    /// divided by `1 + k4 r2 + k5 r4 + k6 r6` for rational_polynomial.
    #[inline]
    fn radial(&self, r2: f64) -> f64 {
        let [k1, k2, _, _, k3] = self.dist;
        let [k4, k5, k6] = self.dist_rational;
        (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    }

    /// Distortion of normalised coordinates (plumb_bob, or rational_polynomial).
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [_, _, p1, p2, _] = self.dist;
        let r2 = x * x + y * y;
        let radial = self.radial(r2);
        (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)
    }

    /// Inverse of [`Camera::distort`] by fixed-point iteration.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let [_, _, p1, p2, _] = self.dist;
        if self.dist == [0.0; 5] && !self.is_rational() {
            return (xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..UNDISTORT_ITERATIONS {
            let r2 = x * x + y * y;
            let radial = self.radial(r2);
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            let (nx, ny) = ((xd - dx) / radial, (yd - dy) / radial);
            let step = (nx - x).abs() + (ny - y).abs();
            (x, y) = (nx, ny);
            // Converged to well below 1e-9 px at any focal length we meet.
            if step < 1e-14 {
                break;
            }
        }
        (x, y)
    }

    /// Projects a point in the camera frame (metres) to pixels; `None` when
    /// it is not in front of the camera.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<Point2<f64>> {
        if p.z <= 1e-9 {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some(Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Direction in the camera frame (z = 1) of the ray through pixel `(u, v)`.
    #[inline]
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let (x, y) = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        Vector3::new(x, y, 1.0)
    }

    /// Whether pixel coordinates fall inside the image (pixel centres
    /// span `0 ..= width-1`; the image covers `-0.5 .. width-0.5`).
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        p.x >= -0.5 && p.y >= -0.5 && p.x < f64::from(self.width) - 0.5 && p.y < f64::from(self.height) - 0.5
    }
}

fn five(d: &[f64]) -> std::result::Result<[f64; 5], String> {
    match d.len() {
        4 => Ok([d[0], d[1], d[2], d[3], 0.0]),
        5 => Ok([d[0], d[1], d[2], d[3], d[4]]),
        n => Err(format!("plumb_bob needs 4 or 5 distortion coefficients, got {n}")),
    }
}

/// rational_polynomial's 8 coefficients (OpenCV's 12 or 14 are taken when
/// the thin-prism and tilt terms past the 8th are zero).
fn eight(d: &[f64]) -> std::result::Result<([f64; 5], [f64; 3]), String> {
    match d.len() {
        8 | 12 | 14 if d[8..].iter().all(|&v| v == 0.0) => Ok(([d[0], d[1], d[2], d[3], d[4]], [d[5], d[6], d[7]])),
        12 | 14 => Err(format!("{} distortion coefficients with thin-prism or tilt terms are not supported (at most 8)", d.len())),
        n => Err(format!("rational_polynomial needs 8 distortion coefficients, got {n}")),
    }
}

/// `fx fy cx cy` of a row-major camera matrix, which must be
/// `[fx 0 cx; 0 fy cy; 0 0 1]`: skew and a last row other than `0 0 1` are
/// refused, not ignored.
fn intrinsics(k: &[f64]) -> std::result::Result<(f64, f64, f64, f64), String> {
    if k[1] != 0.0 {
        return Err(format!("camera_matrix has skew {} (K[0][1]); only a zero skew is supported", k[1]));
    }
    if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err(format!(
            "camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1], but its K[1][0] is {}, and its last row is {} {} {}",
            k[3], k[6], k[7], k[8]
        ));
    }
    Ok((k[0], k[4], k[2], k[5]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Point2d, Point3d, Vector};

    fn camera() -> Camera {
        let mut c = Camera::centred(640, 480, 800.0, [-0.08, 0.03, 0.0007, -0.0004, -0.004]);
        c.cx = 321.7;
        c.fy = 803.0;
        c
    }

    #[test]
    fn projection_matches_opencv() {
        let c = camera();
        let pts: Vec<Vector3<f64>> = (0..50)
            .map(|i| {
                let t = f64::from(i);
                Vector3::new((t * 0.37).sin() * 0.3, (t * 0.71).cos() * 0.25, 0.7 + (t * 0.13).sin() * 0.1)
            })
            .collect();
        let obj: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
        let zero = Mat::from_slice_2d(&[[0.0f64, 0.0, 0.0]]).unwrap();
        let mut img: Vector<Point2d> = Vector::new();
        let mut jac = Mat::default();
        opencv::calib3d::project_points(&obj, &zero, &zero, &c.k_mat().unwrap(), &c.dist_mat().unwrap(), &mut img, &mut jac, 0.0).unwrap();
        for (p, q) in pts.iter().zip(img.iter()) {
            let ours = c.project(p).unwrap();
            assert!((ours.x - q.x).abs() < 1e-9 && (ours.y - q.y).abs() < 1e-9, "{ours:?} vs {q:?}");
            // The ray through the projection points back at the point.
            let r = c.ray(ours.x, ours.y);
            assert!((r.x - p.x / p.z).abs() < 1e-9 && (r.y - p.y / p.z).abs() < 1e-9);
        }
    }

    #[test]
    fn rational_polynomial_projects_as_opencv_does_and_round_trips() {
        let mut c = camera();
        c.dist_rational = [0.02, -0.01, 0.004];
        let pts: Vec<Vector3<f64>> =
            (0..40).map(f64::from).map(|t| Vector3::new((t * 0.41).sin() * 0.3, (t * 0.77).cos() * 0.25, 0.8)).collect();
        let obj: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
        let zero = Mat::from_slice_2d(&[[0.0f64, 0.0, 0.0]]).unwrap();
        let mut img: Vector<Point2d> = Vector::new();
        let mut jac = Mat::default();
        let d = c.dist_mat().unwrap();
        assert_eq!(d.cols(), 8);
        opencv::calib3d::project_points(&obj, &zero, &zero, &c.k_mat().unwrap(), &d, &mut img, &mut jac, 0.0).unwrap();
        for (p, q) in pts.iter().zip(img.iter()) {
            let ours = c.project(p).unwrap();
            assert!((ours.x - q.x).abs() < 1e-9 && (ours.y - q.y).abs() < 1e-9, "{ours:?} vs {q:?}");
            let r = c.ray(ours.x, ours.y);
            assert!((r.x - p.x / p.z).abs() < 1e-9 && (r.y - p.y / p.z).abs() < 1e-9);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rational.yaml");
        c.save(&path).unwrap();
        assert!(std::fs::read_to_string(&path).unwrap().contains("rational_polynomial"));
        assert_eq!(Camera::load(&path).unwrap(), c);
        // Eight coefficients under plumb_bob, or five under rational_polynomial, are refused.
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("rational_polynomial", "plumb_bob")).unwrap();
        assert!(Camera::load(&path).unwrap_err().to_string().contains("4 or 5"));
        camera().save(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("plumb_bob", "rational_polynomial")).unwrap();
        assert!(Camera::load(&path).unwrap_err().to_string().contains("needs 8"));
        std::fs::write(&path, text.replace("plumb_bob", "equidistant")).unwrap();
        assert!(Camera::load(&path).unwrap_err().to_string().contains("\"equidistant\" is not supported"));
    }

    #[test]
    fn skew_and_a_scaled_camera_matrix_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cam.yaml");
        camera().save(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("- 800.0\n  - 0.0\n  - 321.7") && text.contains("- 1.0\ndistortion_model"), "{text}");
        std::fs::write(&path, text.replacen("- 800.0\n  - 0.0\n  - 321.7", "- 800.0\n  - 0.5\n  - 321.7", 1)).unwrap();
        let e = Camera::load(&path).unwrap_err().to_string();
        assert!(e.contains("cam.yaml") && e.contains("skew 0.5"), "{e}");
        std::fs::write(&path, text.replacen("- 1.0\ndistortion_model", "- 2.0\ndistortion_model", 1)).unwrap();
        let e = Camera::load(&path).unwrap_err().to_string();
        assert!(e.contains("last row is 0 0 2"), "{e}");
        let cv = dir.path().join("cv.yaml");
        std::fs::write(&cv, OPENCV_YAML.replace("0., 0., 1. ]", "0., 0., 1.5 ]")).unwrap();
        assert!(Camera::load(&cv).unwrap_err().to_string().contains("last row is 0 0 1.5"));
        std::fs::write(&cv, OPENCV_YAML.replace("800., 0., 319.5", "800., 2., 319.5")).unwrap();
        assert!(Camera::load(&cv).unwrap_err().to_string().contains("skew 2"));
    }

    #[test]
    fn filestorage_sizes_must_be_whole_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let cv = dir.path().join("cv.yaml");
        for bad in ["abc", "12.5", "[ 1, 2 ]", "-640"] {
            std::fs::write(&cv, OPENCV_YAML.replace("image_width: 640", &format!("image_width: {bad}"))).unwrap();
            let e = Camera::load(&cv).unwrap_err().to_string();
            assert!(e.contains("cv.yaml") && e.contains("image_width"), "{bad}: {e}");
        }
        let xml = dir.path().join("cv.xml");
        let body = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>WIDTH</image_width>\n<image_height>480</image_height>\n<camera_matrix type_id=\"opencv-matrix\">\n  <rows>3</rows>\n  <cols>3</cols>\n  <dt>d</dt>\n  <data>\n    800. 0. 319.5 0. 801. 239.5 0. 0. 1.</data></camera_matrix>\n<distortion_coefficients type_id=\"opencv-matrix\">\n  <rows>8</rows>\n  <cols>1</cols>\n  <dt>d</dt>\n  <data>\n    -0.1 0.02 0. 0. 0. 0.01 0. 0.</data></distortion_coefficients>\n</opencv_storage>\n";
        std::fs::write(&xml, body.replace("WIDTH", "640")).unwrap();
        let c = Camera::load(&xml).unwrap();
        assert_eq!((c.width, c.height, c.fx, c.fy, c.cx, c.cy), (640, 480, 800.0, 801.0, 319.5, 239.5));
        assert_eq!((c.dist, c.dist_rational), ([-0.1, 0.02, 0.0, 0.0, 0.0], [0.01, 0.0, 0.0]));
        std::fs::write(&xml, body.replace("WIDTH", "abc")).unwrap();
        let e = Camera::load(&xml).unwrap_err().to_string();
        assert!(e.contains("cv.xml") && e.contains("image_width is \"abc\""), "{e}");
    }

    #[test]
    fn a_principal_point_outside_the_image_is_a_warning() {
        let mut c = camera();
        assert!(c.warnings().is_empty());
        c.cx = 700.0;
        let w = c.warnings();
        assert!(w.len() == 1 && w[0].contains("(700.0, 239.5)") && w[0].contains("640x480"), "{w:?}");
        c.cx = 320.0;
        c.cy = -3.0;
        assert_eq!(c.warnings().len(), 1);
    }

    #[test]
    fn ros_yaml_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cam.yaml");
        let c = camera();
        c.save(&path).unwrap();
        let back = Camera::load(&path).unwrap();
        assert_eq!(back, Camera { name: c.name.clone(), ..c.clone() });
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("rows: 3\n  cols: 3\n  data:", "rows: 2\n  cols: 3\n  data:")).unwrap();
        let e = Camera::load(&path).unwrap_err().to_string();
        assert!(e.contains("cam.yaml") && e.contains("3x3"), "{e}");
        std::fs::write(&path, "image_width: [").unwrap();
        assert!(Camera::load(&path).unwrap_err().to_string().contains("cam.yaml"));
    }

    const OPENCV_YAML: &str = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 800., 0., 319.5, 0., 801., 239.5, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.1, 0.02, 0., 0., 0. ]\n";

    #[test]
    fn opencv_filestorage_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cv.yaml");
        std::fs::write(&path, OPENCV_YAML).unwrap();
        let c = Camera::load(&path).unwrap();
        assert_eq!((c.width, c.height, c.fx, c.fy, c.cx, c.cy), (640, 480, 800.0, 801.0, 319.5, 239.5));
        assert_eq!(c.dist, [-0.1, 0.02, 0.0, 0.0, 0.0]);
        assert_eq!(c.response, Response::Srgb, "a real camera's file, which says no response");
        std::fs::write(&path, format!("{OPENCV_YAML}camera_response: linear\n")).unwrap();
        assert_eq!(Camera::load(&path).unwrap().response, Response::Linear);
        std::fs::write(&path, format!("{OPENCV_YAML}camera_response: log\n")).unwrap();
        let e = Camera::load(&path).unwrap_err().to_string();
        assert!(e.contains("cv.yaml") && e.contains("\"log\""), "{e}");
    }

    #[test]
    fn the_camera_response_is_written_read_back_and_srgb_when_a_file_says_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cam.yaml");
        for response in [Response::Linear, Response::Srgb] {
            Camera { response, ..camera() }.save(&path).unwrap();
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.contains(&format!("camera_response: {}", response.name())), "{text}");
            assert_eq!(Camera::load(&path).unwrap().response, response);
        }
        // ROS's own files have no such key: their cameras encode sRGB.
        let text = std::fs::read_to_string(&path).unwrap();
        let ros: String = text.lines().filter(|l| !l.starts_with("camera_response")).map(|l| format!("{l}\n")).collect();
        std::fs::write(&path, &ros).unwrap();
        assert_eq!(Camera::load(&path).unwrap().response, Response::Srgb);
        std::fs::write(&path, format!("{ros}camera_response: gamma\n")).unwrap();
        let e = Camera::load(&path).unwrap_err().to_string();
        assert!(e.contains("cam.yaml") && e.contains("camera_response \"gamma\""), "{e}");
    }
}
