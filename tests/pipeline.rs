//! The reading pipeline on the simulator's frames: angles against the truth.

use codewheel::camera::Camera;
use codewheel::output::WheelStatus;
use codewheel::pipeline::{Pipeline, PipelineConfig};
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
    let mut sim = Simulator::new(camera.clone(), camera_pose(0.8, tilt_deg.to_radians()), rig.clone(), SimConfig { noise: NoiseConfig::paper(noise), ..SimConfig::default() }).unwrap();
    let mut pipe = Pipeline::new(camera, rig.clone(), PipelineConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let k = rig.robots[0].wheels[0].codebook.length() as f64;
    let (mut n, mut ok) = (0, 0);
    let mut errs = Vec::new();
    for i in 0..frames {
        let state = random_frame(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 0.0, &mut rng).unwrap();
        let f = sim.render(i, &state, &mut rng).unwrap();
        let read = pipe.process(i, 0.0, &f.image).unwrap();
        for truth in &f.truth.robots {
            let got = read.robots.iter().find(|r| r.name == truth.name);
            for tw in truth.wheels.iter().filter(|w| w.status == WheelStatus::Ok) {
                n += 1;
                let Some(gw) = got.and_then(|g| g.wheels.iter().find(|w| w.name == tw.name)) else { continue };
                let Some(a) = gw.angle_rad else { continue };
                let e = wrap(a - tw.angle_rad.unwrap()).abs() * k / TAU;
                errs.push(e);
                if e > 1.0 && std::env::var_os("SHOW").is_some() {
                    eprintln!("frame {i} {} {}: error {e:.2} bits, status {:?} conf {:.2}, truth {:.3}", truth.name, tw.name, gw.status, gw.confidence, tw.angle_rad.unwrap());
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
