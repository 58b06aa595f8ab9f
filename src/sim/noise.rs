//! Image noise of the paper's Section 6 (Gaussian blur, additive white
//! Gaussian noise, reduced dynamic range) and beyond it (uneven lighting,
//! JPEG compression), all scaled by one noise coefficient `C`: each source
//! is its documented maximum times `C` (the paper scales all its sources
//! together the same way, Fig. 6). Pose noise lives in [`super::Simulator`].

use crate::error::Result;
use crate::geometry::CameraFromTag;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use opencv::core::{Mat, Size, Vector, BORDER_REPLICATE, CV_32F};
use opencv::prelude::*;
use rand::Rng;

/// The noise sources and their maxima (values at `C = 1`).
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseConfig {
    /// The noise coefficient `C` (0 = clean).
    pub coefficient: f64,
    /// Gaussian blur sigma at `C = 1`, pixels.
    pub blur_px: f64,
    /// Standard deviation of additive white Gaussian noise at `C = 1`, in
    /// units of the full range (1 = 255 grey levels).
    pub awgn: f64,
    /// Loss of contrast at `C = 1`: intensities are pulled towards mid grey
    /// by this fraction.
    pub range_loss: f64,
    /// Pose noise at `C = 1`: standard deviation of the translation, metres.
    pub pose_m: f64,
    /// Pose noise at `C = 1`: standard deviation of the rotation, radians.
    pub pose_rad: f64,
    /// Uneven lighting at `C = 1`: brightness changes by up to this fraction
    /// across the image along a random direction (0 = off).
    pub lighting: f64,
    /// JPEG quality at `C = 1` (quality falls linearly from 100 at `C = 0`); `None` = no JPEG.
    pub jpeg_quality: Option<u8>,
}

/// Defaults at `C = 1`: chosen so that `C` from 0 to about 1.5 runs from a
/// clean image to one where the single-sequence encoders mostly fail, at
/// about 1 pixel per millimetre as in the paper.
pub const DEFAULT_BLUR_PX: f64 = 1.0;
/// See [`DEFAULT_BLUR_PX`].
pub const DEFAULT_AWGN: f64 = 0.08;
/// See [`DEFAULT_BLUR_PX`].
pub const DEFAULT_RANGE_LOSS: f64 = 0.5;
/// See [`DEFAULT_BLUR_PX`]: 1 mm of position.
pub const DEFAULT_POSE_M: f64 = 0.001;
/// See [`DEFAULT_BLUR_PX`]: half a degree.
pub const DEFAULT_POSE_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;

impl NoiseConfig {
    /// The paper's three image sources and pose noise at their defaults, scaled by `coefficient`.
    pub fn paper(coefficient: f64) -> Self {
        NoiseConfig {
            coefficient,
            blur_px: DEFAULT_BLUR_PX,
            awgn: DEFAULT_AWGN,
            range_loss: DEFAULT_RANGE_LOSS,
            pose_m: DEFAULT_POSE_M,
            pose_rad: DEFAULT_POSE_RAD,
            lighting: 0.0,
            jpeg_quality: None,
        }
    }
}

/// A standard normal draw (Box-Muller; `rand` alone has no normal distribution).
pub fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The pose a paper-mode reader is given: `pose` with Gaussian noise of
/// `pose_m` (translation, each axis) and `pose_rad` (rotation vector, each
/// axis) times the coefficient: the translation in the camera frame, the
/// rotation about the tag's axes. No draws when both are 0.
pub fn perturb_pose(pose: &CameraFromTag, noise: &NoiseConfig, rng: &mut impl Rng) -> CameraFromTag {
    let (sigma_t, sigma_r) = (noise.pose_m * noise.coefficient, noise.pose_rad * noise.coefficient);
    if sigma_t <= 0.0 && sigma_r <= 0.0 {
        return *pose;
    }
    let dt = Vector3::from_fn(|_, _| gaussian(rng) * sigma_t);
    let dr = Vector3::from_fn(|_, _| gaussian(rng) * sigma_r);
    let iso = pose.isometry();
    CameraFromTag::from_isometry(Isometry3::from_parts(
        (iso.translation.vector + dt).into(),
        iso.rotation * UnitQuaternion::from_scaled_axis(dr),
    ))
}

/// Applies the image noise to a clean image (`[0, 1]`, row major) and
/// quantises it to 8 bits.
///
/// # Errors
/// When an OpenCV call (blur, JPEG) fails.
pub fn apply(clean: &[f32], width: u32, height: u32, noise: &NoiseConfig, rng: &mut impl Rng) -> Result<Vec<u8>> {
    let c = noise.coefficient.max(0.0);
    let (w, h) = (width as usize, height as usize);
    let mut img = clean.to_vec();
    if noise.lighting > 0.0 && c > 0.0 {
        let dir: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
        let (dx, dy) = (dir.cos(), dir.sin());
        let diag = ((w * w + h * h) as f64).sqrt();
        for y in 0..h {
            for x in 0..w {
                let t = ((x as f64 - w as f64 / 2.0) * dx + (y as f64 - h as f64 / 2.0) * dy) / diag;
                img[y * w + x] *= (1.0 + noise.lighting * c * t) as f32;
            }
        }
    }
    let sigma = noise.blur_px * c;
    if sigma > 0.01 {
        let src = Mat::new_rows_cols_with_data(height as i32, width as i32, &img)?.try_clone()?;
        let mut dst = Mat::default();
        opencv::imgproc::gaussian_blur(&src, &mut dst, Size::new(0, 0), sigma, sigma, BORDER_REPLICATE)?;
        let mut f = Mat::default();
        dst.convert_to(&mut f, CV_32F, 1.0, 0.0)?;
        img.copy_from_slice(f.data_typed::<f32>()?);
    }
    let keep = (1.0 - noise.range_loss * c).max(0.0) as f32;
    let awgn = noise.awgn * c;
    let mut out: Vec<u8> = img
        .iter()
        .map(|&v| {
            let v = 0.5 + (v - 0.5) * keep;
            let n = if awgn > 0.0 { (gaussian(rng) * awgn) as f32 } else { 0.0 };
            ((v + n) * 255.0).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    if let Some(q) = noise.jpeg_quality {
        let quality = (100.0 - (100.0 - f64::from(q)) * c).round().clamp(1.0, 100.0) as i32;
        let src = Mat::new_rows_cols_with_data(height as i32, width as i32, &out)?.try_clone()?;
        let mut buf = Vector::<u8>::new();
        let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, quality]);
        opencv::imgcodecs::imencode(".jpg", &src, &mut buf, &params)?;
        let dec = opencv::imgcodecs::imdecode(&buf, opencv::imgcodecs::IMREAD_GRAYSCALE)?;
        out.copy_from_slice(dec.data_typed::<u8>()?);
    }
    Ok(out)
}
