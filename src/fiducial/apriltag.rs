//! The native AprilTag 3 detector (Debian's libapriltag-dev) through the C
//! shim in `csrc/`, and AprilTag's own tag images: the reference for the tag
//! and its frame (`docs/design.md`, "The tag and its frame").

use super::{Corners, Detection, Detector, DetectorEntry};
use crate::error::{Error, Result};
use crate::response::Response;
use std::ffi::c_int;
use std::str::FromStr;

#[repr(C)]
#[derive(Clone, Copy, Default)]
struct CwDetection {
    id: i32,
    hamming: i32,
    decision_margin: f32,
    center: [f64; 2],
    corners: [[f64; 2]; 4],
}

#[repr(C)]
struct CwDetector {
    _private: [u8; 0],
}

extern "C" {
    fn cw_apriltag_create(
        nthreads: c_int,
        quad_decimate: f32,
        quad_sigma: f32,
        refine_edges: c_int,
        decode_sharpening: f64,
        max_hamming: c_int,
    ) -> *mut CwDetector;
    fn cw_apriltag_destroy(d: *mut CwDetector);
    fn cw_apriltag_detect(
        d: *mut CwDetector,
        buf: *const u8,
        width: c_int,
        height: c_int,
        stride: c_int,
        min_white_black_diff: c_int,
        out: *mut CwDetection,
        max: c_int,
    ) -> c_int;
    fn cw_tag36h11_count() -> c_int;
    fn cw_tag36h11_image(id: c_int, out: *mut u8, max: c_int) -> c_int;
    fn cw_estimate_tag_pose(
        corners: *const [f64; 2],
        h: *const f64,
        tagsize: f64,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        r: *mut f64,
        t: *mut f64,
    ) -> f64;
}

/// libapriltag's `estimate_tag_pose` on AprilTag's corners `p` (undistorted
/// pixels) with their homography `h` (row-major) from tag coordinates:
/// writes AprilTag's rotation (row-major) and translation, returns the
/// object-space error (negative when it found none).
pub(super) fn estimate_tag_pose(p: &[[f64; 2]; 4], h: &[f64; 9], tag_size: f64, k: [f64; 4], r: &mut [f64; 9], t: &mut [f64; 3]) -> f64 {
    // SAFETY: the shim reads 4 x 2 and 9 doubles and writes 9 and 3, all
    // of which the arrays hold; it keeps no pointer.
    unsafe { cw_estimate_tag_pose(p.as_ptr(), h.as_ptr(), tag_size, k[0], k[1], k[2], k[3], r.as_mut_ptr(), t.as_mut_ptr()) }
}

/// The native detector: owns the C detector and a result buffer.
pub(super) struct Native {
    ptr: *mut CwDetector,
    buffer: Vec<CwDetection>,
    min_contrast: MinContrast,
    /// Refine the corners after the decode ([`super::refine`]).
    refine_after: bool,
    /// The camera's response, which the refinement undoes.
    response: Response,
}

// The C detector is used from one thread at a time (behind &mut self); the
// family's decode table that detectors share is only read once built (the
// shim builds it under a lock).
unsafe impl Send for Native {}

impl Drop for Native {
    fn drop(&mut self) {
        // SAFETY: `ptr` came from cw_apriltag_create and is destroyed once.
        unsafe { cw_apriltag_destroy(self.ptr) }
    }
}

/// The back end's entry of [`super::DETECTORS`].
pub const DETECTOR: DetectorEntry = DetectorEntry {
    name: "apriltag",
    about: "native AprilTag 3, the default",
    apriltag_settings: true,
    make: |config| Ok(Box::new(Native::new(*config)?)),
};

impl Detector for Native {
    fn detect(&mut self, pixels: &[u8], width: u32, height: u32, min_contrast: MinContrast) -> Result<Vec<Detection>> {
        Native::detect(self, pixels, width, height, min_contrast)
    }

    fn min_contrast(&self) -> Option<MinContrast> {
        Some(Native::min_contrast(self))
    }
}

/// Most detections returned from one image.
const MAX_DETECTIONS: usize = 512;

/// AprilTag's own contrast floor (`min_white_black_diff`, grey levels).
pub const APRILTAG_MIN_CONTRAST: u8 = 5;

/// The fraction of a frame's range that `auto` puts the contrast floor at.
pub const AUTO_CONTRAST_FRACTION: f32 = 0.25;

/// The least black-to-white contrast the native detector looks for tags at
/// (AprilTag's `min_white_black_diff`): where a pixel's neighbourhood spans
/// less, it is left out of the quad search. AprilTag's floor of 5 grey
/// levels makes every faint texture edge (sand, carpet, concrete) a quad
/// candidate, and fitting quads to them is most of the time on a busy photo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MinContrast {
    /// A fixed floor in grey levels.
    Fixed(u8),
    /// This fraction of the frame's own range (its 1st to 99th percentile),
    /// and never under AprilTag's floor: a dim frame gets a lower floor.
    Relative(f32),
}

impl MinContrast {
    /// The floor for one 8-bit frame (`width` x `height`, no padding).
    pub fn floor(self, pixels: &[u8], width: u32, height: u32) -> u8 {
        match self {
            MinContrast::Fixed(v) => v,
            MinContrast::Relative(f) => {
                let (lo, hi) = grey_range(pixels, width as usize, height as usize);
                ((f * f32::from(hi.saturating_sub(lo))).round() as u8).max(APRILTAG_MIN_CONTRAST)
            }
        }
    }
}

impl FromStr for MinContrast {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        if s == "auto" {
            return Ok(MinContrast::Relative(AUTO_CONTRAST_FRACTION));
        }
        match s.parse::<u8>() {
            Ok(v) if v >= 1 => Ok(MinContrast::Fixed(v)),
            _ => Err(Error::InvalidParameter(format!("minimum contrast {s:?} is neither auto nor a grey level from 1 to 255"))),
        }
    }
}

/// The 1st and 99th percentile of a frame's grey levels, from every 4th
/// pixel of every 4th row (a 640 x 480 frame: 19 200 pixels, a few µs).
fn grey_range(pixels: &[u8], width: usize, height: usize) -> (u8, u8) {
    let mut histogram = [0u32; 256];
    let mut n = 0u32;
    for row in pixels.chunks_exact(width.max(1)).take(height).step_by(4) {
        for &v in row.iter().step_by(4) {
            histogram[usize::from(v)] += 1;
            n += 1;
        }
    }
    let level = |fraction: f64| {
        let target = (fraction * f64::from(n)).ceil() as u32;
        let mut seen = 0;
        for (v, &count) in histogram.iter().enumerate() {
            seen += count;
            if seen >= target.max(1) {
                return v as u8;
            }
        }
        255
    };
    (level(0.01), level(0.99))
}

/// Parameters of the native AprilTag detector (AprilTag's names and meanings).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApriltagConfig {
    /// Worker threads.
    pub nthreads: usize,
    /// Quad detection on an image decimated by this factor (1 = full resolution).
    pub quad_decimate: f32,
    /// Gaussian blur before quad detection (pixels; 0 = none).
    pub quad_sigma: f32,
    /// Refine the corners on the image's edges: AprilTag's own
    /// `refine_edges`, before the decode.
    pub refine_edges: bool,
    /// With `refine_edges`: at full resolution (`quad_decimate` 1), decode
    /// without AprilTag's refinement and refine the corners afterwards
    /// (`fiducial::refine`: a fit that keeps every tag AprilTag decodes and
    /// is kept only where it fits the edges better). AprilTag's refinement
    /// reaches 3 px from each side whatever the tag's size, into the cells
    /// of a tag of 1.5 px cells, and loses it. On a decimated search
    /// AprilTag's refinement runs too (its quads come from the decimated
    /// image), then this one.
    pub refine_after_decode: bool,
    /// Sharpening of the decoded bits.
    pub decode_sharpening: f64,
    /// Contrast floor of the quad search.
    pub min_contrast: MinContrast,
    /// The camera's response: the corners' refinement after the decode
    /// finds the edges in the light the camera saw (sRGB by default, as
    /// photos are; the pipeline gives its camera's).
    pub response: Response,
}

impl Default for ApriltagConfig {
    /// The settings of AprilTag's reference detections of the peer photos
    /// (full resolution for small tags, no edge refinement; two threads),
    /// with the contrast floor at a quarter of each frame's range instead
    /// of AprilTag's 5 grey levels. On those photos this finds the same 47
    /// tags at the same corners as AprilTag's floor, 1.7x faster; a
    /// tag with under a quarter of the frame's contrast (deep shadow in a
    /// sunny scene) needs `MinContrast::Fixed(5)`. On the simulator's frames
    /// the corner refinement brings the corners from a median of 0.13 px to
    /// 0.03 px of the truth, so `detect` and the reading pipeline turn it on
    /// (see `PipelineConfig`).
    fn default() -> Self {
        ApriltagConfig {
            nthreads: 2,
            quad_decimate: 1.0,
            quad_sigma: 0.0,
            refine_edges: false,
            refine_after_decode: false,
            decode_sharpening: 0.25,
            min_contrast: MinContrast::Relative(AUTO_CONTRAST_FRACTION),
            response: Response::Srgb,
        }
    }
}

/// AprilTag's corners to ours: (0,0) moves from the top-left pixel's outer
/// corner to its centre, and the order from AprilTag's (the printed
/// bottom-left first, then bottom-right, top-right, top-left) to ours (the
/// printed top-left first, then top-right, bottom-right, bottom-left).
fn from_apriltag(d: &CwDetection) -> Detection {
    let p = |k: usize| [d.corners[k][0] - 0.5, d.corners[k][1] - 0.5];
    Detection { id: d.id, corners: Corners(APRILTAG_ORDER.map(p)), hamming: d.hamming, margin: f64::from(d.decision_margin) }
}

/// Index into AprilTag's corners of our corners 0..4. AprilTag documents
/// its order (`lb-rb-rt-lt` in its Python binding; AprilRobotics/apriltag
/// issue 21), and the tests check it on AprilTag's own tag images.
const APRILTAG_ORDER: [usize; 4] = [3, 2, 1, 0];

/// Side in pixels of AprilTag's own image of a tag36h11 tag: the 8 x 8 tag
/// (black border and 6 x 6 data cells) inside a white ring of one cell.
pub const TAG_IMAGE_SIDE: u32 = 10;

/// The number of tags in AprilTag's tag36h11 family (ids `0..count`).
pub fn tag36h11_count() -> u32 {
    // SAFETY: no arguments; the shim creates and frees its own family.
    let n = unsafe { cw_tag36h11_count() };
    u32::try_from(n).unwrap_or(0)
}

/// AprilTag's own image of tag36h11 `id` (libapriltag's `apriltag_to_image`,
/// the same as the AprilRobotics/apriltag-imgs PNGs people print):
/// [`TAG_IMAGE_SIDE`] pixels a side, row 0 at the top as printed, 0 black,
/// 255 white, the white ring included.
///
/// # Errors
/// When `id` is not in the family.
pub fn tag_image(id: i32) -> Result<image::GrayImage> {
    let side = TAG_IMAGE_SIDE as usize;
    let mut pixels = vec![0u8; side * side];
    // SAFETY: `pixels` holds `max` bytes; the shim writes at most that many.
    let n = unsafe { cw_tag36h11_image(id, pixels.as_mut_ptr(), pixels.len() as c_int) };
    if n != TAG_IMAGE_SIDE as c_int {
        return Err(Error::InvalidParameter(format!("tag id {id} is not in tag36h11 (ids 0 to {})", tag36h11_count().saturating_sub(1))));
    }
    image::GrayImage::from_raw(TAG_IMAGE_SIDE, TAG_IMAGE_SIDE, pixels)
        .ok_or_else(|| Error::Internal("tag image buffer size mismatch".into()))
}

/// The tag's 8 x 8 bitmap (black border, 6 x 6 data; 0 black, 255 white),
/// row 0 at the top as printed: [`tag_image`] without its white ring.
///
/// # Errors
/// When `id` is not in the family.
pub fn tag_bitmap(id: i32) -> Result<Vec<u8>> {
    let image = tag_image(id)?;
    Ok((1..9).flat_map(|y| (1..9).map(move |x| (x, y))).map(|(x, y)| image.get_pixel(x, y)[0]).collect())
}

impl Native {
    /// A native detector with `config`.
    pub(super) fn new(config: ApriltagConfig) -> Result<Self> {
        let c = config;
        // AprilTag's refinement where its quads come from a decimated image
        // (it decodes them after refining) or where it is asked for alone,
        // and ours on the corners decoded.
        let refine_after = c.refine_edges && c.refine_after_decode;
        // SAFETY: plain values in; a null pointer is checked below.
        let ptr = unsafe {
            cw_apriltag_create(
                c.nthreads.clamp(1, 64) as c_int,
                c.quad_decimate,
                c.quad_sigma,
                c_int::from(c.refine_edges && (!refine_after || c.quad_decimate > 1.0)),
                c.decode_sharpening,
                2,
            )
        };
        if ptr.is_null() {
            return Err(Error::Detector("AprilTag could not create its detector".into()));
        }
        Ok(Native {
            ptr,
            buffer: vec![CwDetection::default(); MAX_DETECTIONS],
            min_contrast: c.min_contrast,
            refine_after,
            response: c.response,
        })
    }

    /// The configured contrast floor.
    pub(super) fn min_contrast(&self) -> MinContrast {
        self.min_contrast
    }

    /// Tags in an 8-bit image of `width x height` (checked by the caller).
    pub(super) fn detect(&mut self, pixels: &[u8], width: u32, height: u32, min_contrast: MinContrast) -> Result<Vec<Detection>> {
        let floor = c_int::from(min_contrast.floor(pixels, width, height));
        // SAFETY: the buffer holds width*height bytes with stride = width;
        // `out` has MAX_DETECTIONS slots and the shim writes at most that many.
        let n = unsafe {
            cw_apriltag_detect(
                self.ptr,
                pixels.as_ptr(),
                width as c_int,
                height as c_int,
                width as c_int,
                floor,
                self.buffer.as_mut_ptr(),
                MAX_DETECTIONS as c_int,
            )
        };
        if n == -2 {
            return Err(Error::Resources(
                "libapriltag could not start its worker threads: the system is out of memory or threads (a ulimit -v or -u?)".into(),
            ));
        }
        if n < 0 {
            return Err(Error::Detector("AprilTag detection failed".into()));
        }
        let (w, h) = (width as usize, height as usize);
        Ok(self.buffer[..(n as usize).min(MAX_DETECTIONS)]
            .iter()
            .map(|d| {
                let mut found = from_apriltag(d);
                if self.refine_after {
                    if let Some(refined) = super::refine::refine_corners(pixels, w, h, &found.corners, self.response) {
                        found.corners = refined;
                    }
                }
                found
            })
            .collect())
    }
}
