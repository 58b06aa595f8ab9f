//! Simulator speed: one 640x480 frame with one robot (the demo rig), clean
//! and at noise 1, at the default 4x4 supersampling; 1x1 sampling is the
//! baseline (the cost of the geometry without anti-aliasing).

use codewheel::camera::Camera;
use codewheel::rig::Rig;
use codewheel::sim::scene::{camera_pose, random_frame};
use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn simulator(supersample: u32, noise: f64) -> Simulator {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let camera = Camera::load(root.join("calib/sim-640x480.yaml")).unwrap();
    let rig = Rig::load(root.join("fixtures/demo/rig.json")).unwrap();
    let config = SimConfig { supersample, noise: NoiseConfig::paper(noise), exposure_s: 0.0 };
    Simulator::new(camera, camera_pose(0.8, 0.0), rig, config).unwrap()
}

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render 640x480, one robot");
    for (name, ss, noise) in [("4x4 clean", 4, 0.0), ("4x4 noise 1", 4, 1.0), ("1x1 clean (baseline)", 1, 0.0)] {
        let mut sim = simulator(ss, noise);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
        group.bench_function(name, |b| b.iter(|| black_box(sim.render(0, &state, &mut rng).unwrap().image.len())));
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
