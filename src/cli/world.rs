//! `codewheel world`: a camera located in the world of an arena's floor
//! tags ([`codewheel::world`]).

use super::numbers::{number, ERROR_PX};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use codewheel::camera::Camera;
use codewheel::fiducial::{DetectorKind, TagDetector};
use codewheel::source::{DeviceRequest, Input, Source};
use codewheel::world::{locate, LocateOptions, Sighting, World};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum WorldCommand {
    /// The camera's pose in the world from the floor tags it sees.
    ///
    /// Each floor tag's corners are averaged over the frames it is seen in
    /// and the pose is fitted to all of them; it is refused when too few
    /// tags are seen, or when one disagrees with the others (a moved tag,
    /// named). The camera must stand still over the frames.
    ///
    /// Example: codewheel world locate cam0.mp4 --world world.yaml --calib cam0.yaml --out cam0-pose.yaml
    Locate(LocateArgs),
}

#[derive(Args, Debug)]
pub struct LocateArgs {
    /// The camera's view: an image, a folder or glob of images, a video, or a device (/dev/video0).
    input: String,
    /// The floor tags (codewheel-world/1).
    #[arg(long)]
    world: PathBuf,
    /// The camera's calibration.
    #[arg(long)]
    calib: PathBuf,
    /// Where to write the camera's pose (codewheel-camera-pose/1, YAML).
    #[arg(long)]
    out: PathBuf,
    /// The camera's name in the pose file (default: the calibration's camera_name).
    #[arg(long)]
    camera_name: Option<String>,
    /// Frames to look at, at most (from the start).
    #[arg(long, default_value_t = 30)]
    max_frames: u64,
    /// Fewest floor tags to locate from: 3 names a moved tag, 2 notices only a large move.
    #[arg(long, default_value_t = 3)]
    min_tags: usize,
    /// Largest RMS error of one tag's corners against the pose of the others, pixels.
    #[arg(long, default_value_t = 2.0, value_parser = number(ERROR_PX))]
    max_error_px: f64,
}

pub fn run(c: WorldCommand) -> Result<()> {
    match c {
        WorldCommand::Locate(a) => run_locate(a),
    }
}

fn run_locate(a: LocateArgs) -> Result<()> {
    if a.max_frames == 0 {
        bail!("--max-frames 0 would look at nothing");
    }
    if a.min_tags < 2 {
        bail!("--min-tags {}: at least 2, so that a tag that moved is noticed", a.min_tags);
    }
    let mut inputs: Vec<PathBuf> = vec![a.world.clone(), a.calib.clone()];
    inputs.extend(super::input_files(&a.input));
    super::refuse_overwrite(&inputs.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &[a.out.as_path()])?;
    let world = World::load(&a.world)?;
    let mut camera = Camera::load(&a.calib)?;
    for w in camera.warnings() {
        eprintln!("warning: {}: {w}", a.calib.display());
    }
    if let Some(name) = &a.camera_name {
        if name.trim().is_empty() {
            bail!("--camera-name is empty");
        }
        camera.name = name.clone();
    }
    let input = Input::resolve(&a.input)?;
    let source = Source::open(&input, 30.0, DeviceRequest::default())?;
    let mut detector = TagDetector::new(DetectorKind::APRILTAG)?;
    let mut frames: Vec<Vec<Sighting>> = Vec::new();
    let (mut skipped, mut others) = (0usize, std::collections::BTreeSet::new());
    codewheel::interrupt::install().context("cannot install the SIGINT and SIGTERM handlers")?;
    for frame in source.take(a.max_frames as usize) {
        if codewheel::interrupt::requested().is_some() {
            break;
        }
        let image = match frame.image {
            Ok(i) => i,
            Err(e) => {
                eprintln!("warning: {}: frame {} skipped: {e}", a.input, frame.index);
                skipped += 1;
                continue;
            }
        };
        if (image.width(), image.height()) != (camera.width, camera.height) {
            bail!(
                "{}: frame {} is {}x{}, the calibration {} is {}x{}",
                a.input,
                frame.index,
                image.width(),
                image.height(),
                a.calib.display(),
                camera.width,
                camera.height
            );
        }
        let found = detector.detect(image.as_raw(), image.width(), image.height())?;
        others.extend(found.iter().filter(|d| !world.tags.contains_key(&d.id)).map(|d| d.id));
        frames.push(
            found.into_iter().filter(|d| world.tags.contains_key(&d.id)).map(|d| Sighting { id: d.id, corners: d.corners }).collect(),
        );
    }
    if let Some(sig) = codewheel::interrupt::requested() {
        return Err(super::Interrupted(sig).into());
    }
    if frames.is_empty() {
        bail!("{}: no frame could be read{}", a.input, if skipped > 0 { format!(" ({skipped} skipped)") } else { String::new() });
    }
    let options = LocateOptions { min_tags: a.min_tags, max_error_px: a.max_error_px };
    let pose = locate(&camera, &world, &frames, &options).with_context(|| {
        let hint = if others.is_empty() {
            String::new()
        } else {
            format!(" (also seen, not in {}: tag {})", a.world.display(), others.iter().map(i32::to_string).collect::<Vec<_>>().join(", "))
        };
        format!("{} with {}{hint}", a.input, a.world.display())
    })?;
    std::fs::write(&a.out, pose.to_yaml()).with_context(|| format!("cannot write {}", a.out.display()))?;
    let c = pose.world_from_camera.translation();
    eprintln!(
        "{}: camera {} at [{:.4}, {:.4}, {:.4}] m (+-{:.1} mm, +-{:.3} deg), from floor tags {} over {} frames, {:.2} px RMS; wrote {}",
        a.input,
        pose.camera_name,
        c.x,
        c.y,
        c.z,
        pose.position_sigma_m * 1e3,
        pose.rotation_sigma_deg,
        pose.tags.iter().map(i32::to_string).collect::<Vec<_>>().join(", "),
        frames.len(),
        pose.reprojection_error_px,
        a.out.display()
    );
    Ok(())
}
