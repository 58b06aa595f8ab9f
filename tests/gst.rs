//! The GStreamer appsink reader ([`codewheel::source::gst`]) on real
//! pipelines (gstreamer1.0-plugins-base: videotestsrc, videoconvert,
//! rawvideoparse, appsink; `make deps` installs it).

mod common;

use codewheel::source::gst::{GstCapture, GstRead};
use image::GrayImage;
use std::time::{Duration, Instant};

/// Long enough for any frame of a test pipeline that is not stalled.
const FRAME_WAIT: Duration = Duration::from_secs(10);

/// Every frame of `pipeline` up to its end, with its timestamp.
fn all_frames(pipeline: &str) -> Vec<(GrayImage, Option<f64>)> {
    let mut cap = GstCapture::open(pipeline).unwrap();
    let mut frames = Vec::new();
    loop {
        match cap.read(FRAME_WAIT).unwrap() {
            GstRead::Frame { image, pts_s } => frames.push((image, pts_s)),
            GstRead::Eos => return frames,
            GstRead::Timeout => panic!("{pipeline}: no frame in {FRAME_WAIT:?} after {}", frames.len()),
        }
    }
}

#[test]
fn a_test_source_gives_its_frames_at_its_size_then_the_end() {
    let frames =
        all_frames("videotestsrc num-buffers=12 pattern=ball ! video/x-raw,width=320,height=240,framerate=30/1 ! videoconvert ! appsink");
    assert_eq!(frames.len(), 12);
    for (i, (image, pts)) in frames.iter().enumerate() {
        assert_eq!(image.dimensions(), (320, 240), "frame {i}");
        let pts = pts.unwrap_or_else(|| panic!("frame {i} has no timestamp"));
        assert!((pts - i as f64 / 30.0).abs() < 1e-6, "frame {i} at {pts} s");
    }
    // The ball moves: the frames are not one image repeated.
    assert_ne!(frames[0].0, frames[6].0);
}

#[test]
fn rows_are_read_at_their_stride_without_the_padding() {
    // 322 pixels a row: GStreamer's own GRAY8 rows are 324 bytes (padded to
    // 4), and rawvideoparse takes rows of any stride. Every row's padding is
    // 0xEE, which the picture (x + 3y mod 200) never holds.
    let (w, h) = (322usize, 9usize);
    let dir = tempfile::tempdir().unwrap();
    for stride in [324usize, 330] {
        let raw = dir.path().join(format!("s{stride}.gray"));
        let mut bytes = vec![0xEEu8; stride * h * 2];
        for (i, b) in bytes.iter_mut().enumerate() {
            let (x, y) = (i % stride, (i / stride) % h);
            if x < w {
                *b = ((x + 3 * y) % 200) as u8;
            }
        }
        std::fs::write(&raw, &bytes).unwrap();
        let frames = all_frames(&format!(
            "filesrc location={} ! rawvideoparse width={w} height={h} format=gray8 plane-strides=\"<{stride}>\" framerate=30/1 ! appsink",
            raw.display()
        ));
        assert_eq!(frames.len(), 2, "stride {stride}");
        for (image, _) in &frames {
            assert_eq!(image.dimensions(), (w as u32, h as u32));
            for (x, y, p) in image.enumerate_pixels() {
                assert_eq!(p[0], ((x as usize + 3 * y as usize) % 200) as u8, "stride {stride}: ({x}, {y})");
            }
        }
    }
}

#[test]
fn known_colours_read_as_their_grey() {
    // RGB solid colours: 0.299 R + 0.587 G + 0.114 B, within 2 levels from
    // RGB; from YUV (limited range, made full again: white is not read as
    // 235 nor black as 16) within 5, as 219 levels of Y and rounded chroma
    // clip the saturated colours on their way back to RGB.
    for argb in [0xff000000u32, 0xffffffff, 0xff3080c0, 0xffff0000, 0xff00ff00, 0xff0000ff, 0xff808080] {
        for (format, most) in [("RGB", 2.0), ("I420", 5.0), ("YUY2", 5.0)] {
            let pipeline = format!(
                "videotestsrc num-buffers=2 pattern=solid-color foreground-color={argb:#010x} ! \
                 video/x-raw,format={format},width=64,height=48 ! videoconvert ! appsink"
            );
            let frames = all_frames(&pipeline);
            assert_eq!(frames.len(), 2, "{pipeline}");
            let [r, g, b] = [(argb >> 16) & 0xff, (argb >> 8) & 0xff, argb & 0xff].map(f64::from);
            let want = 0.299 * r + 0.587 * g + 0.114 * b;
            for p in frames[0].0.pixels() {
                assert!((f64::from(p[0]) - want).abs() <= most, "{argb:#x} as {format}: {} for {want:.1}", p[0]);
            }
        }
    }
}

#[test]
fn a_raw_grey_video_reads_byte_for_byte() {
    // The demo, decoded by ffmpeg to raw grey, parsed back by GStreamer: the
    // frames are the file's bytes, and GRAY8 in is GRAY8 out.
    let dir = tempfile::tempdir().unwrap();
    let raw = common::raw_grey_demo(dir.path());
    let bytes = std::fs::read(&raw).unwrap();
    let frames = all_frames(&format!(
        "filesrc location={} ! rawvideoparse width=640 height=480 format=gray8 framerate=30/1 ! videoconvert ! appsink",
        raw.display()
    ));
    assert_eq!(frames.len() * 640 * 480, bytes.len());
    for (i, (image, _)) in frames.iter().enumerate() {
        assert!(image.as_raw()[..] == bytes[i * 640 * 480..(i + 1) * 640 * 480], "frame {i}");
    }
}

#[test]
fn pipelines_that_cannot_give_frames_say_why_naming_the_pipeline() {
    let err = |p: &str| GstCapture::open(p).err().unwrap_or_else(|| panic!("{p} opened")).to_string();
    let e = err("videotestsrc ! fakesink");
    assert!(e.starts_with("gst:videotestsrc ! fakesink: ") && e.contains("no appsink"), "{e}");
    let e = err("videotestsrc ! nosuchelement ! appsink");
    assert!(e.starts_with("gst:videotestsrc ! nosuchelement ! appsink: ") && e.contains("nosuchelement"), "{e}");
    let e = err("videotestsrc ! tee name=t ! queue ! appsink t. ! queue ! appsink");
    assert!(e.contains("2 appsinks"), "{e}");
    let e = err("appsink");
    assert!(e.contains("one element"), "{e}");
    let e = err("videotestsrc ! videoconvert ! appsink ! ");
    assert!(e.starts_with("gst:videotestsrc ! videoconvert ! appsink ! : "), "{e}");
}

#[test]
fn video_that_cannot_become_grey_is_an_error_from_the_bus() {
    // YUV without a videoconvert: the appsink's GRAY8 or RGB caps cannot be met.
    let pipeline = "videotestsrc num-buffers=5 ! video/x-raw,format=I420,width=64,height=48 ! appsink";
    let mut cap = GstCapture::open(pipeline).unwrap();
    let started = Instant::now();
    let got = cap.read(FRAME_WAIT);
    let e = got.as_ref().err().unwrap_or_else(|| panic!("{got:?}")).to_string();
    assert!(e.starts_with(&format!("gst:{pipeline}: ")) && e.contains("not-negotiated"), "{e}");
    assert!(started.elapsed() < Duration::from_secs(2), "the error took {:?}", started.elapsed());
}

#[test]
fn a_file_that_is_not_there_is_an_error_at_open_or_first_read() {
    let pipeline = "filesrc location=/nonexistent/x.gray ! rawvideoparse width=4 height=4 format=gray8 ! appsink";
    let e = match GstCapture::open(pipeline) {
        Err(e) => e.to_string(),
        Ok(mut cap) => cap.read(FRAME_WAIT).expect_err("an error").to_string(),
    };
    assert!(e.starts_with("gst:filesrc") && e.contains("/nonexistent/x.gray"), "{e}");
}

#[test]
fn a_stalled_source_times_out_and_goes_on() {
    // A live source at one frame per two seconds: the first frame at once,
    // then nothing for two seconds.
    let mut cap =
        GstCapture::open("videotestsrc is-live=true pattern=ball ! video/x-raw,width=64,height=48,framerate=1/2 ! videoconvert ! appsink")
            .unwrap();
    let GstRead::Frame { pts_s: first, .. } = cap.read(FRAME_WAIT).unwrap() else { panic!("a first frame") };
    let started = Instant::now();
    let got = cap.read(Duration::from_millis(300)).unwrap();
    let waited = started.elapsed();
    assert!(matches!(got, GstRead::Timeout), "{got:?}");
    assert!(waited >= Duration::from_millis(290) && waited < Duration::from_millis(1500), "waited {waited:?}");
    let GstRead::Frame { pts_s: second, .. } = cap.read(FRAME_WAIT).unwrap() else { panic!("a second frame") };
    let (first, second) = (first.unwrap(), second.unwrap());
    assert!((second - first - 2.0).abs() < 0.05, "frames at {first} and {second} s");
    // Dropping a running live pipeline stops it promptly.
    let started = Instant::now();
    drop(cap);
    assert!(started.elapsed() < Duration::from_secs(2));
}

#[test]
fn captures_move_to_other_threads() {
    let mut cap =
        GstCapture::open("videotestsrc num-buffers=3 ! video/x-raw,width=32,height=24,framerate=30/1 ! videoconvert ! appsink").unwrap();
    let GstRead::Frame { .. } = cap.read(FRAME_WAIT).unwrap() else { panic!("a frame") };
    let n = std::thread::spawn(move || {
        let mut n = 1;
        while let GstRead::Frame { .. } = cap.read(FRAME_WAIT).unwrap() {
            n += 1;
        }
        n
    })
    .join()
    .unwrap();
    assert_eq!(n, 3);
}

/// A pipeline that opens but ends before its first frame (no buffers,
/// caps it cannot negotiate) is tried again within `--reconnect` and
/// backing off, then the run ends with an error: not reopened forever,
/// a thousand warnings a second.
#[test]
fn a_pipeline_that_ends_before_its_first_frame_is_given_up_within_the_reconnect_budget() {
    for pipeline in [
        "gst:videotestsrc num-buffers=0 ! video/x-raw,format=GRAY8,width=64,height=48 ! appsink",
        "gst:audiotestsrc num-buffers=5 ! appsink",
    ] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_codewheel"))
            .args(["read", pipeline, "--rig"])
            .arg(common::root("fixtures/demo/rig.json"))
            .arg("--calib")
            .arg(common::root("calib/sim-640x480.yaml"))
            .args(["--reconnect", "1", "--out", "/dev/null"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let started = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if started.elapsed() > Duration::from_secs(20) {
                child.kill().unwrap();
                panic!("{pipeline}: still reopening after 20 s with --reconnect 1");
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert!(!status.success(), "{pipeline}: {err}");
        assert!(err.lines().count() < 30, "{pipeline}: {} lines of messages:\n{err}", err.lines().count());
        assert!(err.contains("(--reconnect)") || err.contains("no frames"), "{pipeline}: {err}");
    }
}
