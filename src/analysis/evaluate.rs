//! Accuracy against noise (the paper's Section 6 and Fig. 7): for each
//! encoder (codebook) and noise coefficient, random robot poses and wheel
//! angles are rendered, read, and the readings within one bit (`+-2 pi / K`,
//! the paper's tolerance) counted.
//!
//! Every encoder sees the same draws: trial `t`'s pose, wheel and angle
//! come from its own seeded stream, and so does the image noise of trial
//! `t` at level `c`. In [`Mode::Paper`] the reader is given the true pose
//! with pose noise (the paper: "minor noise was added to the position"), and
//! only the region around the wheel's tread is rendered (a camera cropped to
//! it: the same rays); the clean render of a trial is made once and every
//! noise level and reader is applied to it. In [`Mode::Pipeline`] whole
//! frames go through tag detection and pose estimation first.
//!
//! Several readers ([`crate::pipeline::READERS`]) read the same images, so
//! each improvement over the paper's decoder is its own curve.

use crate::analysis::compare::{angle_diff, percentile};
use crate::camera::Camera;
use crate::codebook::{derive_seed, Codebook};
use crate::error::{Error, Result};
use crate::fiducial::tracker::best_of;
use crate::fiducial::{Floor, PoseEstimator, PoseMethod, TagTracker, DEFAULT_TILT_SIGMA_DEG};
use crate::geometry::{CameraFromTag, CameraFromWorld};
use crate::number::Limits;
use crate::pipeline::wheel::pick_by_treads;
use crate::pipeline::{PipelineConfig, ReaderOptions, WheelJob, WheelReader, LONG_WINDOW_BITS};
use crate::readings::WheelStatus;
use crate::rig::Rig;
use crate::sim::noise::{self, perturb_pose};
use crate::sim::{scene, NoiseConfig, SceneOptions, SimConfig, Simulator, Tilt};
use image::GrayImage;
use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::f64::consts::TAU;
use std::path::Path;
use std::str::FromStr;
use std::sync::Arc;

/// Pose noise at `C = 1` the evaluation gives its paper-mode reader:
/// translation sigma (metres). The paper calls its pose noise "minor"; at
/// `simulate`'s 1 mm and 0.5 degrees the pose alone slides more than 5% of
/// readings past one bit (2 mm of tread) from `C` of about 0.85, for every
/// encoder and reader alike, and hides the image noise being compared.
pub const DEFAULT_POSE_M: f64 = 0.0002;
/// Rotation sigma at `C = 1`, degrees (see [`DEFAULT_POSE_M`]).
pub const DEFAULT_POSE_DEG: f64 = 0.1;
/// Correct-fraction threshold whose crossing [`breakdown`] reports.
pub const BREAKDOWN_FRACTION: f64 = 0.95;
/// Pixels around the tread's projected box that paper mode renders (room
/// for blur, pose noise and the reader's longest window).
const CROP_MARGIN_PX: f64 = 10.0;
/// Draws of a pose before a trial gives up finding its wheel visible.
const VISIBLE_TRIES: usize = 50;
/// Salt of the image-noise streams.
const NOISE_SALT: u64 = 0x006e_6f69_7365;

/// How the reader gets the robot's pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The true pose with pose noise; only the wheel's region is rendered (the paper).
    Paper,
    /// Whole frames through tag detection and pose estimation.
    Pipeline,
    /// Short videos (a robot driving, its wheels rolling), read like paper
    /// mode frame after frame: for the temporal readers.
    Video,
}

impl FromStr for Mode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Mode::Paper),
            "pipeline" => Ok(Mode::Pipeline),
            "video" => Ok(Mode::Video),
            _ => Err(Error::Unknown { what: "mode", given: s.into(), choices: "paper, pipeline, video".into() }),
        }
    }
}

/// An encoder under test: a name and its codebook.
#[derive(Clone, Debug)]
pub struct Encoder {
    /// Name (the codebook's file stem).
    pub name: String,
    /// The codebook.
    pub book: Arc<Codebook>,
}

impl Encoder {
    /// Loads a codebook; the name is its file stem.
    ///
    /// # Errors
    /// When the codebook cannot be read or is invalid.
    pub fn load(path: &Path) -> Result<Self> {
        let book = Codebook::load(path)?;
        let name = path.file_stem().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned());
        Ok(Encoder { name, book: Arc::new(book) })
    }
}

/// A sweep.
#[derive(Clone, Debug)]
pub struct EvalConfig {
    /// The camera.
    pub camera: Camera,
    /// Its pose.
    pub camera_from_world: CameraFromWorld,
    /// The rig: its first robot is used, every wheel's codebook replaced by the encoder's.
    pub rig: Rig,
    /// Encoders.
    pub encoders: Vec<Encoder>,
    /// Readers: name and options.
    pub readers: Vec<(String, ReaderOptions)>,
    /// Pipeline mode: the pose methods compared (each read by every reader).
    pub poses: Vec<PoseMethod>,
    /// Confidence below which a reading is `low_confidence` (its `ok` precision is counted).
    pub low_confidence: f64,
    /// Noise coefficients.
    pub levels: Vec<f64>,
    /// The noise sources at coefficient 1 (the coefficient field is ignored).
    pub noise: NoiseConfig,
    /// Trials per encoder and level.
    pub trials: usize,
    /// Seed of every draw.
    pub seed: u64,
    /// How the pose is obtained.
    pub mode: Mode,
    /// Probability that a trial's wheel gets an occluder the reader does not know about.
    pub occlusion: f64,
    /// How far the robot tilts in the random frames of paper and pipeline modes.
    pub tilt: Tilt,
    /// Renderer samples per pixel side.
    pub supersample: u32,
    /// Video mode: frames per trial, at 30 frames/s.
    pub video_frames: usize,
    /// Video mode: the robot's speed, m/s.
    pub speed_m_s: f64,
    /// Video mode: the camera's exposure, seconds (the renderer's motion
    /// blur; at most the frame interval).
    pub exposure_s: f64,
}

/// Frame rate of video mode.
pub const VIDEO_FPS: f64 = 30.0;

/// The result of one encoder, reader and noise level.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Encoder name.
    pub encoder: String,
    /// Pose method (pipeline mode), or `given` (the true pose with pose noise).
    pub pose: String,
    /// Reader name.
    pub reader: String,
    /// Noise coefficient.
    pub noise: f64,
    /// Trials.
    pub trials: usize,
    /// Trials that gave an angle.
    pub read: usize,
    /// Trials within one bit.
    pub correct: usize,
    /// Median absolute error of the readings, bits (NaN when none).
    pub median_error_bits: f64,
    /// Readings reported `ok` (confidence at least the threshold).
    pub ok: usize,
    /// Of those, the ones within one bit.
    pub ok_correct: usize,
    /// Frames whose tag was found (pipeline mode; all, otherwise).
    pub found: usize,
    /// Rotation error of the pose, degrees: median and 95th percentile
    /// (pipeline mode, when a tag was found).
    pub rotation_deg: Option<(f64, f64)>,
    /// Translation error of the pose, millimetres: median and 95th percentile.
    pub translation_mm: Option<(f64, f64)>,
}

impl Cell {
    /// Fraction correct.
    pub fn fraction(&self) -> f64 {
        self.correct as f64 / self.trials.max(1) as f64
    }

    /// Wilson 95% interval of the fraction correct.
    pub fn interval(&self) -> (f64, f64) {
        wilson(self.correct, self.trials)
    }

    /// Fraction of the `ok` readings within one bit (1 when none is `ok`).
    pub fn ok_precision(&self) -> f64 {
        if self.ok == 0 {
            1.0
        } else {
            self.ok_correct as f64 / self.ok as f64
        }
    }
}

/// Wilson score interval (95%) of `k` successes in `n` trials.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, n, p) = (1.959_964, n as f64, k as f64 / n as f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// One trial's draw: the scene (one frame, or a video's) and which wheel is read.
struct Draw {
    frames: Vec<scene::FrameState>,
    wheel: usize,
}

impl EvalConfig {
    fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidParameter(m));
        if self.encoders.is_empty() || self.readers.is_empty() || self.levels.is_empty() {
            return bad("an evaluation needs at least one encoder, reader and noise level".into());
        }
        if self.trials == 0 {
            return bad("trials must be at least 1".into());
        }
        if self.mode == Mode::Pipeline && self.poses.is_empty() {
            return bad("pipeline mode needs at least one pose method".into());
        }
        if let Some(c) = self.levels.iter().find(|c| !(c.is_finite() && **c >= 0.0)) {
            return bad(format!("noise level {c} must be >= 0"));
        }
        if self.rig.robots.is_empty() || self.rig.robots[0].wheels.is_empty() {
            return bad("the rig's first robot has no wheels".into());
        }
        if self.mode == Mode::Video && (self.video_frames == 0 || !(self.speed_m_s >= 0.0 && self.speed_m_s.is_finite())) {
            return bad(format!(
                "video mode needs at least one frame and a speed >= 0 (got {} frames, {} m/s)",
                self.video_frames, self.speed_m_s
            ));
        }
        if self.mode == Mode::Video && !(self.exposure_s >= 0.0 && self.exposure_s <= 1.0 / VIDEO_FPS + 1e-12) {
            return bad(format!(
                "exposure {} ms must be between 0 and the frame interval ({:.1} ms)",
                self.exposure_s * 1e3,
                1e3 / VIDEO_FPS
            ));
        }
        let (Tilt::Cone(t) | Tilt::PerAxis(t)) = self.tilt;
        if !(0.0..=std::f64::consts::FRAC_PI_2).contains(&t) {
            return bad(format!("tilt {t} radians must be from 0 to pi/2"));
        }
        if !(0.0..=1.0).contains(&self.occlusion) {
            return bad(format!("occlusion {} must be a probability in [0, 1]", self.occlusion));
        }
        Ok(())
    }

    /// The rig with every wheel carrying `book`, only the first robot.
    /// The rig with only its first robot.
    fn first_robot(&self) -> Rig {
        let mut rig = self.rig.clone();
        rig.robots.truncate(1);
        rig
    }

    fn rig_for(&self, book: &Arc<Codebook>) -> Rig {
        let mut rig = self.first_robot();
        for w in &mut rig.robots[0].wheels {
            w.codebook = Arc::clone(book);
        }
        rig
    }

    /// Trial `t`'s pose, angles and wheel (the same for every encoder): the
    /// wheel is drawn again until the renderer says it is visible.
    fn draw(&self, t: usize) -> Result<Draw> {
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(self.seed, t));
        let one = self.first_robot();
        let robot = &one.robots[0];
        let wheel = t % robot.wheels.len();
        let options = SceneOptions { occlusion: self.occlusion, tilt: self.tilt, ..SceneOptions::default() };
        for _ in 0..VISIBLE_TRIES {
            let frames = match self.mode {
                Mode::Video => scene::trajectory(
                    &self.camera,
                    &self.camera_from_world,
                    &one,
                    &options,
                    self.video_frames,
                    VIDEO_FPS,
                    self.speed_m_s,
                    &mut rng,
                )?,
                _ => vec![scene::random_frame(&self.camera, &self.camera_from_world, &one, &options, 0.0, &mut rng)?],
            };
            let w = &robot.wheels[wheel];
            let visible = frames.iter().all(|state| {
                let pose: CameraFromTag = self.camera_from_world * state.robots[0].world_from_tag;
                let window = crate::projection::reading_window(&self.camera, &pose, robot, w, 1);
                window.facing >= crate::projection::MIN_FACING_COS && window.valid_fraction() >= 0.99
            });
            if visible {
                return Ok(Draw { frames, wheel });
            }
        }
        Err(Error::InvalidParameter(format!("trial {t}: no pose with the wheel in full view in {VISIBLE_TRIES} draws")))
    }

    /// The image region (x0, y0, w, h) around the tread's top that every
    /// reader of every encoder reads in frame `state` of a trial on `wheel`.
    fn crop(&self, state: &scene::FrameState, wheel: usize) -> (u32, u32, u32, u32) {
        let robot = &self.rig.robots[0];
        let wheel = &robot.wheels[wheel];
        let pose: CameraFromTag = self.camera_from_world * state.robots[0].world_from_tag;
        let bits = self
            .encoders
            .iter()
            .flat_map(|e| self.readers.iter().map(move |r| r.1.window.bits.max(e.book.window())))
            .max()
            .unwrap_or(LONG_WINDOW_BITS) as f64
            + 2.0;
        let k = self.encoders.iter().map(|e| e.book.length()).min().unwrap_or(1) as f64;
        let eye = pose.inverse().apply(&Point3::origin());
        let v = eye.coords - wheel.center;
        let alpha_c = v.dot(&wheel.forward).atan2(v.dot(&wheel.up));
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        let steps = 64;
        for i in 0..=steps {
            let alpha = alpha_c + (i as f64 / steps as f64 - 0.5) * bits * TAU / k;
            for x in [-wheel.width / 2.0, 0.0, wheel.width / 2.0] {
                if let Some(p) = self.camera.project(&pose.apply(&wheel.point(alpha, x)).coords) {
                    x0 = x0.min(p.x);
                    y0 = y0.min(p.y);
                    x1 = x1.max(p.x);
                    y1 = y1.max(p.y);
                }
            }
        }
        let (w, h) = (f64::from(self.camera.width), f64::from(self.camera.height));
        let lo = |v: f64, hi: f64| (v - CROP_MARGIN_PX).floor().clamp(0.0, hi - 1.0);
        let up = |v: f64, hi: f64| (v + CROP_MARGIN_PX).ceil().clamp(0.0, hi - 1.0);
        let (cx0, cy0, cx1, cy1) = (lo(x0, w), lo(y0, h), up(x1, w), up(y1, h));
        (cx0 as u32, cy0 as u32, (cx1 - cx0) as u32 + 1, (cy1 - cy0) as u32 + 1)
    }
}

/// Error of a reading in bits, `None` when there is no angle.
fn error_bits(reading: &crate::readings::WheelReading, truth: f64, k: usize) -> Option<f64> {
    reading.read_angle().map(|a| angle_diff(a, truth).abs() * k as f64 / TAU)
}

/// One frame read with one pose: the pose's error (degrees, millimetres)
/// when the tag was found, and per reader the error in bits and whether
/// it was reported `ok`, when read.
struct FrameResult {
    pose_error: Option<(f64, f64)>,
    readings: Vec<Option<(f64, bool)>>,
}

/// Per level, per pose, per frame.
type TrialResults = Vec<Vec<Vec<FrameResult>>>;

/// What a worker thread keeps between pipeline-mode trials: the tag
/// search and one estimator per pose method.
struct Worker {
    tags: TagTracker,
    estimators: Vec<PoseEstimator>,
}

impl EvalConfig {
    /// The pose methods' names: pipeline mode's, or `given`.
    fn pose_names(&self) -> Vec<String> {
        match self.mode {
            Mode::Pipeline => self.poses.iter().map(|m| m.name().to_string()).collect(),
            Mode::Paper | Mode::Video => vec!["given".into()],
        }
    }

    fn worker(&self) -> Result<Worker> {
        let defaults = PipelineConfig::default();
        let robot = &self.rig.robots[0];
        let tags = TagTracker::new(defaults.tags.with_response(self.camera.response), vec![robot.tag_id], false)?;
        // The floor of the floor prior: the simulator's ground, as a user
        // gives it (`read --floor`).
        let up = self.camera_from_world.isometry().rotation * nalgebra::Vector3::z();
        let estimators = self
            .poses
            .iter()
            .map(|&m| {
                let mut e = PoseEstimator::new(m, &[(robot.tag_id, robot.tag_size)])?;
                e.set_floor(Floor::Given(up), DEFAULT_TILT_SIGMA_DEG)?;
                Ok(e)
            })
            .collect::<Result<_>>()?;
        Ok(Worker { tags, estimators })
    }
}

/// Runs the sweep; `progress` is called once per finished trial (of
/// `encoders x trials`). Cells come encoder-major, then pose, reader and level.
///
/// # Errors
/// When the settings are unusable, a trial's wheel is never in view, or an
/// OpenCV call fails.
pub fn run(config: &EvalConfig, progress: &(dyn Fn() + Sync)) -> Result<Vec<Cell>> {
    config.validate()?;
    let draws: Vec<Draw> = (0..config.trials).into_par_iter().map(|t| config.draw(t)).collect::<Result<_>>()?;
    let jobs: Vec<(usize, usize)> = (0..config.encoders.len()).flat_map(|e| (0..config.trials).map(move |t| (e, t))).collect();
    let results: Vec<TrialResults> = jobs
        .par_iter()
        .map_init(
            || None::<Worker>,
            |worker, &(e, t)| {
                let r = trial(config, e, t, &draws[t], worker);
                progress();
                r
            },
        )
        .collect::<Result<_>>()?;
    let quantiles = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| (percentile(&v, 0.5), percentile(&v, 0.95)))
    };
    let mut cells = Vec::new();
    for (e, encoder) in config.encoders.iter().enumerate() {
        let rows = &results[e * config.trials..(e + 1) * config.trials];
        for (p, pose) in config.pose_names().iter().enumerate() {
            for (r, (reader, _)) in config.readers.iter().enumerate() {
                for (l, &level) in config.levels.iter().enumerate() {
                    let frames: Vec<&FrameResult> = rows.iter().flat_map(|row| row[l][p].iter()).collect();
                    let readings: Vec<(f64, bool)> = frames.iter().filter_map(|f| f.readings[r]).collect();
                    let mut read: Vec<f64> = readings.iter().map(|x| x.0).collect();
                    read.sort_by(f64::total_cmp);
                    let errors: Vec<(f64, f64)> = frames.iter().filter_map(|f| f.pose_error).collect();
                    let given = config.mode != Mode::Pipeline;
                    cells.push(Cell {
                        encoder: encoder.name.clone(),
                        pose: pose.clone(),
                        reader: reader.clone(),
                        noise: level,
                        trials: frames.len(),
                        read: read.len(),
                        correct: read.iter().filter(|&&b| b <= 1.0).count(),
                        median_error_bits: percentile(&read, 0.5),
                        ok: readings.iter().filter(|x| x.1).count(),
                        ok_correct: readings.iter().filter(|x| x.1 && x.0 <= 1.0).count(),
                        found: if given { frames.len() } else { errors.len() },
                        rotation_deg: quantiles(errors.iter().map(|x| x.0).collect()),
                        translation_mm: quantiles(errors.iter().map(|x| x.1).collect()),
                    });
                }
            }
        }
    }
    Ok(cells)
}

/// Encoder `e` on trial `t`: every level, every pose, every frame.
fn trial(config: &EvalConfig, e: usize, t: usize, draw: &Draw, worker: &mut Option<Worker>) -> Result<TrialResults> {
    let book = &config.encoders[e].book;
    let rig = config.rig_for(book);
    let robot = &rig.robots[0];
    let wheel = &robot.wheels[draw.wheel];
    let exposure_s = if config.mode == Mode::Video { config.exposure_s } else { 0.0 };
    let sim_config =
        SimConfig { supersample: config.supersample, noise: NoiseConfig { coefficient: 0.0, ..config.noise.clone() }, exposure_s };
    let mut sim = Simulator::new(config.camera.clone(), config.camera_from_world, rig.clone(), sim_config)?;
    // Each frame's camera (cropped to the tread in paper and video modes) and clean render.
    let renders: Vec<(Camera, Vec<f32>)> = draw
        .frames
        .iter()
        .map(|state| {
            let camera = match config.mode {
                Mode::Paper | Mode::Video => {
                    let (x0, y0, w, h) = config.crop(state, draw.wheel);
                    config.camera.crop(x0, y0, w, h)
                }
                Mode::Pipeline => config.camera.clone(),
            };
            sim.set_camera(camera.clone());
            let clean = sim.render_clean(state).to_vec();
            (camera, clean)
        })
        .collect();
    if config.mode == Mode::Pipeline && worker.is_none() {
        *worker = Some(config.worker()?);
    }
    let n_poses = config.pose_names().len();
    // The treads' readers of the rival check (pipeline mode), in this trial's codebook.
    let mut treads: Vec<WheelReader> = match config.mode {
        Mode::Pipeline => robot.wheels.iter().map(|w| ReaderOptions::BEST.wheel_reader(w, config.low_confidence)).collect(),
        Mode::Paper | Mode::Video => Vec::new(),
    };
    let mut out = Vec::with_capacity(config.levels.len());
    for (l, &level) in config.levels.iter().enumerate() {
        // Per pose, per reader: the wheel's reader over the trial's frames.
        let mut states: Vec<Vec<_>> =
            (0..n_poses).map(|_| config.readers.iter().map(|(_, o)| o.wheel_reader(wheel, config.low_confidence)).collect()).collect();
        let mut results: Vec<Vec<FrameResult>> = (0..n_poses).map(|_| Vec::with_capacity(draw.frames.len())).collect();
        let noise = NoiseConfig { coefficient: level, ..config.noise.clone() };
        for (f, (state, (camera, clean))) in draw.frames.iter().zip(&renders).enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(derive_seed(derive_seed(config.seed ^ NOISE_SALT, t), l), f));
            let pixels = noise::apply(clean, camera.width, camera.height, &noise, camera.response, &mut rng)?;
            let image = GrayImage::from_raw(camera.width, camera.height, pixels)
                .ok_or_else(|| Error::Internal("image buffer size mismatch".into()))?;
            let true_pose: CameraFromTag = config.camera_from_world * state.robots[0].world_from_tag;
            let poses: Vec<Option<CameraFromTag>> = match (config.mode, worker.as_mut()) {
                (Mode::Pipeline, Some(w)) => {
                    let detections = w.tags.detect(&image)?;
                    match best_of(detections.iter(), robot.tag_id) {
                        Some(det) => w
                            .estimators
                            .iter_mut()
                            .map(|est| {
                                // As the pipeline does: a rival minimum of the alignment is picked by the treads.
                                Ok(est
                                    .estimate(0, camera, &image, &det.corners)
                                    .ok()
                                    .map(|p| pick_by_treads(&mut treads, camera, robot, &image, &p).unwrap_or(p.pose)))
                            })
                            .collect::<Result<_>>()?,
                        None => vec![None; n_poses],
                    }
                }
                _ => vec![Some(perturb_pose(&true_pose, &noise, &mut rng))],
            };
            let truth = wheel.reported_angle(state.robots[0].wheel_angles[draw.wheel]);
            for ((pose, states), results) in poses.iter().zip(states.iter_mut()).zip(results.iter_mut()) {
                let pose_error = (config.mode == Mode::Pipeline)
                    .then_some(*pose)
                    .flatten()
                    .map(|p| (pose_rotation_error_deg(&p, &true_pose), 1000.0 * (p.translation() - true_pose.translation()).norm()));
                let readings = config
                    .readers
                    .iter()
                    .zip(states.iter_mut())
                    .map(|(_, reader)| {
                        pose.and_then(|pose| {
                            let job = WheelJob { camera, pose: &pose, robot, wheel, image: &image, time_s: state.time_s, occluder: None };
                            let (reading, _) = reader.read(&job);
                            error_bits(&reading, truth, book.length()).map(|b| (b, reading.status == WheelStatus::Ok))
                        })
                    })
                    .collect();
                results.push(FrameResult { pose_error, readings });
            }
        }
        out.push(results);
    }
    Ok(out)
}

/// The angle (degrees) of the rotation between two poses.
pub fn pose_rotation_error_deg(a: &CameraFromTag, b: &CameraFromTag) -> f64 {
    a.rotation_angle_to(b).to_degrees()
}

/// The noise coefficient at which `encoder` read by `reader` first falls
/// below [`BREAKDOWN_FRACTION`] correct, interpolated linearly between the
/// levels around the crossing; `None` when it never falls below (within
/// the levels), `Some(first level)` when it starts below.
pub fn breakdown(cells: &[Cell], encoder: &str, pose: &str, reader: &str) -> Option<f64> {
    let mut curve: Vec<&Cell> = cells.iter().filter(|c| c.encoder == encoder && c.pose == pose && c.reader == reader).collect();
    curve.sort_by(|a, b| a.noise.total_cmp(&b.noise));
    let mut prev: Option<&Cell> = None;
    for c in curve {
        if c.fraction() < BREAKDOWN_FRACTION {
            return Some(match prev {
                None => c.noise,
                Some(p) => p.noise + (p.fraction() - BREAKDOWN_FRACTION) / (p.fraction() - c.fraction()) * (c.noise - p.noise),
            });
        }
        prev = Some(c);
    }
    None
}

/// `results.csv`: a row per cell.
pub fn to_csv(cells: &[Cell]) -> String {
    let mut s = String::from(
        "encoder,pose,reader,noise,trials,read,correct,fraction,ci_low,ci_high,median_error_bits,ok,ok_correct,ok_precision,found,\
         rotation_median_deg,rotation_p95_deg,translation_median_mm,translation_p95_mm\n",
    );
    for c in cells {
        let (lo, hi) = c.interval();
        s += &format!(
            "{},{},{},{:.3},{},{},{},{:.4},{:.4},{:.4},{:.4},{},{},{:.4},{},{:.3},{:.3},{:.3},{:.3}\n",
            c.encoder,
            c.pose,
            c.reader,
            c.noise,
            c.trials,
            c.read,
            c.correct,
            c.fraction(),
            lo,
            hi,
            c.median_error_bits,
            c.ok,
            c.ok_correct,
            c.ok_precision(),
            c.found,
            c.rotation_deg.map_or(f64::NAN, |r| r.0),
            c.rotation_deg.map_or(f64::NAN, |r| r.1),
            c.translation_mm.map_or(f64::NAN, |r| r.0),
            c.translation_mm.map_or(f64::NAN, |r| r.1),
        );
    }
    s
}

/// The distinct values of `key` over `cells`, in order of appearance.
pub fn distinct<T: PartialEq + Clone>(cells: &[Cell], key: impl Fn(&Cell) -> T) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for c in cells {
        let k = key(c);
        if !out.contains(&k) {
            out.push(k);
        }
    }
    out
}

/// A Markdown table: a row per encoder, pose and reader, a column per
/// level (percent correct), and the breakdown point; then, when `ok`
/// precision or pose errors were measured, their tables.
pub fn to_markdown(cells: &[Cell]) -> String {
    let mut levels: Vec<f64> = cells.iter().map(|c| c.noise).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    let keys = distinct(cells, |c| (c.encoder.clone(), c.pose.clone(), c.reader.clone()));
    let header = |first: &str| {
        let mut s = format!("| encoder | pose | reader |{first}");
        for l in &levels {
            s += &format!(" {l:.1} |");
        }
        s
    };
    let find = |e: &str, p: &str, r: &str, l: f64| cells.iter().find(|c| c.encoder == e && c.pose == p && c.reader == r && c.noise == l);
    let mut s = header("");
    s += " below 95% at |\n|---|---|---|";
    s += &"---:|".repeat(levels.len() + 1);
    s += "\n";
    for (e, p, r) in &keys {
        s += &format!("| {e} | {p} | {r} |");
        for &l in &levels {
            match find(e, p, r, l) {
                Some(c) => s += &format!(" {:.1} |", 100.0 * c.fraction()),
                None => s += " |",
            }
        }
        match breakdown(cells, e, p, r) {
            Some(b) => s += &format!(" {b:.2} |\n"),
            None => s += &format!(" > {:.1} |\n", levels.last().copied().unwrap_or(0.0)),
        }
    }
    s += "\nPrecision of `ok` (percent of the readings reported ok that are within one bit; ok / read):\n\n";
    s += &header("");
    s += "\n|---|---|---|";
    s += &"---:|".repeat(levels.len());
    s += "\n";
    for (e, p, r) in &keys {
        s += &format!("| {e} | {p} | {r} |");
        for &l in &levels {
            match find(e, p, r, l) {
                Some(c) => s += &format!(" {:.1} ({}/{}) |", 100.0 * c.ok_precision(), c.ok, c.read),
                None => s += " |",
            }
        }
        s += "\n";
    }
    if cells.iter().any(|c| c.rotation_deg.is_some()) {
        s += "\nPose error: rotation median / p95 (degrees), translation median (mm), tags found:\n\n| pose |";
        for l in &levels {
            s += &format!(" {l:.1} |");
        }
        s += "\n|---|";
        s += &"---:|".repeat(levels.len());
        s += "\n";
        for p in distinct(cells, |c| c.pose.clone()) {
            s += &format!("| {p} |");
            for &l in &levels {
                match cells.iter().find(|c| c.pose == p && c.noise == l) {
                    Some(Cell { rotation_deg: Some(r), translation_mm: Some(t), found, trials, .. }) => {
                        s += &format!(" {:.2} / {:.2}, {:.1} mm, {found}/{trials} |", r.0, r.1, t.0)
                    }
                    Some(c) => s += &format!(" none found, 0/{} |", c.trials),
                    None => s += " |",
                }
            }
            s += "\n";
        }
    }
    s
}

/// Most noise levels one sweep takes.
pub const MAX_LEVELS: usize = 1000;

/// Parses `A:B:STEP` (inclusive of B up to rounding) or a comma-separated
/// list, at most [`MAX_LEVELS`] levels, each within `limits`; `what` names
/// the levels in the errors (`--speeds`, `noise levels`).
///
/// # Errors
/// When the text is neither, a level is outside `limits`, or the step is not positive.
pub fn parse_levels(text: &str, what: &str, limits: Limits) -> Result<Vec<f64>> {
    let bad = || Error::InvalidParameter(format!("{what} {text:?}: expected A:B:STEP (e.g. 0:1.5:0.1) or a list (0,0.5,1)"));
    let number = |p: &str| limits.parse(p).map_err(|e| Error::InvalidParameter(format!("{what} {text:?}: {e}")));
    let parts: Vec<&str> = text.split(':').collect();
    let levels = if let [a, b, step] = parts[..] {
        let (a, b) = (number(a)?, number(b)?);
        let step = step.trim().parse::<f64>().map_err(|_| bad())?;
        if !(step > 0.0 && step.is_finite() && b >= a) {
            return Err(bad());
        }
        let count = ((b - a) / step + 1e-9).floor();
        if count.is_nan() || count >= MAX_LEVELS as f64 {
            return Err(Error::InvalidParameter(format!(
                "{what} {text:?}: {count} levels, at most {MAX_LEVELS} (a larger step, or fewer levels)"
            )));
        }
        let n = count as usize;
        (0..=n).map(|i| ((a + i as f64 * step) * 1e9).round() / 1e9).collect()
    } else {
        text.split(',').map(number).collect::<Result<Vec<_>>>()?
    };
    if levels.is_empty() || levels.len() > MAX_LEVELS {
        return Err(bad());
    }
    Ok(levels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_parse_ranges_and_lists() {
        let parse = |t: &str| parse_levels(t, "noise levels", Limits::new(0.0, 10.0, ""));
        assert_eq!(parse("0:1.5:0.1").unwrap().len(), 16);
        assert_eq!(parse("0:1.5:0.1").unwrap()[15], 1.5);
        assert_eq!(parse("0, 0.5,1").unwrap(), vec![0.0, 0.5, 1.0]);
        assert!(parse("1:0:0.1").is_err());
        assert!(parse("0:1:0").is_err());
        assert!(parse("a,b").is_err());
        assert!(parse("-1").is_err());
        assert!(parse("0,1e300").is_err());
    }

    #[test]
    fn wilson_interval_contains_the_fraction_and_narrows() {
        let (lo, hi) = wilson(95, 100);
        assert!(lo < 0.95 && hi > 0.95 && hi <= 1.0);
        let (lo2, hi2) = wilson(950, 1000);
        assert!(hi2 - lo2 < hi - lo);
        assert_eq!(wilson(0, 0), (0.0, 1.0));
        let (lo3, hi3) = wilson(10, 10);
        assert!(hi3 > 0.999 && lo3 > 0.6, "{lo3} {hi3}");
    }

    fn cell(noise: f64, correct: usize) -> Cell {
        Cell {
            encoder: "e".into(),
            pose: "p".into(),
            reader: "r".into(),
            noise,
            trials: 100,
            read: 100,
            correct,
            median_error_bits: 0.1,
            ok: 0,
            ok_correct: 0,
            found: 100,
            rotation_deg: None,
            translation_mm: None,
        }
    }

    #[test]
    fn breakdown_interpolates_the_crossing() {
        let cells = vec![cell(0.0, 100), cell(0.5, 99), cell(1.0, 91)];
        let b = breakdown(&cells, "e", "p", "r").unwrap();
        assert!((b - 0.75).abs() < 1e-9, "{b}");
        assert_eq!(breakdown(&cells[..2], "e", "p", "r"), None);
        assert_eq!(breakdown(&[cell(0.0, 10)], "e", "p", "r"), Some(0.0));
    }
}
