//! The reading pipeline: one frame in, one readings line out. Tags are
//! detected and posed ([`crate::fiducial`]), each wheel's reading window is
//! projected ([`crate::projection`]), sampled ([`crate::sampling`]) and
//! decoded ([`crate::decode`]) into the wheel angle of DESIGN.md. The
//! [`Pipeline`] owns its configuration, detector, decoders and buffers,
//! allocated once; [`Pipeline::process`] runs the stages once per frame.

use crate::camera::Camera;
use crate::decode::{Decoder, LOW_CONFIDENCE};
use crate::error::{Error, Result};
use crate::fiducial::{tag_pose, ApriltagConfig, Detection, DetectorKind, TagDetector};
use crate::geometry::CameraFromTag;
use crate::output::{FrameReadings, RobotReading, WheelReading, WheelStatus};
use crate::projection::{reading_window, Window, MIN_FACING_COS};
use crate::rig::Rig;
use crate::sampling::sample;
use image::GrayImage;
use std::time::{Duration, Instant};

/// Default samples per bit (the paper's `p`).
pub const DEFAULT_SAMPLES_PER_BIT: usize = 5;
/// Least fraction of usable samples for a wheel to be read at all.
pub const MIN_VALID_FRACTION: f64 = 0.5;

/// Pipeline settings.
#[derive(Clone, Debug)]
pub struct PipelineConfig {
    /// Tag detector.
    pub detector: DetectorKind,
    /// Native detector parameters.
    pub apriltag: ApriltagConfig,
    /// Samples per bit `p`.
    pub samples_per_bit: usize,
    /// Confidence below which a reading is `low_confidence`.
    pub low_confidence: f64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            detector: DetectorKind::Apriltag,
            apriltag: ApriltagConfig::default(),
            samples_per_bit: DEFAULT_SAMPLES_PER_BIT,
            low_confidence: LOW_CONFIDENCE,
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
    /// Projection, sampling and decoding of one wheel.
    Wheel,
}

/// A hook that receives how long each stage took.
pub type TimingHook = Box<dyn FnMut(Stage, Duration) + Send>;

/// Frames to readings.
pub struct Pipeline {
    camera: Camera,
    rig: Rig,
    config: PipelineConfig,
    detector: TagDetector,
    /// Per robot, per wheel.
    decoders: Vec<Vec<Decoder>>,
    values: Vec<f32>,
    timing: Option<TimingHook>,
    keep_windows: bool,
    windows: Vec<(usize, usize, Window)>,
}

impl Pipeline {
    /// A pipeline for `rig` seen by `camera`.
    ///
    /// # Errors
    /// When the detector cannot be created or the settings are unusable.
    pub fn new(camera: Camera, rig: Rig, config: PipelineConfig) -> Result<Self> {
        if !(1..=64).contains(&config.samples_per_bit) {
            return Err(Error::InvalidParameter(format!("samples per bit {} must be in 1..=64", config.samples_per_bit)));
        }
        let detector = TagDetector::with_config(config.detector, config.apriltag)?;
        let decoders = rig.robots.iter().map(|r| r.wheels.iter().map(|w| Decoder::new(&w.codebook, config.samples_per_bit)).collect()).collect();
        Ok(Pipeline { camera, rig, config, detector, decoders, values: Vec::new(), timing: None, keep_windows: false, windows: Vec::new() })
    }

    /// Keeps each frame's reading windows (for annotated output).
    pub fn keep_windows(&mut self, keep: bool) {
        self.keep_windows = keep;
    }

    /// The last frame's reading windows: (robot, wheel, window), when kept.
    pub fn windows(&self) -> &[(usize, usize, Window)] {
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

    /// Reads one frame: every robot of the rig whose tag is seen.
    ///
    /// # Errors
    /// When the frame's size differs from the calibration's, or a stage fails.
    pub fn process(&mut self, frame: u64, time_s: f64, image: &GrayImage) -> Result<FrameReadings> {
        if (image.width(), image.height()) != (self.camera.width, self.camera.height) {
            return Err(Error::InvalidParameter(format!(
                "frame {frame} is {}x{}, the calibration is {}x{}",
                image.width(),
                image.height(),
                self.camera.width,
                self.camera.height
            )));
        }
        self.windows.clear();
        let t = Instant::now();
        let detections = self.detector.detect(image.as_raw(), image.width(), image.height())?;
        self.time(Stage::Detect, t);
        let mut robots = Vec::new();
        for k in 0..self.rig.robots.len() {
            let id = self.rig.robots[k].tag_id;
            // One tag per robot: the most confident detection of its id.
            let Some(det) = detections.iter().filter(|d| d.id == id).max_by(|a, b| a.margin.total_cmp(&b.margin)) else { continue };
            let t = Instant::now();
            let pose = tag_pose(&self.camera, &det.corners, self.rig.robots[k].tag_size)?;
            self.time(Stage::Pose, t);
            let wheels = self.read_robot(k, &pose.pose, image);
            let (rvec, tvec) = pose.pose.rvec_tvec();
            robots.push(RobotReading {
                name: self.rig.robots[k].name.clone(),
                tag_id: id,
                rvec,
                tvec,
                reprojection_error_px: pose.reprojection_error_px,
                tag_corners_px: None,
                reader_rvec: None,
                reader_tvec: None,
                wheels,
            });
        }
        Ok(FrameReadings { frame, time_s, robots, error: None })
    }

    /// Reads the wheels of robot `k` (rig order) posed at `pose`: the part of
    /// the pipeline after the tag (the paper's evaluation gives the pose).
    pub fn read_robot(&mut self, k: usize, pose: &CameraFromTag, image: &GrayImage) -> Vec<WheelReading> {
        let robot = &self.rig.robots[k];
        let mut out = Vec::with_capacity(robot.wheels.len());
        for (wi, wheel) in robot.wheels.iter().enumerate() {
            let t = Instant::now();
            let mut window = reading_window(&self.camera, pose, robot, wheel, self.config.samples_per_bit);
            let reading = if window.facing < MIN_FACING_COS {
                WheelReading::not_visible(&wheel.name)
            } else {
                sample(image, &mut window, &mut self.values);
                let decoder = &mut self.decoders[k][wi];
                match decoder.decode(&self.values, &window.valid) {
                    Some(d) if window.valid_fraction() >= MIN_VALID_FRACTION => {
                        let status = if d.confidence < self.config.low_confidence { WheelStatus::LowConfidence } else { WheelStatus::Ok };
                        WheelReading::with_angle(&wheel.name, status, decoder.angle(&d, window.alpha_start), d.confidence)
                    }
                    _ => WheelReading::not_visible(&wheel.name),
                }
            };
            out.push(reading);
            if self.keep_windows {
                self.windows.push((k, wi, window));
            }
            if let Some(hook) = self.timing.as_mut() {
                hook(Stage::Wheel, t.elapsed());
            }
        }
        out
    }
}

/// Detections of one image with their poses (for `codewheel detect`).
pub fn detect_with_pose(detector: &mut TagDetector, image: &GrayImage, camera: Option<&Camera>, tag_size: Option<f64>) -> Result<Vec<(Detection, Option<crate::fiducial::TagPose>)>> {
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
