//! Image noise of the paper's Section 6 (Gaussian blur, additive white
//! Gaussian noise, reduced dynamic range) and beyond it (uneven lighting,
//! JPEG compression), all scaled by one noise coefficient `C`: each source
//! is its documented maximum times `C` (the paper scales all its sources
//! together the same way, Fig. 6). Pose noise lives in [`super::Simulator`].

use crate::error::{Error, Result};
use crate::geometry::CameraFromTag;
use crate::response::Response;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use opencv::core::{Mat, Size, BORDER_REPLICATE, CV_32F};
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

/// Applies the image noise to a clean image (`[0, 1]` of linear light, row
/// major) and quantises it to 8 bits: the lighting, the blur and the loss of
/// range act on the light, which the camera's `response` then encodes (sRGB:
/// as a real camera's frames; linear: the values are the light), and the
/// white noise and JPEG's artefacts act on the pixel values.
///
/// # Errors
/// When OpenCV's blur or the JPEG round trip (the `image` crate's
/// encoder and decoder) fails.
pub fn apply(clean: &[f32], width: u32, height: u32, noise: &NoiseConfig, response: Response, rng: &mut impl Rng) -> Result<Vec<u8>> {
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
    let curve = response.curve();
    let mut out: Vec<u8> = img
        .iter()
        .map(|&v| {
            let v = 0.5 + (v - 0.5) * keep;
            let v = curve.map_or(v, |c| (c.encode(f64::from(v) * 255.0) / 255.0) as f32);
            let n = if awgn > 0.0 { (gaussian(rng) * awgn) as f32 } else { 0.0 };
            ((v + n) * 255.0).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    if let Some(q) = noise.jpeg_quality {
        let quality = (100.0 - (100.0 - f64::from(q)) * c).round().clamp(1.0, 100.0) as u8;
        let jpeg = crate::source::still::encode_jpeg(&out, width, height, 1, quality)?;
        let dec = crate::source::still::decode_grey(&jpeg)
            .map_err(|e| Error::InvalidParameter(format!("the simulated JPEG at quality {quality}: {e}")))?;
        out = dec.into_raw();
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A 64 x 48 picture with hard edges (a checkerboard of 8-pixel squares,
    /// offset so that edges fall inside JPEG's 8 x 8 blocks) over a ramp.
    fn picture() -> Vec<f32> {
        (0..64 * 48)
            .map(|i| {
                let (x, y) = (i % 64, i / 64);
                let square = ((x + 3) / 8 + (y + 5) / 8) % 2 == 0;
                0.1 + 0.6 * f32::from(u8::from(square)) + 0.2 * x as f32 / 64.0
            })
            .collect()
    }

    fn jpeg_only(quality: Option<u8>) -> NoiseConfig {
        NoiseConfig {
            blur_px: 0.0,
            awgn: 0.0,
            range_loss: 0.0,
            pose_m: 0.0,
            pose_rad: 0.0,
            jpeg_quality: quality,
            ..NoiseConfig::paper(1.0)
        }
    }

    fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
        a.iter().zip(b).map(|(x, y)| f64::from(x.abs_diff(*y))).sum::<f64>() / a.len() as f64
    }

    #[test]
    fn jpeg_noise_adds_artefacts_that_grow_as_the_quality_falls() {
        let clean = picture();
        let apply_q = |q| apply(&clean, 64, 48, &jpeg_only(q), Response::Linear, &mut ChaCha8Rng::seed_from_u64(7)).unwrap();
        let plain = apply_q(None);
        let (fine, coarse) = (apply_q(Some(90)), apply_q(Some(10)));
        let (e_fine, e_coarse) = (mean_abs_diff(&plain, &fine), mean_abs_diff(&plain, &coarse));
        assert!(e_fine > 0.0, "quality 90 changed nothing");
        assert!(e_coarse > 2.0 * e_fine, "quality 10 off by {e_coarse:.2} levels, 90 by {e_fine:.2}");
        // Ringing: at quality 10 the flat squares are no longer flat.
        let distinct = |img: &[u8]| img.iter().collect::<std::collections::BTreeSet<_>>().len();
        assert!(distinct(&coarse) > distinct(&plain));
        // Deterministic, like the rest of the simulator.
        assert_eq!(coarse, apply_q(Some(10)));
    }

    #[test]
    fn jpeg_quality_scales_with_the_coefficient() {
        // At C = 0 the quality is 100 (nearly lossless); at C = 1 it is the one set.
        let clean = picture();
        let at = |c: f64| {
            let noise = NoiseConfig { coefficient: c, ..jpeg_only(Some(20)) };
            apply(&clean, 64, 48, &noise, Response::Linear, &mut ChaCha8Rng::seed_from_u64(1)).unwrap()
        };
        let plain = apply(&clean, 64, 48, &jpeg_only(None), Response::Linear, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert!(mean_abs_diff(&plain, &at(0.0)) < 1.0);
        assert!(mean_abs_diff(&plain, &at(1.0)) > mean_abs_diff(&plain, &at(0.5)));
    }
}
