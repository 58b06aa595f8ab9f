//! AprilTag 36h11 detection and tag pose: the first stage of the reading
//! pipeline. Two detector back ends ([`Detector`], listed in [`DETECTORS`]),
//! selectable (`--detector`):
//!
//! - `apriltag` (default): the native AprilTag 3 library through a small C
//!   shim ([`apriltag`]); the reference detector;
//! - `aruco`: OpenCV 4.6's aruco module with `DICT_APRILTAG_36h11`, default
//!   parameters ([`aruco`]; the baseline).
//!
//! Corners come out in one convention whatever the detector
//! (`docs/design.md`): pixel (0,0) is the centre of the top-left pixel, and
//! the order is the tag's top-left, top-right, bottom-right, bottom-left as
//! printed, "as printed" meaning AprilTag's own tag images ([`tag_image`]).
//! The pose: [`pose`]. Following tags from frame to frame: [`tracker`].

pub mod apriltag;
pub mod aruco;
pub mod corners;
pub mod estimator;
mod grid_pass;
pub mod occluder;
pub mod photometric;
pub mod pose;
mod refine;
pub mod tracker;

pub use apriltag::{
    tag36h11_count, tag_bitmap, tag_image, ApriltagConfig, MinContrast, APRILTAG_MIN_CONTRAST, AUTO_CONTRAST_FRACTION, TAG_IMAGE_SIDE,
};
pub use corners::Corners;
pub use estimator::{Floor, PoseEstimator, PoseMethod, DEFAULT_TILT_SIGMA_DEG, POSE_METHODS};
pub use photometric::{AlignOptions, Aligner, FloorPrior, PhotometricFit, TagTemplate};
pub use pose::{
    apriltag_tag_pose, refine_pose, reprojection_error, tag_corner_points, tag_junctions, tag_pose, tag_pose_solutions, TagPose,
    AMBIGUITY_RATIO, REFINE_MAX_RESIDUAL_PX, REFINE_MIN_CELL_PX,
};
pub use tracker::TagTracker;

use crate::error::{Error, Result};
use std::str::FromStr;

/// A tag detector back end: finds tag36h11 tags in an 8-bit grey image.
/// One file of this folder implements it and registers it in [`DETECTORS`].
pub trait Detector: Send {
    /// Tags in `pixels`, `width x height`, row major (size checked by
    /// [`TagDetector`]), with corners in docs/design.md's convention, in any
    /// order; `min_contrast` is the contrast floor asked for (a back end
    /// without one ignores it).
    ///
    /// # Errors
    /// When the back end fails on the image.
    fn detect(&mut self, pixels: &[u8], width: u32, height: u32, min_contrast: MinContrast) -> Result<Vec<Detection>>;

    /// The contrast floor it was made with, when it has one.
    fn min_contrast(&self) -> Option<MinContrast> {
        None
    }
}

/// A detector back end as `--detector` names it.
pub struct DetectorEntry {
    /// The name `--detector` takes.
    pub name: &'static str,
    /// What it is, for `--help`.
    pub about: &'static str,
    /// Whether it takes AprilTag's native settings ([`ApriltagConfig`]):
    /// the decimation, the blur and the contrast floor that the tracker's
    /// second looks change.
    pub apriltag_settings: bool,
    /// Makes one with `config` (a back end without AprilTag's settings ignores it).
    pub make: fn(&ApriltagConfig) -> Result<Box<dyn Detector>>,
}

/// Every detector back end, the default first.
pub const DETECTORS: [DetectorEntry; 2] = [apriltag::DETECTOR, aruco::DETECTOR];

/// Which detector: one of [`DETECTORS`], by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DetectorKind(&'static str);

impl DetectorKind {
    /// Native AprilTag 3 (the default).
    pub const APRILTAG: DetectorKind = DetectorKind(apriltag::DETECTOR.name);
    /// OpenCV aruco, default parameters (the baseline).
    pub const ARUCO: DetectorKind = DetectorKind(aruco::DETECTOR.name);

    /// Its entry.
    fn entry(self) -> &'static DetectorEntry {
        DETECTORS.iter().find(|e| e.name == self.0).unwrap_or(&DETECTORS[0])
    }

    /// The name `--detector` takes.
    pub fn name(self) -> &'static str {
        self.0
    }

    /// Whether it takes AprilTag's native settings ([`DetectorEntry::apriltag_settings`]).
    pub fn apriltag_settings(self) -> bool {
        self.entry().apriltag_settings
    }

    /// The `--detector` help: each back end and what it is.
    pub fn help() -> String {
        DETECTORS.iter().map(|e| format!("{} ({})", e.name, e.about)).collect::<Vec<_>>().join(", ")
    }
}

impl Default for DetectorKind {
    fn default() -> Self {
        DetectorKind::APRILTAG
    }
}

impl FromStr for DetectorKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        DETECTORS.iter().find(|e| e.name == s).map(|e| DetectorKind(e.name)).ok_or_else(|| Error::Unknown {
            what: "detector",
            given: s.into(),
            choices: DETECTORS.map(|e| e.name).join(", "),
        })
    }
}

impl std::fmt::Display for DetectorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

/// One detected tag.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Tag id.
    pub id: i32,
    /// Corners (pixels; the printed top-left, top-right, bottom-right, bottom-left).
    pub corners: Corners,
    /// Bits corrected (AprilTag; 0 for aruco); for a tag the tracker
    /// followed by its edges, the cells of 64 seen the other way.
    pub hamming: i32,
    /// AprilTag's decision margin (0 for aruco); for a tag followed by its
    /// edges, half its contrast (light). Compared only between detections of one source.
    pub margin: f64,
}

/// A tag detector, configured once and reused frame after frame.
pub struct TagDetector {
    kind: DetectorKind,
    backend: Box<dyn Detector>,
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
        Ok(TagDetector { kind, backend: (kind.entry().make)(&config)? })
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
    /// When the buffer does not match the size, the image is smaller than
    /// [`MIN_IMAGE_SIDE`], or the detector fails.
    pub fn detect(&mut self, pixels: &[u8], width: u32, height: u32) -> Result<Vec<Detection>> {
        let min_contrast = self.backend.min_contrast().unwrap_or(MinContrast::Fixed(APRILTAG_MIN_CONTRAST));
        self.detect_with_min_contrast(pixels, width, height, min_contrast)
    }

    /// [`TagDetector::detect`] with this contrast floor instead of the
    /// configured one (the native detector; aruco has none).
    ///
    /// # Errors
    /// When the buffer does not match the size, the image is smaller than
    /// [`MIN_IMAGE_SIDE`], or the detector fails.
    pub fn detect_with_min_contrast(
        &mut self,
        pixels: &[u8],
        width: u32,
        height: u32,
        min_contrast: MinContrast,
    ) -> Result<Vec<Detection>> {
        if pixels.len() != width as usize * height as usize {
            return Err(Error::Detector(format!("image buffer of {} bytes is not {width}x{height}", pixels.len())));
        }
        if width < MIN_IMAGE_SIDE || height < MIN_IMAGE_SIDE {
            // No tag fits, and libapriltag's quad search reads past very short images.
            return Err(Error::FrameSize {
                width,
                height,
                reason: format!("the tag detector needs at least {MIN_IMAGE_SIDE} x {MIN_IMAGE_SIDE} pixels"),
            });
        }
        let mut found = self.backend.detect(pixels, width, height, min_contrast)?;
        found.sort_by(|a, b| {
            a.id.cmp(&b.id).then(a.corners[0][1].total_cmp(&b.corners[0][1])).then(a.corners[0][0].total_cmp(&b.corners[0][0]))
        });
        Ok(found)
    }
}

/// Least image side the detectors look at (pixels): a tag36h11 tag of 10
/// cells (its white ring included) at 2 pixels a cell, the least AprilTag
/// decodes.
pub const MIN_IMAGE_SIDE: u32 = 20;
