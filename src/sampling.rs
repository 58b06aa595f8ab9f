//! Sampling the image at the reading window's points: bilinear
//! interpolation of the 8-bit grey frame, with samples that touch saturated
//! pixels (255: a highlight, whose true brightness is unknown) masked. Black
//! clipping is kept: ink is dark, and a clipped dark pixel still says so.

use crate::projection::Window;
use crate::response::Response;
use image::GrayImage;

/// Grey level at which a pixel counts as saturated.
const SATURATED: u8 = 255;

/// Bilinear sample at `(x, y)` (pixel-centre convention); `None` outside
/// the image or when one of the four pixels is saturated.
#[inline]
pub fn bilinear(img: &GrayImage, x: f64, y: f64) -> Option<f32> {
    bilinear_at(img.as_raw(), img.width() as usize, img.height() as usize, x, y, &f32::from)
}

/// [`bilinear`] on a row-major buffer of `w x h` pixels, of each pixel's
/// `level` (its value, or its light).
#[inline(always)]
fn bilinear_at(raw: &[u8], w: usize, h: usize, x: f64, y: f64, level: &impl Fn(u8) -> f32) -> Option<f32> {
    // (An empty image leaves no point inside.)
    if !(x >= 0.0 && y >= 0.0 && x <= w as f64 - 1.0 && y <= h as f64 - 1.0) {
        return None;
    }
    // SAFETY: x and y are in [0, w - 1] and [0, h - 1] (checked just
    // above, NaN excluded), so truncating them (their floor) fits a u32:
    // one instruction each, without the saturating cast's clamps.
    let (xi, yi) = unsafe { (x.to_int_unchecked::<u32>() as usize, y.to_int_unchecked::<u32>() as usize) };
    let (fx, fy) = ((x - xi as f64) as f32, (y - yi as f64) as f32);
    let dx = usize::from(xi + 1 < w);
    let dy = if yi + 1 < h { w } else { 0 };
    let i = yi * w + xi;
    let (a, b, c, d) = (raw[i], raw[i + dx], raw[i + dy], raw[i + dy + dx]);
    if a.max(b).max(c).max(d) == SATURATED {
        return None;
    }
    let (a, b, c, d) = (level(a), level(b), level(c), level(d));
    Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
}

/// Samples every point of `window` (clearing `window.valid` where a point
/// cannot be used) and averages each sample's lines across the strip into
/// `values` (grey levels 0..255, `p n` a strip, strip-major); `mask` says
/// which samples are usable: those with at least half their lines usable.
/// The values are the light the camera saw, its `response` undone: a
/// motion-smeared tread mixes its code's light, not its pixel values.
pub fn sample(img: &GrayImage, window: &mut Window, values: &mut Vec<f32>, mask: &mut Vec<bool>, response: Response) {
    // One loop for each: the pixel's value or its light.
    match response.curve().map(|c| c.light()) {
        None => sample_with(img, window, values, mask, &f32::from),
        Some(light) => sample_with(img, window, values, mask, &|v| light[usize::from(v)]),
    }
}

/// [`sample`] with each pixel's `level`.
#[inline(always)]
fn sample_with(img: &GrayImage, window: &mut Window, values: &mut Vec<f32>, mask: &mut Vec<bool>, level: &impl Fn(u8) -> f32) {
    values.clear();
    mask.clear();
    let lines = window.lines.max(1);
    let (raw, w, h) = (img.as_raw(), img.width() as usize, img.height() as usize);
    for (points, oks) in window.points.chunks(lines).zip(window.valid.chunks_mut(lines)) {
        let (mut sum, mut used) = (0.0f32, 0usize);
        for (p, ok) in points.iter().zip(oks.iter_mut()) {
            if !*ok {
                continue;
            }
            match bilinear_at(raw, w, h, p.x, p.y, level) {
                Some(v) => {
                    sum += v;
                    used += 1;
                }
                None => *ok = false,
            }
        }
        let usable = 2 * used >= lines && used > 0;
        values.push(if usable { sum / used as f32 } else { 0.0 });
        mask.push(usable);
    }
}
