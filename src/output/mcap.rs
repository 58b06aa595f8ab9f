//! MCAP recordings of readings for ROS 2 tools and Foxglove, without ROS:
//! per frame, in time order,
//! - `/codewheel/joint_states`: `sensor_msgs/msg/JointState` (CDR), a joint
//!   per wheel read, named `<robot>/<wheel>`, position unwrapped across frames
//!   ([`crate::output::unwrap`]) so a turning wheel counts its turns, velocity from
//!   the frame before (NaN when there is none);
//! - `/codewheel/tags/<robot>`: the tag pose as `geometry_msgs/msg/PoseStamped`
//!   in frame `camera`, one channel per robot;
//! - `/codewheel/image_annotated` (when images are given):
//!   `sensor_msgs/msg/CompressedImage`, JPEG;
//! - `/codewheel/readings`: the frame's readings line (docs/design.md's schema)
//!   as `json`, with a JSON Schema attached.
//!
//! Every message is logged and stamped (ROS `header.stamp`) at its frame's
//! wall-clock time ([`Timebase::epoch_ns`]: a live device's wall clock, a
//! file's start time plus its frame time); the ROS channels carry rosbag2's
//! `offered_qos_profiles` ([`ros::offered_qos_profiles`]) for `ros2 bag play`.

use crate::error::{Error, Result};
use crate::output::topics::{self, FrameMessages};
use crate::readings::FrameReadings;
use crate::ros2::msg as ros;
use crate::source::clock::Timebase;
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Topic of the joint states.
pub const JOINT_STATES: &str = "/codewheel/joint_states";
/// Topic of the annotated images.
pub const IMAGE: &str = "/codewheel/image_annotated";
/// Topic of the readings lines.
pub const READINGS: &str = "/codewheel/readings";

/// The JSON Schema of a readings line (docs/design.md), attached to [`READINGS`].
pub const READINGS_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "codewheel readings line",
  "type": "object",
  "required": ["frame", "time_s", "robots"],
  "properties": {
    "frame": { "type": "integer", "minimum": 0 },
    "time_s": { "type": "number" },
    "error": { "type": "string" },
    "robots": { "type": "array", "items": {
      "type": "object",
      "required": ["name", "tag_id", "rvec", "tvec", "reprojection_error_px", "wheels"],
      "properties": {
        "name": { "type": "string" },
        "tag_id": { "type": "integer" },
        "rvec": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 },
        "tvec": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 },
        "reprojection_error_px": { "type": "number" },
        "tag_fit": { "type": "number" },
        "tag_hidden": { "type": "boolean" },
        "wheels": { "type": "array", "items": {
          "type": "object",
          "required": ["name", "status", "confidence"],
          "properties": {
            "name": { "type": "string" },
            "status": { "enum": ["ok", "low_confidence", "not_visible"] },
            "angle_rad": { "type": ["number", "null"] },
            "angle_deg": { "type": ["number", "null"] },
            "confidence": { "type": "number" }
          } } }
      } } }
  }
}"#;

/// The metadata of a ROS channel: rosbag2's QoS profiles.
fn ros_channel_metadata() -> BTreeMap<String, String> {
    BTreeMap::from([("offered_qos_profiles".to_string(), ros::offered_qos_profiles())])
}

/// Frame time after which the open chunk is closed and written out, so a
/// killed run loses at most about this much (nanoseconds: one second).
pub const CHUNK_NANOS: u64 = 1_000_000_000;
/// Frames after which the open chunk is closed all the same (frames whose
/// times do not advance).
pub const CHUNK_FRAMES: u32 = 120;

/// An MCAP error with its cause (the I/O error under "I/O error from writing").
fn reason(e: &mcap::McapError) -> String {
    match std::error::Error::source(e) {
        Some(cause) => format!("{e}: {cause}"),
        None => e.to_string(),
    }
}

/// Writes an MCAP file as frames are read, closing a chunk (and writing it
/// to the file) about every second of frames ([`CHUNK_NANOS`]).
pub struct McapRecorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    joint_channel: u16,
    pose_schema: u16,
    tag_channels: BTreeMap<String, u16>,
    world_channels: BTreeMap<String, u16>,
    frame_id: String,
    image_channel: Option<u16>,
    readings_channel: u16,
    messages: FrameMessages,
    sequence: u32,
    /// Log time of the open chunk's first frame and its frames so far.
    chunk: Option<(u64, u32)>,
}

impl McapRecorder {
    /// Creates `path`; `images` adds the annotated-image channel.
    ///
    /// # Errors
    /// When the file cannot be created or the MCAP header cannot be written.
    pub fn create(path: &Path, images: bool) -> Result<Self> {
        let err = |e: mcap::McapError| Error::Mcap { path: path.into(), reason: reason(&e) };
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        let mut writer = mcap::WriteOptions::new().profile("ros2").create(BufWriter::new(file)).map_err(err)?;
        let none = BTreeMap::new();
        let qos = ros_channel_metadata();
        let joint_schema = writer.add_schema("sensor_msgs/msg/JointState", "ros2msg", ros::joint_state_schema().as_bytes()).map_err(err)?;
        let joint_channel = writer.add_channel(joint_schema, JOINT_STATES, "cdr", &qos).map_err(err)?;
        let pose_schema =
            writer.add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", ros::pose_stamped_schema().as_bytes()).map_err(err)?;
        let image_channel = if images {
            let s =
                writer.add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", ros::compressed_image_schema().as_bytes()).map_err(err)?;
            Some(writer.add_channel(s, IMAGE, "cdr", &qos).map_err(err)?)
        } else {
            None
        };
        let readings_schema = writer.add_schema("codewheel/FrameReadings", "jsonschema", READINGS_SCHEMA.as_bytes()).map_err(err)?;
        let readings_channel = writer.add_channel(readings_schema, READINGS, "json", &none).map_err(err)?;
        Ok(McapRecorder {
            path: path.into(),
            writer,
            joint_channel,
            pose_schema,
            tag_channels: BTreeMap::new(),
            world_channels: BTreeMap::new(),
            frame_id: topics::CAMERA_FRAME.to_string(),
            image_channel,
            readings_channel,
            messages: FrameMessages::new(),
            sequence: 0,
            chunk: None,
        })
    }

    /// Names the frame the tag poses are in (the camera's; `world` for a fused stream).
    pub fn with_frame_id(mut self, frame_id: &str) -> Self {
        self.frame_id = frame_id.to_string();
        self
    }

    /// Logs and stamps the frames at `timebase`'s wall-clock times (by
    /// default from the Unix epoch: a frame's time in seconds).
    pub fn with_timebase(mut self, timebase: Timebase) -> Self {
        self.messages.set_timebase(timebase);
        self
    }

    fn err(&self, e: mcap::McapError) -> Error {
        Error::Mcap { path: self.path.clone(), reason: reason(&e) }
    }

    fn write(&mut self, channel: u16, time: u64, data: &[u8]) -> Result<()> {
        self.sequence += 1;
        let header = MessageHeader { channel_id: channel, sequence: self.sequence, log_time: time, publish_time: time };
        self.writer.write_to_known_channel(&header, data).map_err(|e| self.err(e))
    }

    /// The channel of `robot`'s tag pose (or, `in_world`, its world pose),
    /// added the first time it is asked for.
    fn pose_channel(&mut self, in_world: bool, robot: &str) -> Result<u16> {
        let known = if in_world { &self.world_channels } else { &self.tag_channels };
        if let Some(&c) = known.get(robot) {
            return Ok(c);
        }
        let topic = if in_world { topics::world_topic(robot) } else { topics::tag_topic(robot) };
        let c = self.writer.add_channel(self.pose_schema, &topic, "cdr", &ros_channel_metadata()).map_err(|e| self.err(e))?;
        if in_world { &mut self.world_channels } else { &mut self.tag_channels }.insert(robot.to_string(), c);
        Ok(c)
    }

    /// Writes one frame's messages; `jpeg` is its annotated image. Frame
    /// times that go backwards are held at the last time, so the file stays
    /// in time order.
    ///
    /// # Errors
    /// When writing fails.
    pub fn write_frame(&mut self, frame: &FrameReadings, jpeg: Option<&[u8]>) -> Result<()> {
        let (stamp, time) = self.messages.times(frame);
        if let Some(msg) = self.messages.joint_state(frame, stamp) {
            self.write(self.joint_channel, time, &msg)?;
        }
        for r in &frame.robots {
            let channel = self.pose_channel(false, &r.name)?;
            self.write(channel, time, &topics::tag_pose_in(r, stamp, &self.frame_id))?;
            // A robot with a world pose (a located camera's) also on /codewheel/world/<robot>.
            if let Some(msg) = topics::world_pose(r, stamp) {
                let channel = self.pose_channel(true, &r.name)?;
                self.write(channel, time, &msg)?;
            }
        }
        if let (Some(c), Some(data)) = (self.image_channel, jpeg) {
            self.write(c, time, &topics::image(data, stamp))?;
        }
        let line = serde_json::to_vec(frame).map_err(|e| Error::Mcap { path: self.path.clone(), reason: e.to_string() })?;
        self.write(self.readings_channel, time, &line)?;
        let (start, frames) = self.chunk.get_or_insert((time, 0));
        *frames += 1;
        if time.saturating_sub(*start) >= CHUNK_NANOS || *frames >= CHUNK_FRAMES {
            // Closes the chunk (its length and CRC written) and flushes it to the file.
            self.writer.flush().map_err(|e| self.err(e))?;
            self.chunk = None;
        }
        Ok(())
    }

    /// Writes the summary and closes the file.
    ///
    /// # Errors
    /// When writing fails.
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish().map_err(|e| self.err(e))?;
        Ok(())
    }
}

impl super::Sink for McapRecorder {
    fn wants_annotation(&self) -> bool {
        self.image_channel.is_some()
    }

    fn write(&mut self, frame: &super::SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> Result<()> {
        let jpeg = match frame.annotated {
            Some(img) if self.image_channel.is_some() => Some(topics::jpeg(img)?),
            _ => None,
        };
        self.write_frame(frame.readings, jpeg.as_deref())
    }

    fn finish(&mut self) -> Result<Option<String>> {
        self.writer.finish().map_err(|e| self.err(e))?;
        Ok(Some(format!("MCAP recording: {}", self.path.display())))
    }
}
