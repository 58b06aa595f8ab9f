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
    bilinear_raw(img.as_raw(), img.width() as usize, img.height() as usize, x, y, None)
}

/// [`bilinear`] on a row-major buffer of `w x h` pixels, of the pixels'
/// light through `light` (the light of each value) when given.
#[inline(always)]
fn bilinear_raw(raw: &[u8], w: usize, h: usize, x: f64, y: f64, light: Option<&[f32; 256]>) -> Option<f32> {
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    // Truncation is the floor here (both are at least 0). Through i32: a
    // float to and from i32 is one instruction, where `floor` may be a call
    // into libm and usize conversions take a dozen.
    let (xi, yi) = (x as i32, y as i32);
    let (fx, fy) = ((x - f64::from(xi)) as f32, (y - f64::from(yi)) as f32);
    let (x0, y0) = (xi as usize, yi as usize);
    let dx = usize::from(x0 + 1 < w);
    let dy = if y0 + 1 < h { w } else { 0 };
    let i = y0 * w + x0;
    let (a, b, c, d) = (raw[i], raw[i + dx], raw[i + dy], raw[i + dy + dx]);
    if a.max(b).max(c).max(d) == SATURATED {
        return None;
    }
    let (a, b, c, d) = match light {
        None => (f32::from(a), f32::from(b), f32::from(c), f32::from(d)),
        Some(l) => (l[usize::from(a)], l[usize::from(b)], l[usize::from(c)], l[usize::from(d)]),
    };
    Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
}

/// Samples every point of `window` (clearing `window.valid` where a point
/// cannot be used) and averages each sample's lines across the strip into
/// `values` (grey levels 0..255, `p n` a strip, strip-major); `mask` says
/// which samples are usable: those with at least half their lines usable.
/// The values are the light the camera saw, its `response` undone: a
/// motion-smeared tread mixes its code's light, not its pixel values.
pub fn sample(img: &GrayImage, window: &mut Window, values: &mut Vec<f32>, mask: &mut Vec<bool>, response: Response) {
    let light = response.curve().map(|c| c.light());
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
            match bilinear_raw(raw, w, h, p.x, p.y, light) {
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
