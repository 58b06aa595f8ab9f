//! `read --ros2` and `echo` against outside clients, on the loopback
//! address only (multicast scouting and gossip off, every wait bounded):
//! - Zenoh's own Python package as the router and listener, with rosbags'
//!   CDR reader and RIHS01 hashes (tests/ros2/listen.py): the keys, the
//!   liveliness tokens, an attachment on every message, every payload
//!   decoded and equal to the JSON Lines of the same run;
//! - codewheel's own `echo` against the same run;
//! - a router that appears late and one that goes away mid-run: the files
//!   lose nothing, and publishing resumes.

mod common;
use common::*;

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The longest any wait here takes before the test fails.
const PATIENCE: Duration = Duration::from_secs(120);
/// A fixed time 0 for the demo's stamps (2024-05-01T12:00:00Z).
const START: &str = "1714564800";
const START_NS: u64 = 1_714_564_800_000_000_000;

/// The Python router and listener on `port`, for at most `seconds` or
/// until `count` readings messages; returns once it listens.
fn listener(port: u16, seconds: u32, count: u32, out: &Path) -> Child {
    zenoh_listener(port, seconds, count, out)
}

/// Waits for the listener to end and reads what it wrote.
fn records(mut child: Child, out: &Path) -> Vec<Value> {
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(started.elapsed() < PATIENCE, "the listener did not end");
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(child.wait().unwrap().success(), "the listener failed");
    let text = std::fs::read_to_string(out).unwrap();
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn demo_read(extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_codewheel"));
    c.args(["read", s(&root("fixtures/demo/demo.mp4")), "--rig", s(&root("fixtures/demo/rig.json"))])
        .args(["--calib", s(&root("calib/sim-640x480.yaml")), "--start-time", START])
        .args(extra)
        .env_remove("ROS_DOMAIN_ID");
    c
}

fn samples<'a>(records: &'a [Value], topic: &str) -> Vec<&'a Value> {
    records.iter().filter(|r| r["kind"] == "sample" && r["topic"] == topic).collect()
}

fn stamp_ns(header: &Value) -> u64 {
    header["stamp"]["sec"].as_u64().unwrap() * 1_000_000_000 + header["stamp"]["nanosec"].as_u64().unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

#[test]
fn an_outside_zenoh_client_sees_the_node_and_decodes_every_message() {
    let dir = tempfile::tempdir().unwrap();
    let (port, out, listened) = (free_port(), dir.path().join("r.jsonl"), dir.path().join("heard.jsonl"));
    let child = listener(port, 90, 60, &listened);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = demo_read(&["--out", s(&out), "--ros2", "--zenoh-connect", &endpoint, "--zenoh-listen", "tcp/127.0.0.1:0"]).output().unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(err.contains("ROS 2 node /codewheel on domain 0") && err.contains("messages published"), "{err}");
    let heard = records(child, &listened);
    let errors: Vec<&Value> = heard.iter().filter(|r| r["kind"] == "error").collect();
    assert!(errors.is_empty(), "messages the outside reader could not decode: {errors:?}");
    let lines = codewheel::output::read_json_lines(&out).unwrap();
    assert_eq!(lines.len(), 60);

    // The node's and each publisher's token, with rmw_zenoh's layout and QoS.
    let tokens: Vec<&str> = heard.iter().filter(|r| r["kind"] == "token").map(|r| r["key"].as_str().unwrap()).collect();
    let node = tokens.iter().find(|t| t.ends_with("/NN/%/%/codewheel")).unwrap_or_else(|| panic!("no node token in {tokens:?}"));
    let zid = node.split('/').nth(2).unwrap();
    for (topic, ty) in [
        ("%codewheel%joint_states", "sensor_msgs::msg::dds_::JointState_"),
        ("%codewheel%readings", "std_msgs::msg::dds_::String_"),
        ("%tf", "tf2_msgs::msg::dds_::TFMessage_"),
        ("%codewheel%tags%m3_1", "geometry_msgs::msg::dds_::PoseStamped_"),
    ] {
        let t = tokens
            .iter()
            .find(|t| t.contains(&format!("/MP/%/%/codewheel/{topic}/{ty}/RIHS01_")))
            .unwrap_or_else(|| panic!("no publisher token of {topic} in {tokens:?}"));
        assert!(t.starts_with(&format!("@ros2_lv/0/{zid}/0/")), "{t}");
        assert!(t.ends_with(if topic == "%tf" { "/::,100:,:,:,," } else { "/::,10:,:,:,," }), "{t}");
    }

    // Every message: its key's type hash is rosbags' RIHS01, an attachment
    // with sequence numbers from 1 and the gid of its publisher's token.
    let all: Vec<&Value> = heard.iter().filter(|r| r["kind"] == "sample").collect();
    assert!(all.iter().all(|r| r["hash_ok"] == true), "a type hash differs from rosbags'");
    for topic in ["/codewheel/joint_states", "/codewheel/readings", "/tf", "/codewheel/tags/m3_1"] {
        let got = samples(&heard, topic);
        assert_eq!(got.len(), 60, "{topic}: every frame");
        let key = got[0]["key"].as_str().unwrap();
        let mangled = format!("%{}", topic.trim_start_matches('/').replace('/', "%"));
        let token = tokens.iter().find(|t| t.contains(&format!("/codewheel/{mangled}/"))).unwrap();
        let gid = codewheel::ros2::names::gid(token);
        for (i, r) in got.iter().enumerate() {
            assert_eq!(r["key"], key);
            let hex = r["attachment_hex"].as_str().unwrap_or_else(|| panic!("{topic}: a message without an attachment"));
            let bytes: Vec<u8> = (0..hex.len()).step_by(2).map(|j| u8::from_str_radix(&hex[j..j + 2], 16).unwrap()).collect();
            let a = codewheel::ros2::attachment::Attachment::decode(&bytes).unwrap();
            assert_eq!(a.sequence_number, i as i64 + 1, "{topic}");
            assert_eq!(a.gid, gid, "{topic}: the gid of the publisher's token");
            assert!(a.source_timestamp_ns > 1_700_000_000_000_000_000, "{topic}: the publishing time");
        }
    }

    // The payloads, decoded by rosbags, against the JSON Lines of the run.
    let joints = samples(&heard, "/codewheel/joint_states");
    let readings = samples(&heard, "/codewheel/readings");
    let poses = samples(&heard, "/codewheel/tags/m3_1");
    let tf = samples(&heard, "/tf");
    for (i, line) in lines.iter().enumerate() {
        let want_stamp = START_NS + (line.time_s * 1e9).round() as u64;
        let read: Value = serde_json::from_str(readings[i]["message"]["data"].as_str().unwrap()).unwrap();
        assert_eq!(read, serde_json::to_value(line).unwrap(), "frame {i}: the readings line");
        let j = &joints[i]["message"];
        assert_eq!(stamp_ns(&j["header"]), want_stamp, "frame {i}");
        let robot = &line.robots[0];
        for (k, w) in robot.wheels.iter().enumerate() {
            assert_eq!(j["name"][k], format!("{}/{}", robot.name, w.name));
            let position = j["position"][k].as_f64().unwrap();
            let angle = w.read_angle().unwrap();
            assert!(close(position.rem_euclid(std::f64::consts::TAU), angle.rem_euclid(std::f64::consts::TAU)), "frame {i}");
        }
        let p = &poses[i]["message"];
        assert_eq!(p["header"]["frame_id"], "sim-640x480", "the calibration's camera name");
        assert_eq!(stamp_ns(&p["header"]), want_stamp);
        let t = &tf[i]["message"]["transforms"][0];
        assert_eq!((t["header"]["frame_id"].as_str(), t["child_frame_id"].as_str()), (Some("sim-640x480"), Some("m3-1")));
        for (axis, c) in ["x", "y", "z"].into_iter().enumerate() {
            assert!(close(p["pose"]["position"][c].as_f64().unwrap(), robot.tvec[axis]));
            assert!(close(t["transform"]["translation"][c].as_f64().unwrap(), robot.tvec[axis]));
        }
    }
}

#[test]
fn echo_prints_what_read_publishes() {
    let dir = tempfile::tempdir().unwrap();
    let (port, out, listened) = (free_port(), dir.path().join("r.jsonl"), dir.path().join("heard.jsonl"));
    let router = listener(port, 90, 60, &listened);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut echo = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["echo", "/codewheel/joint_states", "--zenoh-connect", &endpoint])
        .args(["--count", "60", "--timeout", "90"])
        .env_remove("ROS_DOMAIN_ID")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(echo.stderr.as_mut().unwrap()).read_line(&mut line).unwrap();
    assert!(line.starts_with("echo: /codewheel/joint_states"), "{line}");
    // The subscription reaches the router before the first frame is sent.
    std::thread::sleep(Duration::from_secs(1));
    let run = demo_read(&["--out", s(&out), "--ros2", "--zenoh-connect", &endpoint, "--zenoh-listen", "tcp/127.0.0.1:0"]).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let printed = echo.wait_with_output().unwrap();
    assert!(printed.status.success());
    let lines = codewheel::output::read_json_lines(&out).unwrap();
    let echoed: Vec<Value> = String::from_utf8_lossy(&printed.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(echoed.len(), 60, "every frame's joint states");
    for (line, e) in lines.iter().zip(&echoed) {
        let ns = e["stamp"]["sec"].as_u64().unwrap() * 1_000_000_000 + e["stamp"]["nanosec"].as_u64().unwrap();
        assert_eq!(ns, START_NS + (line.time_s * 1e9).round() as u64);
        assert_eq!(e["name"][0], "m3-1/left");
        let angle = line.robots[0].wheels[0].read_angle().unwrap();
        let p = e["position"][0].as_f64().unwrap();
        assert!(close(p.rem_euclid(std::f64::consts::TAU), angle.rem_euclid(std::f64::consts::TAU)));
    }
    records(router, &listened);
}

/// The demo looped `times` over as Motion JPEG.
fn looped_demo(dir: &Path, times: usize) -> PathBuf {
    let out = dir.join("long.avi");
    let loops = (times - 1).to_string();
    ffmpeg(&["-stream_loop", &loops, "-i", s(&root("fixtures/demo/demo.mp4")), "-c:v", "mjpeg", "-q:v", "3", s(&out)]);
    out
}

fn lines_in(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

#[test]
fn a_router_late_or_gone_loses_nothing_from_the_files_and_publishing_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let input = looped_demo(dir.path(), 40);
    let (port, out) = (free_port(), dir.path().join("r.jsonl"));
    let endpoint = format!("tcp/127.0.0.1:{port}");
    // About 40 frames a second: 2400 frames, 60 s, ended by SIGINT once both rounds are heard.
    let mut reader = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["read", s(&input), "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&root("calib/sim-640x480.yaml"))])
        .args(["--out", s(&out), "--ros2", "--zenoh-connect", &endpoint, "--zenoh-listen", "tcp/127.0.0.1:0", "--slow-down-ms", "25"])
        .env_remove("ROS_DOMAIN_ID")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while lines_in(&out) < 100 {
        assert!(started.elapsed() < PATIENCE && reader.try_wait().unwrap().is_none(), "the reader stopped early");
        std::thread::sleep(Duration::from_millis(50));
    }
    // The router comes late; then goes; then comes back.
    let mut heard_frames = Vec::new();
    for round in 0..2 {
        let listened = dir.path().join(format!("heard{round}.jsonl"));
        let before = lines_in(&out);
        let heard = records(listener(port, 30, 20, &listened), &listened);
        let frames: Vec<u64> = samples(&heard, "/codewheel/readings")
            .iter()
            .map(|r| serde_json::from_str::<Value>(r["message"]["data"].as_str().unwrap()).unwrap()["frame"].as_u64().unwrap())
            .collect();
        assert!(frames.len() >= 20, "round {round}: {} readings heard", frames.len());
        assert!(frames[0] as usize >= before, "round {round}: frame {} published before the router was there", frames[0]);
        heard_frames.push(frames);
    }
    assert!(heard_frames[1][0] > *heard_frames[0].last().unwrap());
    // SAFETY: a signal to the child this test started.
    unsafe { libc::kill(reader.id() as i32, libc::SIGINT) };
    let done = reader.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(130), "{err}");
    assert_eq!(err.matches("no Zenoh router or node answers").count(), 1, "said once: {err}");
    assert!(err.contains("connection to") && err.contains("is lost"), "{err}");
    // The file has every frame read, in order.
    let lines = codewheel::output::read_json_lines(&out).unwrap();
    assert!(lines.iter().enumerate().all(|(i, f)| f.frame == i as u64) && lines.len() > 200);
}

#[test]
fn bad_ros_2_names_and_endpoints_are_refused_before_the_first_frame() {
    for (flags, needle) in [
        (vec!["--ros2", "--ros2-node", "1node"], "starts with a digit"),
        (vec!["--ros2", "--ros2-namespace", "/a//b"], "empty part"),
        (vec!["--ros2", "--zenoh-connect", "udp/127.0.0.1:7447"], "tcp/HOST:PORT"),
        (vec!["--ros2-node", "n"], "need --ros2"),
    ] {
        let mut args = vec!["read", "--out", "/dev/null"];
        args.extend(flags);
        let err = fails(&args);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("frames in"), "no frame read: {err}");
    }
    let run = Command::new(env!("CARGO_BIN_EXE_codewheel")).args(["read", "--ros2"]).env("ROS_DOMAIN_ID", "x").output().unwrap();
    assert!(!run.status.success() && String::from_utf8_lossy(&run.stderr).contains("ROS_DOMAIN_ID"));
}
