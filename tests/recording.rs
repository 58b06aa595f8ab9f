//! `read --mcap` and `read --udp` on the committed demo: the recording opens
//! with the mcap crate, has the channels, schemas, counts and time order it
//! should, and its JointState CDR decodes (with a decoder written here, not
//! the writer's) back to the readings it came from; every readings line
//! arrives as one datagram.

mod common;

use codewheel::output::read_json_lines;
use codewheel::readings::WheelStatus;
use common::{fails, read_demo, s};
use std::collections::BTreeMap;
use std::f64::consts::TAU;

/// A minimal little-endian CDR reader (alignment from the end of the 4-byte header).
struct Cdr<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Cdr<'a> {
    fn new(buf: &'a [u8]) -> Self {
        assert_eq!(&buf[..4], &[0, 1, 0, 0], "CDR little-endian encapsulation");
        Cdr { buf, at: 4 }
    }
    fn align(&mut self, n: usize) {
        let off = self.at - 4;
        self.at += (n - off % n) % n;
    }
    fn u32(&mut self) -> u32 {
        self.align(4);
        let v = u32::from_le_bytes(self.buf[self.at..self.at + 4].try_into().unwrap());
        self.at += 4;
        v
    }
    fn f64(&mut self) -> f64 {
        self.align(8);
        let v = f64::from_le_bytes(self.buf[self.at..self.at + 8].try_into().unwrap());
        self.at += 8;
        v
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        let s = std::str::from_utf8(&self.buf[self.at..self.at + n - 1]).unwrap().to_string();
        assert_eq!(self.buf[self.at + n - 1], 0, "strings end in NUL");
        self.at += n;
        s
    }
    fn f64s(&mut self) -> Vec<f64> {
        let n = self.u32() as usize;
        (0..n).map(|_| self.f64()).collect()
    }
}

/// An image file's pixels as ffmpeg decodes them: RGB, 8 bits, rows packed.
fn ffmpeg_rgb(path: &std::path::Path) -> Vec<u8> {
    let o = std::process::Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .unwrap();
    assert!(o.status.success(), "ffmpeg cannot decode {}: {}", path.display(), String::from_utf8_lossy(&o.stderr));
    o.stdout
}

#[test]
fn mcap_recording_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, jsonl, ann) = (dir.path().join("r.mcap"), dir.path().join("r.jsonl"), dir.path().join("ann"));
    read_demo(&["--out", s(&jsonl), "--mcap", s(&mcap), "--annotate", s(&ann)]);
    let readings = read_json_lines(&jsonl).unwrap();
    assert_eq!(readings.len(), 60);
    let bytes = std::fs::read(&mcap).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let topics: BTreeMap<String, (String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().expect("every channel has a schema");
            (c.topic.clone(), (c.message_encoding.clone(), schema.name.clone(), schema.encoding.clone()))
        })
        .collect();
    let want = [
        ("/codewheel/joint_states", ("cdr", "sensor_msgs/msg/JointState", "ros2msg")),
        ("/codewheel/tags/m3-1", ("cdr", "geometry_msgs/msg/PoseStamped", "ros2msg")),
        ("/codewheel/image_annotated", ("cdr", "sensor_msgs/msg/CompressedImage", "ros2msg")),
        ("/codewheel/readings", ("json", "codewheel/FrameReadings", "jsonschema")),
    ];
    assert_eq!(topics.len(), want.len(), "{topics:?}");
    for (topic, (enc, schema, schema_enc)) in want {
        assert_eq!(topics.get(topic), Some(&(enc.to_string(), schema.to_string(), schema_enc.to_string())), "{topic}");
    }
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut last_time = 0;
    let mut joints = Vec::new();
    let mut first_jpeg = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= last_time, "messages in time order");
        last_time = m.log_time;
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        match m.channel.topic.as_str() {
            "/codewheel/joint_states" => {
                let mut c = Cdr::new(&m.data);
                let (sec, nanosec) = (c.u32() as i32, c.u32());
                let _frame_id = c.string();
                let n = c.u32() as usize;
                let names: Vec<String> = (0..n).map(|_| c.string()).collect();
                let (pos, vel, effort) = (c.f64s(), c.f64s(), c.f64s());
                assert_eq!(m.log_time, sec as u64 * 1_000_000_000 + u64::from(nanosec));
                assert!(effort.is_empty());
                assert_eq!(c.at, m.data.len(), "no trailing bytes");
                joints.push((names, pos, vel));
            }
            "/codewheel/image_annotated" => {
                let mut c = Cdr::new(&m.data);
                c.u32();
                c.u32();
                c.string();
                assert_eq!(c.string(), "jpeg");
                let n = c.u32() as usize;
                assert_eq!(&m.data[c.at..c.at + 2], &[0xFF, 0xD8], "a JPEG");
                assert_eq!(c.at + n, m.data.len());
                first_jpeg.get_or_insert_with(|| m.data[c.at..].to_vec());
            }
            "/codewheel/readings" => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                assert!(v["frame"].is_u64());
            }
            _ => {}
        }
    }
    for topic in ["/codewheel/joint_states", "/codewheel/tags/m3-1", "/codewheel/image_annotated", "/codewheel/readings"] {
        assert_eq!(counts.get(topic), Some(&60), "{topic}: {counts:?}");
    }
    // An outside reader (ffmpeg) decodes the first image, and it is the
    // first annotated PNG up to JPEG's losses.
    let jpeg = dir.path().join("first.jpg");
    std::fs::write(&jpeg, first_jpeg.expect("an image")).unwrap();
    let (from_jpeg, from_png) = (ffmpeg_rgb(&jpeg), ffmpeg_rgb(&ann.join("frame_000000.png")));
    assert_eq!((from_jpeg.len(), from_png.len()), (640 * 480 * 3, 640 * 480 * 3));
    let mean = from_jpeg.iter().zip(&from_png).map(|(a, b)| f64::from(a.abs_diff(*b))).sum::<f64>() / from_png.len() as f64;
    assert!(mean < 3.0, "the JPEG is {mean:.2} levels off the PNG on average");
    // JointState positions are the readings' angles, unwrapped.
    let mut prev: Option<Vec<f64>> = None;
    for (frame, (names, pos, vel)) in readings.iter().zip(&joints) {
        assert_eq!(names, &["m3-1/left".to_string(), "m3-1/right".to_string()]);
        for (i, w) in frame.robots[0].wheels.iter().enumerate() {
            assert_eq!(w.status, WheelStatus::Ok);
            let a = w.angle_rad.unwrap();
            assert!((pos[i].rem_euclid(TAU) - a).abs() < 1e-9, "frame {}: {} vs {a}", frame.frame, pos[i]);
            if let Some(p) = &prev {
                assert!((pos[i] - p[i]).abs() <= std::f64::consts::PI + 1e-9, "unwrapped steps stay within half a turn");
                assert!((vel[i] - (pos[i] - p[i]) * 30.0).abs() < 1e-6 * vel[i].abs().max(1.0), "velocity from the frame before");
            } else {
                assert!(vel[i].is_nan());
            }
        }
        prev = Some(pos.clone());
    }
    // The demo's wheels turn: at least one has left its first turn.
    let last = &joints.last().unwrap().1;
    assert!(last.iter().zip(&joints[0].1).any(|(l, f)| (l - f).abs() > 1.0), "{last:?}");
}

#[test]
fn udp_sends_every_readings_line() {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(std::time::Duration::from_secs(30))).unwrap();
    let addr = socket.local_addr().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.jsonl");
    read_demo(&["--max-frames", "5", "--out", s(&out), "--udp", &addr]);
    let mut buf = [0u8; 65536];
    for i in 0..5u64 {
        let n = socket.recv(&mut buf).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&buf[..n]).unwrap();
        assert_eq!(v["frame"].as_u64(), Some(i));
        assert_eq!(v["robots"][0]["wheels"].as_array().unwrap().len(), 2);
    }
    let err = fails(&["read", "--udp", "not an address", "--max-frames", "1"]);
    assert!(err.contains("--udp"), "{err}");
    let err = fails(&["read", "--mcap", "/no/such/dir/r.mcap", "--max-frames", "1"]);
    assert!(err.contains("/no/such/dir/r.mcap"), "{err}");
}
