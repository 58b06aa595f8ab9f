//! The camera's response: how the light that reaches a pixel becomes its
//! value.
//!
//! A lens blurs light, and a moving wheel smears it, in linear light: the
//! value half-way across a blurred black-to-white edge is half the white's
//! light. Nearly every camera a robot carries (USB, IP, phone) then encodes
//! its pixels for display with the sRGB curve (or BT.709's, which is close),
//! so that half-way light is stored as 188 of 255, not 128, and a blurred
//! edge looks shifted towards its dark side. A model that blurs the
//! printed pattern in pixel values reads such a tag small and far: on
//! Blender's sRGB renders the detected corners sit 0.26-0.30 px inside the
//! true ones. Machine-vision cameras can send linear values; our own
//! simulator renders them unless its calibration says otherwise.
//!
//! The calibration file says which (`camera_response: srgb` or `linear`,
//! docs/design.md); a file without the key is a real camera's, sRGB.

use std::sync::OnceLock;

/// The curve from linear light to pixel values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Response {
    /// Pixel values proportional to the light (plus the black level).
    Linear,
    /// IEC 61966-2-1's sRGB encoding: a linear toe, then a power of 1/2.4.
    #[default]
    Srgb,
}

impl Response {
    /// Every response, as [`Response::name`] spells them.
    pub const NAMES: [&'static str; 2] = ["linear", "srgb"];

    /// The name in calibration files and flags.
    pub fn name(self) -> &'static str {
        match self {
            Response::Linear => "linear",
            Response::Srgb => "srgb",
        }
    }

    /// The response called `name` (any case).
    ///
    /// # Errors
    /// When `name` is none of [`Response::NAMES`].
    pub fn parse(name: &str) -> Result<Self, String> {
        match name.trim().to_ascii_lowercase().as_str() {
            "linear" => Ok(Response::Linear),
            "srgb" => Ok(Response::Srgb),
            other => Err(format!("camera_response {other:?} is not one of {}", Response::NAMES.join(", "))),
        }
    }

    /// The curve's tables, `None` for the linear response.
    pub fn curve(self) -> Option<&'static Curve> {
        match self {
            Response::Linear => None,
            Response::Srgb => {
                static SRGB: OnceLock<Curve> = OnceLock::new();
                Some(SRGB.get_or_init(|| Curve::new(srgb_encode, srgb_decode)))
            }
        }
    }
}

/// Intervals of the encoding's table over the 0-255 range.
const ENCODE_STEPS: usize = 4096;

/// A response's curve, in grey levels (0-255) on both sides: the linear
/// light of each 8-bit pixel value (what the reader works in), and the
/// encoding of light (255 the white that saturates) as a table of
/// 4096 intervals (what the simulator renders through).
#[derive(Debug)]
pub struct Curve {
    encode: Vec<f64>,
    /// The light of each 8-bit value, exactly.
    light: [f32; 256],
}

impl Curve {
    fn new(encode: fn(f64) -> f64, decode: fn(f64) -> f64) -> Self {
        let encode = (0..=ENCODE_STEPS).map(|i| 255.0 * encode(i as f64 / ENCODE_STEPS as f64)).collect();
        let light = std::array::from_fn(|v| (255.0 * decode(v as f64 / 255.0)) as f32);
        Curve { encode, light }
    }

    /// The linear light (grey levels) of each 8-bit pixel value.
    pub fn light(&self) -> &[f32; 256] {
        &self.light
    }

    /// The pixel value of linear light `l`: the table interpolated
    /// linearly, and past 0 and 255 on as a line with its end's slope.
    #[inline]
    pub fn encode(&self, l: f64) -> f64 {
        let t = &self.encode;
        let step = 255.0 / ENCODE_STEPS as f64;
        let s = l / step;
        let i = if s.is_nan() { 0 } else { (s.floor().max(0.0) as usize).min(ENCODE_STEPS - 1) };
        t[i] + (l - i as f64 * step) * (t[i + 1] - t[i]) / step
    }
}

/// sRGB's encoding of linear `x` in [0, 1].
fn srgb_encode(x: f64) -> f64 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB's decoding of value `y` in [0, 1].
fn srgb_decode(y: f64) -> f64 {
    if y <= 0.040_45 {
        y / 12.92
    } else {
        ((y + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgbs_tables_follow_the_standards_curve_and_invert_each_other() {
        let c = Response::Srgb.curve().unwrap();
        // The standard's curve at 18% grey (117.6) and at half the light (187.5).
        assert!((c.encode(0.18 * 255.0) - 117.65).abs() < 0.05, "{}", c.encode(0.18 * 255.0));
        assert!((c.encode(127.5) - 187.5).abs() < 0.1, "{}", c.encode(127.5));
        assert_eq!(c.encode(0.0), 0.0);
        assert!((c.encode(255.0) - 255.0).abs() < 1e-9);
        for i in 0..=2550 {
            let l = i as f64 / 10.0;
            let exact = 255.0 * srgb_encode(l / 255.0);
            assert!((c.encode(l) - exact).abs() < 0.02, "encode({l}) = {}, not {exact}", c.encode(l));
        }
        // Past the range: on as lines, no NaN.
        assert!((c.encode(-1.0) + 12.92).abs() < 1e-6);
        assert!(c.encode(300.0) > 255.0);
        assert!(c.encode(f64::NAN).is_nan());
        // The light of each value: the standard's decoding, which the encoding takes back.
        for v in 0..=255u8 {
            let light = f64::from(c.light()[usize::from(v)]);
            let want = 255.0 * srgb_decode(f64::from(v) / 255.0);
            assert!((light - want).abs() < 1e-4 * (1.0 + want), "light of {v}: {light} not {want}");
            assert!((c.encode(light) - f64::from(v)).abs() < 0.02, "encode(light of {v}) = {}", c.encode(light));
        }
    }

    #[test]
    fn names_parse_back_and_others_are_refused() {
        for r in [Response::Linear, Response::Srgb] {
            assert_eq!(Response::parse(r.name()), Ok(r));
        }
        assert_eq!(Response::parse(" sRGB "), Ok(Response::Srgb));
        let e = Response::parse("gamma").unwrap_err();
        assert!(e.contains("\"gamma\"") && e.contains("linear, srgb"), "{e}");
        assert!(Response::Linear.curve().is_none());
    }
}
