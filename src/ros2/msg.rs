//! ROS 2 messages without ROS: the few message types codewheel publishes,
//! serialised in CDR (little endian, the encapsulation ROS 2 and Foxglove
//! read from MCAP files), and their `ros2msg` schema texts.
//!
//! CDR: a 4-byte encapsulation header (`00 01 00 00`, CDR little endian),
//! then the fields in order, each aligned to its own size counted from the
//! end of the header; strings as a `u32` length including the terminating
//! NUL, the bytes, the NUL; sequences as a `u32` count and the elements.

/// A ROS time stamp.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `[0, 1e9)`.
    pub nanosec: u32,
}

impl Time {
    /// The stamp of `seconds` (negative clamps to 0).
    pub fn from_seconds(seconds: f64) -> Self {
        let ns = (seconds.max(0.0) * 1e9).round() as u64;
        Time { sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32, nanosec: (ns % 1_000_000_000) as u32 }
    }

    /// The stamp of `ns` nanoseconds since the Unix epoch (seconds past
    /// `i32::MAX`, in 2038, clamp to it).
    pub fn from_nanos(ns: u64) -> Self {
        Time { sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32, nanosec: (ns % 1_000_000_000) as u32 }
    }

    /// Nanoseconds since the epoch of the stamps.
    pub fn nanos(&self) -> u64 {
        self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// The `offered_qos_profiles` channel metadata rosbag2 writes into MCAP
/// files (`rosbag2_storage`'s YAML encoding of a list of QoS profiles),
/// which `ros2 bag play` offers again when it replays the topic: one
/// profile, keep last 10, reliable, volatile, automatic liveliness, no
/// deadline, lifespan or lease (0 s: the publisher defaults). The policies
/// are written as rmw's enum numbers (history 1 keep_last, reliability 1
/// reliable, durability 2 volatile, liveliness 1 automatic): rosbag2 reads
/// numbers from every bag version (its MCAP reader takes a file without a
/// `rosbag2` metadata record as version 2, which it reads as numbers only),
/// where the names of its version 9 encoding fail in Humble.
pub fn offered_qos_profiles() -> String {
    let zero = "\n    sec: 0\n    nsec: 0";
    format!(
        "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:{zero}\n  lifespan:{zero}\n  liveliness: 1\n  liveliness_lease_duration:{zero}\n  avoid_ros_namespace_conventions: false\n"
    )
}

/// A CDR (little endian) writer.
#[derive(Clone, Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter { buf: vec![0x00, 0x01, 0x00, 0x00] }
    }
}

impl CdrWriter {
    /// An empty message (the encapsulation header only).
    pub fn new() -> Self {
        Self::default()
    }

    fn align(&mut self, n: usize) {
        let offset = self.buf.len() - 4;
        let pad = (n - offset % n) % n;
        self.buf.extend(std::iter::repeat_n(0u8, pad));
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// A `float64[]`.
    pub fn f64_seq(&mut self, v: &[f64]) -> &mut Self {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
        self
    }

    /// A `string[]`.
    pub fn string_seq(&mut self, v: &[String]) -> &mut Self {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s);
        }
        self
    }

    /// A `uint8[]`.
    pub fn bytes(&mut self, v: &[u8]) -> &mut Self {
        self.u32(v.len() as u32);
        self.buf.extend_from_slice(v);
        self
    }

    /// A `std_msgs/Header`.
    pub fn header(&mut self, stamp: Time, frame_id: &str) -> &mut Self {
        self.i32(stamp.sec).u32(stamp.nanosec).string(frame_id)
    }

    /// The serialised message.
    pub fn finish(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.buf)
    }
}

/// `sensor_msgs/msg/JointState` in CDR.
pub fn joint_state(stamp: Time, frame_id: &str, names: &[String], positions: &[f64], velocities: &[f64]) -> Vec<u8> {
    CdrWriter::new().header(stamp, frame_id).string_seq(names).f64_seq(positions).f64_seq(velocities).f64_seq(&[]).finish()
}

/// `geometry_msgs/msg/PoseStamped` in CDR: position and orientation (x, y, z, w).
pub fn pose_stamped(stamp: Time, frame_id: &str, position: [f64; 3], orientation: [f64; 4]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(stamp, frame_id);
    for v in position.iter().chain(&orientation) {
        w.f64(*v);
    }
    w.finish()
}

/// `sensor_msgs/msg/CompressedImage` in CDR.
pub fn compressed_image(stamp: Time, frame_id: &str, format: &str, data: &[u8]) -> Vec<u8> {
    CdrWriter::new().header(stamp, frame_id).string(format).bytes(data).finish()
}

/// One `geometry_msgs/msg/TransformStamped`: the parent frame is the header's.
#[derive(Clone, Debug, PartialEq)]
pub struct Transform {
    /// The child frame.
    pub child_frame_id: String,
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation (x, y, z, w).
    pub rotation: [f64; 4],
}

/// `tf2_msgs/msg/TFMessage` in CDR: every transform stamped `stamp` from `frame_id`.
pub fn tf_message(stamp: Time, frame_id: &str, transforms: &[Transform]) -> Vec<u8> {
    let parented: Vec<(&str, Transform)> = transforms.iter().map(|t| (frame_id, t.clone())).collect();
    tf_message_from(stamp, &parented)
}

/// `tf2_msgs/msg/TFMessage` in CDR: every transform stamped `stamp`, each from its own parent frame.
pub fn tf_message_from(stamp: Time, transforms: &[(&str, Transform)]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.u32(transforms.len() as u32);
    for (frame_id, t) in transforms {
        w.header(stamp, frame_id).string(&t.child_frame_id);
        for v in t.translation.iter().chain(&t.rotation) {
            w.f64(*v);
        }
    }
    w.finish()
}

/// `std_msgs/msg/String` in CDR.
pub fn string_message(text: &str) -> Vec<u8> {
    CdrWriter::new().string(text).finish()
}

/// A CDR (little endian) reader, the [`CdrWriter`]'s inverse.
#[derive(Clone, Debug)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    /// Reads `msg`, which must start with the little-endian CDR header.
    ///
    /// # Errors
    /// When it does not.
    pub fn new(msg: &'a [u8]) -> crate::Result<Self> {
        if msg.len() < 4 || msg[..2] != [0x00, 0x01] {
            return Err(cdr_error("no little-endian CDR header (00 01)"));
        }
        Ok(CdrReader { buf: &msg[4..], at: 0 })
    }

    fn take(&mut self, n: usize, align: usize) -> crate::Result<&'a [u8]> {
        self.at += (align - self.at % align) % align;
        let end = self.at.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or_else(|| cdr_error("the message ends early"))?;
        let out = &self.buf[self.at..end];
        self.at = end;
        Ok(out)
    }

    /// A `uint32`.
    ///
    /// # Errors
    /// When the message ends.
    pub fn u32(&mut self) -> crate::Result<u32> {
        Ok(u32::from_le_bytes(self.take(4, 4)?.try_into().expect("4 bytes")))
    }

    /// An `int32`.
    ///
    /// # Errors
    /// When the message ends.
    pub fn i32(&mut self) -> crate::Result<i32> {
        Ok(i32::from_le_bytes(self.take(4, 4)?.try_into().expect("4 bytes")))
    }

    /// A `float64`.
    ///
    /// # Errors
    /// When the message ends.
    pub fn f64(&mut self) -> crate::Result<f64> {
        Ok(f64::from_le_bytes(self.take(8, 8)?.try_into().expect("8 bytes")))
    }

    /// A count of elements, each at least `min_size` bytes (so a count
    /// past the message is an error, not an allocation).
    fn count(&mut self, min_size: usize) -> crate::Result<usize> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_size) > self.buf.len() - self.at {
            return Err(cdr_error("a sequence longer than the message"));
        }
        Ok(n)
    }

    /// A `string`.
    ///
    /// # Errors
    /// When the message ends or the string is not UTF-8 with its NUL.
    pub fn string(&mut self) -> crate::Result<String> {
        let n = self.count(1)?;
        let b = self.take(n, 1)?;
        let text = b.strip_suffix(&[0]).ok_or_else(|| cdr_error("a string without its NUL"))?;
        String::from_utf8(text.to_vec()).map_err(|_| cdr_error("a string that is not UTF-8"))
    }

    /// A `float64[]`.
    ///
    /// # Errors
    /// When the message ends.
    pub fn f64_seq(&mut self) -> crate::Result<Vec<f64>> {
        let n = self.count(8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    /// A `string[]`.
    ///
    /// # Errors
    /// When the message ends.
    pub fn string_seq(&mut self) -> crate::Result<Vec<String>> {
        let n = self.count(5)?;
        (0..n).map(|_| self.string()).collect()
    }

    /// A `uint8[]`.
    ///
    /// # Errors
    /// When the message ends.
    pub fn bytes(&mut self) -> crate::Result<&'a [u8]> {
        let n = self.count(1)?;
        self.take(n, 1)
    }

    /// A `std_msgs/Header`: its stamp and frame.
    ///
    /// # Errors
    /// When the message ends.
    pub fn header(&mut self) -> crate::Result<(Time, String)> {
        let sec = self.i32()?;
        let nanosec = self.u32()?;
        Ok((Time { sec, nanosec }, self.string()?))
    }

    /// `n` `float64`s.
    ///
    /// # Errors
    /// When the message ends.
    pub fn f64s<const N: usize>(&mut self) -> crate::Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// A `tf2_msgs/msg/TFMessage`'s transforms, each with its header.
    ///
    /// # Errors
    /// When the message ends.
    pub fn tf_message(&mut self) -> crate::Result<Vec<(Time, String, Transform)>> {
        let n = self.count(4 + 4 + 4 + 4 + 56)?;
        (0..n)
            .map(|_| {
                let (stamp, frame) = self.header()?;
                let child_frame_id = self.string()?;
                Ok((stamp, frame, Transform { child_frame_id, translation: self.f64s()?, rotation: self.f64s()? }))
            })
            .collect()
    }
}

fn cdr_error(reason: &str) -> crate::Error {
    crate::Error::InvalidParameter(format!("CDR message: {reason}"))
}

const SEPARATOR: &str = "================================================================================\n";

const HEADER_MSG: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";

fn with_header(top: &str) -> String {
    format!("{top}{SEPARATOR}MSG: std_msgs/Header\n{HEADER_MSG}{SEPARATOR}MSG: builtin_interfaces/Time\n{TIME_MSG}")
}

/// The `ros2msg` schema of `sensor_msgs/msg/JointState` (with its dependencies).
pub fn joint_state_schema() -> String {
    with_header("std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n")
}

/// The `ros2msg` schema of `geometry_msgs/msg/PoseStamped`.
pub fn pose_stamped_schema() -> String {
    format!(
        "{}{SEPARATOR}MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n{SEPARATOR}MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n{SEPARATOR}MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
        with_header("std_msgs/Header header\ngeometry_msgs/Pose pose\n")
    )
}

const QUATERNION_MSG: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";

/// The `ros2msg` schema of `tf2_msgs/msg/TFMessage`.
pub fn tf_message_schema() -> String {
    format!(
        "geometry_msgs/TransformStamped[] transforms\n{SEPARATOR}MSG: geometry_msgs/TransformStamped\n{}{SEPARATOR}MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n{SEPARATOR}MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n{SEPARATOR}MSG: geometry_msgs/Quaternion\n{QUATERNION_MSG}",
        with_header("std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n")
    )
}

/// The `ros2msg` schema of `std_msgs/msg/String`.
pub fn string_schema() -> String {
    "string data\n".to_string()
}

/// The `ros2msg` schema of `sensor_msgs/msg/CompressedImage`.
pub fn compressed_image_schema() -> String {
    with_header("std_msgs/Header header\nstring format\nuint8[] data\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_from_the_end_of_the_header() {
        let msg = CdrWriter::new().u32(7).f64(1.5).string("ab").finish();
        assert_eq!(&msg[..4], &[0, 1, 0, 0]);
        // u32 at 0, padding to 8, f64 at 8, string length at 16.
        assert_eq!(&msg[4..8], &7u32.to_le_bytes());
        assert_eq!(&msg[8..12], &[0, 0, 0, 0]);
        assert_eq!(&msg[12..20], &1.5f64.to_le_bytes());
        assert_eq!(&msg[20..24], &3u32.to_le_bytes());
        assert_eq!(&msg[24..27], b"ab\0");
    }

    #[test]
    fn the_reader_reads_what_the_writer_wrote_and_refuses_short_messages() {
        let stamp = Time { sec: 5, nanosec: 7 };
        let names = vec!["r/left".to_string(), "r/right".to_string()];
        let msg = joint_state(stamp, "cam", &names, &[1.0, 2.0], &[0.5, f64::NAN]);
        let mut r = CdrReader::new(&msg).unwrap();
        assert_eq!(r.header().unwrap(), (stamp, "cam".to_string()));
        assert_eq!(r.string_seq().unwrap(), names);
        assert_eq!(r.f64_seq().unwrap(), [1.0, 2.0]);
        assert!(r.f64_seq().unwrap()[1].is_nan());
        assert!(r.f64_seq().unwrap().is_empty());
        let t = Transform { child_frame_id: "r".into(), translation: [1.0, 2.0, 3.0], rotation: [0.0, 0.0, 0.0, 1.0] };
        let tf = tf_message(stamp, "cam", std::slice::from_ref(&t));
        assert_eq!(CdrReader::new(&tf).unwrap().tf_message().unwrap(), vec![(stamp, "cam".to_string(), t)]);
        // Every field read, the last (effort, empty) included: any cut is an error.
        let read_all = |m: &[u8]| -> crate::Result<()> {
            let mut r = CdrReader::new(m)?;
            r.header()?;
            r.string_seq()?;
            for _ in 0..3 {
                r.f64_seq()?;
            }
            Ok(())
        };
        assert!(read_all(&msg).is_ok());
        for cut in 0..msg.len() {
            assert!(read_all(&msg[..cut]).is_err(), "cut at {cut}");
        }
        let huge = CdrWriter::new().u32(u32::MAX).finish();
        assert!(CdrReader::new(&huge).unwrap().string_seq().is_err());
    }

    #[test]
    fn stamps_split_seconds() {
        let t = Time::from_seconds(12.25);
        assert_eq!((t.sec, t.nanosec), (12, 250_000_000));
        assert_eq!(t.nanos(), 12_250_000_000);
        assert_eq!(Time::from_seconds(-1.0).nanos(), 0);
    }

    #[test]
    fn qos_profiles_are_the_yaml_rosbag2_decodes() {
        let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&offered_qos_profiles()).unwrap();
        let list = v.as_sequence().expect("a list of profiles");
        assert_eq!(list.len(), 1);
        let p = &list[0];
        // The keys rosbag2_storage's decoder reads, each with the type it reads it as.
        for (key, want) in [("history", 1), ("depth", 10), ("reliability", 1), ("durability", 2), ("liveliness", 1)] {
            assert_eq!(p[key].as_u64(), Some(want), "{key}");
        }
        for key in ["deadline", "lifespan", "liveliness_lease_duration"] {
            assert_eq!((p[key]["sec"].as_u64(), p[key]["nsec"].as_u64()), (Some(0), Some(0)), "{key}");
        }
        assert_eq!(p["avoid_ros_namespace_conventions"].as_bool(), Some(false));
        assert_eq!(p.as_mapping().map(|m| m.len()), Some(9), "no other keys");
        assert_eq!(Time::from_nanos(1_714_564_800_250_000_000), Time { sec: 1_714_564_800, nanosec: 250_000_000 });
    }

    #[test]
    fn schemas_name_their_dependencies() {
        let s = joint_state_schema();
        assert!(s.starts_with("std_msgs/Header header\n"));
        assert!(s.contains("MSG: std_msgs/Header\n") && s.contains("MSG: builtin_interfaces/Time\n"));
        assert!(pose_stamped_schema().contains("MSG: geometry_msgs/Quaternion\nfloat64 x"));
    }
}
