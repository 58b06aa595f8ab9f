//! `simulate --cameras N`: one arena seen by several cameras
//! ([`codewheel::sim::arena`]), each camera's frames and truth in a folder
//! of its own, the world's truth and floor tags beside them.

use super::{sim_config, SimulateArgs};
use anyhow::{bail, Context, Result};
use codewheel::camera::Camera;
use codewheel::output::lock::OutputLock;
use codewheel::output::video::{is_video, VideoFile};
use codewheel::output::JsonLinesWriter;
use codewheel::readings::{FrameReadings, RobotReading, WheelReading, WheelStatus};
use codewheel::rig::Rig;
use codewheel::sim::arena::{Arena, ArenaOptions};
use codewheel::sim::scene::in_view;
use codewheel::sim::Simulator;
use codewheel::world::CameraPose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

/// First id of the floor tags.
const FIRST_FLOOR_ID: i32 = 100;
/// How much each camera's focal length differs from --calib's, at most (a fraction).
const FOCAL_SPREAD: f64 = 0.03;
/// How far each camera's principal point lies from --calib's, at most (pixels).
const CENTRE_SPREAD_PX: f64 = 4.0;

/// One camera of the arena and its outputs.
struct ArenaCamera {
    name: String,
    dir: PathBuf,
    sim: Simulator,
    truth: JsonLinesWriter,
    video: Option<VideoFile>,
}

/// The name of camera `k`.
pub fn camera_name(k: usize) -> String {
    format!("cam{k}")
}

pub fn run(a: &SimulateArgs, n: usize) -> Result<()> {
    if !matches!(a.scene.as_str(), "random" | "trajectory") {
        bail!("--cameras: the robots drive the arena's own ellipse, so --scene {} is not used; leave it out", a.scene);
    }
    if a.camera_tilt != 0.0 || a.wobble != 0.0 || a.occlusion != 0.0 || a.cable.is_some() {
        bail!(
            "--cameras: the arena's cameras look straight down at robots driving flat; leave out --camera-tilt, --wobble, --occlusion and --cable"
        );
    }
    let video_name = match &a.video {
        Some(v) if v.components().count() != 1 || !is_video(v) => {
            bail!("--video {}: with --cameras it is one file name (video.mp4), written in each camera's folder", v.display())
        }
        v => v.clone(),
    };
    let config = sim_config(a)?;
    let base = Camera::load(&a.calib)?;
    let rig = Rig::load(&a.rig)?;
    if let Some(r) = rig.robots.iter().find(|r| r.tag_id >= FIRST_FLOOR_ID) {
        bail!("{}: robot {} has tag {}, and the floor tags of an arena are {FIRST_FLOOR_ID} on", a.rig.display(), r.name, r.tag_id);
    }
    let options = ArenaOptions {
        cameras: n,
        height: a.camera_height.unwrap_or(super::DEFAULT_CAMERA_HEIGHT_M),
        overlap: a.overlap,
        floor_tag_size: a.floor_tag_size,
        first_floor_id: FIRST_FLOOR_ID,
    };
    let arena = Arena::new(&base, &options)?;
    let frames = arena.drive(&rig, &options, a.frames, a.fps, a.speed)?;
    let world_path = a.out.join("world.yaml");
    let truth_path = a.out.join("truth.jsonl");
    let dirs: Vec<PathBuf> = (0..n).map(|k| a.out.join(camera_name(k))).collect();
    let mut outputs = vec![world_path.clone(), truth_path.clone()];
    for d in &dirs {
        outputs.extend([d.join("calib.yaml"), d.join("camera-pose.yaml"), d.join("truth.jsonl")]);
        outputs.extend(video_name.as_ref().map(|v| d.join(v)));
    }
    let inputs = [a.rig.as_path(), a.calib.as_path()];
    super::super::refuse_overwrite(&inputs, &outputs.iter().map(PathBuf::as_path).collect::<Vec<_>>())?;
    let _lock = OutputLock::acquire(&a.out, true)?;
    std::fs::write(&world_path, arena.world.to_yaml()).with_context(|| format!("cannot write {}", world_path.display()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let mut cams = Vec::with_capacity(n);
    for (k, (dir, cfw)) in dirs.iter().zip(&arena.cameras).enumerate() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot make {}", dir.display()))?;
        let mut camera = base.clone();
        camera.name = camera_name(k);
        let f = 1.0 + rng.gen_range(-FOCAL_SPREAD..=FOCAL_SPREAD);
        camera.fx *= f;
        camera.fy *= f;
        camera.cx += rng.gen_range(-CENTRE_SPREAD_PX..=CENTRE_SPREAD_PX);
        camera.cy += rng.gen_range(-CENTRE_SPREAD_PX..=CENTRE_SPREAD_PX);
        camera.save(dir.join("calib.yaml"))?;
        let pose = CameraPose {
            camera_name: camera.name.clone(),
            image_size: (camera.width, camera.height),
            world_from_camera: cfw.inverse(),
            position_sigma_m: 0.0,
            rotation_sigma_deg: 0.0,
            reprojection_error_px: 0.0,
            tags: Vec::new(),
            frames: 0,
        };
        let pose_path = dir.join("camera-pose.yaml");
        std::fs::write(&pose_path, pose.to_yaml()).with_context(|| format!("cannot write {}", pose_path.display()))?;
        let video = match &video_name {
            Some(v) => Some(VideoFile::create(&dir.join(v), a.fps, camera.width, camera.height).context("--video")?),
            None => None,
        };
        let mut sim = Simulator::new(camera, *cfw, rig.clone(), config.clone())?;
        sim.set_floor(&arena.world)?;
        cams.push(ArenaCamera {
            name: camera_name(k),
            dir: dir.clone(),
            truth: JsonLinesWriter::create(dir.join("truth.jsonl"))?,
            sim,
            video,
        });
    }
    let mut world_truth = JsonLinesWriter::create(&truth_path)?;
    let bar = super::frames_bar(frames.len());
    codewheel::interrupt::install().context("cannot install the SIGINT and SIGTERM handlers")?;
    let mut written = 0;
    for (i, state) in frames.iter().enumerate() {
        if codewheel::interrupt::requested().is_some() {
            break;
        }
        let mut world = FrameReadings { frame: i as u64, time_s: state.time_s, stamp_s: Some(state.time_s), ..FrameReadings::default() };
        let mut seen_by: Vec<Vec<String>> = vec![Vec::new(); state.robots.len()];
        for cam in &mut cams {
            let mut frame = cam.sim.render(i as u64, state, &mut rng)?;
            // A camera's truth holds the robots it sees whole.
            let keep: Vec<bool> = state
                .robots
                .iter()
                .map(|r| in_view(cam.sim.camera(), cam.sim.camera_from_world(), cam.sim.rig(), r.robot, &r.world_from_tag))
                .collect();
            for (k, seen) in keep.iter().enumerate() {
                if *seen {
                    seen_by[k].push(cam.name.clone());
                }
            }
            let mut keep_iter = keep.iter();
            frame.truth.robots.retain(|_| *keep_iter.next().unwrap_or(&false));
            frame.truth.camera = Some(cam.name.clone());
            frame.truth.stamp_s = Some(state.time_s);
            if !a.no_png {
                let path = cam.dir.join(format!("frame_{i:06}.png"));
                frame.image.save(&path).with_context(|| format!("cannot write {}", path.display()))?;
            }
            if let Some(v) = cam.video.as_mut() {
                v.write_grey(&frame.image)?;
            }
            cam.truth.write(&frame.truth)?;
        }
        world.robots = world_robots(&rig, state);
        for (r, views) in world.robots.iter_mut().zip(seen_by) {
            r.views = Some(views);
        }
        world.views = Some(cams.iter().map(|c| c.name.clone()).collect());
        world_truth.write(&world)?;
        written += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    for cam in &mut cams {
        if let Some(mut v) = cam.video.take() {
            v.finish()?;
        }
    }
    eprintln!(
        "wrote {written} of {} frames of {n} cameras ({}), world.yaml ({} floor tags) and truth.jsonl to {}",
        frames.len(),
        cams.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        arena.world.tags.len(),
        a.out.display()
    );
    match codewheel::interrupt::requested().filter(|_| written < frames.len()) {
        Some(sig) => Err(super::super::Interrupted(sig).into()),
        None => Ok(()),
    }
}

/// The robots of one frame in the world frame (`rvec`/`tvec` and
/// `rotation`/`position` alike), every wheel with its true angle.
fn world_robots(rig: &Rig, state: &codewheel::sim::FrameState) -> Vec<RobotReading> {
    state
        .robots
        .iter()
        .map(|rs| {
            let robot = &rig.robots[rs.robot];
            let (rvec, tvec) = rs.world_from_tag.rvec_tvec();
            let wheels = robot
                .wheels
                .iter()
                .zip(&rs.wheel_angles)
                .map(|(w, &body)| WheelReading::with_angle(&w.name, WheelStatus::Ok, w.reported_angle(body), 1.0))
                .collect();
            RobotReading {
                position: Some(tvec),
                rotation: Some(rvec),
                ..RobotReading::posed(&robot.name, robot.tag_id, rvec, tvec, wheels)
            }
        })
        .collect()
}
