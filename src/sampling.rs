//! Sampling the image at the reading window's points: bilinear
//! interpolation of the 8-bit grey frame, with samples that touch saturated
//! pixels (255: a highlight, whose true brightness is unknown) masked. Black
//! clipping is kept: ink is dark, and a clipped dark pixel still says so.

use crate::projection::Window;
use image::GrayImage;

/// Grey level at which a pixel counts as saturated.
const SATURATED: u8 = 255;

/// Bilinear sample at `(x, y)` (pixel-centre convention); `None` outside
/// the image or when one of the four pixels is saturated.
#[inline]
pub fn bilinear(img: &GrayImage, x: f64, y: f64) -> Option<f32> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let raw = img.as_raw();
    let p = [raw[y0 * w + x0], raw[y0 * w + x1], raw[y1 * w + x0], raw[y1 * w + x1]];
    if p.contains(&SATURATED) {
        return None;
    }
    let f = p.map(f32::from);
    Some((f[0] * (1.0 - fx) + f[1] * fx) * (1.0 - fy) + (f[2] * (1.0 - fx) + f[3] * fx) * fy)
}

/// Samples every point of `window` (clearing `window.valid` where a point
/// cannot be used) and averages each sample's lines across the strip into
/// `values` (grey levels 0..255, `p n` a strip, strip-major); `mask` says
/// which samples are usable: those with at least half their lines usable.
pub fn sample(img: &GrayImage, window: &mut Window, values: &mut Vec<f32>, mask: &mut Vec<bool>) {
    values.clear();
    mask.clear();
    let lines = window.lines.max(1);
    for (points, oks) in window.points.chunks(lines).zip(window.valid.chunks_mut(lines)) {
        let (mut sum, mut used) = (0.0f32, 0usize);
        for (p, ok) in points.iter().zip(oks.iter_mut()) {
            let v = if *ok { bilinear(img, p.x, p.y) } else { None };
            *ok = v.is_some();
            if let Some(v) = v {
                sum += v;
                used += 1;
            }
        }
        let usable = 2 * used >= lines && used > 0;
        values.push(if usable { sum / used as f32 } else { 0.0 });
        mask.push(usable);
    }
}
