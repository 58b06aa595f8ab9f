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

/// Intervals of the tables over the 0-255 range.
const ENCODE_STEPS: usize = 4096;
const DECODE_STEPS: usize = 1024;

/// A response's curve as tables, in grey levels (0-255) on both sides:
/// `encode` takes linear light (255 the white that saturates) to a pixel
/// value, `decode` the other way. Between entries the tables are
/// interpolated linearly; past 0 and 255 each goes on as a line with its
/// end's slope, so a fit's photometry may stray past the range smoothly.
#[derive(Debug)]
pub struct Curve {
    encode: Vec<f64>,
    decode: Vec<f64>,
    /// The light of each 8-bit value, exactly.
    light: [f32; 256],
}

impl Curve {
    fn new(encode: fn(f64) -> f64, decode: fn(f64) -> f64) -> Self {
        let table = |f: fn(f64) -> f64, n: usize| (0..=n).map(|i| 255.0 * f(i as f64 / n as f64)).collect();
        let light = std::array::from_fn(|v| (255.0 * decode(v as f64 / 255.0)) as f32);
        Curve { encode: table(encode, ENCODE_STEPS), decode: table(decode, DECODE_STEPS), light }
    }

    /// The linear light (grey levels) of each 8-bit pixel value.
    pub fn light(&self) -> &[f32; 256] {
        &self.light
    }

    /// The pixel value of linear light `l` and the curve's slope there.
    #[inline]
    pub fn encode(&self, l: f64) -> (f64, f64) {
        lookup(&self.encode, l)
    }

    /// The linear light of pixel value `v`.
    #[inline]
    pub fn decode(&self, v: f64) -> f64 {
        lookup(&self.decode, v).0
    }
}

/// The table `t` (over 0-255) interpolated at `x`, and its slope there.
#[inline]
fn lookup(t: &[f64], x: f64) -> (f64, f64) {
    let n = t.len() - 1;
    let step = 255.0 / n as f64;
    let s = x / step;
    let i = if s.is_nan() {
        0
    } else {
        // Past the ends the end's interval goes on.
        (s.floor().max(0.0) as usize).min(n - 1)
    };
    let slope = (t[i + 1] - t[i]) / step;
    (t[i] + (x - i as f64 * step) * slope, slope)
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
        assert!((c.encode(0.18 * 255.0).0 - 117.65).abs() < 0.05, "{}", c.encode(0.18 * 255.0).0);
        assert!((c.encode(127.5).0 - 187.5).abs() < 0.1, "{}", c.encode(127.5).0);
        assert_eq!(c.encode(0.0).0, 0.0);
        assert!((c.encode(255.0).0 - 255.0).abs() < 1e-9);
        for i in 0..=2550 {
            let l = i as f64 / 10.0;
            let (v, slope) = c.encode(l);
            let exact = 255.0 * srgb_encode(l / 255.0);
            assert!((v - exact).abs() < 0.02, "encode({l}) = {v}, not {exact}");
            assert!((c.decode(v) - l).abs() < 0.02 + 0.002 * l, "decode(encode({l})) = {}", c.decode(v));
            // The slope is the curve's, from the toe's 12.92 down to 1.055 / 2.4 at white.
            let h = 0.01;
            let numeric = (255.0 * (srgb_encode((l + h) / 255.0) - srgb_encode((l - h).max(0.0) / 255.0))) / (l + h - (l - h).max(0.0));
            assert!(slope > 0.43 && slope <= 12.93, "slope {slope} at {l}");
            if l > 2.0 {
                assert!((slope / numeric - 1.0).abs() < 0.01, "slope {slope} at {l}, not {numeric}");
            }
        }
        // Past the range: on as lines, no NaN.
        assert!((c.encode(-1.0).0 + 12.92).abs() < 1e-6);
        assert!(c.encode(300.0).0 > 255.0 && c.decode(-5.0) < 0.0 && c.decode(260.0) > 255.0);
        assert!(c.encode(f64::NAN).0.is_nan());
        for v in 0..=255u8 {
            let want = c.decode(f64::from(v));
            assert!((f64::from(c.light()[usize::from(v)]) - want).abs() < 0.02, "light of {v}: {} not {want}", c.light()[usize::from(v)]);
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
