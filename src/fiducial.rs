//! AprilTag 36h11 detection and tag pose: the first stage of the reading
//! pipeline. Two detectors, selectable (`--detector`):
//!
//! - `apriltag` (default): the native AprilTag 3 library (Debian's
//!   libapriltag-dev) through a small C shim; the reference detector;
//! - `aruco`: OpenCV 4.6's aruco module with `DICT_APRILTAG_36h11`, default
//!   parameters (the baseline).
//!
//! Corners come out in one convention whatever the detector
//! (`docs/design.md`): pixel (0,0) is the centre of the top-left pixel, and
//! the order is the tag's top-left, top-right, bottom-right, bottom-left as
//! printed, "as printed" meaning AprilTag's own tag images ([`tag_image`]). The pose
//! is `solvePnPGeneric` with `SOLVEPNP_IPPE_SQUARE` (not 4.6's
//! estimatePoseSingleMarkers, which passes the flag into the wrong argument);
//! both solutions are kept and the one with the smaller reprojection error
//! wins; the pose is flagged ambiguous when the other is nearly as good.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::geometry::CameraFromTag;
use opencv::core::{Mat, Point2f, Point3d, Vector};
use opencv::prelude::*;
use std::ffi::c_int;
use std::str::FromStr;

/// Ratio of the two IPPE solutions' reprojection errors above which the pose
/// is flagged ambiguous (the planar pose flip a small or frontal tag allows).
pub const AMBIGUITY_RATIO: f64 = 0.6;

/// Which detector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectorKind {
    /// Native AprilTag 3.
    Apriltag,
    /// OpenCV aruco, default parameters.
    Aruco,
}

impl FromStr for DetectorKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "apriltag" => Ok(DetectorKind::Apriltag),
            "aruco" => Ok(DetectorKind::Aruco),
            _ => Err(Error::InvalidParameter(format!("unknown detector {s:?} (apriltag or aruco)"))),
        }
    }
}

/// One detected tag.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Tag id.
    pub id: i32,
    /// Corners (pixels; the printed top-left, top-right, bottom-right, bottom-left).
    pub corners: [[f64; 2]; 4],
    /// Bits corrected (AprilTag; 0 for aruco).
    pub hamming: i32,
    /// AprilTag's decision margin (0 for aruco).
    pub margin: f64,
}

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
    fn cw_apriltag_create(nthreads: c_int, quad_decimate: f32, quad_sigma: f32, refine_edges: c_int, decode_sharpening: f64, max_hamming: c_int) -> *mut CwDetector;
    fn cw_apriltag_destroy(d: *mut CwDetector);
    fn cw_apriltag_detect(d: *mut CwDetector, buf: *const u8, width: c_int, height: c_int, stride: c_int, min_white_black_diff: c_int, out: *mut CwDetection, max: c_int) -> c_int;
    fn cw_tag36h11_count() -> c_int;
    fn cw_tag36h11_image(id: c_int, out: *mut u8, max: c_int) -> c_int;
}

/// The native detector: owns the C detector and a result buffer.
struct Native {
    ptr: *mut CwDetector,
    buffer: Vec<CwDetection>,
    min_contrast: MinContrast,
}

// The C detector is used from one thread at a time (behind &mut self).
unsafe impl Send for Native {}

impl Drop for Native {
    fn drop(&mut self) {
        // SAFETY: `ptr` came from cw_apriltag_create and is destroyed once.
        unsafe { cw_apriltag_destroy(self.ptr) }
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
    /// Snap quad edges to strong gradients.
    pub refine_edges: bool,
    /// Sharpening of the decoded bits.
    pub decode_sharpening: f64,
    /// Contrast floor of the quad search.
    pub min_contrast: MinContrast,
}

impl Default for ApriltagConfig {
    /// The settings of AprilTag's reference detections of the peer photos
    /// (full resolution for small tags, no edge refinement; two threads),
    /// with the contrast floor at a quarter of each frame's range instead
    /// of AprilTag's 5 grey levels. On those photos this finds the same 47
    /// tags at the same corners as AprilTag's floor, 1.7x faster; a
    /// tag with under a quarter of the frame's contrast (deep shadow in a
    /// sunny scene) needs `MinContrast::Fixed(5)`. On the simulator's frames
    /// edge refinement brings the corners from about 0.25 px to under 0.1 px
    /// of the truth, so the reading pipeline turns it on (see
    /// `PipelineConfig`).
    fn default() -> Self {
        ApriltagConfig { nthreads: 2, quad_decimate: 1.0, quad_sigma: 0.0, refine_edges: false, decode_sharpening: 0.25, min_contrast: MinContrast::Relative(AUTO_CONTRAST_FRACTION) }
    }
}

/// A tag detector, configured once and reused frame after frame.
pub struct TagDetector {
    kind: DetectorKind,
    native: Option<Native>,
    aruco: Option<(opencv::core::Ptr<opencv::aruco::Dictionary>, opencv::core::Ptr<opencv::aruco::DetectorParameters>)>,
}

impl TagDetector {
    /// A detector of `kind` (the native one with [`ApriltagConfig::default`]).
    ///
    /// # Errors
    /// When the underlying library cannot create its detector.
    pub fn new(kind: DetectorKind) -> Result<Self> {
        Self::with_config(kind, ApriltagConfig::default())
    }

    /// A detector of `kind`; `config` applies to the native one.
    ///
    /// # Errors
    /// When the underlying library cannot create its detector.
    pub fn with_config(kind: DetectorKind, config: ApriltagConfig) -> Result<Self> {
        match kind {
            DetectorKind::Apriltag => {
                let c = config;
                // SAFETY: plain values in; a null pointer is checked below.
                let ptr = unsafe {
                    cw_apriltag_create(c.nthreads.clamp(1, 64) as c_int, c.quad_decimate, c.quad_sigma, c_int::from(c.refine_edges), c.decode_sharpening, 2)
                };
                if ptr.is_null() {
                    return Err(Error::InvalidParameter("AprilTag could not create its detector".into()));
                }
                Ok(TagDetector { kind, native: Some(Native { ptr, buffer: vec![CwDetection::default(); MAX_DETECTIONS], min_contrast: c.min_contrast }), aruco: None })
            }
            DetectorKind::Aruco => {
                let dict = opencv::aruco::get_predefined_dictionary(opencv::aruco::PREDEFINED_DICTIONARY_NAME::DICT_APRILTAG_36h11)?;
                // Default parameters, as the baseline measured in the README.
                let params = opencv::aruco::DetectorParameters::create()?;
                Ok(TagDetector { kind, native: None, aruco: Some((dict, params)) })
            }
        }
    }

    /// The detector's kind.
    pub fn kind(&self) -> DetectorKind {
        self.kind
    }

    /// Detects tags in an 8-bit grey image of `width x height` (row major,
    /// no padding), in a fixed order: by id, then by the first corner from
    /// top to bottom and left to right (the detectors' own order depends
    /// on their segmentation).
    ///
    /// # Errors
    /// When the buffer does not match the size, or the detector fails.
    pub fn detect(&mut self, pixels: &[u8], width: u32, height: u32) -> Result<Vec<Detection>> {
        let min_contrast = self.native.as_ref().map_or(MinContrast::Fixed(APRILTAG_MIN_CONTRAST), |n| n.min_contrast);
        self.detect_with_min_contrast(pixels, width, height, min_contrast)
    }

    /// [`TagDetector::detect`] with this contrast floor instead of the
    /// configured one (the native detector; aruco has none).
    ///
    /// # Errors
    /// When the buffer does not match the size, or the detector fails.
    pub fn detect_with_min_contrast(&mut self, pixels: &[u8], width: u32, height: u32, min_contrast: MinContrast) -> Result<Vec<Detection>> {
        let mut found = self.detect_unordered(pixels, width, height, min_contrast)?;
        found.sort_by(|a, b| a.id.cmp(&b.id).then(a.corners[0][1].total_cmp(&b.corners[0][1])).then(a.corners[0][0].total_cmp(&b.corners[0][0])));
        Ok(found)
    }

    fn detect_unordered(&mut self, pixels: &[u8], width: u32, height: u32, min_contrast: MinContrast) -> Result<Vec<Detection>> {
        if pixels.len() != width as usize * height as usize || width == 0 || height == 0 {
            return Err(Error::InvalidParameter(format!("image buffer of {} bytes is not {width}x{height}", pixels.len())));
        }
        if let Some(native) = self.native.as_mut() {
            // SAFETY: the buffer holds width*height bytes with stride = width;
            // `out` has MAX_DETECTIONS slots and the shim writes at most that many.
            let floor = c_int::from(min_contrast.floor(pixels, width, height));
            let n = unsafe {
                cw_apriltag_detect(native.ptr, pixels.as_ptr(), width as c_int, height as c_int, width as c_int, floor, native.buffer.as_mut_ptr(), MAX_DETECTIONS as c_int)
            };
            if n < 0 {
                return Err(Error::InvalidParameter("AprilTag detection failed".into()));
            }
            return Ok(native.buffer[..(n as usize).min(MAX_DETECTIONS)].iter().map(from_apriltag).collect());
        }
        let Some((dict, params)) = &self.aruco else { return Ok(Vec::new()) };
        let img = Mat::new_rows_cols_with_data(height as i32, width as i32, pixels)?;
        let mut corners: Vector<Vector<Point2f>> = Vector::new();
        let mut ids: Vector<i32> = Vector::new();
        let mut rejected: Vector<Vector<Point2f>> = Vector::new();
        opencv::aruco::detect_markers(&img, dict, &mut corners, &mut ids, params, &mut rejected)?;
        Ok(ids
            .iter()
            .zip(corners.iter())
            .map(|(id, c)| {
                let mut theirs = [[0.0; 2]; 4];
                for (k, p) in c.iter().take(4).enumerate() {
                    theirs[k] = [f64::from(p.x), f64::from(p.y)];
                }
                Detection { id, corners: ARUCO_ORDER.map(|k| theirs[k]), hamming: 0, margin: 0.0 }
            })
            .collect())
    }
}

/// AprilTag's corners to ours: (0,0) moves from the top-left pixel's outer
/// corner to its centre, and the order from AprilTag's (the printed
/// bottom-left first, then bottom-right, top-right, top-left) to ours (the
/// printed top-left first, then top-right, bottom-right, bottom-left).
fn from_apriltag(d: &CwDetection) -> Detection {
    let p = |k: usize| [d.corners[k][0] - 0.5, d.corners[k][1] - 0.5];
    Detection { id: d.id, corners: APRILTAG_ORDER.map(p), hamming: d.hamming, margin: f64::from(d.decision_margin) }
}

/// Index into AprilTag's corners of our corners 0..4. AprilTag documents
/// its order (`lb-rb-rt-lt` in its Python binding; AprilRobotics/apriltag
/// issue 21), and the tests check it on AprilTag's own tag images.
const APRILTAG_ORDER: [usize; 4] = [3, 2, 1, 0];

/// Index into aruco's corners of our corners 0..4. OpenCV 4.6's
/// `DICT_APRILTAG_36h11` holds every tag turned by 180 degrees against
/// AprilTag's own images, so aruco's first corner is the printed
/// bottom-right of a real tag: ours are two places on.
const ARUCO_ORDER: [usize; 4] = [2, 3, 0, 1];

/// A tag pose with its quality.
#[derive(Clone, Copy, Debug)]
pub struct TagPose {
    /// The pose.
    pub pose: CameraFromTag,
    /// RMS reprojection error of the corners (pixels).
    pub reprojection_error_px: f64,
    /// Whether the other IPPE solution is nearly as good.
    pub ambiguous: bool,
}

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
    image::GrayImage::from_raw(TAG_IMAGE_SIDE, TAG_IMAGE_SIDE, pixels).ok_or_else(|| Error::InvalidParameter("tag image buffer size mismatch".into()))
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

/// The outer corners of a tag of edge `tag_size` (tag frame, metres), in
/// order of the printed tag: top-left, top-right, bottom-right, bottom-left.
pub fn tag_corner_points(tag_size: f64) -> [nalgebra::Point3<f64>; 4] {
    let h = tag_size / 2.0;
    [(-h, h), (h, h), (h, -h), (-h, -h)].map(|(x, y)| nalgebra::Point3::new(x, y, 0.0))
}

/// The points of a tag (tag frame, metres) where four of its 8 x 8 cells
/// meet as a checkerboard cross (two black cells on one diagonal, two
/// white on the other): corners the image pins down as sharply as the
/// tag's outer corners, and many more of them.
pub fn tag_junctions(bitmap: &[u8], tag_size: f64) -> Vec<[f64; 3]> {
    let cell = |r: usize, c: usize| bitmap[r * 8 + c] > 127;
    let mut out = Vec::new();
    for j in 1..8 {
        for i in 1..8 {
            let (tl, tr, bl, br) = (cell(j - 1, i - 1), cell(j - 1, i), cell(j, i - 1), cell(j, i));
            // Only crosses: an L corner (one or three white cells) moves
            // inward under blur, and with L corners the reading got worse.
            if tl == br && tr == bl && tl != tr {
                out.push([-tag_size / 2.0 + i as f64 * tag_size / 8.0, tag_size / 2.0 - j as f64 * tag_size / 8.0, 0.0]);
            }
        }
    }
    out
}

/// Largest RMS residual (pixels) of the points under a refined pose for
/// [`refine_pose`] to keep it.
pub const REFINE_MAX_RESIDUAL_PX: f64 = 0.2;

/// Least cell size (pixels) at which [`refine_pose`] looks for junctions.
pub const REFINE_MIN_CELL_PX: f64 = 4.0;

/// Refines `initial` (from the four corners) with the tag's cross
/// junctions ([`tag_junctions`]): each is found near where the pose puts it
/// (`cornerSubPix`), and the pose is re-solved (Levenberg-Marquardt) over
/// the corners and the junctions found. Four corners leave a small tag's
/// tilt loose (0.1 px of corner error can tilt a 50-pixel tag by 5
/// degrees); a dozen more points spread over the tag hold it. Returns
/// `initial` unchanged when the tag is too small in the image or too few
/// junctions are found.
///
/// # Errors
/// When an OpenCV call fails.
pub fn refine_pose(camera: &Camera, image: &image::GrayImage, junctions: &[[f64; 3]], corners: &[[f64; 2]; 4], tag_size: f64, initial: &TagPose) -> Result<TagPose> {
    let edge = (0..4).map(|i| (corners[i][0] - corners[(i + 1) % 4][0]).hypot(corners[i][1] - corners[(i + 1) % 4][1])).fold(f64::INFINITY, f64::min);
    let cell_px = edge / 8.0;
    if cell_px < REFINE_MIN_CELL_PX || junctions.len() < 4 {
        return Ok(*initial);
    }
    let (w, h) = (f64::from(image.width()), f64::from(image.height()));
    let predicted: Vec<_> = junctions.iter().filter_map(|p| camera.project(&initial.pose.apply(&nalgebra::Point3::new(p[0], p[1], p[2])).coords).map(|q| (*p, q))).collect();
    let margin = cell_px;
    let inside: Vec<_> = predicted.into_iter().filter(|(_, q)| q.x > margin && q.y > margin && q.x < w - margin && q.y < h - margin).collect();
    if inside.len() < 4 {
        return Ok(*initial);
    }
    let mat = Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.as_raw())?;
    let mut found: Vector<opencv::core::Point2f> = inside.iter().map(|(_, q)| opencv::core::Point2f::new(q.x as f32, q.y as f32)).collect();
    let win = (cell_px * 0.35).floor().max(2.0) as i32;
    let criteria = opencv::core::TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 12, 1e-2)?;
    opencv::imgproc::corner_sub_pix(&mat, &mut found, opencv::core::Size::new(win, win), opencv::core::Size::new(-1, -1), criteria)?;
    let frame = SolverFrame::for_corners(corners);
    let mut points: Vec<[f64; 3]> = tag_corner_points(tag_size).iter().map(|p| [p.x, p.y, p.z]).collect();
    let mut pixels: Vec<opencv::core::Point2d> = corners.iter().map(|c| opencv::core::Point2d::new(c[0], c[1])).collect();
    for ((p, q), f) in inside.iter().zip(found.iter()) {
        // A junction that wandered off was not one (blur, occlusion).
        if (f64::from(f.x) - q.x).hypot(f64::from(f.y) - q.y) < 0.3 * cell_px {
            points.push(*p);
            pixels.push(opencv::core::Point2d::new(f64::from(f.x), f64::from(f.y)));
        }
    }
    if points.len() < 6 {
        return Ok(*initial);
    }
    let (r, t) = frame.vectors(&initial.pose);
    // 3 x 1 columns: OpenCV 4.6's solvePnPRefineLM reads and writes them by
    // row and, given 1 x 3 rows, silently leaves them as they were.
    let mut rvec = Mat::from_slice(&r)?.reshape(1, 3)?.try_clone()?;
    let mut tvec = Mat::from_slice(&t)?.reshape(1, 3)?.try_clone()?;
    let object: Vector<Point3d> = points.iter().map(|p| frame.point(p)).collect();
    let pixels: Vector<opencv::core::Point2d> = pixels.into_iter().collect();
    let criteria = opencv::core::TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 4, 1e-8)?;
    opencv::calib3d::solve_pnp_refine_lm(&object, &pixels, &camera.k_mat()?, &camera.dist_mat()?, &mut rvec, &mut tvec, criteria)?;
    let v = |m: &Mat| -> Result<[f64; 3]> {
        let d = m.data_typed::<f64>()?;
        Ok([d[0], d[1], d[2]])
    };
    let pose = frame.tag_pose(v(&rvec)?, v(&tvec)?);
    // Every point's squared residual under the refined pose (the corners
    // first): junctions blurred or drowned in noise are found loosely, and
    // then four corners do better.
    let squared: Vec<f64> = points
        .iter()
        .zip(pixels.iter())
        .map(|(o, p)| camera.project(&pose.apply(&nalgebra::Point3::new(o[0], o[1], o[2])).coords).map_or(0.0, |q| (q.x - p.x).powi(2) + (q.y - p.y).powi(2)))
        .collect();
    let rms = |v: &[f64]| (v.iter().sum::<f64>() / v.len() as f64).sqrt();
    if rms(&squared) > REFINE_MAX_RESIDUAL_PX {
        return Ok(*initial);
    }
    // The corners' reprojection error, as reported for the initial pose.
    Ok(TagPose { pose, reprojection_error_px: rms(&squared[..4]), ambiguous: initial.ambiguous })
}

/// The frame a tag's pose is solved in: the tag frame turned so that the
/// camera sees the solver frame near rotation 0 (facing the camera, its x
/// within 45 degrees of the image's right). OpenCV 4.6's IPPE turns its
/// rotation into a vector by dividing by the sine of the angle, which fails
/// at exactly 180 degrees, and in the tag frame itself that is every tag
/// seen exactly face-on (its z points at the camera, against the camera's
/// z). A seen tag's rotation in the solver frame stays far from 180 degrees.
struct SolverFrame {
    /// Rotation from the tag frame to the solver frame.
    solver_from_tag: nalgebra::UnitQuaternion<f64>,
    /// For each of IPPE_SQUARE's corners, (-s/2, s/2), (s/2, s/2), (s/2, -s/2),
    /// (-s/2, -s/2) in the solver frame, the index of that corner in ours.
    order: [usize; 4],
}

impl SolverFrame {
    /// The solver frame for a tag with these corners (pixels, our order).
    fn for_corners(corners: &[[f64; 2]; 4]) -> Self {
        // The image direction of the tag's +x: the top and bottom edges, left to right.
        let dx = (corners[1][0] - corners[0][0]) + (corners[2][0] - corners[3][0]);
        let dy = (corners[1][1] - corners[0][1]) + (corners[2][1] - corners[3][1]);
        let quarter = ((dy.atan2(dx) / std::f64::consts::FRAC_PI_2).round() as i64).rem_euclid(4);
        // Face-on, the camera sees the tag at Rz(angle) Rx(180 degrees).
        let flip = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0));
        let solver_from_tag = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), quarter as f64 * std::f64::consts::FRAC_PI_2) * flip;
        let square = tag_corner_points(1.0);
        let order = square.map(|layout| (0..4).min_by(|&a, &b| ((solver_from_tag * square[a]) - layout).norm().total_cmp(&((solver_from_tag * square[b]) - layout).norm())).unwrap_or(0));
        SolverFrame { solver_from_tag, order }
    }

    /// A tag-frame point in the solver frame.
    fn point(&self, p: &[f64; 3]) -> Point3d {
        let q = self.solver_from_tag * nalgebra::Point3::new(p[0], p[1], p[2]);
        Point3d::new(q.x, q.y, q.z)
    }

    /// The tag's pose from the solver frame's rotation and translation vectors.
    fn tag_pose(&self, rvec: [f64; 3], tvec: [f64; 3]) -> CameraFromTag {
        let rot = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(rvec)) * self.solver_from_tag;
        CameraFromTag::from_isometry(nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(nalgebra::Vector3::from(tvec)), rot))
    }

    /// The solver frame's rotation and translation vectors of a tag pose.
    fn vectors(&self, pose: &CameraFromTag) -> ([f64; 3], [f64; 3]) {
        let iso = pose.isometry();
        let r = (iso.rotation * self.solver_from_tag.inverse()).scaled_axis();
        let t = iso.translation.vector;
        ([r.x, r.y, r.z], [t.x, t.y, t.z])
    }
}

/// Pose of a tag of edge `tag_size` (metres) from its corners.
///
/// # Errors
/// When OpenCV's solver fails or returns no solution.
pub fn tag_pose(camera: &Camera, corners: &[[f64; 2]; 4], tag_size: f64) -> Result<TagPose> {
    // IPPE_SQUARE's corner layout is the solver frame's.
    let frame = SolverFrame::for_corners(corners);
    let object: Vector<Point3d> = tag_corner_points(tag_size).iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let image: Vector<opencv::core::Point2d> = frame.order.iter().map(|&k| opencv::core::Point2d::new(corners[k][0], corners[k][1])).collect();
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let mut errors = Mat::default();
    let rvec = Mat::default();
    let tvec = Mat::default();
    let n = opencv::calib3d::solve_pnp_generic(
        &object,
        &image,
        &camera.k_mat()?,
        &camera.dist_mat()?,
        &mut rvecs,
        &mut tvecs,
        false,
        opencv::calib3d::SolvePnPMethod::SOLVEPNP_IPPE_SQUARE,
        &rvec,
        &tvec,
        &mut errors,
    )?;
    if n < 1 || rvecs.is_empty() {
        return Err(Error::InvalidParameter("solvePnP found no pose".into()));
    }
    let vec3 = |m: &Mat| -> Result<[f64; 3]> {
        let mut m64 = Mat::default();
        m.convert_to(&mut m64, opencv::core::CV_64F, 1.0, 0.0)?;
        let d = m64.data_typed::<f64>()?;
        if d.len() < 3 {
            return Err(Error::InvalidParameter("solvePnP returned a short vector".into()));
        }
        Ok([d[0], d[1], d[2]])
    };
    let mut solutions = Vec::new();
    for i in 0..(n as usize).min(rvecs.len()).min(tvecs.len()) {
        let (r, t) = (vec3(&rvecs.get(i)?)?, vec3(&tvecs.get(i)?)?);
        let e = errors.at::<f64>(i as i32).copied().unwrap_or(f64::INFINITY);
        let e = if r.iter().chain(&t).all(|v| v.is_finite()) && e.is_finite() { e } else { f64::INFINITY };
        solutions.push((r, t, e));
    }
    let errs: Vec<f64> = solutions.iter().map(|s| s.2).collect();
    let best = (0..errs.len()).min_by(|&a, &b| errs[a].total_cmp(&errs[b])).unwrap_or(0);
    if !errs.get(best).is_some_and(|e| e.is_finite()) {
        return Err(Error::InvalidParameter("solvePnP found no finite pose".into()));
    }
    let pose = frame.tag_pose(solutions[best].0, solutions[best].1);
    let other = errs.iter().enumerate().filter(|&(i, _)| i != best).map(|(_, &e)| e).fold(f64::INFINITY, f64::min);
    let ambiguous = other.is_finite() && errs[best] / other.max(1e-12) > AMBIGUITY_RATIO;
    Ok(TagPose { pose, reprojection_error_px: errs[best], ambiguous })
}
