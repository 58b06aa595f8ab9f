//! One frame's messages on codewheel's ROS 2 topics, built once for every
//! sink that publishes them: the MCAP recording ([`super::mcap`]) and the
//! live Foxglove server ([`super::foxglove`]). The topics, their schemas and
//! encodings are listed in [`super::mcap`]; the CDR and the schema texts are
//! [`crate::ros2::msg`]'s.
//!
//! Time: a message's stamp (its `header.stamp`) and its log time are the
//! frame time, [`FrameReadings::time_s`], converted here and nowhere else
//! ([`FrameMessages::times`]).

use crate::error::Result;
use crate::output::unwrap::Unwrapper;
use crate::readings::{FrameReadings, RobotReading, WheelKey};
use crate::ros2::msg::{self as ros, Time};
use crate::source::clock::Timebase;
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// The frame of the tag poses and of the images in every header.
pub const CAMERA_FRAME: &str = "camera";

/// JPEG quality of the annotated images.
pub const JPEG_QUALITY: u8 = 85;

/// What carries over from frame to frame: each wheel's unwrapping (for the
/// joint positions and rates), the last log time, and the wall-clock time
/// of frame time 0.
#[derive(Clone, Debug, Default)]
pub struct FrameMessages {
    unwrappers: BTreeMap<WheelKey, Unwrapper>,
    last_log_time: u64,
    timebase: Timebase,
}

impl FrameMessages {
    /// Nothing read yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stamps frames at `timebase`'s wall-clock times (by default from the
    /// Unix epoch: a frame's time in seconds).
    pub fn set_timebase(&mut self, timebase: Timebase) {
        self.timebase = timebase;
    }

    /// The frame's stamp, its wall-clock time ([`Timebase::epoch_ns`]), and
    /// its log time in nanoseconds: the stamp, held at the last log time when
    /// frame times go backwards (so a recording stays in time order).
    pub fn times(&mut self, frame: &FrameReadings) -> (Time, u64) {
        let stamp = Time::from_nanos(self.timebase.epoch_ns(frame.time_s));
        self.last_log_time = stamp.nanos().max(self.last_log_time);
        (stamp, self.last_log_time)
    }

    /// The frame's `sensor_msgs/msg/JointState`: a joint per wheel read,
    /// named `<robot>/<wheel>`, its position unwrapped across frames and its
    /// velocity from the frame before (NaN when there is none); `None` when
    /// no wheel was read. Call it for every frame, in order (it unwraps).
    pub fn joint_state(&mut self, frame: &FrameReadings, stamp: Time) -> Option<Vec<u8>> {
        let (mut names, mut positions, mut velocities) = (Vec::new(), Vec::new(), Vec::new());
        for r in &frame.robots {
            for w in &r.wheels {
                let Some(a) = w.read_angle() else { continue };
                let key = WheelKey::new(&r.name, &w.name);
                names.push(key.to_string());
                let u = self.unwrappers.entry(key).or_default().push(frame.frame, frame.time_s, a);
                positions.push(u.position);
                velocities.push(u.velocity.unwrap_or(f64::NAN));
            }
        }
        (!names.is_empty()).then(|| ros::joint_state(stamp, "", &names, &positions, &velocities))
    }
}

/// Topic prefix of the tag poses, relative to the namespace (a topic per robot).
pub const TAGS: &str = "codewheel/tags";
/// Topic prefix of the robots' poses in the world (`read --camera-pose`, `fuse`).
pub const WORLD: &str = "codewheel/world";

/// The topic of `robot`'s tag pose.
pub fn tag_topic(robot: &str) -> String {
    format!("/{TAGS}/{robot}")
}

/// The topic of `robot`'s pose in the world.
pub fn world_topic(robot: &str) -> String {
    format!("/{WORLD}/{robot}")
}

/// A robot's tag pose as `geometry_msgs/msg/PoseStamped` in [`CAMERA_FRAME`].
pub fn tag_pose(robot: &RobotReading, stamp: Time) -> Vec<u8> {
    tag_pose_in(robot, stamp, CAMERA_FRAME)
}

/// A robot's tag pose, its orientation as a quaternion (x, y, z, w).
fn pose_of(robot: &RobotReading) -> ([f64; 3], [f64; 4]) {
    let q = UnitQuaternion::from_scaled_axis(Vector3::from(robot.rvec));
    (robot.tvec, [q.i, q.j, q.k, q.w])
}

/// A robot's tag pose as `geometry_msgs/msg/PoseStamped` in the camera frame `frame_id`.
pub fn tag_pose_in(robot: &RobotReading, stamp: Time, frame_id: &str) -> Vec<u8> {
    let (position, orientation) = pose_of(robot);
    ros::pose_stamped(stamp, frame_id, position, orientation)
}

/// The frame's `tf2_msgs/msg/TFMessage`: from the camera frame `frame_id`
/// to each robot seen (its tag's frame, named as the robot); `None` when
/// no robot was seen.
pub fn tf(frame: &FrameReadings, stamp: Time, frame_id: &str) -> Option<Vec<u8>> {
    let transforms: Vec<ros::Transform> = frame
        .robots
        .iter()
        .map(|r| {
            let (translation, rotation) = pose_of(r);
            ros::Transform { child_frame_id: r.name.clone(), translation, rotation }
        })
        .collect();
    (!transforms.is_empty()).then(|| ros::tf_message(stamp, frame_id, &transforms))
}

/// The world frame's name in ROS 2 messages.
pub const WORLD_FRAME: &str = "world";

/// `/tf` of one camera of several: from `world` to the camera frame
/// `frame_id` (when the camera was located), and from the camera frame to
/// each robot seen, named `camera/robot` so that the cameras' transforms
/// never give one frame two parents.
pub fn tf_placed(
    frame: &FrameReadings,
    stamp: Time,
    frame_id: &str,
    camera: &str,
    world_from_camera: Option<&crate::world::WorldFromCamera>,
) -> Option<Vec<u8>> {
    let mut transforms: Vec<(&str, ros::Transform)> = Vec::new();
    if let Some(wfc) = world_from_camera {
        let (r, t) = wfc.rvec_tvec();
        let q = UnitQuaternion::from_scaled_axis(Vector3::from(r));
        transforms
            .push((WORLD_FRAME, ros::Transform { child_frame_id: frame_id.to_string(), translation: t, rotation: [q.i, q.j, q.k, q.w] }));
    }
    for r in &frame.robots {
        let (translation, rotation) = pose_of(r);
        transforms.push((frame_id, ros::Transform { child_frame_id: format!("{camera}/{}", r.name), translation, rotation }));
    }
    (!transforms.is_empty()).then(|| ros::tf_message_from(stamp, &transforms))
}

/// A robot's pose in the world as `geometry_msgs/msg/PoseStamped` in
/// `world`, when the readings give it.
pub fn world_pose(robot: &RobotReading, stamp: Time) -> Option<Vec<u8>> {
    let (position, rotation) = (robot.position?, robot.rotation?);
    let q = UnitQuaternion::from_scaled_axis(Vector3::from(rotation));
    Some(ros::pose_stamped(stamp, WORLD_FRAME, position, [q.i, q.j, q.k, q.w]))
}

/// An annotated frame (BGR) as a baseline JPEG at [`JPEG_QUALITY`].
///
/// # Errors
/// When the frame is not 8-bit BGR or grey, or cannot be encoded.
pub fn jpeg(annotated: &opencv::core::Mat) -> Result<Vec<u8>> {
    let rgb = super::annotate::rgb_pixels(annotated)?;
    crate::source::still::encode_jpeg(rgb.as_raw(), rgb.width(), rgb.height(), 3, JPEG_QUALITY)
}

/// A JPEG as `sensor_msgs/msg/CompressedImage` in [`CAMERA_FRAME`].
pub fn image(jpeg: &[u8], stamp: Time) -> Vec<u8> {
    image_in(jpeg, stamp, CAMERA_FRAME)
}

/// A JPEG as `sensor_msgs/msg/CompressedImage` in the camera frame `frame_id`.
pub fn image_in(jpeg: &[u8], stamp: Time, frame_id: &str) -> Vec<u8> {
    ros::compressed_image(stamp, frame_id, "jpeg", jpeg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readings::{WheelReading, WheelStatus};

    fn frame(index: u64, time_s: f64, angle: f64) -> FrameReadings {
        FrameReadings {
            frame: index,
            time_s,
            robots: vec![RobotReading {
                reprojection_error_px: 0.1,
                ..RobotReading::posed(
                    "r",
                    0,
                    [0.0, 0.0, 0.5],
                    [0.1, 0.2, 0.7],
                    vec![WheelReading::with_angle("w", WheelStatus::Ok, angle, 1.0), WheelReading::not_visible("hidden")],
                )
            }],
            ..FrameReadings::default()
        }
    }

    #[test]
    fn log_times_never_go_backwards() {
        let mut m = FrameMessages::new();
        assert_eq!(m.times(&frame(0, 1.5, 0.0)).1, 1_500_000_000);
        let (stamp, log) = m.times(&frame(1, 1.0, 0.0));
        assert_eq!((stamp.nanos(), log), (1_000_000_000, 1_500_000_000));
    }

    #[test]
    fn joint_states_unwrap_across_frames_and_skip_unread_wheels() {
        let mut m = FrameMessages::new();
        let a = m.joint_state(&frame(0, 0.0, 6.0), Time::from_seconds(0.0)).expect("a wheel was read");
        let b = m.joint_state(&frame(1, 0.5, 0.2), Time::from_seconds(0.5)).expect("a wheel was read");
        // After the 4-byte encapsulation: stamp (8), frame_id "" (4 + 1, padded
        // to 16), one name "r/w" (4 + 4 + 4), then the position sequence's count
        // at 28 and its value at 32, the velocity's count at 40 and value at 48.
        let f = |m: &[u8], at: usize| f64::from_le_bytes(m[4 + at..12 + at].try_into().expect("8 bytes"));
        assert_eq!(&a[4 + 20..4 + 28], b"\x04\0\0\0r/w\0");
        assert_eq!((f(&a, 32), f(&a, 48).is_nan()), (6.0, true));
        let step = 0.2 + std::f64::consts::TAU - 6.0;
        assert!((f(&b, 32) - (6.0 + step)).abs() < 1e-12, "position {} unwrapped past 2 pi", f(&b, 32));
        assert!((f(&b, 48) - step / 0.5).abs() < 1e-9, "velocity {}", f(&b, 48));
        let mut none = frame(2, 1.0, 0.0);
        none.robots[0].wheels.remove(0);
        assert_eq!(m.joint_state(&none, Time::from_seconds(1.0)), None);
    }
}
