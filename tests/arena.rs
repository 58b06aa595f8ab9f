//! Several cameras, one world, end to end on the simulator's two-camera
//! arena: `world locate` against each camera's true pose, two `read
//! --ros2 --camera-pose` processes and `fuse` as separate processes over
//! Zenoh on 127.0.0.1 (Zenoh's Python package as the router, multicast and
//! gossip off, every wait bounded), the fused stream against the world's
//! truth, a camera killed mid-run, and bad world and camera-pose files.

mod common;
use common::*;

use codewheel::output::read_json_lines;
use codewheel::readings::FrameReadings;
use codewheel::world::CameraPose;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The longest any wait here takes before the test fails.
const PATIENCE: Duration = Duration::from_secs(150);
/// Frames of the arena clip: the robot crosses from one view to the other.
const FRAMES: usize = 90;

/// Zenoh's Python router and listener (tests/ros2/listen.py) on `port`.
fn router(port: u16, seconds: u32, out: &Path) -> Child {
    zenoh_listener(port, seconds, 1_000_000, out)
}

fn wait(child: &mut Child, what: &str) -> std::process::ExitStatus {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(started.elapsed() < PATIENCE, "{what} did not end");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn signal(child: &Child, sig: &str) {
    assert!(Command::new("kill").args([sig, &child.id().to_string()]).status().unwrap().success());
}

/// The two-camera arena.
fn arena(dir: &Path) -> PathBuf {
    arena_of(dir, 2, FRAMES)
}

/// An arena of `cameras` cameras, `frames` frames, each camera's frames as a video.
fn arena_of(dir: &Path, cameras: usize, frames: usize) -> PathBuf {
    let out = dir.join(format!("arena{cameras}"));
    let o = simulate_demo(&[
        "--cameras",
        &cameras.to_string(),
        "--frames",
        &frames.to_string(),
        "--speed",
        "0.4",
        "--noise",
        "0.3",
        "--supersample",
        "2",
        "--seed",
        "4",
        "--no-png",
        "--video",
        "video.mp4",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn cam(arena: &Path, k: usize, file: &str) -> PathBuf {
    arena.join(format!("cam{k}")).join(file)
}

fn locate(arena: &Path, k: usize) -> PathBuf {
    let out = cam(arena, k, "located.yaml");
    ok(&[
        "world",
        "locate",
        s(&cam(arena, k, "video.mp4")),
        "--world",
        s(&arena.join("world.yaml")),
        "--calib",
        s(&cam(arena, k, "calib.yaml")),
        "--out",
        s(&out),
    ]);
    out
}

fn reader(arena: &Path, k: usize, port: u16, out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["read", s(&cam(arena, k, "video.mp4")), "--rig", s(&root("fixtures/demo/rig.json"))])
        .args(["--calib", s(&cam(arena, k, "calib.yaml")), "--camera-pose", s(&cam(arena, k, "located.yaml"))])
        .args(["--out", s(out), "--ros2", "--zenoh-connect", &format!("tcp/127.0.0.1:{port}")])
        .env_remove("ROS_DOMAIN_ID")
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn fuse(arena: &Path, port: u16, out: &Path, err: &Path) -> Child {
    fuse_of(arena, "cam0,cam1", port, out, err)
}

fn fuse_of(arena: &Path, cameras: &str, port: u16, out: &Path, err: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_codewheel"))
        .args(["fuse", "--cameras", cameras, "--world", s(&arena.join("world.yaml")), "--out", s(out), "--ros2"])
        .args(["--zenoh-connect", &format!("tcp/127.0.0.1:{port}"), "--duration", "120", "--silence", "1.5"])
        .env_remove("ROS_DOMAIN_ID")
        .stderr(std::fs::File::create(err).unwrap())
        .spawn()
        .unwrap()
}

/// What a whole run of an arena's cameras gave: `fuse`'s exit status and
/// stderr, the paths of the fused lines, of each reader's lines and of what
/// the router heard.
struct ArenaRun {
    fuse_status: std::process::ExitStatus,
    fuse_err: String,
    fused: PathBuf,
    outs: Vec<PathBuf>,
    heard: PathBuf,
}

/// Runs `cameras` located cameras of `arena` over Zenoh on 127.0.0.1: the
/// router (recording what it hears, at most `router_s` seconds), `fuse`,
/// then one reader a camera; `fuse` is stopped by SIGINT once the readers
/// are done and its last lines are in.
fn run_arena(dir: &Path, arena: &Path, cameras: usize, router_s: u32) -> ArenaRun {
    let port = free_port();
    let heard = dir.join("heard.jsonl");
    let mut listener = router(port, router_s, &heard);
    let (fused, err) = (dir.join("fused.jsonl"), dir.join("fuse.err"));
    let names: Vec<String> = (0..cameras).map(|k| format!("cam{k}")).collect();
    let mut fuser = fuse_of(arena, &names.join(","), port, &fused, &err);
    std::thread::sleep(Duration::from_millis(800));
    let outs: Vec<PathBuf> = (0..cameras).map(|k| dir.join(format!("cam{k}.jsonl"))).collect();
    let mut readers: Vec<Child> = (0..cameras).map(|k| reader(arena, k, port, &outs[k])).collect();
    for (k, r) in readers.iter_mut().enumerate() {
        assert!(wait(r, "a reader").success(), "cam{k}'s read failed");
    }
    std::thread::sleep(Duration::from_millis(2500));
    signal(&fuser, "-INT");
    let fuse_status = wait(&mut fuser, "fuse");
    signal(&listener, "-INT");
    wait(&mut listener, "the router");
    ArenaRun { fuse_status, fuse_err: std::fs::read_to_string(&err).unwrap(), fused, outs, heard }
}

/// A wheel's error against the truth, radians on the circle.
fn angle_error(a: f64, b: f64) -> f64 {
    ((a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI).abs()
}

/// One bit of the demo's codebook, radians.
fn bit_rad() -> f64 {
    let rig = codewheel::rig::Rig::load(root("fixtures/demo/rig.json")).unwrap();
    std::f64::consts::TAU / rig.robots[0].wheels[0].codebook.length() as f64
}

/// Per truth frame, whether each wheel of `readings` (matched by frame) is within one bit.
fn within_one_bit(truth: &[FrameReadings], readings: &[FrameReadings]) -> Vec<Option<bool>> {
    let bit = bit_rad();
    let mut out = Vec::new();
    for t in truth {
        let r = readings.iter().find(|r| r.frame == t.frame);
        for tr in &t.robots {
            for tw in &tr.wheels {
                let got = r
                    .and_then(|r| r.robots.iter().find(|x| x.name == tr.name))
                    .and_then(|x| x.wheels.iter().find(|w| w.name == tw.name))
                    .and_then(|w| w.read_angle());
                out.push(got.map(|g| angle_error(g, tw.angle_rad.unwrap()) <= bit));
            }
        }
    }
    out
}

#[test]
fn two_cameras_locate_read_and_fuse_into_one_world_stream() {
    let dir = tempfile::tempdir().unwrap();
    let arena = arena(dir.path());
    // Each camera within 0.2 degrees and 2 mm of its true pose.
    for k in 0..2 {
        let found = CameraPose::load(locate(&arena, k)).unwrap();
        let truth = CameraPose::load(cam(&arena, k, "camera-pose.yaml")).unwrap();
        let d = (found.world_from_camera.translation() - truth.world_from_camera.translation()).norm();
        let a = found.world_from_camera.rotation_angle_to(&truth.world_from_camera).to_degrees();
        assert!(d < 0.002 && a < 0.2, "cam{k}: {d} m, {a} deg");
        assert!(found.position_sigma_m > 0.0 && found.position_sigma_m < 0.005, "{}", found.position_sigma_m);
        assert!(found.tags.len() >= 6, "{:?}", found.tags);
    }
    let ArenaRun { fuse_status, fuse_err: err, fused: fused_path, outs, heard } = run_arena(dir.path(), &arena, 2, 100);
    assert_eq!(fuse_status.code(), Some(130), "{err}");

    let truth = read_json_lines(arena.join("truth.jsonl")).unwrap();
    let fused = read_json_lines(&fused_path).unwrap();
    assert_eq!(fused.len(), FRAMES, "{err}");
    assert!(err.contains("fuse: 180 lines received"), "{err}");
    let singles: Vec<Vec<FrameReadings>> = outs.iter().map(|o| read_json_lines(o).unwrap()).collect();
    // Every robot in every frame where a camera sees it whole, its world pose within 3 mm.
    let mut handover = false;
    for (t, f) in truth.iter().zip(&fused) {
        assert_eq!(t.frame, f.frame);
        for tr in t.robots.iter().filter(|r| !r.views.as_ref().unwrap().is_empty()) {
            let fr = f.robots.iter().find(|r| r.name == tr.name).unwrap_or_else(|| panic!("frame {}: {} lost", t.frame, tr.name));
            let d = (nalgebra::Vector3::from(fr.position.unwrap()) - nalgebra::Vector3::from(tr.position.unwrap())).norm();
            assert!(d < 0.003, "frame {}: {d} m", t.frame);
            handover |= fr.views.as_ref().unwrap().len() == 2;
        }
    }
    assert!(handover, "the robot was never seen by both cameras");
    // >= 99% of the wheels within one bit, and no single camera better.
    let score = |v: &[Option<bool>]| v.iter().filter(|x| **x == Some(true)).count();
    let fused_ok = within_one_bit(&truth, &fused);
    assert!(score(&fused_ok) as f64 >= 0.99 * fused_ok.len() as f64, "{} of {}", score(&fused_ok), fused_ok.len());
    for (k, single) in singles.iter().enumerate() {
        let cam_truth = read_json_lines(cam(&arena, k, "truth.jsonl")).unwrap();
        let mine = within_one_bit(&cam_truth, single);
        assert!(score(&fused_ok) >= score(&mine), "cam{k} alone reads {} wheels right, fused {}", score(&mine), score(&fused_ok));
    }
    // One track across the handover: the fused turn rate follows the truth's, frame by frame, with no jump.
    let mut rated = 0;
    for (pair, fpair) in truth.windows(2).zip(fused.windows(2)) {
        let (a, b) = (&pair[0].robots[0].wheels[0], &pair[1].robots[0].wheels[0]);
        let true_rate = ((b.angle_rad.unwrap() - a.angle_rad.unwrap() + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI)
            / (pair[1].time_s - pair[0].time_s);
        let Some(rate) = fpair[1].robots.first().and_then(|r| r.wheels[0].rate_rad_s) else { continue };
        assert!((rate - true_rate).abs() < 2.0, "frame {}: fused rate {rate} rad/s, truth {true_rate}", pair[1].frame);
        rated += 1;
    }
    assert!(rated >= FRAMES - 2, "{rated}");
    // An outside reader (rosbags) decodes the fused node's world poses and the readers' /tf from world.
    let heard: Vec<Value> = std::fs::read_to_string(&heard).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let world_poses: Vec<&Value> = heard.iter().filter(|r| r["topic"] == "/arena/codewheel/tags/m3_1").collect();
    assert!(world_poses.len() >= 80, "{}", world_poses.len());
    assert!(world_poses.iter().all(|p| p["hash_ok"] == true && p["message"]["header"]["frame_id"] == "world"));
    let tf_from_world = heard
        .iter()
        .filter(|r| r["topic"] == "/tf")
        .flat_map(|r| r["message"]["transforms"].as_array().cloned().unwrap_or_default())
        .filter(|t| t["header"]["frame_id"] == "world" && t["child_frame_id"] == "cam0")
        .count();
    assert!(tf_from_world >= 80, "{tf_from_world}");
}

#[test]
fn a_camera_killed_mid_run_leaves_the_others_fused() {
    let dir = tempfile::tempdir().unwrap();
    let arena = arena(dir.path());
    for k in 0..2 {
        locate(&arena, k);
    }
    let port = free_port();
    let heard = dir.path().join("heard.jsonl");
    let mut listener = router(port, 100, &heard);
    let (fused_path, fuse_err) = (dir.path().join("fused.jsonl"), dir.path().join("fuse.err"));
    let mut fuser = fuse(&arena, port, &fused_path, &fuse_err);
    std::thread::sleep(Duration::from_millis(800));
    let outs: Vec<PathBuf> = (0..2).map(|k| dir.path().join(format!("cam{k}.jsonl"))).collect();
    // cam1 reads slowly and is killed after a third of its frames.
    let mut slow = reader(&arena, 1, port, &outs[1]);
    std::thread::sleep(Duration::from_millis(300));
    let mut fast = reader(&arena, 0, port, &outs[0]);
    let started = Instant::now();
    while std::fs::read_to_string(&outs[1]).map_or(0, |t| t.lines().count()) < FRAMES / 3 {
        assert!(started.elapsed() < PATIENCE, "cam1 did not read");
        std::thread::sleep(Duration::from_millis(5));
    }
    signal(&slow, "-KILL");
    wait(&mut slow, "the killed reader");
    assert!(wait(&mut fast, "cam0's reader").success());
    std::thread::sleep(Duration::from_millis(2500));
    signal(&fuser, "-TERM");
    assert_eq!(wait(&mut fuser, "fuse").code(), Some(143));
    signal(&listener, "-INT");
    wait(&mut listener, "the router");
    let err = std::fs::read_to_string(&fuse_err).unwrap();
    assert!(err.contains("camera cam1 has gone silent"), "{err}");
    let fused = read_json_lines(&fused_path).unwrap();
    let cam0 = read_json_lines(&outs[0]).unwrap();
    // Every robot cam0 saw is in the fused stream, at cam0's stamp.
    for line in cam0.iter().filter(|l| !l.robots.is_empty()) {
        let t = line.stamp_s.unwrap();
        let f = fused.iter().find(|f| (f.stamp_s.unwrap() - t).abs() < 0.02).unwrap_or_else(|| panic!("stamp {t} not fused: {err}"));
        assert!(f.robots.iter().any(|r| r.name == line.robots[0].name && r.views.as_ref().unwrap().contains(&"cam0".to_string())));
    }
}

#[test]
fn bad_world_and_camera_pose_files_are_refused_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("world.yaml");
    std::fs::write(&world, "format: codewheel-world/1\ntag_family: tag36h11\ntags:\n  - {id: 10, size: 0.08, position: [0, 0, 0]}\n")
        .unwrap();
    let pose = dir.path().join("pose.yaml");
    std::fs::write(&pose, "format: codewheel-camera-pose/1\ncamera_name: cam0\n").unwrap();
    let video = root("fixtures/demo/demo.mp4");
    let calib = root("calib/sim-640x480.yaml");
    let out = dir.path().join("out.yaml");
    let err = fails(&["world", "locate", s(&video), "--world", s(&world), "--calib", s(&calib), "--out", s(&out)]);
    assert!(err.contains(s(&world)) && err.contains("rotation"), "{err}");
    let err = fails(&["read", s(&video), "--rig", s(&root("fixtures/demo/rig.json")), "--calib", s(&calib), "--camera-pose", s(&pose)]);
    assert!(err.contains(s(&pose)) && err.contains("missing field"), "{err}");
    // The demo sees no floor tag of a good world: refused, saying how many were seen.
    std::fs::write(
        &world,
        "format: codewheel-world/1\ntag_family: tag36h11\ntags:\n  - {id: 10, size: 0.08, position: [0, 0, 0], rotation: [0, 0, 0]}\n",
    )
    .unwrap();
    let err = fails(&["world", "locate", s(&video), "--world", s(&world), "--calib", s(&calib), "--out", s(&out)]);
    assert!(err.contains("0 of the world's 1 floor tags") && err.contains("tag 0"), "{err}");
    assert!(!out.exists());
    // The output may not be an input.
    let err = fails(&["world", "locate", s(&video), "--world", s(&world), "--calib", s(&calib), "--out", s(&world)]);
    assert!(err.contains("input"), "{err}");
}

#[test]
fn four_cameras_in_a_grid_are_each_located_within_two_millimetres() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("arena4");
    let o = simulate_demo(&["--cameras", "4", "--frames", "3", "--noise", "0.3", "--supersample", "2", "--seed", "2", "--out", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut centres = Vec::new();
    for k in 0..4 {
        let located = cam(&out, k, "located.yaml");
        let frames = cam(&out, k, "frame_*.png");
        ok(&[
            "world",
            "locate",
            s(&frames),
            "--world",
            s(&out.join("world.yaml")),
            "--calib",
            s(&cam(&out, k, "calib.yaml")),
            "--out",
            s(&located),
        ]);
        let found = CameraPose::load(&located).unwrap();
        let truth = CameraPose::load(cam(&out, k, "camera-pose.yaml")).unwrap();
        let d = (found.world_from_camera.translation() - truth.world_from_camera.translation()).norm();
        let a = found.world_from_camera.rotation_angle_to(&truth.world_from_camera).to_degrees();
        assert!(d < 0.002 && a < 0.2, "cam{k}: {d} m, {a} deg");
        centres.push(truth.world_from_camera.translation());
    }
    // A 2 x 2 grid: four distinct corners of one rectangle.
    let (xs, ys): (Vec<f64>, Vec<f64>) = centres.iter().map(|c| (c.x, c.y)).unzip();
    assert!(xs.iter().filter(|x| **x > 0.0).count() == 2 && ys.iter().filter(|y| **y > 0.0).count() == 2, "{centres:?}");
}

#[test]
fn four_cameras_fuse_into_one_stream_with_every_robot_in_every_frame() {
    const FOUR_FRAMES: usize = 60;
    let dir = tempfile::tempdir().unwrap();
    let arena = arena_of(dir.path(), 4, FOUR_FRAMES);
    for k in 0..4 {
        locate(&arena, k);
    }
    let ArenaRun { fuse_err: err, fused: fused_path, .. } = run_arena(dir.path(), &arena, 4, 120);
    let truth = read_json_lines(arena.join("truth.jsonl")).unwrap();
    let fused = read_json_lines(&fused_path).unwrap();
    assert_eq!(fused.len(), FOUR_FRAMES, "{err}");
    let mut cameras_seen = std::collections::BTreeSet::new();
    for (t, f) in truth.iter().zip(&fused) {
        for tr in t.robots.iter().filter(|r| !r.views.as_ref().unwrap().is_empty()) {
            let fr = f.robots.iter().find(|r| r.name == tr.name).unwrap_or_else(|| panic!("frame {}: {} lost: {err}", t.frame, tr.name));
            let d = (nalgebra::Vector3::from(fr.position.unwrap()) - nalgebra::Vector3::from(tr.position.unwrap())).norm();
            assert!(d < 0.003, "frame {}: {d} m", t.frame);
            cameras_seen.extend(fr.views.clone().unwrap());
        }
    }
    assert!(cameras_seen.len() >= 2, "the robot stayed in one view: {cameras_seen:?}");
    let fused_ok = within_one_bit(&truth, &fused);
    let right = fused_ok.iter().filter(|x| **x == Some(true)).count();
    assert!(right as f64 >= 0.99 * fused_ok.len() as f64, "{right} of {}", fused_ok.len());
}
