//! `read --foxglove` with a real client: npm's `@foxglove/ws-protocol`
//! (FoxgloveClient over `ws`, in Node) subscribes on loopback to every
//! channel of a `codewheel read` of the committed demo, decodes the CDR with
//! `@foxglove/rosmsg2-serialization` and the schema texts the server sends
//! (parsed by `@foxglove/rosmsg`), and what it received is checked against
//! the readings JSONL of the same run. The npm packages (tests/node) are
//! installed into target/node-foxglove by `make deps`, or here when missing;
//! the test skips, saying so, only when npm cannot install them.

mod common;
use common::*;

use nalgebra::{UnitQuaternion, Vector3};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::mpsc;

/// The npm packages of tests/node, installed; `None` (and why) when npm
/// cannot install them.
fn node_modules() -> Result<PathBuf, String> {
    let dir = root("target/node-foxglove");
    let modules = dir.join("node_modules");
    let wanted = ["@foxglove/ws-protocol", "@foxglove/rosmsg2-serialization", "@foxglove/rosmsg", "ws"];
    let lock_same = std::fs::read(dir.join("package-lock.json")).ok() == std::fs::read(root("tests/node/package-lock.json")).ok();
    if lock_same && wanted.iter().all(|p| modules.join(p).join("package.json").exists()) {
        return Ok(modules);
    }
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for f in ["package.json", "package-lock.json"] {
        std::fs::copy(root("tests/node").join(f), dir.join(f)).map_err(|e| format!("{f}: {e}"))?;
    }
    let out = Command::new("npm")
        .args(["ci", "--no-audit", "--no-fund", "--loglevel=error"])
        .current_dir(&dir)
        .output()
        .map_err(|e| format!("npm cannot run ({e})"))?;
    if !out.status.success() {
        return Err(format!("npm ci failed: {}", String::from_utf8_lossy(&out.stderr)));
    }
    Ok(modules)
}

fn f64s(v: &Value) -> Vec<Option<f64>> {
    v.as_array().expect("an array").iter().map(Value::as_f64).collect()
}

fn stamp_ns(header: &Value) -> u64 {
    let t = &header["stamp"];
    t["sec"].as_u64().expect("sec") * 1_000_000_000 + t["nanosec"].as_u64().expect("nanosec")
}

fn frame_ns(line: &Value) -> u64 {
    (line["time_s"].as_f64().expect("time_s") * 1e9).round() as u64
}

#[test]
fn a_foxglove_client_receives_every_topic_of_the_demo() {
    let modules = match node_modules() {
        Ok(m) => m,
        Err(why) => {
            eprintln!("SKIPPED: the Foxglove client's npm packages cannot be installed: {why}");
            return;
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let jsonl = dir.path().join("r.jsonl");
    let mut read = Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["read", "--out", s(&jsonl), "--foxglove", "127.0.0.1:0", "--foxglove-wait"])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("run codewheel");
    // The server says where it listens (port 0: a free port) before it waits.
    let (tx, rx) = mpsc::channel();
    let stderr = read.stderr.take().expect("piped");
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(url) = line.split_whitespace().find(|w| w.starts_with("ws://")) {
                let _ = tx.send(url.to_string());
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let Ok(url) = rx.recv() else {
        let _ = read.wait();
        panic!("no server address: {}", reader.join().unwrap());
    };
    let client = Command::new("node")
        .arg(root("tests/node/foxglove-client.cjs"))
        .args([url.as_str(), "60"])
        .env("NODE_PATH", &modules)
        .output()
        .expect("run node");
    if !client.status.success() {
        // A client that never subscribed would leave the server waiting.
        let _ = read.kill();
    }
    let status = read.wait().expect("codewheel ends");
    let err = reader.join().unwrap();
    assert!(client.status.success(), "client: {}", String::from_utf8_lossy(&client.stderr));
    assert!(status.success(), "{err}");
    assert!(err.contains("Foxglove server ws://127.0.0.1:") && err.contains("closed (1 client connected)"), "{err}");
    let got: Value = serde_json::from_slice(&client.stdout).expect("the client's report");
    assert_eq!(got["errors"], serde_json::json!([]), "the client decoded everything");

    // Every topic of the MCAP recording, with its schema and encodings.
    let mut channels: Vec<(String, String, String, String)> = got["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let f = |k: &str| c[k].as_str().unwrap_or_default().to_string();
            (f("topic"), f("encoding"), f("schemaName"), f("schemaEncoding"))
        })
        .collect();
    channels.sort();
    let want = |t: &str, e: &str, n: &str, se: &str| (t.to_string(), e.to_string(), n.to_string(), se.to_string());
    assert_eq!(
        channels,
        vec![
            want("/codewheel/image_annotated", "cdr", "sensor_msgs/msg/CompressedImage", "ros2msg"),
            want("/codewheel/joint_states", "cdr", "sensor_msgs/msg/JointState", "ros2msg"),
            want("/codewheel/readings", "json", "codewheel/FrameReadings", "jsonschema"),
            want("/codewheel/tags/m3-1", "cdr", "geometry_msgs/msg/PoseStamped", "ros2msg"),
        ]
    );

    let lines: Vec<Value> =
        std::fs::read_to_string(&jsonl).unwrap().lines().map(|l| serde_json::from_str(l).expect("a readings line")).collect();
    assert_eq!(lines.len(), 60);
    let messages = got["messages"].as_array().unwrap();
    let on = |topic: &str| messages.iter().filter(move |m| m["topic"] == topic).collect::<Vec<_>>();
    let log_ns = |m: &Value| m["timestamp"].as_str().and_then(|t| t.parse::<u64>().ok()).expect("a log time");

    // The readings: every line, the same as the file's (as readings: the
    // client's JSON writes 1.0 as 1).
    let as_readings = |v: &Value| serde_json::from_value::<codewheel::readings::FrameReadings>(v.clone()).expect("a readings line");
    let readings = on("/codewheel/readings");
    assert_eq!(readings.iter().map(|m| as_readings(&m["msg"])).collect::<Vec<_>>(), lines.iter().map(as_readings).collect::<Vec<_>>());

    // The joint states: a frame's wheels read, by name, at their angles
    // (unwrapped: the same modulo a turn, no step over half a turn), stamped
    // with the frame time.
    let joints = on("/codewheel/joint_states");
    let read_lines: Vec<&Value> = lines
        .iter()
        .filter(|l| {
            l["robots"].as_array().unwrap().iter().any(|r| r["wheels"].as_array().unwrap().iter().any(|w| w["status"] != "not_visible"))
        })
        .collect();
    assert_eq!(joints.len(), read_lines.len());
    assert!(joints.len() >= 55, "the demo reads its wheels in nearly every frame: {}", joints.len());
    let mut last: Option<Vec<Option<f64>>> = None;
    for (m, line) in joints.iter().zip(&read_lines) {
        let msg = &m["msg"];
        assert_eq!(stamp_ns(&msg["header"]), frame_ns(line));
        assert_eq!(log_ns(m), frame_ns(line));
        let mut names = Vec::new();
        let mut angles = Vec::new();
        for r in line["robots"].as_array().unwrap() {
            for w in r["wheels"].as_array().unwrap().iter().filter(|w| w["status"] != "not_visible") {
                names.push(Value::String(format!("{}/{}", r["name"].as_str().unwrap(), w["name"].as_str().unwrap())));
                angles.push(w["angle_rad"].as_f64().unwrap());
            }
        }
        assert_eq!(msg["name"], Value::Array(names));
        let positions = f64s(&msg["position"]);
        assert_eq!(positions.len(), angles.len());
        for (p, a) in positions.iter().zip(&angles) {
            let p = p.expect("a position");
            let off = (p - a) / std::f64::consts::TAU;
            assert!((off - off.round()).abs() < 1e-9, "position {p} is not the angle {a} plus whole turns");
        }
        if let Some(prev) = &last {
            for (p, q) in positions.iter().zip(prev) {
                assert!((p.unwrap() - q.unwrap()).abs() <= std::f64::consts::PI, "unwrapped");
            }
        }
        assert_eq!(msg["velocity"].as_array().unwrap().len(), angles.len());
        last = Some(positions);
    }

    // The tag poses: the readings' translation and rotation, in frame `camera`.
    let poses = on("/codewheel/tags/m3-1");
    let seen: Vec<&Value> = lines.iter().filter(|l| !l["robots"].as_array().unwrap().is_empty()).collect();
    assert_eq!(poses.len(), seen.len());
    for (m, line) in poses.iter().zip(&seen) {
        let (msg, robot) = (&m["msg"], &line["robots"][0]);
        assert_eq!(msg["header"]["frame_id"], "camera");
        assert_eq!(stamp_ns(&msg["header"]), frame_ns(line));
        let p = &msg["pose"]["position"];
        let t = f64s(&robot["tvec"]);
        assert_eq!([p["x"].as_f64(), p["y"].as_f64(), p["z"].as_f64()], [t[0], t[1], t[2]]);
        let r = f64s(&robot["rvec"]);
        let want = UnitQuaternion::from_scaled_axis(Vector3::new(r[0].unwrap(), r[1].unwrap(), r[2].unwrap()));
        let o = &msg["pose"]["orientation"];
        let q = [o["x"].as_f64().unwrap(), o["y"].as_f64().unwrap(), o["z"].as_f64().unwrap(), o["w"].as_f64().unwrap()];
        let dot = q[0] * want.i + q[1] * want.j + q[2] * want.k + q[3] * want.w;
        assert!((dot.abs() - 1.0).abs() < 1e-9, "orientation {q:?} is the tag's rotation {r:?}");
    }

    // The annotated images: one JPEG per frame, stamped.
    let images = on("/codewheel/image_annotated");
    assert_eq!(images.len(), 60);
    for (m, line) in images.iter().zip(&lines) {
        let msg = &m["msg"];
        assert_eq!((msg["format"].as_str(), msg["jpeg_magic"].as_bool()), (Some("jpeg"), Some(true)));
        assert!(msg["bytes"].as_u64().unwrap() > 1000, "a whole frame");
        assert_eq!(stamp_ns(&msg["header"]), frame_ns(line));
    }
}

#[test]
fn foxglove_flags_are_checked() {
    let err = fails(&["read", "--foxglove-wait", "--max-frames", "1"]);
    assert!(err.contains("--foxglove"), "{err}");
    let err = fails(&["read", "--foxglove", "nowhere", "--max-frames", "1"]);
    assert!(err.contains("--foxglove") && err.contains("nowhere") && err.contains("HOST:PORT"), "{err}");
}

#[test]
fn without_a_client_the_run_ends_by_itself() {
    // No client ever connects: nothing waits, and the server closes at the end.
    let out = codewheel(&["read", "--foxglove", "127.0.0.1:0", "--max-frames", "3"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("3 frames") && err.contains("closed (0 clients connected)"), "{err}");
}

#[test]
fn the_layout_shows_the_served_topics() {
    let text = std::fs::read_to_string(root("docs/foxglove-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    for key in ["configById", "layout", "globalVariables", "userNodes", "playbackConfig"] {
        assert!(layout.get(key).is_some(), "a Foxglove layout has {key}");
    }
    // Every panel of the layout tree has its configuration, and no other.
    fn panels(node: &Value, out: &mut Vec<String>) {
        match node {
            Value::String(id) => out.push(id.clone()),
            Value::Object(split) => {
                panels(&split["first"], out);
                panels(&split["second"], out);
            }
            other => panic!("not a layout node: {other}"),
        }
    }
    let mut ids = Vec::new();
    panels(&layout["layout"], &mut ids);
    ids.sort();
    let config = layout["configById"].as_object().unwrap();
    assert_eq!(ids, config.keys().cloned().collect::<Vec<_>>());
    let of = |kind: &str| config.iter().find(|(id, _)| id.starts_with(&format!("{kind}!"))).map(|(_, c)| c).expect(kind);
    assert_eq!(of("Image")["imageMode"]["imageTopic"], codewheel::output::mcap::IMAGE);
    let paths: Vec<&str> = of("Plot")["paths"].as_array().unwrap().iter().map(|p| p["value"].as_str().unwrap()).collect();
    let rig = codewheel::rig::Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let wheels: usize = rig.robots.iter().map(|r| r.wheels.len()).sum();
    let want: Vec<String> = (0..wheels).map(|i| format!("{}.position[{i}]", codewheel::output::mcap::JOINT_STATES)).collect();
    assert_eq!(paths, want, "a plot line per wheel of the demo");
    let topics: Vec<&String> = of("3D")["topics"].as_object().unwrap().keys().collect();
    let tags: Vec<String> = rig.robots.iter().map(|r| codewheel::output::topics::tag_topic(&r.name)).collect();
    assert_eq!(topics, tags.iter().collect::<Vec<_>>(), "the 3D panel shows every robot's tag");
}
