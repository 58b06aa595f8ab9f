//! Frame numbers and times from the source (issue 16 item 1, issue 15 item
//! 15): videos made here with ffmpeg from the committed demo, with frames
//! dropped (variable frame rate, real timestamps kept) or with random bytes
//! over the middle of the file, read with `codewheel read`; the readings'
//! `frame` and `time_s` are the container's, the truth still lines up by
//! `frame`, and the frames lost or cut off are reported. Also image
//! sequences named by a printf pattern (issue 16 item 3) and the MCAP
//! recording's log times and QoS metadata. ffmpeg is installed by `make deps`.

mod common;

use codewheel::analysis::compare::compare;
use codewheel::output::read_json_lines;
use codewheel::readings::FrameReadings;
use common::{codewheel, fails, root, s};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The demo's frame rate and length.
const FPS: f64 = 30.0;
const FRAMES: u64 = 60;

fn ffmpeg(args: &[&str]) {
    let out = Command::new("ffmpeg").args(["-v", "error", "-y"]).args(args).output().expect("ffmpeg runs (make deps installs it)");
    assert!(out.status.success(), "ffmpeg {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// `codewheel read INPUT --out OUT` with the demo's rig and calibration and
/// `extra`; must succeed; the readings and stderr.
fn read(input: &Path, out: &Path, extra: &[&str]) -> (Vec<FrameReadings>, String) {
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mut args = vec!["read", s(input), "--rig", s(&rig), "--calib", s(&calib), "--out", s(out)];
    args.extend_from_slice(extra);
    let o = codewheel(&args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{args:?}: {err}");
    (read_json_lines(out).unwrap(), err)
}

fn truth() -> Vec<FrameReadings> {
    read_json_lines(root("fixtures/demo/truth.jsonl")).unwrap()
}

/// (read, correct) wheels against the demo's truth, lined up by `frame`.
fn score(readings: &[FrameReadings]) -> (usize, usize) {
    let all = compare(&truth(), readings, |_, _| 170, 1.0).pop().unwrap();
    (all.read, all.correct)
}

/// `src` with seeded random bytes over the middle 20% of the file.
fn damaged(src: &Path, dst: &Path, seed: u64) {
    let mut bytes = std::fs::read(src).unwrap();
    let n = bytes.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for b in &mut bytes[n * 2 / 5..n * 3 / 5] {
        *b = rng.gen();
    }
    std::fs::write(dst, bytes).unwrap();
}

#[test]
fn a_variable_frame_rate_video_is_read_at_its_own_timestamps() {
    let dir = tempfile::tempdir().unwrap();
    let demo = root("fixtures/demo/demo.mp4");
    // Every third frame dropped, the others keeping their timestamps; the
    // mp4 states its average rate (20.3 fps), the mkv 30 fps at 1 ms steps.
    for ext in ["mp4", "mkv"] {
        let vfr = dir.path().join(format!("vfr.{ext}"));
        ffmpeg(&["-i", s(&demo), "-vf", "select='mod(n+1\\,3)'", "-vsync", "vfr", "-c:v", "libx264", "-preset", "ultrafast", s(&vfr)]);
        let (readings, err) = read(&vfr, &dir.path().join(format!("{ext}.jsonl")), &[]);
        let kept: Vec<u64> = (0..FRAMES).filter(|n| (n + 1) % 3 != 0).collect();
        assert_eq!(readings.iter().map(|r| r.frame).collect::<Vec<_>>(), kept, "{ext}: frames are the source's");
        for r in &readings {
            assert!((r.time_s - r.frame as f64 / FPS).abs() < 1.5e-3, "{ext}: frame {} at {} s", r.frame, r.time_s);
        }
        assert!((readings.last().unwrap().time_s - 58.0 / FPS).abs() < 1.5e-3, "{ext}: ends at 1.933 s");
        // Lined up by frame, every frame read is the truth's frame.
        let (read, correct) = score(&readings);
        assert_eq!(read, 2 * kept.len(), "{ext}: {err}");
        assert_eq!(correct, read, "{ext}: every wheel read within one bit of its own frame's truth");
        // 19 gaps inside the stream (its last frame, 59, is dropped too: past its end).
        assert!(err.contains("19 frames missing in the source"), "{ext}: {err}");
    }
}

#[test]
fn a_damaged_mkv_keeps_each_frame_at_its_own_number_and_says_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let (mkv, bad) = (dir.path().join("demo.mkv"), dir.path().join("bad.mkv"));
    ffmpeg(&["-i", s(&root("fixtures/demo/demo.mp4")), "-c", "copy", s(&mkv)]);
    damaged(&mkv, &bad, 7);
    let (readings, err) = read(&bad, &dir.path().join("r.jsonl"), &[]);
    let frames: Vec<u64> = readings.iter().map(|r| r.frame).collect();
    let n = frames.len() as u64;
    assert!(n < FRAMES && n > FRAMES / 2, "some frames lost, most read: {frames:?}");
    assert!(frames.windows(2).all(|w| w[1] > w[0]), "{frames:?}");
    assert_eq!(*frames.last().unwrap(), FRAMES - 1, "the frames after the damage keep their numbers");
    for r in &readings {
        assert_eq!(r.frame, (r.time_s * FPS).round() as u64, "frame {} is its time {} s", r.frame, r.time_s);
    }
    let missing = FRAMES - n;
    assert!(err.contains(&format!("{missing} frames missing in the source")), "{err}");
    let gap = frames.windows(2).find(|w| w[1] > w[0] + 1).unwrap();
    assert!(err.contains(&format!("gaps after {:.2} s", gap[0] as f64 / FPS)), "{err}");
    // The frames after the gap are the truth's frames of the same number.
    let after: Vec<FrameReadings> = readings.iter().filter(|r| r.frame > gap[1] + 2).cloned().collect();
    let (read, correct) = score(&after);
    assert!(read > 20 && correct == read, "{correct} of {read} after the gap");
}

#[test]
fn a_damaged_mp4_says_which_frames_do_not_decode_and_reads_on() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.mp4");
    damaged(&root("fixtures/demo/demo.mp4"), &bad, 7);
    let (readings, err) = read(&bad, &dir.path().join("r.jsonl"), &[]);
    // Every frame the container holds is a line at its own number.
    assert_eq!(readings.iter().map(|r| r.frame).collect::<Vec<_>>(), (0..FRAMES).collect::<Vec<_>>(), "{err}");
    let failed: Vec<&FrameReadings> = readings.iter().filter(|r| r.error.is_some()).collect();
    assert!(!failed.is_empty() && failed.len() < FRAMES as usize / 2, "{} frames failed", failed.len());
    for r in &failed {
        let e = r.error.as_deref().unwrap_or_default();
        assert!(e.contains("bad.mp4") && e.contains("does not decode"), "frame {}: {e}", r.frame);
        assert!(err.contains(&format!("frame {} skipped", r.frame)), "{err}");
    }
    // The frames before the damage read as the truth's (the last of them
    // may be partly damaged: the decoder conceals what it lost).
    let before: Vec<FrameReadings> = readings.iter().take_while(|r| r.error.is_none()).cloned().collect();
    let (read, correct) = score(&before);
    assert!(before.len() > 10 && read == 2 * before.len() && correct + 2 >= read, "{correct} of {read} before the damage");
}

#[test]
fn a_stream_that_ends_before_its_stated_length_says_so() {
    let dir = tempfile::tempdir().unwrap();
    // A Matroska file states its duration at its start: cut short, it holds fewer frames.
    let (mkv, cut) = (dir.path().join("demo.mkv"), dir.path().join("cut.mkv"));
    ffmpeg(&["-i", s(&root("fixtures/demo/demo.mp4")), "-c", "copy", s(&mkv)]);
    let bytes = std::fs::read(&mkv).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() * 7 / 10]).unwrap();
    let (readings, err) = read(&cut, &dir.path().join("r.jsonl"), &[]);
    let n = readings.len();
    assert!(n < FRAMES as usize && n > 0, "{n}");
    assert!(err.contains(&format!("ended at frame {n} of the {FRAMES} its container states")), "{err}");
    // Not said of a whole file, nor of a run stopped by --max-frames.
    let (_, err) = read(&root("fixtures/demo/demo.mp4"), &dir.path().join("all.jsonl"), &[]);
    assert!(!err.contains("ended at frame") && !err.contains("missing"), "{err}");
    let (_, err) = read(&cut, &dir.path().join("five.jsonl"), &["--max-frames", "5"]);
    assert!(!err.contains("ended at frame"), "{err}");
}

#[test]
fn a_printf_pattern_reads_the_sequence_ffmpeg_wrote() {
    let dir = tempfile::tempdir().unwrap();
    // ffmpeg numbers from 1.
    let pattern = dir.path().join("frame_%04d.png");
    ffmpeg(&["-i", s(&root("fixtures/demo/demo.mp4")), "-frames:v", "6", s(&pattern)]);
    assert!(dir.path().join("frame_0001.png").exists() && !dir.path().join("frame_0000.png").exists());
    let (by_pattern, _) = read(&pattern, &dir.path().join("p.jsonl"), &[]);
    let glob = dir.path().join("frame_*.png");
    let (by_glob, _) = read(&glob, &dir.path().join("g.jsonl"), &[]);
    assert_eq!(by_pattern.len(), 6);
    assert_eq!(by_pattern.iter().map(|r| r.frame).collect::<Vec<_>>(), [0, 1, 2, 3, 4, 5]);
    assert_eq!(by_pattern, by_glob, "the pattern reads what the glob reads");
    assert_eq!(score(&by_pattern), (12, 12), "frame_0001.png is the video's frame 0");
    // A pattern with no first file says which files it looked for, once.
    let none = dir.path().join("none_%04d.png");
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let err = fails(&["read", s(&none), "--rig", s(&rig), "--calib", s(&calib)]);
    assert!(err.contains("none_0000.png") && err.contains("none_0004.png"), "{err}");
    assert!(!err.contains("no such file: no such file"), "{err}");
}

/// Every message's log time and the channels' metadata of an MCAP file.
fn mcap_times(path: &PathBuf) -> (Vec<u64>, Vec<(String, Option<String>)>) {
    let bytes = std::fs::read(path).unwrap();
    let times = mcap::MessageStream::new(&bytes).unwrap().map(|m| m.unwrap().log_time).collect();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let channels = summary.channels.values().map(|c| (c.topic.clone(), c.metadata.get("offered_qos_profiles").cloned())).collect();
    (times, channels)
}

#[test]
fn mcap_log_times_start_at_the_given_or_the_containers_start_time() {
    let dir = tempfile::tempdir().unwrap();
    let demo = root("fixtures/demo/demo.mp4");
    let start_ns = 1_714_564_800_000_000_000u64; // 2024-05-01T12:00:00Z
    let mcap = dir.path().join("given.mcap");
    let (readings, err) = read(&demo, &dir.path().join("g.jsonl"), &["--mcap", s(&mcap), "--start-time", "2024-05-01T14:00:00+02:00"]);
    assert!(err.contains("2024-05-01T12:00:00.000Z (--start-time)"), "{err}");
    let (times, channels) = mcap_times(&mcap);
    assert_eq!(times[0], start_ns);
    let last = readings.last().unwrap().time_s;
    assert_eq!(*times.last().unwrap(), start_ns + (last * 1e9).round() as u64);
    // Every ROS channel offers rosbag2's QoS; the JSON readings are no ROS topic.
    for (topic, qos) in &channels {
        let ros = topic != "/codewheel/readings";
        assert_eq!(qos.as_ref().is_some_and(|q| q.contains("reliability: 1") && q.contains("depth: 10")), ros, "{topic}: {qos:?}");
    }
    // Without --start-time: the container's creation time (mp4 and mkv), else 0.
    for ext in ["mp4", "mkv"] {
        let dated = dir.path().join(format!("dated.{ext}"));
        ffmpeg(&["-i", s(&demo), "-c", "copy", "-metadata", "creation_time=2024-05-01T12:00:00Z", s(&dated)]);
        let mcap = dir.path().join(format!("{ext}.mcap"));
        let (_, err) = read(&dated, &dir.path().join(format!("{ext}.jsonl")), &["--mcap", s(&mcap), "--max-frames", "3"]);
        assert!(err.contains("(the file's creation time)"), "{ext}: {err}");
        assert_eq!(mcap_times(&mcap).0[0], start_ns, "{ext}");
    }
    let undated = dir.path().join("undated.mp4");
    ffmpeg(&["-i", s(&demo), "-c", "copy", "-map_metadata", "-1", "-fflags", "+bitexact", s(&undated)]);
    let mcap = dir.path().join("undated.mcap");
    let (_, err) = read(&undated, &dir.path().join("u.jsonl"), &["--mcap", s(&mcap), "--max-frames", "3"]);
    assert!(err.contains("1970-01-01T00:00:00.000Z (the file holds no creation time"), "{err}");
    assert_eq!(mcap_times(&mcap).0[0], 0);
    let err = fails(&[
        "read",
        s(&demo),
        "--rig",
        s(&root("fixtures/demo/rig.json")),
        "--calib",
        s(&root("calib/sim-640x480.yaml")),
        "--start-time",
        "noon",
    ]);
    assert!(err.contains("--start-time") && err.contains("RFC 3339"), "{err}");
}

/// Issue 33, 17: a `--start-time` past what a ROS Time stamp holds (its
/// seconds an i32: 2038-01-19T03:14:07Z) is refused, naming the limit: it
/// was clamped to 2038 in the MCAP while the summary said 2065, and
/// 9999-12-31 wrapped to 2400. The last second that fits is taken.
#[test]
fn start_times_past_ros_time_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let demo = root("fixtures/demo/demo.mp4");
    let (rig, calib) = (root("fixtures/demo/rig.json"), root("calib/sim-640x480.yaml"));
    let mcap = dir.path().join("late.mcap");
    for late in ["2065-01-01T00:00:00Z", "9999-12-31T23:59:59Z", "2038-01-19T03:14:08Z", "3000000000"] {
        let err = fails(&["read", s(&demo), "--rig", s(&rig), "--calib", s(&calib), "--mcap", s(&mcap), "--start-time", late]);
        assert!(err.contains("--start-time") && err.contains(late) && err.contains("2038-01-19T03:14:07Z"), "{late}: {err}");
    }
    assert_eq!(codewheel::source::clock::parse_start_time("2038-01-19T03:14:07Z"), Ok(i32::MAX as u64 * 1_000_000_000));
}
