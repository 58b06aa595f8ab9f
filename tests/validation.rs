//! Validation end to end (issue 15, items 17 to 21; issue 16, item 4): what
//! the program reads it checks, what it writes a standard reader reads back,
//! and each refusal names the file or flag and the problem, with a non-zero
//! exit and no panic.

mod common;
use common::*;

use std::path::{Path, PathBuf};

fn rig() -> PathBuf {
    root("fixtures/demo/rig.json")
}

fn calib() -> PathBuf {
    root("calib/sim-640x480.yaml")
}

/// The demo rig rewritten by `edit` (as JSON) into `dir`, its codebook
/// paths made absolute.
fn edited_rig(dir: &Path, name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let text = std::fs::read_to_string(rig()).unwrap().replace("../codebooks/", &format!("{}/", root("fixtures/codebooks").display()));
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    edit(&mut v);
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    path
}

/// Four simulated frames of the demo rig (PNG) with their truth.
fn frames(dir: &Path) -> PathBuf {
    let frames = dir.join("frames");
    let o = simulate_demo(&["--frames", "4", "--seed", "3", "--out", s(&frames)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    frames
}

fn pngs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "png")).collect();
    v.sort();
    v
}

fn read_dir_of(input: &Path, rig: &Path, out: &Path) -> (bool, String) {
    let o = codewheel(&["read", s(input), "--rig", s(rig), "--calib", s(&calib()), "--out", s(out)]);
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn csv_names_with_commas_and_quotes_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let rig = edited_rig(dir.path(), "rig.json", |v| {
        v["robots"][0]["name"] = "a,b\"".into();
        v["robots"][0]["wheels"][0]["name"] = "left \"1\", front\nrow".into();
    });
    let csv_path = dir.path().join("r.csv");
    let o = codewheel(&[
        "read",
        s(&root("fixtures/demo/demo.mp4")),
        "--rig",
        s(&rig),
        "--calib",
        s(&calib()),
        "--max-frames",
        "3",
        "--csv",
        s(&csv_path),
        "--out",
        s(&dir.path().join("r.jsonl")),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut reader = csv::Reader::from_path(&csv_path).unwrap();
    assert_eq!(reader.headers().unwrap().iter().collect::<Vec<_>>(), codewheel::output::csv::HEADER);
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 6);
    for row in &rows {
        assert_eq!(row.len(), 9, "{row:?}");
        assert_eq!(&row[2], "a,b\"");
    }
    assert_eq!(rows.iter().filter(|r| &r[4] == "left \"1\", front\nrow").count(), 3);
}

#[test]
fn a_csv_write_error_names_the_file() {
    let err = fails(&["read", s(&root("fixtures/demo/demo.mp4")), "--rig", s(&rig()), "--calib", s(&calib()), "--csv", "/dev/full"]);
    assert!(err.contains("/dev/full") && err.contains("No space left"), "{err}");
}

#[test]
fn a_truncated_jpeg_is_an_error_frame_and_16_bit_pngs_read() {
    let dir = tempfile::tempdir().unwrap();
    let frames = frames(dir.path());
    // The same frames as JPEG, one cut short, and as 16-bit PNG.
    let (jpegs, deep) = (dir.path().join("jpeg"), dir.path().join("deep"));
    std::fs::create_dir_all(&jpegs).unwrap();
    std::fs::create_dir_all(&deep).unwrap();
    for (i, png) in pngs(&frames).iter().enumerate() {
        let img = image::open(png).unwrap().to_luma8();
        let jpg = jpegs.join(format!("f{i}.jpg"));
        let jpeg = codewheel::source::still::encode_jpeg(img.as_raw(), img.width(), img.height(), 1, 95).unwrap();
        std::fs::write(&jpg, jpeg).unwrap();
        let wide = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(img.width(), img.height(), |x, y| {
            image::Luma([u16::from(img.get_pixel(x, y)[0]) * 257])
        });
        wide.save(deep.join(png.file_name().unwrap())).unwrap();
    }
    let cut = jpegs.join("f2.jpg");
    let bytes = std::fs::read(&cut).unwrap();
    assert_eq!(codewheel::source::jpeg_truncation(&bytes), None);
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = dir.path().join("jpeg.jsonl");
    let (read, err) = read_dir_of(&jpegs, &rig(), &out);
    assert!(read, "{err}");
    assert!(err.contains("frame 2 skipped") && err.contains("f2.jpg") && err.contains("cut short"), "{err}");
    let readings = codewheel::output::read_json_lines(&out).unwrap();
    assert_eq!(readings.len(), 4);
    for (i, f) in readings.iter().enumerate() {
        assert_eq!(f.error.is_some(), i == 2, "frame {i}: {f:?}");
        assert_eq!(f.robots.is_empty(), i == 2, "frame {i} read its robot");
    }
    // 16-bit PNGs read as their 8-bit originals do.
    let (eight, sixteen) = (dir.path().join("8.jsonl"), dir.path().join("16.jsonl"));
    let (ok8, err8) = read_dir_of(&frames, &rig(), &eight);
    let (ok16, err16) = read_dir_of(&deep, &rig(), &sixteen);
    assert!(ok8 && ok16, "{err8}\n{err16}");
    assert!(err16.contains("0 frames skipped"), "{err16}");
    let (a, b) = (codewheel::output::read_json_lines(&eight).unwrap(), codewheel::output::read_json_lines(&sixteen).unwrap());
    assert_eq!(a.len(), 4);
    for (x, y) in a.iter().zip(&b) {
        let angles = |f: &codewheel::readings::FrameReadings| -> Vec<Option<f64>> {
            f.robots.iter().flat_map(|r| r.wheels.iter().map(|w| w.angle_rad.map(|v| (v * 1e6).round()))).collect()
        };
        assert!(!x.robots.is_empty());
        assert_eq!(angles(x), angles(y), "frame {}", x.frame);
    }
    // detect reads the 16-bit PNG too.
    let detected = ok(&["detect", s(&pngs(&deep)[0]), "--json"]);
    assert!(detected.contains("\"id\":0") || detected.contains("\"id\": 0"), "{detected}");
}

#[test]
fn a_rig_tag_never_seen_is_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let rig = edited_rig(dir.path(), "rig.json", |v| {
        let mut other = v["robots"][0].clone();
        other["name"] = "ghost".into();
        other["tag_id"] = 7.into();
        v["robots"].as_array_mut().unwrap().push(other);
    });
    let o = codewheel(&["read", s(&root("fixtures/demo/demo.mp4")), "--rig", s(&rig), "--calib", s(&calib()), "--max-frames", "5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("robot \"ghost\": its tag 7 was not seen in any of the 5 frames"), "{err}");
    assert!(!err.contains("robot \"m3-1\": its tag"), "{err}");
}

#[test]
fn rig_tag_ids_out_of_range_and_used_twice_are_told_apart() {
    let dir = tempfile::tempdir().unwrap();
    let far = edited_rig(dir.path(), "far.json", |v| v["robots"][0]["tag_id"] = 600.into());
    let err = fails(&["read", s(&root("fixtures/demo/demo.mp4")), "--rig", s(&far), "--calib", s(&calib())]);
    assert!(err.contains("tag_id 600 is outside 0..587") && !err.contains("twice"), "{err}");
    let twice = edited_rig(dir.path(), "twice.json", |v| {
        let mut other = v["robots"][0].clone();
        other["name"] = "b".into();
        v["robots"].as_array_mut().unwrap().push(other);
    });
    let err = fails(&["read", s(&root("fixtures/demo/demo.mp4")), "--rig", s(&twice), "--calib", s(&calib())]);
    assert!(err.contains("tag_id 0 is used twice") && !err.contains("outside"), "{err}");
}

#[test]
fn wheels_sharing_a_codebook_share_one_load() {
    // A rig of 2000 wheels on 100 robots, all printed with one codebook.
    let dir = tempfile::tempdir().unwrap();
    let rig = edited_rig(dir.path(), "big.json", |v| {
        let robot = v["robots"][0].clone();
        let wheel = robot["wheels"][0].clone();
        let robots: Vec<serde_json::Value> = (0..100)
            .map(|r| {
                let mut robot = robot.clone();
                robot["name"] = format!("r{r}").into();
                robot["tag_id"] = r.into();
                robot["wheels"] = (0..20)
                    .map(|w| {
                        let mut wheel = wheel.clone();
                        wheel["name"] = format!("w{w}").into();
                        wheel
                    })
                    .collect();
                robot
            })
            .collect();
        v["robots"] = robots.into();
    });
    let loaded = codewheel::rig::Rig::load(&rig).unwrap();
    let wheels: Vec<&codewheel::rig::Wheel> = loaded.robots.iter().flat_map(|r| &r.wheels).collect();
    assert_eq!(wheels.len(), 2000);
    // One codebook in memory: every wheel holds the same one.
    assert!(wheels.iter().all(|w| std::sync::Arc::ptr_eq(&w.codebook, &wheels[0].codebook)));
    assert_eq!(std::sync::Arc::strong_count(&wheels[0].codebook), 2000);
    // One decoder's templates for them all: the reader's start-up is that
    // of one codebook, not of 2000 wheels.
    for reader in ["motion", "blur", "paper"] {
        let options = codewheel::pipeline::ReaderOptions::parse(reader).unwrap();
        let states = options.rig_states(&loaded);
        let first = &states[0][0].decoder;
        assert_eq!(states.iter().flatten().count(), 2000);
        assert!(states.iter().flatten().all(|s| s.decoder.shares_tables_with(first)), "{reader}");
        // Wheels of other codebooks get decoders of their own.
        assert!(!options.wheel_state(wheels[0]).decoder.shares_tables_with(first));
    }
}

#[test]
fn frame_rates_and_table_ranges_that_mean_nothing_are_refused() {
    let video = root("fixtures/demo/demo.mp4");
    for fps in ["1e-320", "0", "-5", "inf", "NaN", "1e9"] {
        let flag = format!("--fps={fps}");
        let err = fails(&["read", s(&video), "--rig", s(&rig()), "--calib", s(&calib()), &flag]);
        assert!(err.contains("--fps") && err.contains("frames per second"), "{fps}: {err}");
    }
    let dir = tempfile::tempdir().unwrap();
    let err = fails(&["simulate", "--rig", s(&rig()), "--calib", s(&calib()), "--fps", "1e-320", "--out", s(&dir.path().join("o"))]);
    assert!(err.contains("--fps 0.00000") || err.contains("--fps 1e-320") || err.contains("frames per second"), "{err}");
    let err = fails(&["sequence", "table", "--n", "0"]);
    assert!(err.contains("--n 0"), "{err}");
    let err = fails(&["sequence", "table", "--d", "9"]);
    assert!(err.contains("--n 3 is below every distance of --d (at least 9)"), "{err}");
    let err = fails(&["sequence", "table", "--n", "3..5", "--d", "9"]);
    assert!(err.contains("--d 9 is above every window of --n (at most 5)"), "{err}");
    let err = fails(&["sequence", "table", "--d", "0..2"]);
    assert!(err.contains("--d 0"), "{err}");
    let err = fails(&["sequence", "table", "--n", "2", "--d", "3..4"]);
    assert!(err.contains("above every window"), "{err}");
}

#[test]
fn compare_and_report_say_what_is_wrong_with_their_files() {
    let dir = tempfile::tempdir().unwrap();
    let (truth, readings) = (root("fixtures/demo/truth.jsonl"), root("fixtures/demo/readings.jsonl"));
    // An empty truth.
    let empty = dir.path().join("empty.jsonl");
    std::fs::write(&empty, "").unwrap();
    let o = codewheel(&["compare", s(&empty), s(&readings)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("empty.jsonl") && err.contains("no frames"), "{err}");
    assert!(!String::from_utf8_lossy(&o.stdout).contains("NaN"));
    // One file as both.
    let err = fails(&["compare", s(&truth), s(&truth)]);
    assert!(err.contains("both the truth and the readings"), "{err}");
    let html = dir.path().join("r.html");
    let err = fails(&["report", s(&readings), "--truth", s(&readings), "--out", s(&html)]);
    assert!(err.contains("both the readings and the truth"), "{err}");
    // The same run twice in one file counts once, with a warning.
    let text = std::fs::read_to_string(&readings).unwrap();
    let doubled = dir.path().join("doubled.jsonl");
    std::fs::write(&doubled, format!("{text}{text}")).unwrap();
    let score = |r: &Path| -> (serde_json::Value, String) {
        let o = codewheel(&["compare", s(&truth), s(r), "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (serde_json::from_slice(&o.stdout).unwrap(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (once, quiet) = score(&readings);
    let (twice, warned) = score(&doubled);
    assert_eq!(once, twice);
    assert!(!quiet.contains("warning"), "{quiet}");
    assert!(warned.contains("60 lines repeat a frame"), "{warned}");
    let text_truth = std::fs::read_to_string(&truth).unwrap();
    let doubled_truth = dir.path().join("doubled-truth.jsonl");
    std::fs::write(&doubled_truth, format!("{text_truth}{text_truth}")).unwrap();
    let o = codewheel(&["compare", s(&doubled_truth), s(&readings), "--json"]);
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap(), once);
    // A last line cut short (a full disk) is left out with a warning; in the middle it is an error.
    let cut = dir.path().join("cut.jsonl");
    let last = text.trim_end().rfind('\n').unwrap();
    std::fs::write(&cut, &text[..last + 40]).unwrap();
    let (partial, warned) = score(&cut);
    assert!(warned.contains("cut.jsonl: line 60, the last, is cut short"), "{warned}");
    let all = |v: &serde_json::Value| v.as_array().unwrap().last().unwrap()["read"].as_u64().unwrap();
    assert_eq!(all(&partial) + 2, all(&once), "the cut frame's two wheels are not read");
    let o = codewheel(&["report", s(&cut), "--out", s(&html)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("is cut short"), "{err}");
    let middle = dir.path().join("middle.jsonl");
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&middle, format!("{}\n{}\n{}\n", lines[0], &lines[1][..30], lines[2..].join("\n"))).unwrap();
    let err = fails(&["compare", s(&truth), s(&middle)]);
    assert!(err.contains("middle.jsonl: line 2"), "{err}");
    let err = fails(&["report", s(&middle), "--out", s(&html)]);
    assert!(err.contains("middle.jsonl: line 2"), "{err}");
}

#[test]
fn error_messages_say_each_thing_once() {
    let dir = tempfile::tempdir().unwrap();
    // An output that is a directory.
    let err = fails(&["read", s(&root("fixtures/demo/demo.mp4")), "--rig", s(&rig()), "--calib", s(&calib()), "--out", s(dir.path())]);
    assert_eq!(err.matches("Is a directory").count(), 1, "{err}");
    // An empty path.
    let err = fails(&["read", "", "--rig", s(&rig()), "--calib", s(&calib())]);
    assert!(err.contains("empty path") && err.matches("no such file").count() == 1, "{err}");
    // A calibration that is a directory.
    let err = fails(&["read", s(&root("fixtures/demo/demo.mp4")), "--rig", s(&rig()), "--calib", s(dir.path())]);
    assert_eq!(err.matches("Is a directory").count(), 1, "{err}");
    // A missing file.
    let err = fails(&["read", s(&dir.path().join("none.mp4")), "--rig", s(&rig()), "--calib", s(&calib())]);
    assert_eq!(err.matches("no such file").count(), 1, "{err}");
    let err = fails(&["codebook", "check", s(&dir.path().join("none.json"))]);
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    // A malformed JSON codebook.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{").unwrap();
    let err = fails(&["codebook", "check", s(&bad)]);
    assert_eq!(err.matches("EOF while parsing").count(), 1, "{err}");
}

#[test]
fn opencv_tutorial_xml_reads_as_opencv_reads_it() {
    let path = root("fixtures/calibrations/out_camera_data.xml");
    let c = codewheel::camera::Camera::load(&path).unwrap();
    // OpenCV's own reader of the same file.
    use opencv::prelude::*;
    let fs = opencv::core::FileStorage::new(s(&path), opencv::core::FileStorage_READ, "").unwrap();
    let k = fs.get("Camera_Matrix").unwrap().mat().unwrap();
    let d = fs.get("Distortion_Coefficients").unwrap().mat().unwrap();
    let at = |m: &opencv::core::Mat, i: i32| *m.at::<f64>(i).unwrap();
    assert_eq!((c.fx, c.cx, c.fy, c.cy), (at(&k, 0), at(&k, 2), at(&k, 4), at(&k, 5)));
    assert_eq!(c.dist.to_vec(), (0..5).map(|i| at(&d, i)).collect::<Vec<_>>());
    assert_eq!(c.width as i32, fs.get("image_Width").unwrap().to_i32().unwrap());
    assert_eq!(c.height as i32, fs.get("image_Height").unwrap().to_i32().unwrap());
    assert_eq!((c.width, c.height), (1288, 964));
    assert!(c.warnings().is_empty());
    // calibrate --convert writes it in the ROS layout, which reads back the same.
    let dir = tempfile::tempdir().unwrap();
    let ros = dir.path().join("cam.yaml");
    ok(&["calibrate", "--convert", s(&path), "--out", s(&ros)]);
    let back = codewheel::camera::Camera::load(&ros).unwrap();
    assert_eq!((back.fx, back.fy, back.cx, back.cy, back.dist), (c.fx, c.fy, c.cx, c.cy, c.dist));
    // A principal point outside the image is said.
    let text = std::fs::read_to_string(&path).unwrap().replace("6.8212401516064733e+02", "1.5e+03");
    let moved = dir.path().join("moved.xml");
    std::fs::write(&moved, text).unwrap();
    let o = codewheel(&["calibrate", "--convert", s(&moved), "--out", s(&dir.path().join("moved.yaml"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("warning") && err.contains("principal point (1500.0, 466.3) lies outside"), "{err}");
}

#[test]
fn calibrate_on_a_video_without_a_board_shows_progress() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cam.yaml");
    // Twelve frames of the demo rig: no board in any.
    let video = dir.path().join("robots.mkv");
    let o = simulate_demo(&["--frames", "12", "--seed", "2", "--video", s(&video), "--out", s(&dir.path().join("sim"))]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = fails(&["calibrate", "--board", "chessboard:9x6:0.025", s(&video), "--out", s(&out), "--max-views", "0"]);
    assert!(err.contains("--max-views 0 is below the 6 views a calibration needs"), "{err}");
    let err = fails(&["calibrate", "--board", "chessboard:9x6:0.025", s(&video), "--out", s(&out)]);
    assert!(err.contains("frame 10 of 12, board seen in 0, 0 views taken"), "{err}");
    assert!(err.contains("12 frames read, board seen in 0, 0 views taken"), "{err}");
    assert!(err.contains("no board"), "{err}");
}

#[test]
fn a_video_ffmpeg_cannot_open_is_one_error_without_gstreamer_noise() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("notes.mp4");
    std::fs::write(&bad, "hello\n").unwrap();
    let err = fails(&["read", s(&bad), "--rig", s(&rig()), "--calib", s(&calib())]);
    assert!(err.contains("notes.mp4: cannot open it: Invalid data"), "{err}");
    assert!(!err.contains("GStreamer") && !err.contains("WARN") && !err.contains("ERROR:"), "{err}");
}

#[test]
fn a_printf_width_no_name_holds_and_too_many_threads_are_refused_without_a_panic() {
    for pattern in ["f_%100000d.png", "f_%99999999999999999999d.png"] {
        let err = fails(&["read", pattern, "--rig", s(&rig()), "--calib", s(&calib())]);
        assert!(err.contains(pattern) && err.contains("digits wide"), "{err}");
    }
    let err = fails(&["read", "--threads", "100000"]);
    assert!(err.contains("100000") && err.contains("256"), "{err}");
}

#[test]
fn a_report_of_readings_timed_across_f64s_range_is_refused_not_endless() {
    let dir = tempfile::tempdir().unwrap();
    let readings = dir.path().join("r.jsonl");
    let demo = std::fs::read_to_string(root("fixtures/demo/readings.jsonl")).unwrap();
    let mut text = String::new();
    for (line, t) in demo.lines().zip([-1e308, 1e308]) {
        let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
        v["time_s"] = serde_json::json!(t);
        text += &format!("{v}\n");
    }
    std::fs::write(&readings, text).unwrap();
    let started = std::time::Instant::now();
    let err = fails(&["report", s(&readings), "--out", s(&dir.path().join("r.html"))]);
    assert!(err.contains("too wide"), "{err}");
    assert!(started.elapsed() < std::time::Duration::from_secs(60));
}

/// Issue 33, 19: messages that misled. A rig or calibration that starts
/// with a UTF-8 byte-order mark is read (it was "expected value at line 1
/// column 1"); an image named with glob characters (`a[1].png`) is read as
/// that file (it was "no images match"); `calibrate --max-views 1` on
/// image files says what it needs without speaking of a video; `--speeds`
/// errors name `--speeds`, not noise levels.
#[test]
fn messages_that_misled_say_what_happened() {
    let dir = tempfile::tempdir().unwrap();
    let bom = |from: &Path, name: &str| {
        let path = dir.path().join(name);
        let mut bytes = b"\xEF\xBB\xBF".to_vec();
        bytes.extend(std::fs::read(from).unwrap());
        std::fs::write(&path, bytes).unwrap();
        path
    };
    let rig_json = bom(&edited_rig(dir.path(), "plain.json", |_| {}), "bom.json");
    let calib_yaml = bom(&calib(), "bom.yaml");
    let calib_xml = bom(&root("fixtures/calibrations/out_camera_data.xml"), "bom.xml");
    codewheel::rig::Rig::load(&rig_json).unwrap();
    codewheel::camera::Camera::load(&calib_yaml).unwrap();
    codewheel::camera::Camera::load(&calib_xml).unwrap();
    // A file named like a glob pattern is that file.
    let frames = dir.path().join("frames");
    let o = simulate_demo(&["--frames", "1", "--out", s(&frames)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let literal = dir.path().join("a[1].png");
    std::fs::copy(frames.join("frame_000000.png"), &literal).unwrap();
    let out = ok(&["read", s(&literal), "--rig", s(&rig()), "--calib", s(&calib())]);
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(out.contains("\"status\":\"ok\""), "{out}");
    // --max-views on image files.
    let err =
        fails(&["calibrate", "--board", "chessboard:9x6:0.025", s(&literal), "--out", s(&dir.path().join("c.yaml")), "--max-views", "1"]);
    assert!(err.contains("--max-views 1") && !err.contains("from a video"), "{err}");
    // --speeds and --exposures name themselves.
    for flag in ["--speeds", "--exposures"] {
        let mut args = vec!["evaluate", "--mode", "video", "--trials", "1", "--out", s(dir.path()), "--speeds", "0.1", "--exposures", "0"];
        let at = args.iter().position(|a| a == &flag).unwrap();
        args[at + 1] = "a,b";
        let err = fails(&args);
        assert!(err.contains(flag) && !err.contains("noise levels"), "{err}");
    }
}
