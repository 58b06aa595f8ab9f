//! The reading pipeline on the simulator's frames: angles against the truth.

use codewheel::camera::Camera;
use codewheel::pipeline::{Pipeline, PipelineConfig};
use codewheel::readings::WheelStatus;
use codewheel::rig::Rig;
use codewheel::sim::scene::{camera_pose, random_frame};
use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// Signed angle difference in (-pi, pi].
fn wrap(d: f64) -> f64 {
    (d + PI).rem_euclid(TAU) - PI
}

/// (wheels compared, correct within one bit, errors in bits) over `frames` random frames.
pub fn accuracy(noise: f64, tilt_deg: f64, frames: u64, seed: u64) -> (usize, usize, Vec<f64>) {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let mut sim = Simulator::new(
        camera.clone(),
        camera_pose(0.8, tilt_deg.to_radians()),
        rig.clone(),
        SimConfig { noise: NoiseConfig::paper(noise), ..SimConfig::default() },
    )
    .unwrap();
    let mut pipe = Pipeline::new(camera, rig.clone(), PipelineConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let k = rig.robots[0].wheels[0].codebook.length() as f64;
    let (mut n, mut ok) = (0, 0);
    let mut errs = Vec::new();
    for i in 0..frames {
        let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
        let f = sim.render(i, &state, &mut rng).unwrap();
        let read = pipe.process(i, 0.0, &f.image).unwrap().readings;
        for truth in &f.truth.robots {
            let got = read.robots.iter().find(|r| r.name == truth.name);
            for tw in truth.wheels.iter().filter(|w| w.status == WheelStatus::Ok) {
                n += 1;
                let Some(gw) = got.and_then(|g| g.wheels.iter().find(|w| w.name == tw.name)) else { continue };
                let Some(a) = gw.angle_rad else { continue };
                let e = wrap(a - tw.angle_rad.unwrap()).abs() * k / TAU;
                errs.push(e);
                if e > 1.0 && std::env::var_os("SHOW").is_some() {
                    eprintln!(
                        "frame {i} {} {}: error {e:.2} bits, status {:?} conf {:.2}, truth {:.3}",
                        truth.name,
                        tw.name,
                        gw.status,
                        gw.confidence,
                        tw.angle_rad.unwrap()
                    );
                }
                if e <= 1.0 {
                    ok += 1;
                }
            }
        }
    }
    errs.sort_by(f64::total_cmp);
    (n, ok, errs)
}

#[test]
fn clean_frames_read_within_one_bit() {
    let (n, ok, errs) = accuracy(0.0, 0.0, 40, 1);
    eprintln!("noise 0: {ok}/{n} within one bit, median {:.3} bit, p95 {:.3}", errs[errs.len() / 2], errs[errs.len() * 95 / 100]);
    assert!(n >= 60);
    assert_eq!(ok, n);
    assert!(errs[errs.len() / 2] < 0.2);
}

fn rig_file(dir: &Path) -> PathBuf {
    let books = root("fixtures/codebooks");
    let wheel = |name: &str, y: f64, book: &str| {
        serde_json::json!({ "name": name, "center": [0.0, y, -0.03], "axle": [0.0, 1.0, 0.0], "up": [0.0, 0.0, 1.0],
            "radius": 0.055, "width": 0.012, "codebook": books.join(book) })
    };
    let v = serde_json::json!({ "format": "codewheel-rig/2", "tag_family": "tag36h11", "robots": [
        { "name": "a", "tag_id": 0, "tag_size": 0.05, "wheels": [wheel("left", 0.06, "2x10-2.json"), wheel("right", -0.06, "2x10-2.json")] },
        { "name": "b", "tag_id": 5, "tag_size": 0.05, "wheels": [wheel("left", 0.06, "3x8-1.json"), wheel("right", -0.06, "10-2.json")] } ] });
    let p = dir.join("two.json");
    std::fs::write(&p, v.to_string()).unwrap();
    p
}

/// (wheels compared, correct within one bit, reported ok, reported ok and correct).
fn run(rig: &Rig, noise: f64, occlusion: f64, frames: u64, seed: u64) -> (usize, usize, usize, usize) {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let mut sim = Simulator::new(
        camera.clone(),
        camera_pose(0.8, 0.0),
        rig.clone(),
        SimConfig { noise: NoiseConfig::paper(noise), ..SimConfig::default() },
    )
    .unwrap();
    let mut pipe = Pipeline::new(camera, rig.clone(), PipelineConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let options = SceneOptions { occlusion, ..SceneOptions::default() };
    let (mut n, mut ok, mut claimed, mut claimed_ok) = (0, 0, 0, 0);
    for i in 0..frames {
        let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &options, 0.0, &mut rng).unwrap();
        let f = sim.render(i, &state, &mut rng).unwrap();
        let read = pipe.process(i, 0.0, &f.image).unwrap().readings;
        for truth in &f.truth.robots {
            let robot = rig.robots.iter().find(|r| r.name == truth.name).unwrap();
            for (tw, wheel) in truth.wheels.iter().zip(&robot.wheels).filter(|(w, _)| w.status == WheelStatus::Ok) {
                n += 1;
                let k = wheel.codebook.length() as f64;
                let got = read.robots.iter().find(|r| r.name == truth.name).and_then(|r| r.wheels.iter().find(|w| w.name == tw.name));
                let right = got.and_then(|w| w.angle_rad).is_some_and(|a| wrap(a - tw.angle_rad.unwrap()).abs() * k / TAU <= 1.0);
                let said_ok = got.is_some_and(|w| w.status == WheelStatus::Ok);
                ok += usize::from(right);
                claimed += usize::from(said_ok);
                claimed_ok += usize::from(said_ok && right);
            }
        }
    }
    (n, ok, claimed, claimed_ok)
}

#[test]
fn several_robots_each_with_their_own_codebooks() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::load(rig_file(dir.path())).unwrap();
    let (n, ok, _, _) = run(&rig, 0.0, 0.0, 15, 4);
    assert!(n >= 50, "{n}");
    assert_eq!(ok, n, "{ok}/{n}");
}

/// An object over part of every tread (the reader cannot know it is there):
/// most wheels still read, and the confidence flags most of those that do not.
#[test]
fn partial_occlusion_is_read_or_flagged() {
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let (n, ok, claimed, claimed_ok) = run(&rig, 0.0, 1.0, 30, 6);
    eprintln!("occluded: {ok}/{n} correct; {claimed_ok}/{claimed} of those reported ok");
    assert!(ok as f64 >= 0.6 * n as f64, "{ok}/{n}");
    assert!(claimed_ok as f64 >= 0.9 * claimed as f64, "{claimed_ok}/{claimed}");
}

#[test]
fn moderate_noise_still_reads_most_wheels() {
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let (n, ok, _, _) = run(&rig, 0.5, 0.0, 30, 7);
    eprintln!("noise 0.5: {ok}/{n}");
    assert!(ok as f64 >= 0.9 * n as f64, "{ok}/{n}");
}

/// The tag's cross junctions hold its pose: on clean frames the refined
/// pose is tilted less than the four-corner one, on average and at worst.
#[test]
fn junction_refinement_steadies_the_tag_pose() {
    use codewheel::fiducial::{refine_pose, tag_bitmap, tag_junctions, tag_pose, ApriltagConfig, DetectorKind, TagDetector};
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let robot = &rig.robots[0];
    let mut sim = Simulator::new(camera.clone(), camera_pose(0.8, 0.0), rig.clone(), SimConfig::default()).unwrap();
    let mut det = TagDetector::with_config(
        DetectorKind::APRILTAG,
        ApriltagConfig { refine_edges: true, quad_sigma: 0.8, ..ApriltagConfig::default() },
    )
    .unwrap();
    let junctions = tag_junctions(&tag_bitmap(robot.tag_id).unwrap(), robot.tag_size);
    assert!(junctions.len() >= 4, "{} junctions", junctions.len());
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let (mut plain, mut refined) = (Vec::new(), Vec::new());
    for i in 0..40 {
        let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
        let f = sim.render(i, &state, &mut rng).unwrap();
        let truth = codewheel::geometry::CameraFromTag::from_rvec_tvec(f.truth.robots[0].rvec, f.truth.robots[0].tvec);
        let found = det.detect(f.image.as_raw(), f.image.width(), f.image.height()).unwrap();
        let Some(d) = found.iter().find(|d| d.id == robot.tag_id) else { continue };
        let p0 = tag_pose(&camera, &d.corners, robot.tag_size).unwrap();
        let p1 = refine_pose(&camera, &f.image, &junctions, &d.corners, robot.tag_size, &p0).unwrap();
        let angle = |p: &codewheel::geometry::CameraFromTag| (p.rotation().inverse() * truth.rotation()).angle().to_degrees();
        plain.push(angle(&p0.pose));
        refined.push(angle(&p1.pose));
    }
    assert!(plain.len() >= 38);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "rotation error: four corners mean {:.2} max {:.2} deg; refined mean {:.2} max {:.2} deg",
        mean(&plain),
        max(&plain),
        mean(&refined),
        max(&refined)
    );
    assert!(mean(&refined) < 0.8 * mean(&plain), "refined {} against {}", mean(&refined), mean(&plain));
    assert!(max(&refined) < max(&plain) && max(&refined) < 2.0, "worst {} against {}", max(&refined), max(&plain));
}

#[test]
fn frames_searched_ahead_read_as_frames_read_one_by_one() {
    // The demo's frames, read one by one and with each next frame's tags
    // searched beside (as `read` does on a file), on two workers; a frame
    // of the wrong size among them is refused at its own turn, the same way.
    use codewheel::pipeline::ReaderOptions;
    use codewheel::source::{DeviceRequest, Input, Source};
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let input = Input::Video(root("fixtures/demo/demo.mp4"));
    let mut frames: Vec<(u64, f64, image::GrayImage)> =
        Source::open(&input, 30.0, DeviceRequest::default()).unwrap().take(40).map(|f| (f.index, f.time_s, f.image.unwrap())).collect();
    assert_eq!(frames.len(), 40);
    frames[20].2 = image::GrayImage::new(320, 240);
    let config = || PipelineConfig { reader: ReaderOptions::named("motion").unwrap(), threads: 2, ..PipelineConfig::default() };
    let mut one_by_one = Pipeline::new(camera.clone(), rig.clone(), config()).unwrap();
    let mut ahead = Pipeline::new(camera, rig, config()).unwrap();
    let mut read = 0;
    for (i, (index, time_s, image)) in frames.iter().enumerate() {
        let want = one_by_one.process(*index, *time_s, image).map(|r| r.readings).map_err(|e| e.to_string());
        let next = frames.get(i + 1).map(|(n, _, next)| (*n, next));
        let got = ahead.process_ahead(*index, *time_s, image, next).map(|r| r.readings).map_err(|e| e.to_string());
        assert_eq!(got, want, "frame {index}");
        read += usize::from(got.is_ok_and(|r| r.robots.iter().any(|r| !r.wheels.is_empty())));
    }
    assert_eq!(read, 39, "every frame but the wrong-sized one is read");
}

/// A sink lent to the reading loop is read back after it: the demo's first
/// frames collected in memory are the lines the JSON Lines sink wrote
/// beside it, in order, each with the demo's robot and its two wheels.
#[test]
fn the_reading_loop_hands_a_lent_sink_every_frame_in_order() {
    use codewheel::output::memory::Collected;
    use codewheel::output::{JsonLinesWriter, Sink};
    use codewheel::read::{run, Quiet, ReadOptions};
    use codewheel::source::{DeviceRequest, Input, Source};
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let mut pipe = Pipeline::new(camera, rig, PipelineConfig::default()).unwrap();
    let source =
        Source::open(&Input::resolve(root("fixtures/demo/demo.mp4").to_str().unwrap()).unwrap(), 30.0, DeviceRequest::default()).unwrap();
    let out = std::env::temp_dir().join(format!("codewheel-lent-sink-{}.jsonl", std::process::id()));
    let mut collected = Collected::default();
    {
        let mut sinks: Vec<Box<dyn Sink + '_>> = vec![Box::new(JsonLinesWriter::create(&out).unwrap()), Box::new(&mut collected)];
        let summary =
            run(source, &mut pipe, &mut sinks, ReadOptions { max_frames: Some(12), ..ReadOptions::default() }, &mut Quiet).unwrap();
        assert_eq!(summary.frames, 12);
    }
    let written: Vec<String> = std::fs::read_to_string(&out).unwrap().lines().map(str::to_string).collect();
    std::fs::remove_file(&out).ok();
    assert_eq!(collected.frames.len(), 12);
    assert_eq!(collected.frames.iter().map(|f| f.frame).collect::<Vec<_>>(), (0..12).collect::<Vec<u64>>());
    // The same lines: what the JSON Lines sink wrote is the collected readings, serialised.
    assert_eq!(written, collected.frames.iter().map(|f| serde_json::to_string(f).unwrap()).collect::<Vec<_>>());
    assert!(collected.frames.iter().all(|f| f.robots.len() == 1 && f.robots[0].wheels.len() == 2), "{:?}", collected.frames[0]);
}

/// A frame that cannot be read for want of memory ends the run with that
/// error, its line written and every line before it kept; a frame that
/// cannot be read for another reason is skipped.
#[test]
fn a_frame_out_of_resources_ends_the_run_after_its_line() {
    use codewheel::output::memory::Collected;
    use codewheel::output::Sink;
    use codewheel::read::{run, Quiet, ReadOptions};
    use codewheel::source::Frame;
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let mut pipe = Pipeline::new(camera, rig, PipelineConfig::default()).unwrap();
    let bad = |index: u64, error: codewheel::Error| Frame {
        index,
        time_s: index as f64 / 30.0,
        image: Err(error),
        warning: None,
        live: None,
        damaged: false,
    };
    let frames = vec![
        bad(0, codewheel::Error::Source { input: "clip.mp4".into(), reason: "a damaged packet".into() }),
        bad(1, codewheel::Error::Resources("the video decoder gave no frame in 30 s".into())),
        bad(2, codewheel::Error::Source { input: "clip.mp4".into(), reason: "never read".into() }),
    ];
    let mut collected = Collected::default();
    let result = {
        let mut sinks: Vec<Box<dyn Sink + '_>> = vec![Box::new(&mut collected)];
        run(frames.into_iter(), &mut pipe, &mut sinks, ReadOptions::default(), &mut Quiet)
    };
    let Err(e) = result else { panic!("the run ends with the error") };
    let e = e.to_string();
    assert!(e.contains("out of resources") && e.contains("no frame in 30 s"), "{e}");
    assert_eq!(collected.frames.iter().map(|f| f.frame).collect::<Vec<_>>(), vec![0, 1]);
    assert!(collected.frames.iter().all(|f| f.error.is_some()));
}
