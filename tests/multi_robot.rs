//! Many robots at once: the simulator's trajectories for up to 16 robots
//! (apart at every frame, in view), and `codewheel read` of a multi-robot
//! video, the same bytes on one worker thread as on several, within one
//! bit of the truth.

mod common;
use codewheel::camera::Camera;
use codewheel::output::read_json_lines;
use codewheel::readings::{FrameReadings, WheelStatus};
use codewheel::rig::Rig;
use codewheel::sim::scene::{camera_pose, footprint, in_view, trajectory};
use codewheel::sim::SceneOptions;
use common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};
use std::path::Path;

#[test]
fn trajectories_of_up_to_16_robots_stay_apart_and_in_view() {
    let dir = tempfile::tempdir().unwrap();
    // (robots, width, height, camera height in metres): crowded views, where
    // random circles find no room, at several resolutions and heights.
    for (n, w, h, height) in [(3, 1920, 1080, 1.2), (4, 1920, 1080, 1.5), (16, 1920, 1080, 2.4), (16, 3840, 2160, 2.4), (16, 640, 480, 2.2)]
    {
        let camera = Camera::load(scaled_calibration(dir.path(), w, h)).unwrap();
        let rig = Rig::load(many_robots_rig(dir.path(), n)).unwrap();
        let cfw = camera_pose(height, 0.0);
        let options = SceneOptions { wobble: 3f64.to_radians(), ..SceneOptions::default() };
        let frames = trajectory(&camera, &cfw, &rig, &options, 90, 30.0, 0.2, &mut ChaCha8Rng::seed_from_u64(7))
            .unwrap_or_else(|e| panic!("{n} robots at {w}x{h}, {height} m: {e}"));
        let foot: Vec<f64> = (0..n).map(|k| footprint(&rig, k)).collect();
        for f in &frames {
            assert_eq!(f.robots.len(), n);
            for a in &f.robots {
                assert!(
                    in_view(&camera, &cfw, &rig, a.robot, &a.world_from_tag),
                    "{n} robots: {} leaves the view at {} s",
                    a.robot,
                    f.time_s
                );
                for b in f.robots.iter().filter(|b| b.robot > a.robot) {
                    let d = (a.world_from_tag.translation() - b.world_from_tag.translation()).xy().norm();
                    assert!(
                        d > foot[a.robot] + foot[b.robot],
                        "{n} robots: {} and {} meet at {} s ({d:.3} m apart)",
                        a.robot,
                        b.robot,
                        f.time_s
                    );
                }
            }
        }
        // They drive: every robot covers its 0.2 m/s.
        for k in 0..n {
            let driven: f64 = frames
                .windows(2)
                .map(|p| (p[1].robots[k].world_from_tag.translation() - p[0].robots[k].world_from_tag.translation()).norm())
                .sum();
            assert!((driven - 0.2 * 89.0 / 30.0).abs() < 0.01, "{n} robots: robot {k} drove {driven:.3} m in 89 frames at 0.2 m/s");
        }
    }
    // A view that cannot hold them says how far off it is.
    let camera = Camera::load(scaled_calibration(dir.path(), 640, 480)).unwrap();
    let rig = Rig::load(many_robots_rig(dir.path(), 16)).unwrap();
    let e = trajectory(&camera, &camera_pose(0.8, 0.0), &rig, &SceneOptions::default(), 2, 30.0, 0.2, &mut ChaCha8Rng::seed_from_u64(1))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("16 robots") && e.contains("raise the camera"), "{e}");
}

/// Simulates `frames` frames of `n` robots driving at `w x h` from
/// `height` metres (noise 0.3) into `dir`: (rig, calibration, video).
fn clip(dir: &Path, n: usize, w: u32, h: u32, height: f64, frames: usize) -> [String; 3] {
    clip_with(dir, n, w, h, height, frames, &["--speed", "0.15", "--seed", "4"])
}

/// [`clip`] with the speed, the seed and any more of `simulate`'s flags in `extra`.
fn clip_with(dir: &Path, n: usize, w: u32, h: u32, height: f64, frames: usize, extra: &[&str]) -> [String; 3] {
    let rig = many_robots_rig(dir, n);
    let calib = scaled_calibration(dir, w, h);
    let video = dir.join(format!("{n}.mp4"));
    let frames = frames.to_string();
    let height = height.to_string();
    let mut args = vec![
        "simulate",
        "--rig",
        s(&rig),
        "--calib",
        s(&calib),
        "--scene",
        "trajectory",
        "--frames",
        &frames,
        "--noise",
        "0.3",
        "--camera-height",
        &height,
        "--supersample",
        "2",
        "--out",
        s(dir),
        "--video",
        s(&video),
        "--no-png",
    ];
    args.extend_from_slice(extra);
    ok(&args);
    [s(&rig).to_string(), s(&calib).to_string(), s(&video).to_string()]
}

/// (wheels of the truth that are visible, read within one bit).
fn within_one_bit(truth: &[FrameReadings], read: &[FrameReadings]) -> (usize, usize) {
    let (mut n, mut good) = (0, 0);
    for (t, r) in truth.iter().zip(read) {
        assert_eq!(t.frame, r.frame);
        for tr in &t.robots {
            for tw in tr.wheels.iter().filter(|w| w.status == WheelStatus::Ok) {
                n += 1;
                let got = r.robots.iter().find(|x| x.name == tr.name).and_then(|x| x.wheels.iter().find(|w| w.name == tw.name));
                if let (Some(a), Some(b)) = (got.and_then(|g| g.angle_rad), tw.angle_rad) {
                    let e = ((a - b + PI).rem_euclid(TAU) - PI).abs() * 170.0 / TAU;
                    good += usize::from(e <= 1.0);
                }
            }
        }
    }
    (n, good)
}

#[test]
fn four_robots_read_the_same_on_one_thread_and_on_three_and_within_one_bit() {
    let dir = tempfile::tempdir().unwrap();
    let [rig, calib, video] = clip(dir.path(), 4, 1280, 720, 1.4, 40);
    let mut outputs = Vec::new();
    for threads in ["1", "3"] {
        let out = dir.path().join(format!("r{threads}.jsonl"));
        ok(&["read", &video, "--rig", &rig, "--calib", &calib, "--threads", threads, "--out", s(&out)]);
        outputs.push(std::fs::read(&out).unwrap());
    }
    assert!(outputs[0] == outputs[1], "the readings of --threads 1 and --threads 3 differ");
    let read = read_json_lines(dir.path().join("r1.jsonl")).unwrap();
    assert!(read.iter().all(|f| f.robots.len() == 4), "every robot is seen in every frame");
    let truth = read_json_lines(dir.path().join("truth.jsonl")).unwrap();
    let (n, good) = within_one_bit(&truth, &read);
    assert!(n >= 40 * 8 * 9 / 10, "{n} visible wheels");
    assert!(good as f64 >= 0.97 * n as f64, "{good} of {n} wheels within one bit");
}

#[test]
fn four_robots_with_a_long_exposure_find_it_on_four_wheels_and_read_as_with_it_given() {
    // Eight wheels, four of which search for the exposure while the others
    // decode with the one leading the search: the exposure is still found,
    // the readings are the same for any thread count, and the wheels read
    // as well as with the exposure given.
    let dir = tempfile::tempdir().unwrap();
    let [rig, calib, video] = clip_with(dir.path(), 4, 640, 480, 1.3, 60, &["--speed", "0.25", "--seed", "3", "--exposure", "20"]);
    let truth = read_json_lines(dir.path().join("truth.jsonl")).unwrap();
    let read = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["read", &video, "--rig", &rig, "--calib", &calib, "--out", s(&out)];
        args.extend_from_slice(extra);
        let o = codewheel(&args);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{err}");
        (std::fs::read(&out).unwrap(), read_json_lines(&out).unwrap(), err)
    };
    let (bytes, auto, summary) = read("auto.jsonl", &["--threads", "2"]);
    let found = found_exposure_ms(&summary);
    assert!((found - 20.0).abs() < 3.0, "exposure found {found} ms for 20 ms");
    assert!(read("one.jsonl", &["--threads", "1"]).0 == bytes, "the readings of --threads 1 and --threads 2 differ");
    let (_, given, _) = read("given.jsonl", &["--exposure", "20"]);
    let ((n, good_auto), (m, good_given)) = (within_one_bit(&truth, &auto), within_one_bit(&truth, &given));
    assert_eq!(n, m);
    assert!(n >= 60 * 8 * 9 / 10, "{n} visible wheels");
    assert!(good_given as f64 >= 0.95 * n as f64, "{good_given} of {n} wheels within one bit with the exposure given");
    assert!(good_auto + n / 100 >= good_given, "found: {good_auto} of {n} within one bit, given: {good_given}");
}

#[test]
fn sixteen_robots_read_the_same_on_one_thread_and_on_two_and_within_one_bit() {
    let dir = tempfile::tempdir().unwrap();
    let [rig, calib, video] = clip(dir.path(), 16, 1920, 1080, 2.4, 16);
    let mut outputs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("r{threads}.jsonl"));
        ok(&["read", &video, "--rig", &rig, "--calib", &calib, "--threads", threads, "--out", s(&out)]);
        outputs.push(std::fs::read(&out).unwrap());
    }
    assert!(outputs[0] == outputs[1], "the readings of --threads 1 and --threads 2 differ");
    let read = read_json_lines(dir.path().join("r1.jsonl")).unwrap();
    let truth = read_json_lines(dir.path().join("truth.jsonl")).unwrap();
    let (n, good) = within_one_bit(&truth, &read);
    assert!(n >= 16 * 32 * 9 / 10, "{n} visible wheels");
    assert!(good as f64 >= 0.95 * n as f64, "{good} of {n} wheels within one bit");
}

#[test]
fn thirty_two_robots_are_simulated_with_the_camera_raised_until_they_fit() {
    // 32 robots do not fit the 640x480 view from 0.8 m: without
    // --camera-height the camera goes up until they do, and says so.
    let dir = tempfile::tempdir().unwrap();
    let (rig, calib) = (many_robots_rig(dir.path(), 32), scaled_calibration(dir.path(), 640, 480));
    let out = dir.path().join("sim");
    let args = [
        "simulate",
        "--rig",
        s(&rig),
        "--calib",
        s(&calib),
        "--scene",
        "trajectory",
        "--frames",
        "2",
        "--supersample",
        "1",
        "--out",
        s(&out),
    ];
    let o = codewheel(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let raised: f64 = err
        .split("raised to ")
        .nth(1)
        .and_then(|t| t.split(" m").next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no height said: {err}"));
    assert!(raised > 0.8, "{err}");
    let truth = codewheel::output::read_json_lines(out.join("truth.jsonl")).unwrap();
    assert!(truth.len() == 2 && truth.iter().all(|f| f.robots.len() == 32), "{} frames", truth.len());
    // Given, the height is kept, and a view too small is refused.
    let low = dir.path().join("low");
    let mut given = args.to_vec();
    let last = given.len() - 1;
    given[last] = s(&low);
    given.extend(["--camera-height", "0.8"]);
    let o = codewheel(&given);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("raise the camera"));
}
