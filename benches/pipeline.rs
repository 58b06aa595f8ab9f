//! Reading speed, each against its baseline in the same run:
//! - one wheel's decode stage (window projection, sampling, correlation)
//!   against the plain reference correlation;
//! - tag detection on AprilTag's test photos: native AprilTag 3 against
//!   OpenCV aruco, on AprilTag's test photos (`fixtures/apriltag-photos`);
//! - the tag's pose, per tag on noisy frames (noise 1.0): each pose method
//!   against the junction pose it replaces, and AprilTag's own estimator;
//! - the whole pipeline on a 300-frame 640x480 video with one robot, two
//!   wheels, read as `read` reads a video (the temporal reader and pose),
//!   against OpenCV decoding the same video and nothing else;
//! - an image file's RGB pixels made grey (a 1080p frame) against OpenCV's
//!   `cvtColor`.

use codewheel::camera::Camera;
use codewheel::decode::{correlate_reference, Decoder};
use codewheel::fiducial::{
    ApriltagConfig, DetectorKind, Floor, MinContrast, PoseEstimator, PoseMethod, TagDetector, APRILTAG_MIN_CONTRAST, DEFAULT_TILT_SIGMA_DEG,
};
use codewheel::pipeline::{Pipeline, PipelineConfig};
use codewheel::pipeline::{ReaderOptions, WheelJob};
use codewheel::projection::{reading_window, reading_window_with};
use codewheel::rig::Rig;
use codewheel::sampling::sample;
use codewheel::sim::scene::{camera_pose, trajectory};
use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator};
use codewheel::source::{DeviceRequest, Input, Source};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::path::{Path, PathBuf};

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn setup() -> (Camera, Rig, Simulator) {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    let config = SimConfig { noise: NoiseConfig::paper(0.3), ..SimConfig::default() };
    let sim = Simulator::new(camera.clone(), camera_pose(0.8, 0.0), rig.clone(), config).unwrap();
    (camera, rig, sim)
}

fn decode_stage(c: &mut Criterion) {
    let (camera, rig, mut sim) = setup();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let states = trajectory(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 1, 30.0, 0.1, &mut rng).unwrap();
    let frame = sim.render(0, &states[0], &mut rng).unwrap();
    let pose = frame.reader_poses[0];
    let robot = &rig.robots[0];
    let wheel = &robot.wheels[0];
    let mut group = c.benchmark_group("decode one wheel (2x(10,2))");
    for (name, options) in [
        ("paper reader: window + sampling + correlation", ReaderOptions::PAPER),
        ("best reader: window + sampling + correlation", ReaderOptions::BEST),
    ] {
        let mut reader = options.wheel_reader(wheel, 0.2);
        let job = WheelJob { camera: &camera, pose: &pose, robot, wheel, image: &frame.image, time_s: 0.0, occluder: None };
        group.bench_function(name, |b| b.iter(|| black_box(reader.read(&job))));
    }
    let mut decoder = Decoder::new(&wheel.codebook, 5);
    let mut w = reading_window(&camera, &pose, robot, wheel, 5);
    let (mut values, mut mask) = (Vec::new(), Vec::new());
    sample(&frame.image, &mut w, &mut values, &mut mask, camera.response);
    let centred: Vec<f64> = values.iter().map(|v| f64::from(*v) / 255.0 - 0.5).collect();
    group.bench_function("correlation only (p = 5, n bits)", |b| b.iter(|| black_box(decoder.decode(&values, &mask))));
    let mut best = ReaderOptions::BEST.decoder(wheel);
    let mut wb = reading_window_with(&camera, &pose, robot, wheel, &ReaderOptions::BEST.window);
    let (mut vb, mut mb) = (Vec::new(), Vec::new());
    sample(&frame.image, &mut wb, &mut vb, &mut mb, camera.response);
    group.bench_function("correlation only (best: p = 3, 40 bits, six blurs)", |b| b.iter(|| black_box(best.decode(&vb, &mb))));
    // The motion reader's decode of a fast wheel: smears of 9 bits at the
    // window's centre to 15 at its ends (0.25 m/s, 20 ms, the outer wheel
    // of a tight turn), templates cached after the first call.
    let n = vb.len() / wheel.codebook.strips();
    let smear: Vec<f32> = (0..n).map(|j| 9.0 + 12.0 * (j as f32 / n as f32 - 0.5).abs()).collect();
    group.bench_function("correlation only (motion: best + smears of 9 to 15 bits)", |b| {
        b.iter(|| black_box(best.decode_smeared(&vb, &mb, &smear)))
    });
    group.bench_function("window only (best: 40 bits, up to 7 lines)", |b| {
        b.iter(|| black_box(reading_window_with(&camera, &pose, robot, wheel, &ReaderOptions::BEST.window)))
    });
    group.bench_function("sampling only (best)", |b| {
        b.iter(|| {
            sample(&frame.image, &mut wb, &mut vb, &mut mb, camera.response);
            black_box(vb.len())
        })
    });
    group.bench_function("reference correlation (baseline)", |b| b.iter(|| black_box(correlate_reference(&wheel.codebook, 5, &centred))));
    group.finish();
}

fn detection(c: &mut Criterion) {
    let dir = root("fixtures/apriltag-photos");
    let mut photos = Vec::new();
    for name in ["33369213973_9d9bb4cc96_c.jpg", "34085369442_304b6bafd9_c.jpg", "34139872896_defdb2f8d9_c.jpg"] {
        let img = codewheel::source::still::read_grey(&dir.join(name)).unwrap();
        let (w, h) = img.dimensions();
        photos.push((img.into_raw(), w, h));
    }
    // Each iteration detects all three photos: divide by 3 for a photo.
    let mut group = c.benchmark_group("detect the 3 peer photos (47 tags)");
    let reference = ApriltagConfig { min_contrast: MinContrast::Fixed(APRILTAG_MIN_CONTRAST), ..ApriltagConfig::default() };
    for (name, kind, config) in [
        ("apriltag, contrast floor auto (default)", DetectorKind::APRILTAG, ApriltagConfig::default()),
        ("apriltag, AprilTag's floor of 5", DetectorKind::APRILTAG, reference),
        ("aruco (baseline)", DetectorKind::ARUCO, ApriltagConfig::default()),
    ] {
        let mut det = TagDetector::with_config(kind, config).unwrap();
        let mut run = || photos.iter().map(|(bytes, w, h)| det.detect(bytes, *w, *h).unwrap().len()).sum::<usize>();
        eprintln!("{name}: {} tags found", run());
        group.bench_function(name, |b| b.iter(|| black_box(run())));
    }
    group.finish();
}

fn pose_stage(c: &mut Criterion) {
    let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
    let mut rig = Rig::load(root("fixtures/demo/rig.json")).unwrap();
    rig.robots.truncate(1);
    let config = SimConfig { noise: NoiseConfig::paper(1.0), ..SimConfig::default() };
    let mut sim = Simulator::new(camera.clone(), camera_pose(0.8, 0.0), rig.clone(), config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let states = trajectory(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 30, 30.0, 0.2, &mut rng).unwrap();
    let mut det = TagDetector::with_config(DetectorKind::APRILTAG, ApriltagConfig::default()).unwrap();
    let (id, size) = (rig.robots[0].tag_id, rig.robots[0].tag_size);
    let frames: Vec<_> = states
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let f = sim.render(i as u64, s, &mut rng).unwrap();
            let d = det.detect(f.image.as_raw(), 640, 480).unwrap().into_iter().find(|d| d.id == id)?;
            Some((f.image, d.corners))
        })
        .collect();
    let up = sim.camera_from_world().isometry().rotation * nalgebra::Vector3::z();
    let mut group = c.benchmark_group(format!("tag pose, {} frames of a 50 px tag at noise 1.0", frames.len()));
    for (name, method, temporal) in [
        ("junctions (baseline: the pose before the alignment)", PoseMethod::Junctions, false),
        ("corners only", PoseMethod::Corners, false),
        ("photometric, each frame alone", PoseMethod::Photometric, false),
        ("floor, each frame alone", PoseMethod::Floor, false),
        ("floor, frames followed (as read does on a video)", PoseMethod::Floor, true),
        ("AprilTag's estimate_tag_pose", PoseMethod::Apriltag, false),
    ] {
        let mut est = PoseEstimator::new(method, &[(id, size)]).unwrap();
        est.set_floor(Floor::Given(up), DEFAULT_TILT_SIGMA_DEG).unwrap();
        group.bench_function(name, |b| {
            b.iter(|| {
                est.set_temporal(temporal);
                for (image, corners) in &frames {
                    black_box(est.estimate(0, &camera, image, corners).unwrap());
                }
            })
        });
    }
    group.finish();
}

fn end_to_end(c: &mut Criterion) {
    let (camera, rig, mut sim) = setup();
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("run.mkv");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let states = trajectory(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 300, 30.0, 0.1, &mut rng).unwrap();
    let mut writer = codewheel::output::video::VideoFile::create(&video, 30.0, 640, 480).unwrap();
    for (i, s) in states.iter().enumerate() {
        let f = sim.render(i as u64, s, &mut rng).unwrap();
        writer.write_grey(&f.image).unwrap();
    }
    writer.finish().unwrap();
    let input = Input::Video(video.clone());
    let mut group = c.benchmark_group("300-frame 640x480 video");
    group.sample_size(10);
    group.bench_function("decode only (OpenCV, baseline)", |b| {
        b.iter(|| {
            let src = Source::open(&input, 30.0, DeviceRequest::default()).unwrap();
            black_box(src.filter(|f| f.image.is_ok()).count())
        })
    });
    // As `read` reads a video: the motion reader, and with it the followed pose.
    let motion = ReaderOptions::named("motion").unwrap();
    let mut pipe = Pipeline::new(camera, rig, PipelineConfig { reader: motion, ..PipelineConfig::default() }).unwrap();
    // One pass with the timing hook, to say where the time goes.
    let totals = std::sync::Arc::new(std::sync::Mutex::new([0f64; 3]));
    let sink = totals.clone();
    pipe.set_timing(Some(Box::new(move |stage, d| {
        if let Ok(mut t) = sink.lock() {
            t[stage as usize] += d.as_secs_f64();
        }
    })));
    for f in Source::open(&input, 30.0, DeviceRequest::default()).unwrap() {
        if let Ok(img) = f.image {
            pipe.process(f.index, f.time_s, &img).unwrap();
        }
    }
    if let Ok(t) = totals.lock() {
        eprintln!("per frame: detect {:.2} ms, pose {:.3} ms, wheels {:.3} ms", t[0] * 1e3 / 300.0, t[1] * 1e3 / 300.0, t[2] * 1e3 / 300.0);
    }
    pipe.set_timing(None);
    for (name, depth) in [
        ("full pipeline, frames decoded ahead on a second thread (as read does)", Some(4)),
        ("full pipeline, decoding on the same thread", None),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let src = Source::open(&input, 30.0, DeviceRequest::default()).unwrap();
                let frames: Box<dyn Iterator<Item = codewheel::source::Frame>> = match depth {
                    Some(d) => Box::new(src.prefetch(d)),
                    None => Box::new(src),
                };
                let mut read = 0;
                for f in frames {
                    if let Ok(img) = f.image {
                        read += pipe.process(f.index, f.time_s, &img).unwrap().readings.robots.len();
                    }
                }
                black_box(read)
            })
        });
    }
    group.finish();
}

fn rgb_to_grey(c: &mut Criterion) {
    use opencv::core::Mat;
    use opencv::prelude::*;
    use rand::Rng;
    let (w, h) = (1920, 1080);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let rgb = image::RgbImage::from_fn(w, h, |_, _| image::Rgb(rng.gen()));
    // One thread each: OpenCV's cvtColor would otherwise share the frame
    // out among its threads. Ours makes a new frame each time, OpenCV's
    // writes into the one it keeps.
    opencv::core::set_num_threads(1).unwrap();
    let mut group = c.benchmark_group("RGB to grey, a 1920x1080 frame");
    group.bench_function("OpenCV cvtColor RGB2GRAY (baseline)", |b| {
        let src = Mat::new_rows_cols_with_data(h as i32, (w * 3) as i32, rgb.as_raw()).unwrap();
        let src = src.reshape(3, h as i32).unwrap();
        let mut grey = Mat::default();
        b.iter(|| {
            opencv::imgproc::cvt_color(&src, &mut grey, opencv::imgproc::COLOR_RGB2GRAY, 0).unwrap();
            black_box(grey.data_bytes().unwrap()[0])
        })
    });
    group.bench_function("grey_of_pixels (as read takes an image file)", |b| {
        b.iter(|| black_box(codewheel::source::still::grey_of_pixels::<3>(rgb.as_raw())))
    });
    group.bench_function("pixel by pixel through the image crate's iterator", |b| {
        b.iter(|| black_box(rgb.pixels().map(|p| codewheel::source::still::grey_of_rgb(p[0], p[1], p[2])).collect::<Vec<u8>>()))
    });
    group.finish();
    opencv::core::set_num_threads(-1).unwrap();
}

criterion_group!(benches, decode_stage, detection, pose_stage, end_to_end, rgb_to_grey);
criterion_main!(benches);
