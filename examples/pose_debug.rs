use codewheel::analysis::evaluate::pose_rotation_error_deg;
use codewheel::camera::Camera;
use codewheel::fiducial::*;
use codewheel::fiducial::tracker::best_of;
use codewheel::rig::Rig;
use codewheel::sim::{scene, NoiseConfig, SceneOptions, SimConfig, Simulator};
use codewheel::geometry::CameraFromTag;
use rand::SeedableRng;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let noise: f64 = args.get(1).map_or(1.0, |s| s.parse().unwrap());
    let n: u64 = args.get(2).map_or(20, |s| s.parse().unwrap());
    let camera = Camera::load("calib/sim-640x480.yaml")?;
    let mut rig = Rig::load("fixtures/demo/rig.json")?;
    rig.robots.truncate(1);
    let cfw = scene::camera_pose(0.8, 0.0);
    let cfg = SimConfig { noise: NoiseConfig::paper(noise), ..SimConfig::default() };
    let mut sim = Simulator::new(camera.clone(), cfw, rig.clone(), cfg)?;
    let pc = codewheel::pipeline::PipelineConfig::default();
    let mut tags = TagTracker::new(pc.detector, pc.apriltag, pc.apriltag_roi, vec![rig.robots[0].tag_id], false)?;
    let id = rig.robots[0].tag_id; let size = rig.robots[0].tag_size;
    let template = TagTemplate::new(id, size)?;
    let mut al = Aligner::new();
    for i in 0..n {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i);
        let state = scene::random_frame(&camera, &cfw, &rig, &SceneOptions::default(), 0.0, &mut rng)?;
        let fr = sim.render(i, &state, &mut rng)?;
        let img = fr.image;
        let truth: CameraFromTag = cfw * state.robots[0].world_from_tag;
        let dets = tags.detect(&img)?;
        let Some(d) = best_of(dets.iter(), id) else { println!("{i}: not found"); continue };
        let sols = tag_pose_solutions(&camera, &d.corners, size)?;
        let e: Vec<String> = sols.iter().map(|s| format!("{:.2}({:.2}px)", pose_rotation_error_deg(&s.0, &truth), s.1)).collect();
        let mut line = format!("{i}: ippe {}", e.join(" "));
        let floor = codewheel::fiducial::photometric::FloorPrior { normal: cfw.isometry().rotation * nalgebra::Vector3::z(), sigma_rad: 3f64.to_radians() };
        let opts = AlignOptions { floor: Some(floor), ..AlignOptions::FRAME };
        let starts: Vec<_> = sols.iter().map(|s| s.0).collect();
        let fl = al.align(&camera, &img, &template, &starts, &opts).unwrap();
        let nf = al.align(&camera, &img, &template, &starts, &AlignOptions::FRAME).unwrap();
        println!("{i}: floor {:.2} nofloor {:.2}", pose_rotation_error_deg(&fl.pose, &truth), pose_rotation_error_deg(&nf.pose, &truth));
        let tr = al.align(&camera, &img, &template, &[truth], &AlignOptions::FRAME).unwrap();
        for (k, s) in sols.iter().enumerate() {
            let f = al.align(&camera, &img, &template, &[s.0], &AlignOptions::FRAME).unwrap();
            let ct = al.cost_at(&camera, &img, &truth, f.huber_scale).unwrap();
            line += &format!(" | from{k}: {:.2} cost {:.2} (truth {:.2}) blur {} ncc {:.3}", pose_rotation_error_deg(&f.pose, &truth), f.cost, ct, f.blur_px, f.ncc);
        }
        line += &format!(" | from truth: {:.2} cost {:.2} blur {}", pose_rotation_error_deg(&tr.pose, &truth), tr.cost, tr.blur_px);
        let px = (d.corners[0][0]-d.corners[1][0]).hypot(d.corners[0][1]-d.corners[1][1]);
        line += &format!(" tag {px:.0}px");
        println!("{line}");
    }
    Ok(())
}
