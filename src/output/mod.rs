//! Readings in the JSON Lines schema of docs/design.md: one line per frame, also
//! for frames with no tag. The simulator writes its truth in the same schema
//! (each robot with `tag_corners_px` added), so two files compare line by line.

pub mod mcap;
pub mod ros;
pub mod unwrap;

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// What became of one wheel in one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WheelStatus {
    /// Decoded with a clear correlation margin.
    Ok,
    /// Decoded, but the margin says it may be wrong.
    LowConfidence,
    /// No angle: the tread is out of view or hidden.
    NotVisible,
}

/// One wheel's reading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WheelReading {
    /// Wheel name from the rig.
    pub name: String,
    /// Status.
    pub status: WheelStatus,
    /// Wheel angle in `[0, 2 pi)` radians (docs/design.md convention); absent when not visible.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_rad: Option<f64>,
    /// The same in degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_deg: Option<f64>,
    /// Confidence in `[0, 1]`.
    pub confidence: f64,
}

/// One robot in one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotReading {
    /// Robot name from the rig.
    pub name: String,
    /// Tag id.
    pub tag_id: i32,
    /// Pose: rotation vector of `CameraFromTag`.
    pub rvec: [f64; 3],
    /// Pose: translation of `CameraFromTag` (metres).
    pub tvec: [f64; 3],
    /// RMS reprojection error of the tag corners (pixels).
    pub reprojection_error_px: f64,
    /// Tag corners in pixels, in the order top-left, top-right, bottom-right, bottom-left of the printed tag (truth files only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag_corners_px: Option<[[f64; 2]; 4]>,
    /// The pose a paper-mode reader is given (truth with pose noise; truth files only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reader_rvec: Option<[f64; 3]>,
    /// Translation of that pose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reader_tvec: Option<[f64; 3]>,
    /// Wheels.
    pub wheels: Vec<WheelReading>,
}

/// One frame's line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameReadings {
    /// Frame index (0-based).
    pub frame: u64,
    /// Frame time in seconds.
    pub time_s: f64,
    /// Robots seen (or, in truth, rendered).
    pub robots: Vec<RobotReading>,
    /// Why the frame was skipped, when it was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl WheelReading {
    /// A wheel read at `angle_rad` (taken into `[0, 2 pi)`).
    pub fn with_angle(name: &str, status: WheelStatus, angle_rad: f64, confidence: f64) -> Self {
        let a = angle_rad.rem_euclid(std::f64::consts::TAU);
        WheelReading { name: name.into(), status, angle_rad: Some(a), angle_deg: Some(a.to_degrees()), confidence }
    }

    /// The angle, when the wheel was read (`ok` or `low_confidence`); a
    /// `not_visible` wheel has none even where the simulator's truth records it.
    pub fn read_angle(&self) -> Option<f64> {
        self.angle_rad.filter(|_| self.status != WheelStatus::NotVisible)
    }

    /// A wheel with no angle.
    pub fn not_visible(name: &str) -> Self {
        WheelReading { name: name.into(), status: WheelStatus::NotVisible, angle_rad: None, angle_deg: None, confidence: 0.0 }
    }
}

/// Writes frames as JSON Lines, flushing every line so an interrupted run
/// keeps what it wrote.
pub struct JsonLinesWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
}

impl JsonLinesWriter {
    /// Creates (truncates) `path`.
    ///
    /// # Errors
    /// When the file cannot be created.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
        Ok(JsonLinesWriter { path, out: std::io::BufWriter::new(file) })
    }

    /// Appends one frame.
    ///
    /// # Errors
    /// When writing fails.
    pub fn write(&mut self, frame: &FrameReadings) -> Result<()> {
        let line = serde_json::to_string(frame).map_err(|e| Error::Json { path: self.path.clone(), source: e })?;
        writeln!(self.out, "{line}").and_then(|_| self.out.flush()).map_err(|e| Error::io(&self.path, e))
    }
}

/// Reads a JSON Lines file of frames.
///
/// # Errors
/// When the file cannot be read or a line is not a frame (the error names the line).
pub fn read_json_lines(path: impl AsRef<Path>) -> Result<Vec<FrameReadings>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| Error::InvalidParameter(format!("{}: line {}: {e}", path.display(), i + 1)))
        })
        .collect()
}
