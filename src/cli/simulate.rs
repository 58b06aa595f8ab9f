//! `codewheel simulate`: flags -> simulator configuration -> frames on disk
//! (PNG and/or video) and `truth.jsonl`.

use super::numbers::{
    number, AWGN, BLUR_PX, CABLE_HEIGHT_M, CAMERA_HEIGHT_M, CAMERA_TILT_DEG, EXPOSURE_MS, FLOOR_TAG_M, FPS, FRACTION, NOISE_COEFFICIENT,
    OVERLAP_M, POSE_DEG, POSE_M, SPEED_M_S, TILT_DEG, WOBBLE_DEG,
};
use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::camera::Camera;
use codewheel::output::lock::OutputLock;
use codewheel::output::video::{is_video, VideoFile};
use codewheel::output::JsonLinesWriter;
use codewheel::rig::Rig;
use codewheel::sim::noise::{DEFAULT_AWGN, DEFAULT_BLUR_PX, DEFAULT_POSE_M, DEFAULT_RANGE_LOSS};
use codewheel::sim::scene::{camera_pose, load_scene, random_frame, trajectory, Cable, FrameState, CABLE_DIAMETER_M};
use codewheel::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator, Tilt, DEFAULT_SUPERSAMPLE};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Rig file (robots, tags, wheels, codebooks).
    #[arg(long)]
    rig: PathBuf,
    /// Camera calibration (ROS camera_info YAML or OpenCV FileStorage).
    #[arg(long)]
    calib: PathBuf,
    /// Number of frames (random and trajectory scenes).
    #[arg(long, default_value_t = 10)]
    frames: usize,
    /// Seed of poses, wheel angles and noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Noise coefficient C: every source at C times its maximum (0 = clean).
    #[arg(long, default_value_t = 0.0, value_parser = number(NOISE_COEFFICIENT))]
    noise: f64,
    /// Output directory for frame_NNNNNN.png and truth.jsonl.
    #[arg(long)]
    out: PathBuf,
    /// Also write the frames as a video (FFmpeg; .mp4, .avi or .mkv).
    #[arg(long)]
    video: Option<PathBuf>,
    /// Leave out the PNG frames (with --video).
    #[arg(long)]
    no_png: bool,
    /// Frames per second (trajectory timing and video).
    #[arg(long, default_value_t = 30.0, value_parser = number(FPS))]
    fps: f64,
    /// "random" (each frame drawn anew), "trajectory" (robots drive circles), or a scene file.
    #[arg(long, default_value = "random")]
    scene: String,
    /// Random scenes: each robot tilted by up to DEG about each of the
    /// floor's two axes (uniform from -DEG to DEG: an uneven floor, a ramp's
    /// edge). Unless given, by up to 4 degrees about one random axis.
    #[arg(long, value_name = "DEG", value_parser = number(TILT_DEG))]
    tilt: Option<f64>,
    /// Trajectories: the largest tilt of the robots' wobble as they drive, degrees (0 = flat).
    #[arg(long, default_value_t = 0.0, value_parser = number(WOBBLE_DEG))]
    wobble: f64,
    /// Robot speed on a trajectory, m/s.
    #[arg(long, default_value_t = 0.1, value_parser = number(SPEED_M_S))]
    speed: f64,
    /// Camera height above the ground, metres. Unless given: 0.8 m, or
    /// the lowest height above it (10% steps) at which the robots fit the
    /// view (said on stderr).
    #[arg(long, value_parser = number(CAMERA_HEIGHT_M))]
    camera_height: Option<f64>,
    /// Camera tilt from straight down, degrees (oblique views).
    #[arg(long, default_value_t = 0.0, value_parser = number(CAMERA_TILT_DEG))]
    camera_tilt: f64,
    /// Samples per pixel side (4 = 16 samples a pixel).
    #[arg(long, default_value_t = DEFAULT_SUPERSAMPLE)]
    supersample: u32,
    /// Motion blur: the exposure as a fraction of the frame interval (0 = off).
    #[arg(long, default_value_t = 0.0, conflicts_with = "exposure", value_parser = number(FRACTION))]
    motion_blur: f64,
    /// Motion blur: the exposure in milliseconds, at most the frame
    /// interval (instead of --motion-blur). Each pixel's samples are spread
    /// over the exposure; robots move and wheels roll during it.
    #[arg(long, value_name = "MS", value_parser = number(EXPOSURE_MS))]
    exposure: Option<f64>,
    /// Uneven lighting at C = 1: brightness change across the image (e.g. 0.3).
    #[arg(long, default_value_t = 0.0, value_parser = number(FRACTION))]
    lighting: f64,
    /// JPEG compression: the quality at C = 1 (100 at C = 0).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=100))]
    jpeg: Option<u8>,
    /// Probability that a wheel gets an occluding object over its tread.
    #[arg(long, default_value_t = 0.0, value_parser = number(FRACTION))]
    occlusion: f64,
    /// A black cable 8 mm thick strung level across the view, HEIGHT_M
    /// metres over the floor (0.25 unless given): it runs across the middle
    /// of the first robot's path at a heading drawn from the seed, so a
    /// robot driving a circle passes under it twice a lap, and hides the tag,
    /// the treads and the floor beneath it (the truth stays the wheels'
    /// true angles).
    #[arg(long, value_name = "HEIGHT_M", num_args = 0..=1, default_missing_value = "0.25", value_parser = number(CABLE_HEIGHT_M))]
    cable: Option<f64>,
    #[command(flatten)]
    image_noise: ImageNoiseArgs,
    /// Pose noise at C = 1: translation sigma, metres.
    #[arg(long, default_value_t = DEFAULT_POSE_M, value_parser = number(POSE_M))]
    pose_m_max: f64,
    /// Pose noise at C = 1: rotation sigma, degrees.
    #[arg(long, default_value_t = 0.5, value_parser = number(POSE_DEG))]
    pose_deg_max: f64,
    /// Several cameras over one arena (1 to 16, in a grid), looking
    /// straight down from --camera-height, their views overlapping by
    /// --overlap, floor tags along the arena's border, the robots driving
    /// one ellipse across every view. Writes OUT/world.yaml and OUT/truth.jsonl
    /// (the world frame), and per camera OUT/camK/ with its calibration
    /// (calib.yaml: --calib's, its focal length and centre varied by the
    /// seed), its true pose (camera-pose.yaml), its truth (its own frame)
    /// and its frames; --video NAME is each camera's OUT/camK/NAME.
    #[arg(long, value_name = "N")]
    cameras: Option<usize>,
    /// With --cameras: how far neighbouring views overlap on the floor, metres.
    #[arg(long, default_value_t = 0.2, value_parser = number(OVERLAP_M))]
    overlap: f64,
    /// With --cameras: edge of the floor tags, metres (ids from 100).
    #[arg(long, default_value_t = 0.06, value_parser = number(FLOOR_TAG_M))]
    floor_tag_size: f64,
}

/// The maxima (values at C = 1) of the paper's three image noise sources.
#[derive(Args, Debug, Clone)]
pub struct ImageNoiseArgs {
    /// Gaussian blur sigma at C = 1, pixels.
    #[arg(long, default_value_t = DEFAULT_BLUR_PX, value_parser = number(BLUR_PX))]
    pub blur_max: f64,
    /// Additive white Gaussian noise sigma at C = 1 (1 = full range).
    #[arg(long, default_value_t = DEFAULT_AWGN, value_parser = number(AWGN))]
    pub awgn_max: f64,
    /// Contrast loss at C = 1 (fraction pulled to mid grey).
    #[arg(long, default_value_t = DEFAULT_RANGE_LOSS, value_parser = number(FRACTION))]
    pub range_loss_max: f64,
}

impl ImageNoiseArgs {
    /// The noise at `coefficient` with these maxima, `pose_m` / `pose_deg`
    /// of pose noise, and nothing else (each value checked by its flag's parser).
    pub fn noise(&self, coefficient: f64, pose_m: f64, pose_deg: f64) -> NoiseConfig {
        NoiseConfig {
            coefficient,
            blur_px: self.blur_max,
            awgn: self.awgn_max,
            range_loss: self.range_loss_max,
            pose_m,
            pose_rad: pose_deg.to_radians(),
            lighting: 0.0,
            jpeg_quality: None,
        }
    }
}

mod arena;

/// The progress bar of a run of `frames` frames.
fn frames_bar(frames: usize) -> ProgressBar {
    let bar = ProgressBar::new(frames as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {per_sec}, eta {eta}").unwrap_or(ProgressStyle::default_bar()),
    );
    bar
}

/// The random scenes' tilt of `--tilt DEG` (`simulate` and `evaluate`):
/// up to DEG about each of the floor's axes; unless given, the default.
pub(super) fn tilt(deg: Option<f64>) -> Tilt {
    deg.map_or(SceneOptions::default().tilt, |d| Tilt::PerAxis(d.to_radians()))
}

/// The renderer's settings from the flags.
fn sim_config(a: &SimulateArgs) -> Result<SimConfig> {
    let noise = NoiseConfig { lighting: a.lighting, jpeg_quality: a.jpeg, ..a.image_noise.noise(a.noise, a.pose_m_max, a.pose_deg_max) };
    let exposure_s = match a.exposure {
        Some(ms) if ms / 1000.0 > 1.0 / a.fps + 1e-12 => {
            bail!("--exposure {ms} ms must be between 0 and the frame interval ({:.3} ms at --fps {})", 1000.0 / a.fps, a.fps)
        }
        Some(ms) => ms / 1000.0,
        None => a.motion_blur / a.fps,
    };
    Ok(SimConfig { supersample: a.supersample, noise, exposure_s })
}

/// The camera's height unless given (metres).
pub(super) const DEFAULT_CAMERA_HEIGHT_M: f64 = 0.8;
/// Highest the camera is raised to fit the robots (metres).
const MAX_RAISED_HEIGHT_M: f64 = 20.0;

/// The scene of `scene` at the default camera height, or at the lowest
/// height above it, in steps of 10%, at which it can be made (the robots
/// fit the view): the height, the camera pose and the frames. Each try
/// starts from the same draws of `rng`, so a scene that fits at the
/// default height is the one it always was.
fn raised_until_fit<T>(
    rng: &mut ChaCha8Rng,
    mut scene: impl FnMut(f64, &mut ChaCha8Rng) -> codewheel::Result<T>,
) -> codewheel::Result<(f64, T)> {
    let mut height = DEFAULT_CAMERA_HEIGHT_M;
    loop {
        let mut attempt = rng.clone();
        match scene(height, &mut attempt) {
            Ok(made) => {
                *rng = attempt;
                return Ok((height, made));
            }
            Err(e) if height * 1.1 > MAX_RAISED_HEIGHT_M => return Err(e),
            Err(_) => height *= 1.1,
        }
    }
}

/// The cable of `--cable`: `height` over the floor, across the middle of
/// the first robot's path (the mean of its places over the frames: the
/// centre of its circle on a trajectory of a lap or more, about the view's
/// centre in random frames), at a heading drawn from `rng`.
fn cable(height: f64, camera_height: f64, frames: &[FrameState], rng: &mut impl rand::Rng) -> Result<Cable> {
    if height >= camera_height {
        bail!("--cable {height} m: the cable must hang below the camera (--camera-height {camera_height} m)");
    }
    let places: Vec<_> = frames.iter().filter_map(|f| f.robots.first()).map(|r| r.world_from_tag.isometry().translation.vector).collect();
    let mean = places.iter().sum::<nalgebra::Vector3<f64>>() / places.len().max(1) as f64;
    Ok(Cable::across(mean.x, mean.y, rng.gen_range(0.0..std::f64::consts::PI), height, CABLE_DIAMETER_M))
}

pub fn run(a: SimulateArgs) -> Result<()> {
    if a.no_png && a.video.is_none() {
        bail!("--no-png needs --video, or nothing would be written");
    }
    if let Some(n) = a.cameras {
        return arena::run(&a, n);
    }
    let truth_path = a.out.join("truth.jsonl");
    let scene_file = Path::new(&a.scene);
    let inputs = [Some(a.rig.as_path()), Some(a.calib.as_path()), scene_file.is_file().then_some(scene_file)];
    let outputs = [Some(truth_path.as_path()), a.video.as_deref()];
    super::refuse_overwrite(&inputs.into_iter().flatten().collect::<Vec<_>>(), &outputs.into_iter().flatten().collect::<Vec<_>>())?;
    let camera = Camera::load(&a.calib)?;
    let rig = Rig::load(&a.rig)?;
    let config = sim_config(&a)?;
    let options = SceneOptions { occlusion: a.occlusion, wobble: a.wobble.to_radians(), tilt: tilt(a.tilt) };
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let scene = |height: f64, rng: &mut ChaCha8Rng| {
        let cfw = camera_pose(height, a.camera_tilt.to_radians());
        let frames = match a.scene.as_str() {
            "random" => (0..a.frames)
                .map(|f| random_frame(&camera, &cfw, &rig, &options, f as f64 / a.fps, rng))
                .collect::<codewheel::Result<Vec<_>>>(),
            "trajectory" => trajectory(&camera, &cfw, &rig, &options, a.frames, a.fps, a.speed, rng),
            file => load_scene(Path::new(file), &rig),
        };
        frames.map(|f| (cfw, f))
    };
    // A scene file's places are given: the camera is not moved for them.
    let (camera_height, (cfw, frames)) = match a.camera_height {
        Some(h) => (h, scene(h, &mut rng)?),
        None if matches!(a.scene.as_str(), "random" | "trajectory") => raised_until_fit(&mut rng, scene)?,
        None => (DEFAULT_CAMERA_HEIGHT_M, scene(DEFAULT_CAMERA_HEIGHT_M, &mut rng)?),
    };
    if a.camera_height.is_none() && camera_height > DEFAULT_CAMERA_HEIGHT_M {
        eprintln!(
            "the camera is raised to {camera_height:.2} m, the lowest height from {DEFAULT_CAMERA_HEIGHT_M} m at which the {} robots fit the view (--camera-height to choose)",
            rig.robots.len()
        );
    }
    // A second run into the same folder (or video) is refused, not mixed
    // into this one's frames and truth. A --video name that is no video is
    // left to its own error, not made as an empty file by its lock.
    let _locks = [Some(&a.out), a.video.as_ref().filter(|v| is_video(v))]
        .into_iter()
        .flatten()
        .map(|p| OutputLock::acquire(p, p == &a.out))
        .collect::<codewheel::Result<Vec<_>>>()?;
    let mut truth = JsonLinesWriter::create(&truth_path)?;
    let (w, h) = (camera.width, camera.height);
    let mut video = match &a.video {
        Some(path) => Some(VideoFile::create(path, a.fps, w, h).context("--video")?),
        None => None,
    };
    if let Some(warning) = video.as_ref().and_then(VideoFile::fallback) {
        eprintln!("warning: {warning}");
    }
    let mut sim = Simulator::new(camera, cfw, rig, config)?;
    if let Some(height) = a.cable {
        sim.set_cables(vec![cable(height, camera_height, &frames, &mut rng)?]);
    }
    let bar = frames_bar(frames.len());
    // SIGINT or SIGTERM stops after the current frame, the video closed.
    codewheel::interrupt::install().context("cannot install the SIGINT and SIGTERM handlers")?;
    let mut written = 0;
    for (i, state) in frames.iter().enumerate() {
        if codewheel::interrupt::requested().is_some() {
            break;
        }
        let frame = sim.render(i as u64, state, &mut rng)?;
        if !a.no_png {
            let path = a.out.join(format!("frame_{i:06}.png"));
            frame.image.save(&path).with_context(|| format!("cannot write {}", path.display()))?;
        }
        if let Some(writer) = video.as_mut() {
            writer.write_grey(&frame.image)?;
        }
        truth.write(&frame.truth)?;
        written += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(mut writer) = video {
        writer.finish()?;
    }
    eprintln!(
        "wrote {written} of {} frames{} and truth.jsonl to {}",
        frames.len(),
        a.video.as_ref().map(|v| format!(" (video {})", v.display())).unwrap_or_default(),
        a.out.display()
    );
    match codewheel::interrupt::requested().filter(|_| written < frames.len()) {
        Some(sig) => Err(super::Interrupted(sig).into()),
        None => Ok(()),
    }
}
