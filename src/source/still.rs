//! Still images: an image file (PNG, JPEG, BMP, TIFF, PGM/PPM, WebP; the
//! format told by its content, not its name) decoded with the `image` crate
//! into the 8-bit grey frames the pipeline reads, and the JPEG encoding of
//! the annotated frames that recordings carry. [`super::Source`] reads image
//! lists through [`read_grey`]; `detect` reads its images the same way.
//!
//! The grey values are OpenCV's, so a frame reads the same as it did when
//! OpenCV decoded it: 16-bit samples are scaled to 8 bits by 1/257 rounded to
//! the nearest (OpenCV's `convertTo(CV_8U, 1/257)`), colour becomes grey
//! with OpenCV's fixed-point `BGR2GRAY` weights (0.299 R + 0.587 G +
//! 0.114 B, in units of 2^-15, rounded half up), and alpha is ignored.

use crate::error::{Error, Result};
use image::{DynamicImage, GrayImage, ImageReader};
use std::path::Path;

/// OpenCV's `BGR2GRAY` weights for 8-bit pixels in units of
/// 2^-[`GREY_SHIFT`] (its `RY15`, `GY15`, `BY15`: 0.299, 0.587, 0.114 of
/// 2^15; they sum to 2^15, so grey stays grey). OpenCV computes 8-bit grey
/// in these, not in the 2^-14 units of its `R2Y` constants: the two differ
/// by one level on about one pixel in a few hundred.
const GREY_WEIGHTS: [u32; 3] = [9798, 19235, 3735];
/// The fixed-point shift of [`GREY_WEIGHTS`].
const GREY_SHIFT: u32 = 15;

/// The grey value of an RGB pixel as OpenCV's `BGR2GRAY` gives it.
#[inline]
pub fn grey_of_rgb(r: u8, g: u8, b: u8) -> u8 {
    let [wr, wg, wb] = GREY_WEIGHTS;
    let y = u32::from(r) * wr + u32::from(g) * wg + u32::from(b) * wb;
    ((y + (1 << (GREY_SHIFT - 1))) >> GREY_SHIFT) as u8
}

/// The grey of each pixel of `raw`, `N` bytes a pixel of which the first
/// three are R, G and B ([`grey_of_rgb`]). With AVX2 the same arithmetic
/// compiled for it (the compiler vectorises the loop): the same bytes, a
/// quarter of the time of the pixel-by-pixel iterator on a 1080p frame
/// (`cargo bench --bench pipeline -- "RGB to grey"`).
pub fn grey_of_pixels<const N: usize>(raw: &[u8]) -> Vec<u8> {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present (checked just above).
        return unsafe { grey_of_pixels_avx2::<N>(raw) };
    }
    grey_of_pixels_plain::<N>(raw)
}

// A plain loop, not `map().collect()`: in the release build that was not
// vectorised even in the AVX2 build below (2.2 ms a 1080p frame), this is.
#[inline(always)]
fn grey_of_pixels_plain<const N: usize>(raw: &[u8]) -> Vec<u8> {
    let mut out = vec![0; raw.len() / N];
    for (o, p) in out.iter_mut().zip(raw.chunks_exact(N)) {
        *o = grey_of_rgb(p[0], p[1], p[2]);
    }
    out
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn grey_of_pixels_avx2<const N: usize>(raw: &[u8]) -> Vec<u8> {
    grey_of_pixels_plain::<N>(raw)
}

/// A 16-bit sample scaled to 8 bits as OpenCV's `convertTo` with a scale of
/// 1/257 does: `v / 257` rounded to the nearest (never a tie: 257 is odd).
#[inline]
pub fn eight_of_sixteen(v: u16) -> u8 {
    ((u32::from(v) + 128) / 257) as u8
}

/// An image of any layout as 8-bit grey ([the module's](self) conversions).
///
/// # Errors
/// For floating-point samples (a 32-bit float TIFF), which OpenCV did not
/// read either: the message says so.
pub fn to_grey(img: DynamicImage) -> std::result::Result<GrayImage, String> {
    let (w, h) = (img.width(), img.height());
    let data: Vec<u8> = match img {
        DynamicImage::ImageLuma8(g) => return Ok(g),
        DynamicImage::ImageLumaA8(g) => g.pixels().map(|p| p[0]).collect(),
        // The image's own pixels: a buffer may hold more.
        DynamicImage::ImageRgb8(c) => grey_of_pixels::<3>(&c.as_raw()[..3 * w as usize * h as usize]),
        DynamicImage::ImageRgba8(c) => grey_of_pixels::<4>(&c.as_raw()[..4 * w as usize * h as usize]),
        DynamicImage::ImageLuma16(g) => g.pixels().map(|p| eight_of_sixteen(p[0])).collect(),
        DynamicImage::ImageLumaA16(g) => g.pixels().map(|p| eight_of_sixteen(p[0])).collect(),
        DynamicImage::ImageRgb16(c) => {
            c.pixels().map(|p| grey_of_rgb(eight_of_sixteen(p[0]), eight_of_sixteen(p[1]), eight_of_sixteen(p[2]))).collect()
        }
        DynamicImage::ImageRgba16(c) => {
            c.pixels().map(|p| grey_of_rgb(eight_of_sixteen(p[0]), eight_of_sixteen(p[1]), eight_of_sixteen(p[2]))).collect()
        }
        other => return Err(format!("pixels of type {:?} are not read (only 8- and 16-bit images)", other.color())),
    };
    GrayImage::from_raw(w, h, data).ok_or_else(|| "the decoded image does not match its size".into())
}

/// Decodes an image file's bytes (the format told by their content) into
/// 8-bit grey. A JPEG that ends before its end-of-image marker is refused
/// ([`jpeg_truncation`]) rather than decoded with its missing part made up.
///
/// # Errors
/// Why the bytes are not an image read here (the decoder's message).
pub fn decode_grey(bytes: &[u8]) -> std::result::Result<GrayImage, String> {
    if let Some(reason) = jpeg_truncation(bytes) {
        return Err(reason);
    }
    let reader = ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(|e| e.to_string())?;
    if reader.format().is_none() {
        return Err(format!("not an image read here (it reads {})", super::IMAGE_FORMATS));
    }
    to_grey(reader.decode().map_err(|e| e.to_string())?)
}

/// Reads the image file at `path` as 8-bit grey ([`decode_grey`]).
///
/// # Errors
/// When the file cannot be read or decoded: the message names the file.
pub fn read_grey(path: &Path) -> Result<GrayImage> {
    let bytes = crate::files::read_bytes(path, crate::files::MAX_IMAGE_BYTES, "image")?;
    decode_grey(&bytes).map_err(|reason| Error::Source { input: path.to_string_lossy().into_owned(), reason })
}

/// Why a JPEG file is cut short, if it is one and is: no end-of-image
/// marker (`FF D9`) after its last start-of-scan (`FF DA`). Inside the
/// entropy-coded data every `FF` is followed by `00` or a restart marker,
/// so the marker cannot appear there by chance; a thumbnail's markers come
/// before the main image's scans. `None` for a complete JPEG or another format.
pub fn jpeg_truncation(bytes: &[u8]) -> Option<String> {
    if !bytes.starts_with(&[0xFF, 0xD8]) {
        return None;
    }
    let find_last = |marker: u8| bytes.windows(2).rposition(|w| w == [0xFF, marker]);
    match (find_last(0xDA), find_last(0xD9)) {
        (None, _) => Some(format!("a JPEG of {} bytes without image data (no start of scan): cut short?", bytes.len())),
        (Some(sos), Some(eoi)) if eoi > sos => None,
        _ => Some(format!("a JPEG cut short: {} bytes and no end-of-image marker after its image data", bytes.len())),
    }
}

/// Encodes 8-bit pixels as a baseline JPEG at `quality` (1-100, libjpeg's
/// scale of the standard quantisation tables). `channels` is 1 (grey) or 3
/// (RGB, in that order); `pixels` holds `width * height * channels` bytes.
///
/// # Errors
/// When the sizes do not match, or the image is empty or larger than a JPEG
/// holds (65535 pixels a side).
pub fn encode_jpeg(pixels: &[u8], width: u32, height: u32, channels: u8, quality: u8) -> Result<Vec<u8>> {
    let color = match channels {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        n => return Err(Error::InvalidParameter(format!("a JPEG is encoded from 1 or 3 channels, not {n}"))),
    };
    if pixels.len() as u64 != u64::from(width) * u64::from(height) * u64::from(channels) {
        return Err(Error::InvalidParameter(format!("{} bytes are not a {width}x{height} image of {channels} channels", pixels.len())));
    }
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode(pixels, width, height, color)
        .map_err(|e| Error::InvalidParameter(format!("JPEG encoding of a {width}x{height} image: {e}")))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, Rgb, Rgba};

    /// OpenCV's `BGR2GRAY` in floating point, for the fixed-point version to match.
    fn reference_grey(r: u8, g: u8, b: u8) -> f64 {
        0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b)
    }

    #[test]
    fn colour_becomes_grey_with_opencvs_weights() {
        for (r, g, b) in [(0, 0, 0), (255, 255, 255), (255, 0, 0), (0, 255, 0), (0, 0, 255), (12, 200, 77), (128, 128, 128)] {
            let y = grey_of_rgb(r, g, b);
            assert!((f64::from(y) - reference_grey(r, g, b)).abs() <= 0.5 + 1e-3, "{r} {g} {b} -> {y}");
        }
        // Grey stays grey: the weights sum to 2^15.
        assert!((0..=255u8).all(|v| grey_of_rgb(v, v, v) == v));
    }

    #[test]
    fn pixels_become_grey_alike_on_every_path() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // Not a multiple of the vector width, so the loop's tail runs too.
        let raw: Vec<u8> = (0..4 * 1001).map(|_| rng.gen()).collect();
        let one_by_one = |n: usize| raw.chunks_exact(n).map(|p| grey_of_rgb(p[0], p[1], p[2])).collect::<Vec<u8>>();
        assert_eq!(grey_of_pixels::<3>(&raw[..3 * 1001]), one_by_one(3)[..1001]);
        assert_eq!(grey_of_pixels::<4>(&raw), one_by_one(4));
        assert_eq!(grey_of_pixels_plain::<3>(&raw[..3 * 1001]), one_by_one(3)[..1001]);
        assert_eq!(grey_of_pixels_plain::<4>(&raw), one_by_one(4));
        assert!(grey_of_pixels::<3>(&[]).is_empty());
    }

    #[test]
    fn sixteen_bits_scale_to_eight_as_opencv_rounds() {
        for v in [0u16, 128, 129, 257, 385, 386, 65535, 65407, 65406] {
            assert_eq!(eight_of_sixteen(v), (f64::from(v) / 257.0).round() as u8, "{v}");
        }
    }

    #[test]
    fn every_layout_reads_as_grey() {
        let rgb = ImageBuffer::from_pixel(3, 2, Rgb([200u8, 100, 50]));
        let want = grey_of_rgb(200, 100, 50);
        let grey = to_grey(DynamicImage::ImageRgb8(rgb)).unwrap();
        assert_eq!(grey.dimensions(), (3, 2));
        assert!(grey.pixels().all(|p| p[0] == want));
        let rgba = ImageBuffer::from_pixel(2, 2, Rgba([200u8, 100, 50, 0]));
        assert!(to_grey(DynamicImage::ImageRgba8(rgba)).unwrap().pixels().all(|p| p[0] == want));
        let deep = ImageBuffer::from_pixel(2, 2, Luma([40_000u16]));
        assert!(to_grey(DynamicImage::ImageLuma16(deep)).unwrap().pixels().all(|p| p[0] == eight_of_sixteen(40_000)));
        let float = DynamicImage::ImageRgb32F(ImageBuffer::new(2, 2));
        assert!(to_grey(float).unwrap_err().contains("8- and 16-bit"));
    }

    #[test]
    fn bytes_that_are_no_image_say_so() {
        let e = decode_grey(b"hello, not an image").unwrap_err();
        assert!(e.contains("not an image"), "{e}");
        let mut jpeg = encode_jpeg(&[128; 64 * 48], 64, 48, 1, 90).unwrap();
        assert!(decode_grey(&jpeg).is_ok());
        jpeg.truncate(jpeg.len() / 2);
        assert!(decode_grey(&jpeg).unwrap_err().contains("cut short"));
    }

    #[test]
    fn jpeg_encoding_checks_its_buffer_and_round_trips() {
        let pixels: Vec<u8> = (0..64 * 48).map(|i| ((i % 64) * 4) as u8).collect();
        let jpeg = encode_jpeg(&pixels, 64, 48, 1, 95).unwrap();
        assert!(jpeg.starts_with(&[0xFF, 0xD8]) && jpeg.ends_with(&[0xFF, 0xD9]));
        let back = decode_grey(&jpeg).unwrap();
        let worst = back.as_raw().iter().zip(&pixels).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
        assert!(worst <= 8, "quality 95 is off by {worst}");
        assert!(encode_jpeg(&pixels, 64, 47, 1, 95).is_err());
        assert!(encode_jpeg(&pixels, 64, 16, 4, 95).is_err());
    }
}
