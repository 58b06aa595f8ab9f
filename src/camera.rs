//! The camera model: OpenCV's pinhole with plumb_bob distortion
//! (k1 k2 p1 p2 k3), loaded from the ROS camera_info YAML of docs/design.md or an
//! OpenCV FileStorage file. Pixel (0,0) is the centre of the top-left pixel;
//! the camera frame has x right, y down, z forward. Used by the simulator to
//! cast rays and by the reader to project tread sample points.

use crate::error::{Error, Result};
use nalgebra::{Point2, Vector3};
use opencv::core::{FileStorage, FileStorage_READ, Mat};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Iterations of the fixed-point undistortion (OpenCV's undistortPoints uses 5;
/// more keep the round trip below 1e-9 px for the distortions we meet).
const UNDISTORT_ITERATIONS: usize = 20;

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
    /// principal point at the image centre, and distortion `dist`.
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
        }
    }

    /// Reads a calibration: ROS camera_info YAML, or OpenCV FileStorage
    /// (`%YAML:1.0` with `!!opencv-matrix` nodes).
    ///
    /// # Errors
    /// When the file cannot be read or parsed, or its values are unusable
    /// (matrix sizes, non-positive focal lengths or image size, a
    /// distortion model other than plumb_bob).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES, "calibration")?;
        let camera = if text.trim_start().starts_with("%YAML") { Self::from_opencv(path)? } else { Self::from_ros_yaml(&text, path)? };
        camera.validate().map_err(|reason| Error::calibration(path, reason))?;
        Ok(camera)
    }

    fn from_ros_yaml(text: &str, path: &Path) -> Result<Self> {
        let info: RosCameraInfo =
            serde_yaml_ng::from_str(text).map_err(|e| Error::calibration(path, format!("not camera_info YAML: {e}")))?;
        if info.distortion_model != "plumb_bob" {
            return Err(Error::calibration(
                path,
                format!("distortion_model {:?} is not supported (only plumb_bob)", info.distortion_model),
            ));
        }
        let k = &info.camera_matrix;
        if k.rows != 3 || k.cols != 3 || k.data.len() != 9 {
            return Err(Error::calibration(
                path,
                format!("camera_matrix must be 3x3 with 9 values, got {}x{} with {}", k.rows, k.cols, k.data.len()),
            ));
        }
        let d = &info.distortion_coefficients;
        if d.rows * d.cols != d.data.len() {
            return Err(Error::calibration(
                path,
                format!("distortion_coefficients says {}x{} but has {} values", d.rows, d.cols, d.data.len()),
            ));
        }
        Ok(Camera {
            width: info.image_width,
            height: info.image_height,
            name: info.camera_name,
            fx: k.data[0],
            fy: k.data[4],
            cx: k.data[2],
            cy: k.data[5],
            dist: five(&d.data).map_err(|r| Error::calibration(path, r))?,
        })
    }

    fn from_opencv(path: &Path) -> Result<Self> {
        let bad = |r: String| Error::calibration(path, r);
        let fs = FileStorage::new(path, FileStorage_READ, "").map_err(|e| bad(format!("OpenCV cannot read it: {e}")))?;
        let int = |key: &str| -> Result<i32> {
            let node = fs.get(key)?;
            if node.empty()? {
                return Err(bad(format!("no {key}")));
            }
            Ok(node.to_i32()?)
        };
        let mat = |key: &str| -> Result<Vec<f64>> {
            let node = fs.get(key)?;
            if node.empty()? {
                return Err(bad(format!("no {key}")));
            }
            let m: Mat = node.mat()?;
            let mut m64 = Mat::default();
            m.convert_to(&mut m64, opencv::core::CV_64F, 1.0, 0.0)?;
            let values: Vec<f64> = if m64.is_continuous() { m64.data_typed::<f64>()?.to_vec() } else { Vec::new() };
            Ok(values)
        };
        let k = mat("camera_matrix")?;
        if k.len() != 9 {
            return Err(bad(format!("camera_matrix must be 3x3, has {} values", k.len())));
        }
        let d = mat("distortion_coefficients")?;
        Ok(Camera {
            width: u32::try_from(int("image_width")?).map_err(|_| bad("negative image_width".into()))?,
            height: u32::try_from(int("image_height")?).map_err(|_| bad("negative image_height".into()))?,
            name: path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            dist: five(&d).map_err(bad)?,
        })
    }

    fn validate(&self) -> std::result::Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!("image size {}x{} is empty", self.width, self.height));
        }
        if !(self.fx > 0.0 && self.fy > 0.0 && self.fx.is_finite() && self.fy.is_finite()) {
            return Err(format!("focal lengths fx = {}, fy = {} must be positive", self.fx, self.fy));
        }
        if !(self.cx.is_finite() && self.cy.is_finite() && self.dist.iter().all(|v| v.is_finite())) {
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
            distortion_model: plumb_bob(),
            distortion_coefficients: RosMatrix { rows: 1, cols: 5, data: self.dist.to_vec() },
            rectification_matrix: Some(RosMatrix { rows: 3, cols: 3, data: vec![1., 0., 0., 0., 1., 0., 0., 0., 1.] }),
            projection_matrix: Some(RosMatrix {
                rows: 3,
                cols: 4,
                data: vec![self.fx, 0., self.cx, 0., 0., self.fy, self.cy, 0., 0., 0., 1., 0.],
            }),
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

    /// The distortion coefficients as an OpenCV `Mat` (1x5, CV_64F).
    ///
    /// # Errors
    /// On an OpenCV allocation failure.
    pub fn dist_mat(&self) -> Result<Mat> {
        Ok(Mat::from_slice_2d(&[&self.dist[..]])?)
    }

    /// plumb_bob distortion of normalised coordinates.
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)
    }

    /// Inverse of [`Camera::distort`] by fixed-point iteration.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        if self.dist == [0.0; 5] {
            return (xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..UNDISTORT_ITERATIONS {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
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

    #[test]
    fn opencv_filestorage_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cv.yaml");
        let text = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 800., 0., 319.5, 0., 801., 239.5, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.1, 0.02, 0., 0., 0. ]\n";
        std::fs::write(&path, text).unwrap();
        let c = Camera::load(&path).unwrap();
        assert_eq!((c.width, c.height, c.fx, c.fy, c.cx, c.cy), (640, 480, 800.0, 801.0, 319.5, 239.5));
        assert_eq!(c.dist, [-0.1, 0.02, 0.0, 0.0, 0.0]);
    }
}
