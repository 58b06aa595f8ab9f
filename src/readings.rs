//! Readings in the JSON Lines schema of docs/design.md: one line per frame,
//! also for frames with no tag, and the reading windows the frame was read
//! through. The pipeline ([`crate::pipeline`]) makes them, the sinks
//! ([`crate::output`]) write them, the analyses ([`crate::analysis`]) and
//! `fuse` ([`crate::fuse`]) read them back. The simulator writes its truth
//! in the same schema (each robot with `tag_corners_px` added), so two
//! files compare line by line.

use crate::fiducial::Corners;
use crate::projection::Window;
use serde::{Deserialize, Serialize};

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
    /// Fused lines (`codewheel fuse`): the wheel's turn rate from the fused
    /// track, rad/s, where it is known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_rad_s: Option<f64>,
    /// Fused lines: the cameras whose readings gave this one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub views: Option<Vec<String>>,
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
    pub tag_corners_px: Option<Corners>,
    /// The pose a paper-mode reader is given (truth with pose noise; truth files only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reader_rvec: Option<[f64; 3]>,
    /// Translation of that pose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reader_tvec: Option<[f64; 3]>,
    /// How well the tag's pattern fits the image at this pose: the
    /// correlation of the photometric alignment (1 = a perfect match; the
    /// `photometric` and `floor` pose methods).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag_fit: Option<f64>,
    /// The tag was not found in this frame (a cable or a hand over it): its
    /// pose is its pattern aligned from where its motion put it, what is
    /// seen of it outvoting what covers it, and `reprojection_error_px`
    /// is 0 (no corners were found). Written only when true.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub tag_hidden: bool,
    /// With a camera pose (`read --camera-pose`) and in fused lines: the
    /// tag's centre in the world frame, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    /// The same pose's rotation vector: the tag frame in the world frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[f64; 3]>,
    /// Fused lines: the cameras that saw the robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub views: Option<Vec<String>>,
    /// Wheels.
    pub wheels: Vec<WheelReading>,
}

/// One frame's line.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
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
    /// Live sources: the wall clock when the frame was taken from the
    /// source, seconds on the same time base as `time_s` (equal to it when
    /// the source has no clock of its own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture_s: Option<f64>,
    /// Live sources: frames the source gave since the frame before this
    /// line that were replaced by newer ones while the pipeline was busy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dropped_before: Option<u64>,
    /// Live sources, on the first frame after the source was lost and
    /// reopened: seconds since the last frame before the loss.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap_before_s: Option<f64>,
    /// The video's decoder concealed errors in this frame (or in one it is
    /// predicted from): what it shows may be wrong, so no wheel of it is `ok`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damaged: Option<bool>,
    /// With `read --camera-name`: the camera that took the frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
    /// With `read --camera-name` and in fused lines: the frame's time in
    /// seconds since the Unix epoch (the stamp of its ROS 2 messages), by
    /// which `fuse` matches the cameras' frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp_s: Option<f64>,
    /// Fused lines: the cameras whose frames made this one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub views: Option<Vec<String>>,
}

impl RobotReading {
    /// Robot `name` (tag `tag_id`) posed at `rvec`, `tvec` (`CameraFromTag`)
    /// with its `wheels`: no reprojection error and every optional field
    /// empty, the others set with struct update syntax.
    pub fn posed(name: &str, tag_id: i32, rvec: [f64; 3], tvec: [f64; 3], wheels: Vec<WheelReading>) -> Self {
        RobotReading {
            name: name.into(),
            tag_id,
            rvec,
            tvec,
            reprojection_error_px: 0.0,
            tag_corners_px: None,
            reader_rvec: None,
            reader_tvec: None,
            tag_fit: None,
            tag_hidden: false,
            position: None,
            rotation: None,
            views: None,
            wheels,
        }
    }
}

impl WheelReading {
    /// A wheel read at `angle_rad` (taken into `[0, 2 pi)`).
    pub fn with_angle(name: &str, status: WheelStatus, angle_rad: f64, confidence: f64) -> Self {
        let a = angle_rad.rem_euclid(std::f64::consts::TAU);
        WheelReading {
            name: name.into(),
            status,
            angle_rad: Some(a),
            angle_deg: Some(a.to_degrees()),
            confidence,
            rate_rad_s: None,
            views: None,
        }
    }

    /// The angle, when the wheel was read (`ok` or `low_confidence`); a
    /// `not_visible` wheel has none even where the simulator's truth records it.
    pub fn read_angle(&self) -> Option<f64> {
        self.angle_rad.filter(|_| self.status != WheelStatus::NotVisible)
    }

    /// A wheel with no angle.
    pub fn not_visible(name: &str) -> Self {
        WheelReading {
            name: name.into(),
            status: WheelStatus::NotVisible,
            angle_rad: None,
            angle_deg: None,
            confidence: 0.0,
            rate_rad_s: None,
            views: None,
        }
    }
}

/// A wheel of the rig, named by its robot and its own name (the rig allows
/// either to hold a `/`, so the pair is kept apart; it prints as `robot/wheel`).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct WheelKey {
    /// Robot name.
    pub robot: String,
    /// Wheel name within the robot.
    pub wheel: String,
}

impl WheelKey {
    /// The key of `wheel` on `robot`.
    pub fn new(robot: &str, wheel: &str) -> Self {
        WheelKey { robot: robot.into(), wheel: wheel.into() }
    }
}

impl std::fmt::Display for WheelKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.robot, self.wheel)
    }
}

/// One wheel's reading window in a frame.
#[derive(Clone, Debug)]
pub struct WheelWindow {
    /// The robot (rig order).
    pub robot: usize,
    /// The wheel (the robot's order).
    pub wheel: usize,
    /// Its sample points and mask.
    pub window: Window,
}

/// What the pipeline makes of one frame: its readings line and the
/// windows its wheels were read through (rig order).
#[derive(Clone, Debug, Default)]
pub struct FrameRead {
    /// The readings line.
    pub readings: FrameReadings,
    /// Every read wheel's window (wheels facing away included).
    pub windows: Vec<WheelWindow>,
}
