//! The reading pipeline: one frame in, one readings line out. Tags are
//! detected and posed ([`crate::fiducial`]), each wheel's reading window is
//! projected ([`crate::projection`]), sampled ([`crate::sampling`]) and
//! decoded ([`crate::decode`]) into the wheel angle of docs/design.md. The
//! [`Pipeline`] owns its configuration, detector, decoders and buffers,
//! allocated once; [`Pipeline::process`] runs the stages once per frame.

pub mod motion;

use crate::camera::Camera;
use crate::decode::temporal::AngleFilter;
use crate::decode::{DecodeOptions, Decoder, Normalise, LOW_CONFIDENCE};
use crate::error::{Error, Result};
use crate::fiducial::tracker::best_of;
use crate::fiducial::{
    tag_pose, ApriltagConfig, Detection, DetectorKind, Floor, PoseEstimator, PoseMethod, TagDetector, TagPose, TagTracker,
    DEFAULT_TILT_SIGMA_DEG,
};
use crate::geometry::CameraFromTag;
use crate::output::{FrameReadings, RobotReading, WheelReading, WheelStatus};
use crate::projection::{reading_window_with, Window, WindowOptions, MIN_FACING_COS};
use crate::rig::{Rig, Robot, Wheel};
use crate::sampling::sample;
use crate::workers::Workers;
use image::GrayImage;
use motion::{Exposure, WheelMotion, MAX_READABLE_SMEAR_BITS};
use std::f64::consts::TAU;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Default samples per bit (the paper's `p`).
pub const DEFAULT_SAMPLES_PER_BIT: usize = 5;
/// Least fraction of usable samples for a wheel to be read at all.
pub const MIN_VALID_FRACTION: f64 = 0.5;
/// Least correlation of a wheel's samples with its code at the decoded
/// shift ([`crate::decode::Decoded::fit`]) for an NCC reading to be `ok`.
/// The margin alone ([`LOW_CONFIDENCE`]) lets noise through: past the
/// decoder's breakdown a wrong peak can stand well clear of the others while
/// matching the samples no better than chance. Calibrated in paper mode on
/// two (10,2) sequences, noise 1.0 to 2.6, 200 trials a level: with 0.35
/// every `ok` reading was within one bit at every level (0.25 let 82% and
/// then 0% through past C = 1.8), and at C = 1.6, the breakdown, 179 of the
/// 197 correct readings stay `ok`.
pub const MIN_FIT: f64 = 0.35;
/// Bits per strip of the long window (about 42 degrees either side of the
/// reading point on a wheel of K = 170, where the tread is still
/// foreshortened by less than 0.75), when the codebook's `n` is shorter.
pub const LONG_WINDOW_BITS: usize = 40;
/// Sample lines across each strip of the wide window.
pub const WIDE_LINES: usize = 7;
/// Samples per bit of the long window: 3 measured as good as 5 (a bit is
/// about two pixels), and the correlation costs `p^2`.
pub const LONG_SAMPLES_PER_BIT: usize = 3;

/// How each wheel is read once its pose is known: the window and the decoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReaderOptions {
    /// Window layout.
    pub window: WindowOptions,
    /// Decoder options.
    pub decode: DecodeOptions,
    /// Filter each wheel's angle over the frames of a video ([`AngleFilter`]);
    /// needs NCC. Only for frames that follow one another.
    pub temporal: bool,
    /// Model the smear of each sample over the exposure from the robot's
    /// and the wheel's motion between frames ([`motion`]); needs NCC. Only
    /// for frames that follow one another.
    pub motion: bool,
}

/// Largest wheel movement between frames before its rate is known: 8 bits
/// (about 0.3 rad; 9 rad/s at 30 frames/s).
pub const TRACK_MAX_STEP_BITS: usize = 8;
/// Largest change of movement between frames once the rate is known: 1 bit.
pub const TRACK_MAX_ACCEL_BITS: usize = 1;

/// What reading one wheel keeps between frames: its decoder and, with
/// temporal filtering, its filter.
#[derive(Clone, Debug)]
pub struct WheelState {
    /// The decoder.
    pub decoder: Decoder,
    /// The angle filter (temporal readers).
    pub filter: Option<AngleFilter>,
    /// The motion between frames (motion-aware readers).
    pub motion: Option<WheelMotion>,
}

impl WheelState {
    /// Sets the exposure of a motion-aware reader (nothing otherwise).
    pub fn set_exposure(&mut self, exposure: Exposure) {
        if let Some(m) = self.motion.as_mut() {
            *m = WheelMotion::new(exposure);
        }
    }

    /// Forgets what follows from earlier frames (the robot was lost).
    fn reset(&mut self) {
        if let Some(f) = self.filter.as_mut() {
            f.reset();
        }
        if let Some(m) = self.motion.as_mut() {
            m.reset();
        }
    }
}

/// One wheel's reading window in the last frame.
#[derive(Clone, Debug)]
pub struct WheelWindow {
    /// The robot (rig order).
    pub robot: usize,
    /// The wheel (the robot's order).
    pub wheel: usize,
    /// Its sample points and mask.
    pub window: Window,
}

/// A named reader.
#[derive(Clone, Copy, Debug)]
pub struct Reader {
    /// The name `--reader` takes.
    pub name: &'static str,
    /// What it adds to the reader before it.
    pub adds: &'static str,
    /// Its window and decoder.
    pub options: ReaderOptions,
}

const fn reader(name: &'static str, adds: &'static str, options: ReaderOptions) -> Reader {
    Reader { name, adds, options }
}

/// The readers `codewheel evaluate` compares, each adding one thing to the
/// one before.
pub const READERS: [Reader; 8] = [
    reader("paper", "the paper's decoder: n bits of the centre line, min-max normalisation, best whole shift", ReaderOptions::PAPER),
    reader(
        "robust",
        "+ percentile normalisation and parabolic peak refinement",
        ReaderOptions::with(
            WindowOptions::paper(DEFAULT_SAMPLES_PER_BIT),
            DecodeOptions { normalise: Normalise::Percentile, ncc: false, refine: true, blur_aware: false },
        ),
    ),
    reader(
        "ncc",
        "+ normalised cross-correlation (centred samples, per-shift template norms)",
        ReaderOptions::with(
            WindowOptions::paper(DEFAULT_SAMPLES_PER_BIT),
            DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: false },
        ),
    ),
    reader(
        "wide",
        "+ seven sample lines across each strip, averaged",
        ReaderOptions::with(
            WindowOptions { per_bit: DEFAULT_SAMPLES_PER_BIT, bits: 0, lines: WIDE_LINES },
            DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: false },
        ),
    ),
    reader(
        "long",
        "+ a window of 40 bits instead of n (3 samples a bit)",
        ReaderOptions::with(
            WindowOptions { per_bit: LONG_SAMPLES_PER_BIT, bits: LONG_WINDOW_BITS, lines: WIDE_LINES },
            DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: false },
        ),
    ),
    reader("blur", "+ blur-aware matching (the best of six blurred templates)", ReaderOptions::BEST),
    reader(
        "track",
        "+ temporal filtering over a video's frames (forward HMM over the scores; videos only)",
        ReaderOptions { temporal: true, ..ReaderOptions::BEST },
    ),
    reader(
        "motion",
        "+ templates smeared by each sample's motion over the exposure (videos only)",
        ReaderOptions { temporal: true, motion: true, ..ReaderOptions::BEST },
    ),
];

impl ReaderOptions {
    /// The paper's reader.
    pub const PAPER: ReaderOptions = ReaderOptions::with(WindowOptions::paper(DEFAULT_SAMPLES_PER_BIT), DecodeOptions::PAPER);
    /// Every improvement: the default of `read`.
    pub const BEST: ReaderOptions = ReaderOptions::with(
        WindowOptions { per_bit: LONG_SAMPLES_PER_BIT, bits: LONG_WINDOW_BITS, lines: WIDE_LINES },
        DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: true },
    );

    /// A single-frame reader of `window` and `decode`.
    pub const fn with(window: WindowOptions, decode: DecodeOptions) -> Self {
        ReaderOptions { window, decode, temporal: false, motion: false }
    }

    /// The reader of [`READERS`] called `name`.
    pub fn named(name: &str) -> Option<Self> {
        READERS.iter().find(|r| r.name == name).map(|r| r.options)
    }

    /// The reader of [`READERS`] called `name`, or an error listing them.
    ///
    /// # Errors
    /// When no reader has that name.
    pub fn parse(name: &str) -> Result<Self> {
        Self::named(name)
            .ok_or_else(|| Error::InvalidParameter(format!("unknown reader {name:?}: one of {}", READERS.map(|r| r.name).join(", "))))
    }

    /// A decoder for `wheel` with these options.
    pub fn decoder(&self, wheel: &Wheel) -> Decoder {
        Decoder::with_options(&wheel.codebook, self.window.per_bit, self.window.bits_for(&wheel.codebook), self.decode)
    }

    /// A fresh reading state for `wheel`.
    pub fn wheel_state(&self, wheel: &Wheel) -> WheelState {
        self.wheel_state_with(wheel, self.decoder(wheel))
    }

    /// Fresh reading states for every wheel of `rig`, by robot: the wheels
    /// of one codebook share one decoder's tables (built once, cloned), so
    /// a rig of thousands of wheels starts in the time of its codebooks.
    pub fn rig_states(&self, rig: &Rig) -> Vec<Vec<WheelState>> {
        let mut decoders: Vec<(*const crate::codebook::Codebook, Decoder)> = Vec::new();
        let mut state = |w: &Wheel| {
            let key = std::sync::Arc::as_ptr(&w.codebook);
            let decoder = match decoders.iter().find(|(k, _)| *k == key) {
                Some((_, d)) => d.clone(),
                None => {
                    let d = self.decoder(w);
                    decoders.push((key, d.clone()));
                    d
                }
            };
            self.wheel_state_with(w, decoder)
        };
        rig.robots.iter().map(|r| r.wheels.iter().map(&mut state).collect()).collect()
    }

    fn wheel_state_with(&self, wheel: &Wheel, decoder: Decoder) -> WheelState {
        let p = self.window.per_bit.max(1);
        let filter = (self.temporal && self.decode.ncc)
            .then(|| AngleFilter::new(p * wheel.codebook.length(), p * TRACK_MAX_STEP_BITS, p * TRACK_MAX_ACCEL_BITS));
        let motion = (self.motion && self.decode.ncc).then(|| WheelMotion::new(Exposure::Auto));
        WheelState { decoder, filter, motion }
    }
}

/// Scratch buffers of [`read_wheel`].
#[derive(Default)]
pub struct Scratch {
    values: Vec<f32>,
    mask: Vec<bool>,
    likelihood: Vec<f32>,
    rolled: Vec<f32>,
    smear: Vec<f32>,
}

/// Reads one wheel of `robot` posed at `pose` in `image`, the frame at
/// `time_s`, with its `state` (made by [`ReaderOptions::wheel_state`] for
/// this wheel): the part of the pipeline after the tag. Returns the reading
/// and its window. A wheel that cannot be read resets its filter.
#[allow(clippy::too_many_arguments)]
pub fn read_wheel(
    camera: &Camera,
    pose: &CameraFromTag,
    robot: &Robot,
    wheel: &Wheel,
    window: &WindowOptions,
    state: &mut WheelState,
    low_confidence: f64,
    time_s: f64,
    image: &GrayImage,
    scratch: &mut Scratch,
) -> (WheelReading, Window) {
    let mut window = reading_window_with(camera, pose, robot, wheel, window);
    if window.facing < MIN_FACING_COS {
        state.reset();
        return (WheelReading::not_visible(&wheel.name), window);
    }
    sample(image, &mut window, &mut scratch.values, &mut scratch.mask);
    let usable = scratch.mask.iter().filter(|&&v| v).count() as f64 / scratch.mask.len().max(1) as f64;
    let (decoded, smear_bits) = decode_window(wheel, &window, pose, time_s, state, scratch);
    let decoded = decoded.filter(|_| usable >= MIN_VALID_FRACTION);
    let decoder = &mut state.decoder;
    // `ok` needs the margin and, for NCC decoders, a match that noise alone
    // does not make, from samples not smeared past reading.
    let fit_ok = decoded.is_none_or(|d| d.fit.is_nan() || d.fit >= MIN_FIT) && smear_bits <= MAX_READABLE_SMEAR_BITS;
    let status = |confidence: f64| if confidence < low_confidence || !fit_ok { WheelStatus::LowConfidence } else { WheelStatus::Ok };
    let reading = match (decoded, state.filter.as_mut()) {
        // Only NCC scores are likelihoods (the pipeline refuses temporal
        // readers without NCC); without one the filter cannot go on.
        (Some(d), Some(filter)) if decoder.log_likelihood(&mut scratch.likelihood).is_some() => {
            // The scores over shifts rolled onto the wheel-angle grid:
            // theta = 2 pi shift / (p K) - alpha_start.
            let pk = decoder.scores().len();
            let exact = window.alpha_start * pk as f64 / TAU;
            let offset = exact.round();
            let off = (offset as i64).rem_euclid(pk as i64) as usize;
            scratch.rolled.clear();
            scratch.rolled.extend((0..pk).map(|i| scratch.likelihood[(i + off) % pk]));
            let Some((bin, confidence)) = filter.update(&scratch.rolled) else {
                filter.reset();
                return (
                    WheelReading::with_angle(
                        &wheel.name,
                        status(d.confidence),
                        wheel.reported_angle(decoder.angle(&d, window.alpha_start)),
                        d.confidence,
                    ),
                    window,
                );
            };
            let theta = (TAU * (bin + offset - exact) / pk as f64).rem_euclid(TAU);
            let confidence = confidence.max(d.confidence);
            WheelReading::with_angle(&wheel.name, status(confidence), wheel.reported_angle(theta), confidence)
        }
        (decoded, filter) => {
            if let Some(f) = filter {
                f.reset();
            }
            match decoded {
                Some(d) => WheelReading::with_angle(
                    &wheel.name,
                    status(d.confidence),
                    wheel.reported_angle(decoder.angle(&d, window.alpha_start)),
                    d.confidence,
                ),
                None => WheelReading::not_visible(&wheel.name),
            }
        }
    };
    (reading, window)
}

/// Smears (bits, even along the window) a motion-aware reader tries when
/// the motion is not known yet: from none to what 0.4 m/s gives over 20 ms
/// on the demo's wheels.
const UNKNOWN_MOTION_SMEARS_BITS: [f64; 6] = [0.0, 2.0, 4.0, 6.0, 9.0, 12.0];

/// Decodes the sampled window: plainly, or with a motion-aware reader
/// against templates smeared by the frame's motion (with every exposure
/// still in the running while the auto exposure is being found, the best
/// fitting one decoded last). Returns the decoded window and the smear at
/// its centre (bits; 0 without a motion model).
fn decode_window(
    wheel: &Wheel,
    window: &Window,
    pose: &CameraFromTag,
    time_s: f64,
    state: &mut WheelState,
    scratch: &mut Scratch,
) -> (Option<crate::decode::Decoded>, f64) {
    let WheelState { decoder, filter, motion } = state;
    let pk = (decoder.scores().len()).max(1) as f64;
    let filter_rate = filter.as_ref().and_then(AngleFilter::rate).map(|bins| bins * TAU / pk);
    let Some(m) = motion.as_mut() else { return (decoder.decode(&scratch.values, &scratch.mask), 0.0) };
    let Some(frame) = m.frame(wheel, window, time_s, pose, filter_rate) else {
        // An exposure of zero smears nothing.
        if m.exposure_s() == Some(0.0) {
            return (decoder.decode(&scratch.values, &scratch.mask), 0.0);
        }
        // No motion known yet (the first frame, or after a gap): the best
        // of a few smears even along the window, none among them.
        let len = decoder.samples_per_strip();
        let mut best: Option<(crate::decode::Decoded, f64)> = None;
        for &l in &UNKNOWN_MOTION_SMEARS_BITS {
            scratch.smear.clear();
            scratch.smear.resize(len, l as f32);
            if let Some(d) = decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear) {
                if best.as_ref().is_none_or(|(b, _)| d.fit > b.fit) {
                    best = Some((d, l));
                }
            }
        }
        let Some((d, l)) = best else { return (None, 0.0) };
        if l != UNKNOWN_MOTION_SMEARS_BITS[UNKNOWN_MOTION_SMEARS_BITS.len() - 1] {
            scratch.smear.iter_mut().for_each(|s| *s = l as f32);
            return (decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear), l);
        }
        return (Some(d), l);
    };
    let smear_at = |e: f64, out: &mut Vec<f32>| {
        out.clear();
        out.extend(frame.rates.iter().map(|r| r * e as f32));
    };
    let mut best: Option<(usize, crate::decode::Decoded)> = None;
    let mut fits = Vec::with_capacity(frame.exposures.len());
    for (i, &e) in frame.exposures.iter().enumerate() {
        smear_at(e, &mut scratch.smear);
        let decoded = decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear);
        let fit = decoded.map_or(f64::NAN, |d| d.fit);
        fits.push(fit);
        if let Some(d) = decoded.filter(|d| d.fit.is_finite() && best.is_none_or(|(_, b)| d.fit > b.fit)) {
            best = Some((i, d));
        }
    }
    if frame.counts {
        m.add_fits(&fits);
    }
    let Some((i, mut decoded)) = best else { return (None, 0.0) };
    smear_at(frame.exposures[i], &mut scratch.smear);
    if i + 1 != frame.exposures.len() {
        // Decoded again so that the decoder's scores (the filter's
        // likelihood) are the best exposure's.
        match decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear) {
            Some(d) => decoded = d,
            None => return (None, 0.0),
        }
    }
    let centre = scratch.smear.get(scratch.smear.len() / 2).map_or(0.0, |s| f64::from(s.abs()));
    (Some(decoded), centre)
}

/// Pipeline settings.
#[derive(Clone, Debug)]
pub struct PipelineConfig {
    /// Tag detector.
    pub detector: DetectorKind,
    /// Native detector parameters of whole-frame searches.
    pub apriltag: ApriltagConfig,
    /// Native detector parameters of the searches around tracked tags.
    pub apriltag_roi: ApriltagConfig,
    /// How wheels are read (window and decoder).
    pub reader: ReaderOptions,
    /// Confidence below which a reading is `low_confidence`.
    pub low_confidence: f64,
    /// Look for each tag near where it was in the last frame (videos);
    /// off, every frame is searched whole.
    pub tracking: bool,
    /// How each tag's pose is found ([`PoseMethod`]).
    pub pose: PoseMethod,
    /// Where the floor of [`PoseMethod::Floor`] comes from.
    pub floor: Floor,
    /// The spread of the tags' tilt about the floor's normal, degrees.
    pub tilt_sigma_deg: f64,
    /// The camera's exposure, for motion-aware readers.
    pub exposure: Exposure,
    /// Worker threads for the robots of a frame (0: one per core; 1: all
    /// on the caller's thread). The readings are the same for any number.
    pub threads: usize,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            detector: DetectorKind::Apriltag,
            // Whole frames at half resolution: 4x faster on noisy frames, and
            // tags of 30 px and more are still found; the small regions
            // around tracked tags at full resolution with edge refinement,
            // for the corners. A little blur before segmentation (0.8 px)
            // keeps image noise from splitting into thousands of quads.
            apriltag: ApriltagConfig { quad_decimate: 2.0, quad_sigma: 0.8, refine_edges: true, ..ApriltagConfig::default() },
            apriltag_roi: ApriltagConfig { nthreads: 1, quad_sigma: 0.8, refine_edges: true, ..ApriltagConfig::default() },
            reader: ReaderOptions::BEST,
            low_confidence: LOW_CONFIDENCE,
            tracking: true,
            pose: PoseMethod::Floor,
            floor: Floor::Auto,
            tilt_sigma_deg: DEFAULT_TILT_SIGMA_DEG,
            exposure: Exposure::Auto,
            threads: 0,
        }
    }
}

/// The stages, for the optional timing hook.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Tag detection.
    Detect,
    /// Pose estimation.
    Pose,
    /// Projection, sampling and decoding of the wheels (in
    /// [`Pipeline::process`], every robot's, as one stage).
    Wheel,
}

/// A hook that receives how long each stage took.
pub type TimingHook = Box<dyn FnMut(Stage, Duration) + Send>;

/// Frames to readings.
pub struct Pipeline {
    camera: Camera,
    rig: Rig,
    config: PipelineConfig,
    /// The tag tracker; `None` only while [`Pipeline::process_ahead`]'s
    /// job beside has it.
    tags: Option<TagTracker>,
    /// The next frame's detections, made beside this frame's poses and wheels.
    ahead: Option<Ahead>,
    /// Per robot, per wheel.
    states: Vec<Vec<WheelState>>,
    /// The tags' poses (robots in rig order).
    poses: PoseEstimator,
    /// Per robot, per wheel: the buffers of the wheel's reading.
    scratch: Vec<Vec<Scratch>>,
    workers: Arc<Workers>,
    timing: Option<TimingHook>,
    keep_windows: bool,
    windows: Vec<WheelWindow>,
}

/// A frame's tag detections made ahead of its turn, and how long they took.
struct Ahead {
    frame: u64,
    detections: Result<Vec<Detection>>,
    took: Duration,
}

impl Pipeline {
    /// A pipeline for `rig` seen by `camera`.
    ///
    /// # Errors
    /// When the detector cannot be created or the settings are unusable.
    pub fn new(camera: Camera, rig: Rig, config: PipelineConfig) -> Result<Self> {
        if !(1..=64).contains(&config.reader.window.per_bit) {
            return Err(Error::InvalidParameter(format!("samples per bit {} must be in 1..=64", config.reader.window.per_bit)));
        }
        if !(1..=9).contains(&config.reader.window.lines) {
            return Err(Error::InvalidParameter(format!("sample lines {} must be in 1..=9", config.reader.window.lines)));
        }
        let tags = TagTracker::new(
            config.detector,
            config.apriltag,
            config.apriltag_roi,
            rig.robots.iter().map(|r| r.tag_id).collect(),
            config.tracking,
        )?;
        if (config.reader.temporal || config.reader.motion) && !config.reader.decode.ncc {
            return Err(Error::InvalidParameter("temporal filtering and the motion model need the NCC decoder".into()));
        }
        let mut states = config.reader.rig_states(&rig);
        states.iter_mut().flatten().for_each(|s| s.set_exposure(config.exposure));
        let tags_of: Vec<(i32, f64)> = rig.robots.iter().map(|r| (r.tag_id, r.tag_size)).collect();
        let mut poses = PoseEstimator::new(config.pose, &tags_of)?;
        poses.set_floor(config.floor, config.tilt_sigma_deg)?;
        // The temporal readers are for frames that follow one another; so is the pose's.
        poses.set_temporal(config.reader.temporal || config.reader.motion);
        let scratch = rig.robots.iter().map(|r| r.wheels.iter().map(|_| Scratch::default()).collect()).collect();
        let workers = Arc::new(Workers::new(config.threads)?);
        Ok(Pipeline {
            camera,
            rig,
            config,
            tags: Some(tags),
            ahead: None,
            states,
            poses,
            scratch,
            workers,
            timing: None,
            keep_windows: false,
            windows: Vec::new(),
        })
    }

    /// Frames followed between whole-frame tag searches while a robot of
    /// the rig is unseen ([`crate::fiducial::tracker::ARENA_UNSEEN_SCAN_EVERY`]
    /// for one camera of several, whose robots come and go).
    pub fn set_unseen_scan_every(&mut self, frames: u32) {
        if let Some(t) = self.tags.as_mut() {
            t.set_unseen_scan_every(frames);
        }
    }

    /// Keeps each frame's reading windows (for annotated output).
    pub fn keep_windows(&mut self, keep: bool) {
        self.keep_windows = keep;
    }

    /// The last frame's reading windows, when kept.
    pub fn windows(&self) -> &[WheelWindow] {
        &self.windows
    }

    /// Sets (or clears) the timing hook.
    pub fn set_timing(&mut self, hook: Option<TimingHook>) {
        self.timing = hook;
    }

    fn time(&mut self, stage: Stage, since: Instant) {
        if let Some(hook) = self.timing.as_mut() {
            hook(stage, since.elapsed());
        }
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    /// The rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }
    /// The settings.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }
    /// The exposure the motion-aware reader uses (seconds): the given one,
    /// or the one found on the wheel that moved most (one camera, one
    /// exposure; a slow wheel tells it poorly); `None` without a motion
    /// reader or while none is found.
    pub fn exposure_s(&self) -> Option<f64> {
        self.states
            .iter()
            .flatten()
            .filter_map(|s| s.motion.as_ref())
            .filter_map(|m| Some((m.found_s()?, m.evidence())))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(e, _)| e)
    }

    /// The floor prior in use now (the automatic floor once it is known).
    pub fn floor_prior(&self) -> Option<crate::fiducial::FloorPrior> {
        self.poses.floor_prior()
    }

    /// The worker threads of the robots (1: none, all on the caller's thread).
    pub fn threads(&self) -> usize {
        self.workers.threads()
    }

    /// Reads one frame: every robot of the rig whose tag is seen. Once the
    /// tags are found, each robot's tag search, pose and wheels are a job
    /// of their own on the worker threads ([`crate::workers`]); the
    /// readings are the same, in rig order, for any number of threads.
    ///
    /// # Errors
    /// When the frame's size differs from the calibration's, or a stage fails.
    pub fn process(&mut self, frame: u64, time_s: f64, image: &GrayImage) -> Result<FrameReadings> {
        self.process_ahead(frame, time_s, image, None)
    }

    /// [`Pipeline::process`], with the tags of `next`, the frame that
    /// comes next (its index and image), searched beside this frame's poses
    /// and wheels, as a job of the worker pool ([`Workers::join`]): a robot's frame is a chain (its
    /// tag's search, then its pose, then its wheels), and the search of the
    /// next frame needs only the searches before it. The readings are the
    /// same as [`Pipeline::process`]'s, frame by frame. The next call must
    /// be for `next` (a call for another frame searches that frame anew,
    /// and the tracker has then seen `next` out of turn). With one worker
    /// thread (`threads` 1) nothing is run beside.
    ///
    /// # Errors
    /// As [`Pipeline::process`], for this frame; the next frame's errors
    /// come with it.
    pub fn process_ahead(&mut self, frame: u64, time_s: f64, image: &GrayImage, next: Option<(u64, &GrayImage)>) -> Result<FrameReadings> {
        self.windows.clear();
        let detections = self.detections(frame, image)?;
        let next = next.filter(|_| self.workers.threads() > 1);
        let Some((next_frame, next_image)) = next else {
            return self.process_detected(frame, time_s, image, detections);
        };
        let mut tags = self.tags.take().ok_or_else(tracker_lost)?;
        let workers = Arc::clone(&self.workers);
        let camera_size = (self.camera.width, self.camera.height);
        let (readings, ahead) = workers.join(
            || self.process_detected(frame, time_s, image, detections),
            || {
                let t = Instant::now();
                let detections = detect(&mut tags, &workers, camera_size, next_frame, next_image);
                Ahead { frame: next_frame, detections, took: t.elapsed() }
            },
        );
        self.tags = Some(tags);
        // A search that failed ahead is made again at its frame's turn.
        self.ahead = ahead;
        readings
    }

    /// Frame `frame`'s detections: made ahead, or now.
    fn detections(&mut self, frame: u64, image: &GrayImage) -> Result<Vec<Detection>> {
        if let Some(ahead) = self.ahead.take().filter(|a| a.frame == frame) {
            if let Some(hook) = self.timing.as_mut() {
                hook(Stage::Detect, ahead.took);
            }
            return ahead.detections;
        }
        let t = Instant::now();
        let tags = self.tags.as_mut().ok_or_else(tracker_lost)?;
        let detections = detect(tags, &self.workers, (self.camera.width, self.camera.height), frame, image);
        self.time(Stage::Detect, t);
        detections
    }

    /// [`Pipeline::process`] after the tags are found.
    fn process_detected(&mut self, frame: u64, time_s: f64, image: &GrayImage, detections: Vec<Detection>) -> Result<FrameReadings> {
        let poses = self.poses_of(time_s, image, &detections)?;
        let t = Instant::now();
        // One camera, one exposure: once a wheel has found it, the others
        // decode with it.
        let exposure = self.exposure_s();
        self.states.iter_mut().flatten().filter_map(|s| s.motion.as_mut()).for_each(|m| m.adopt(exposure));
        // A job a wheel: each has its own state and buffers, so one robot's
        // two wheels also keep two cores busy.
        let mut jobs = Vec::new();
        let mut at = poses.iter().peekable();
        for (k, (states, scratch)) in self.states.iter_mut().zip(self.scratch.iter_mut()).enumerate() {
            if let Some((_, pose)) = at.next_if(|(j, _)| *j == k) {
                jobs.extend(
                    states.iter_mut().zip(scratch.iter_mut()).enumerate().map(|(wi, (state, scratch))| (k, wi, pose, state, scratch)),
                );
            }
        }
        let (camera, rig, config, keep) = (&self.camera, &self.rig, &self.config, self.keep_windows);
        let read = self.workers.map(jobs, |(k, wi, pose, state, scratch)| {
            let robot = &rig.robots[k];
            let (reading, window) = read_wheel(
                camera,
                &pose.pose,
                robot,
                &robot.wheels[wi],
                &config.reader.window,
                state,
                config.low_confidence,
                time_s,
                image,
                scratch,
            );
            (k, wi, reading, keep.then_some(window))
        });
        // Back to one entry a posed robot (a robot without wheels too), in
        // rig order: the jobs came in it.
        let mut read_by_robot: Vec<(usize, Vec<WheelReading>, Vec<WheelWindow>)> =
            poses.iter().map(|(k, _)| (*k, Vec::new(), Vec::new())).collect();
        let mut entry = 0;
        for (k, wi, reading, window) in read {
            while read_by_robot[entry].0 != k {
                entry += 1;
            }
            read_by_robot[entry].1.push(reading);
            read_by_robot[entry].2.extend(window.map(|window| WheelWindow { robot: k, wheel: wi, window }));
        }
        let read = read_by_robot;
        self.time(Stage::Wheel, t);
        let mut robots = Vec::with_capacity(read.len());
        for ((k, wheels, windows), (_, pose)) in read.into_iter().zip(&poses) {
            self.windows.extend(windows);
            let (rvec, tvec) = pose.pose.rvec_tvec();
            robots.push(RobotReading {
                name: self.rig.robots[k].name.clone(),
                tag_id: self.rig.robots[k].tag_id,
                rvec,
                tvec,
                reprojection_error_px: pose.reprojection_error_px,
                tag_corners_px: None,
                reader_rvec: None,
                reader_tvec: None,
                tag_fit: pose.fit.map(|f| (f.ncc * 1e4).round() / 1e4),
                position: None,
                rotation: None,
                views: None,
                wheels,
            });
        }
        Ok(FrameReadings { frame, time_s, robots, ..FrameReadings::default() })
    }

    /// The part of [`Pipeline::process`] before the wheels: the pose of
    /// every robot (rig index) whose tag is seen in frame `frame`, taken at
    /// `time_s` seconds, in rig order.
    ///
    /// # Errors
    /// When the frame's size differs from the calibration's, or a stage fails.
    pub fn robot_poses(&mut self, frame: u64, time_s: f64, image: &GrayImage) -> Result<Vec<(usize, TagPose)>> {
        let detections = self.detections(frame, image)?;
        self.poses_of(time_s, image, &detections)
    }

    /// The poses of the robots whose tags are among `detections`, in rig order.
    fn poses_of(&mut self, time_s: f64, image: &GrayImage, detections: &[Detection]) -> Result<Vec<(usize, TagPose)>> {
        // Followed tags are aligned smeared by their motion once the
        // motion reader knows the exposure.
        let exposure = if self.config.reader.motion { self.exposure_s() } else { None };
        self.poses.set_frame(time_s, exposure);
        let jobs: Vec<(usize, [[f64; 2]; 4])> = (0..self.rig.robots.len())
            .filter_map(|k| best_of(detections.iter(), self.rig.robots[k].tag_id).map(|det| (k, det.corners)))
            .collect();
        let t = Instant::now();
        let poses = self.poses.estimate_all(&jobs, &self.camera, image, &self.workers)?;
        self.time(Stage::Pose, t);
        Ok(jobs.into_iter().map(|(k, _)| k).zip(poses).collect())
    }

    /// Reads the wheels of robot `k` (rig order) posed at `pose` in the frame
    /// at `time_s` (seconds): the part of
    /// the pipeline after the tag (the paper's evaluation gives the pose).
    /// `None` when the rig has no robot `k`.
    pub fn read_robot(&mut self, k: usize, pose: &CameraFromTag, time_s: f64, image: &GrayImage) -> Option<Vec<WheelReading>> {
        let robot = self.rig.robots.get(k)?;
        let mut out = Vec::with_capacity(robot.wheels.len());
        for (wi, wheel) in robot.wheels.iter().enumerate() {
            let t = Instant::now();
            let state = &mut self.states[k][wi];
            let (reading, window) = read_wheel(
                &self.camera,
                pose,
                robot,
                wheel,
                &self.config.reader.window,
                state,
                self.config.low_confidence,
                time_s,
                image,
                &mut self.scratch[k][wi],
            );
            out.push(reading);
            if self.keep_windows {
                self.windows.push(WheelWindow { robot: k, wheel: wi, window });
            }
            if let Some(hook) = self.timing.as_mut() {
                hook(Stage::Wheel, t.elapsed());
            }
        }
        Some(out)
    }
}

/// The error of a pipeline whose tag tracker went with a frame that
/// panicked while the search beside it had the tracker.
fn tracker_lost() -> Error {
    Error::InvalidParameter("the tag tracker was lost to a failed frame".into())
}

/// The tags of frame `frame`, checked first to be of the calibration's `size`.
fn detect(tags: &mut TagTracker, workers: &Workers, size: (u32, u32), frame: u64, image: &GrayImage) -> Result<Vec<Detection>> {
    if image.dimensions() != size {
        return Err(Error::FrameSize {
            width: image.width(),
            height: image.height(),
            reason: format!("frame {frame} does not match the calibration's {}x{}", size.0, size.1),
        });
    }
    tags.detect_with(image, workers)
}

/// Detections of one image with their poses (for `codewheel detect`).
pub fn detect_with_pose(
    detector: &mut TagDetector,
    image: &GrayImage,
    camera: Option<&Camera>,
    tag_size: Option<f64>,
) -> Result<Vec<(Detection, Option<crate::fiducial::TagPose>)>> {
    let found = detector.detect(image.as_raw(), image.width(), image.height())?;
    found
        .into_iter()
        .map(|d| {
            let pose = match (camera, tag_size) {
                (Some(c), Some(s)) => Some(tag_pose(c, &d.corners, s)?),
                _ => None,
            };
            Ok((d, pose))
        })
        .collect()
}
