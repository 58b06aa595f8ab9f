//! The cost of several cameras: what one camera's `read --ros2 --camera-pose`
//! puts on the wire per frame (messages and bytes, by robots in view), and
//! what `fuse` spends per moment, per camera and per robot, beside the
//! baseline it cannot avoid: parsing the same readings lines from JSON.
//!
//! `cargo bench --bench fuse`; results go to docs/performance.md
//! ("Several cameras").

use codewheel::fuse::{FuseOptions, Fuser};
use codewheel::output::topics::{self, FrameMessages};
use codewheel::readings::{FrameReadings, RobotReading, WheelReading, WheelStatus};
use codewheel::ros2::msg::{string_message, Time};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::collections::BTreeSet;

/// One camera's line at `stamp` with `robots` robots of two wheels each, posed in the world.
fn line(camera: &str, stamp: f64, robots: usize, offset: usize) -> FrameReadings {
    let robots = (0..robots)
        .map(|k| {
            let k = k + offset;
            let x = 0.05 * k as f64;
            let wheels = ["left", "right"]
                .iter()
                .map(|w| WheelReading::with_angle(w, WheelStatus::Ok, 1.0 + stamp * 3.0 + k as f64, 0.95))
                .collect();
            RobotReading {
                reprojection_error_px: 0.1,
                tag_fit: Some(0.99),
                position: Some([x, 0.1, 0.085]),
                rotation: Some([0.0, 0.0, 0.3 + 0.01 * k as f64]),
                ..RobotReading::posed(&format!("r{k}"), k as i32, [0.01, -3.1, 0.0], [x, 0.1, 0.7], wheels)
            }
        })
        .collect();
    FrameReadings { frame: 0, time_s: stamp, robots, camera: Some(camera.into()), stamp_s: Some(stamp), ..FrameReadings::default() }
}

/// Messages and bytes one camera publishes for a frame with `robots` robots.
fn wire(robots: usize) -> (usize, usize) {
    let f = line("cam0", 1.0, robots, 0);
    let stamp = Time::from_seconds(1.0);
    let mut m = FrameMessages::new();
    let mut sizes = vec![m.joint_state(&f, stamp).map_or(0, |v| v.len())];
    for r in &f.robots {
        sizes.push(topics::tag_pose_in(r, stamp, "cam0").len());
        sizes.push(topics::world_pose(r, stamp).map_or(0, |v| v.len()));
    }
    let wfc = codewheel::world::WorldFromCamera::from_rvec_tvec([std::f64::consts::PI, 0.0, 0.0], [0.0, 0.0, 0.8]);
    sizes.push(topics::tf_placed(&f, stamp, "cam0", "cam0", Some(&wfc)).map_or(0, |v| v.len()));
    sizes.push(string_message(&serde_json::to_string(&f).unwrap()).len());
    // Each Zenoh sample also carries its key (about 110 bytes) and the 33-byte attachment.
    let n = sizes.len();
    (n, sizes.iter().sum::<usize>() + n * (110 + 33))
}

fn bench(c: &mut Criterion) {
    for robots in [1, 8, 32] {
        let (n, bytes) = wire(robots);
        println!(
            "wire: one camera, {robots} robots in view: {n} messages, {bytes} bytes a frame ({:.0} kB/s at 30 frames/s)",
            bytes as f64 * 30.0 / 1e3
        );
    }
    let mut g = c.benchmark_group("fuse");
    for (cameras, robots) in [(2usize, 1usize), (2, 8), (4, 8), (16, 50)] {
        // Each robot is seen by two neighbouring cameras (an overlap), so a moment holds 2 x robots robot readings.
        let names: Vec<String> = (0..cameras).map(|k| format!("cam{k}")).collect();
        let per_camera = (2 * robots).div_ceil(cameras);
        let texts: Vec<Vec<String>> = (0..64)
            .map(|t| {
                names
                    .iter()
                    .enumerate()
                    .map(|(k, n)| {
                        let first = (k * per_camera / 2) % robots.max(1);
                        serde_json::to_string(&line(n, t as f64 / 30.0, per_camera.min(robots), first)).unwrap()
                    })
                    .collect()
            })
            .collect();
        let id = format!("{cameras} cameras, {robots} robots");
        g.bench_function(BenchmarkId::new("parse only (baseline)", &id), |b| {
            let mut t = 0;
            b.iter(|| {
                for s in &texts[t % texts.len()] {
                    std::hint::black_box(serde_json::from_str::<FrameReadings>(s).unwrap());
                }
                t += 1;
            })
        });
        g.bench_function(BenchmarkId::new("parse and fuse", &id), |b| {
            let mut fuser = Fuser::new(FuseOptions { cameras: names.clone(), tolerance_s: 1.0 / 60.0 });
            let silent = BTreeSet::new();
            let mut t = 0usize;
            b.iter(|| {
                let moment = &texts[t % texts.len()];
                let offset = (t / texts.len()) as f64 * 64.0 / 30.0;
                for s in moment {
                    let mut f: FrameReadings = serde_json::from_str(s).unwrap();
                    f.stamp_s = f.stamp_s.map(|x| x + offset);
                    fuser.push(f);
                }
                std::hint::black_box(fuser.ready(&silent, false));
                t += 1;
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
