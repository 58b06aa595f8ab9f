//! The reading pipeline: one frame in, one readings line out. Tags are
//! detected and posed ([`crate::fiducial`]), each wheel's reading window is
//! projected ([`crate::projection`]), sampled ([`crate::sampling`]) and
//! decoded ([`crate::decode`]) into the wheel angle of docs/design.md. The
//! [`Pipeline`] owns its configuration, detector, decoders and buffers,
//! allocated once; [`Pipeline::process`] runs the stages once per frame.
//!
//! - [`readers`]: how a wheel is read (the window and the decoder), and the
//!   named readers `evaluate` compares;
//! - [`wheel`]: the reader of one wheel ([`WheelReader`]), the stage after the tag;
//! - [`motion`]: the smear of the samples over the exposure;
//! - [`lookback`]: a robot found again in a file, followed back through
//!   the frames held before it;
//! - this module: the frame's stages, in order, on the worker threads.

pub mod lookback;
pub mod motion;
pub mod readers;
pub mod wheel;

pub use readers::{
    Reader, ReaderOptions, DEFAULT_SAMPLES_PER_BIT, LONG_SAMPLES_PER_BIT, LONG_WINDOW_BITS, READERS, TRACK_MAX_ACCEL_BITS,
    TRACK_MAX_STEP_BITS, WIDE_LINES,
};
pub use wheel::{WheelJob, WheelReader, WheelState, MIN_FIT, MIN_VALID_FRACTION};

use crate::camera::Camera;
use crate::decode::LOW_CONFIDENCE;
use crate::error::{Error, Result};
use crate::fiducial::occluder::Band;
use crate::fiducial::pose::reprojection_error;
use crate::fiducial::tracker::{best_of, TagSearch};
use crate::fiducial::Corners;
use crate::fiducial::{
    tag_pose, Detection, Floor, PhotometricFit, PoseEstimator, PoseMethod, TagDetector, TagPose, TagTracker, DEFAULT_TILT_SIGMA_DEG,
};
use crate::readings::{FrameRead, FrameReadings, RobotReading, WheelReading, WheelWindow};
use crate::rig::Rig;
use crate::workers::Workers;
use image::GrayImage;
use motion::{Exposure, WheelMotion};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Pipeline settings.
#[derive(Clone, Debug)]
pub struct PipelineConfig {
    /// How tags are searched for: the detector and its settings.
    pub tags: TagSearch,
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
            tags: TagSearch::default(),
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
    /// Per robot, per wheel: the wheel's reader.
    readers: Vec<Vec<WheelReader>>,
    /// The tags' poses (robots in rig order).
    poses: PoseEstimator,
    workers: Arc<Workers>,
    timing: Option<TimingHook>,
    /// Tags followed hidden in the last frame posed, and their corners
    /// there: given to the tracker after the next frame's search, so that
    /// it looks for them where they are (one frame late with any number of
    /// threads, so that the readings do not depend on it).
    hidden: Vec<(i32, Corners)>,
}

/// A robot (rig index) whose tag is seen, and its tag's pose.
#[derive(Clone, Debug)]
pub struct PosedRobot {
    /// The robot, rig order.
    pub robot: usize,
    /// Its tag's pose.
    pub pose: TagPose,
    /// Its tag was not found in the frame: the pose is its pattern aligned
    /// from where its motion put it ([`PoseEstimator::follow_hidden`]).
    pub hidden: bool,
    /// A hidden tag's straight occluder (a cable), which its wheels'
    /// samples under it are left out by ([`crate::fiducial::occluder`]).
    pub occluder: Option<Band>,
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
        let tags =
            TagTracker::new(config.tags.with_response(camera.response), rig.robots.iter().map(|r| r.tag_id).collect(), config.tracking)?;
        if (config.reader.temporal || config.reader.motion) && !config.reader.decode.ncc {
            return Err(Error::InvalidParameter("temporal filtering and the motion model need the NCC decoder".into()));
        }
        let readers = config
            .reader
            .rig_states(&rig)
            .into_iter()
            .map(|states| {
                let reader = |mut state: WheelState| {
                    state.set_exposure(config.exposure);
                    WheelReader::new(config.reader.window, state, config.low_confidence)
                };
                states.into_iter().map(reader).collect()
            })
            .collect();
        let tags_of: Vec<(i32, f64)> = rig.robots.iter().map(|r| (r.tag_id, r.tag_size)).collect();
        let mut poses = PoseEstimator::new(config.pose, &tags_of)?;
        poses.set_floor(config.floor, config.tilt_sigma_deg)?;
        // The temporal readers are for frames that follow one another; so is the pose's.
        poses.set_temporal(config.reader.temporal || config.reader.motion);
        let workers = Arc::new(Workers::new(config.threads)?);
        Ok(Pipeline { camera, rig, config, tags: Some(tags), ahead: None, readers, poses, workers, timing: None, hidden: Vec::new() })
    }

    /// Frames followed between whole-frame tag searches while a robot of
    /// the rig is unseen ([`crate::fiducial::tracker::ARENA_UNSEEN_SCAN_EVERY`]
    /// for one camera of several, whose robots come and go).
    pub fn set_unseen_scan_every(&mut self, frames: u32) {
        if let Some(t) = self.tags.as_mut() {
            t.set_unseen_scan_every(frames);
        }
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
        self.most_evidence(WheelMotion::found_s)
    }

    /// `exposure` of the wheel with the most evidence
    /// ([`WheelMotion::evidence`]) among those that have one.
    fn most_evidence(&self, exposure: impl Fn(&WheelMotion) -> Option<f64>) -> Option<f64> {
        self.readers
            .iter()
            .flatten()
            .filter_map(|r| r.state().motion.as_ref())
            .filter_map(|m| Some((exposure(m)?, m.evidence())))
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
    pub fn process(&mut self, frame: u64, time_s: f64, image: &GrayImage) -> Result<FrameRead> {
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
    pub fn process_ahead(&mut self, frame: u64, time_s: f64, image: &GrayImage, next: Option<(u64, &GrayImage)>) -> Result<FrameRead> {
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
        self.place_hidden();
        // A search that failed ahead is made again at its frame's turn.
        self.ahead = ahead;
        readings
    }

    /// Tells the tracker where the tags followed hidden are.
    fn place_hidden(&mut self) {
        if let Some(tags) = self.tags.as_mut() {
            for (id, corners) in self.hidden.drain(..) {
                tags.place_hidden(id, corners);
            }
        }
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
        self.place_hidden();
        detections
    }

    /// [`Pipeline::process`] after the tags are found.
    fn process_detected(&mut self, frame: u64, time_s: f64, image: &GrayImage, detections: Vec<Detection>) -> Result<FrameRead> {
        let posed = self.poses_of(time_s, image, &detections)?;
        let t = Instant::now();
        let (wheels, windows) = self.read_wheels(&posed, time_s, image);
        self.time(Stage::Wheel, t);
        let robots = posed
            .iter()
            .zip(wheels)
            .map(|(p, wheels)| {
                let robot = &self.rig.robots[p.robot];
                let (rvec, tvec) = p.pose.pose.rvec_tvec();
                RobotReading {
                    reprojection_error_px: p.pose.reprojection_error_px,
                    tag_fit: p.pose.fit.map(|f| (f.ncc * 1e4).round() / 1e4),
                    tag_hidden: p.hidden,
                    ..RobotReading::posed(&robot.name, robot.tag_id, rvec, tvec, wheels)
                }
            })
            .collect();
        Ok(FrameRead { readings: FrameReadings { frame, time_s, robots, ..FrameReadings::default() }, windows })
    }

    /// Reads the wheels of the robots `posed` (in rig order, each once) in
    /// the frame `image` at `time_s`: a job a wheel on the worker threads
    /// (each has its own reader, so one robot's two wheels also keep two
    /// cores busy). Returns each posed robot's readings, in its order, and
    /// every wheel's window.
    fn read_wheels(&mut self, posed: &[PosedRobot], time_s: f64, image: &GrayImage) -> (Vec<Vec<WheelReading>>, Vec<WheelWindow>) {
        // One camera, one exposure: once a wheel has found it, the others
        // decode with it.
        let exposure = self.exposure_s();
        self.readers.iter_mut().flatten().filter_map(|r| r.state_mut().motion.as_mut()).for_each(|m| m.adopt(exposure));
        if exposure.is_none() {
            self.share_exposure_search(posed);
        }
        let (camera, rig) = (&self.camera, &self.rig);
        let mut jobs = Vec::new();
        let mut at = posed.iter().enumerate().peekable();
        for (k, wheel_readers) in self.readers.iter_mut().enumerate() {
            let Some((entry, p)) = at.next_if(|(_, p)| p.robot == k) else { continue };
            let robot = &rig.robots[k];
            jobs.extend(wheel_readers.iter_mut().zip(&robot.wheels).enumerate().map(|(wi, (reader, wheel))| WheelTask {
                entry,
                at: (k, wi),
                job: WheelJob { camera, pose: &p.pose.pose, robot, wheel, image, time_s, occluder: p.occluder.as_ref() },
                reader,
            }));
        }
        let read = self.workers.map(jobs, |task| {
            let (reading, window) = task.reader.read(&task.job);
            (task.entry, reading, WheelWindow { robot: task.at.0, wheel: task.at.1, window })
        });
        // Back to one entry a posed robot (a robot without wheels too), in
        // the order given: the jobs came in it.
        let mut wheels: Vec<Vec<WheelReading>> = posed.iter().map(|_| Vec::new()).collect();
        let mut windows = Vec::with_capacity(read.len());
        for (entry, reading, window) in read {
            wheels[entry].push(reading);
            windows.push(window);
        }
        (wheels, windows)
    }

    /// While the exposure is being found: a few of the wheels of `posed`
    /// search for it ([`motion::exposure_searchers`]), the others decode
    /// with the exposure leading on the searching wheel with the most
    /// evidence. (A wheel not read in this frame is decided again before
    /// it is.)
    fn share_exposure_search(&mut self, posed: &[PosedRobot]) {
        let leading = self.most_evidence(WheelMotion::leading_s);
        let mut read = posed.iter().map(|p| p.robot).peekable();
        let mut motions: Vec<Option<&mut WheelMotion>> = Vec::new();
        for (k, wheels) in self.readers.iter_mut().enumerate() {
            let is_read = read.next_if_eq(&k).is_some();
            motions.extend(wheels.iter_mut().map(|r| r.state_mut().motion.as_mut().filter(|_| is_read)));
        }
        let searches = motion::exposure_searchers(&motions.iter().map(Option::as_deref).collect::<Vec<_>>());
        for (m, search) in motions.into_iter().zip(searches) {
            if let Some(m) = m {
                m.follow((!search).then_some(leading));
            }
        }
    }

    /// The part of [`Pipeline::process`] before the wheels: the pose of
    /// every robot whose tag is seen in frame `frame`, taken at `time_s`
    /// seconds, in rig order.
    ///
    /// # Errors
    /// When the frame's size differs from the calibration's, or a stage fails.
    pub fn robot_poses(&mut self, frame: u64, time_s: f64, image: &GrayImage) -> Result<Vec<PosedRobot>> {
        let detections = self.detections(frame, image)?;
        self.poses_of(time_s, image, &detections)
    }

    /// The poses of the robots whose tags are among `detections`, in rig order.
    fn poses_of(&mut self, time_s: f64, image: &GrayImage, detections: &[Detection]) -> Result<Vec<PosedRobot>> {
        // Followed tags are aligned smeared by their motion once the
        // motion reader knows the exposure.
        let exposure = if self.config.reader.motion { self.exposure_s() } else { None };
        self.poses.set_frame(time_s, exposure);
        let jobs: Vec<(usize, Corners)> = (0..self.rig.robots.len())
            .filter_map(|k| best_of(detections.iter(), self.rig.robots[k].tag_id).map(|det| (k, det.corners)))
            .collect();
        let t = Instant::now();
        let mut poses = self.poses.estimate_all(&jobs, &self.camera, image, &self.workers)?;
        // A tag whose alignment left a rival minimum (its planar flip):
        // the treads, off the tag's plane, pick between the two.
        for ((k, corners), pose) in jobs.iter().zip(poses.iter_mut()) {
            let robot = &self.rig.robots[*k];
            if let Some(rival) = wheel::pick_by_treads(&mut self.readers[*k], &self.camera, robot, image, pose) {
                self.poses.adopt(*k, &rival);
                pose.reprojection_error_px = reprojection_error(&self.camera, &rival, corners, robot.tag_size);
                pose.fit = pose.fit.map(|f| PhotometricFit { pose: rival, rival: Some(f.pose), ..f });
                pose.pose = rival;
            }
        }
        // The robots followed before whose tags were not found: followed
        // by their patterns while what is seen of them fits.
        let mut found = jobs.iter().map(|j| j.0).peekable();
        let missed: Vec<usize> = (0..self.rig.robots.len()).filter(|&k| found.next_if_eq(&k).is_none()).collect();
        let followed = self.poses.follow_hidden(&missed, &self.camera, image, &self.workers);
        self.time(Stage::Pose, t);
        let mut posed: Vec<PosedRobot> =
            jobs.into_iter().zip(poses).map(|((robot, _), pose)| PosedRobot { robot, pose, hidden: false, occluder: None }).collect();
        for (robot, pose) in missed.into_iter().zip(followed) {
            let Some(pose) = pose else { continue };
            let r = &self.rig.robots[robot];
            let corners = crate::fiducial::tag_corner_points(r.tag_size)
                .map(|c| self.camera.project(&pose.pose.apply(&c).coords).map_or([f64::NAN; 2], |p| [p.x, p.y]));
            if corners.iter().flatten().all(|v| v.is_finite()) {
                self.hidden.push((r.tag_id, Corners(corners)));
            }
            let occluder = self.poses.hidden_band(robot);
            posed.push(PosedRobot { robot, pose, hidden: true, occluder });
        }
        posed.sort_by_key(|p| p.robot);
        Ok(posed)
    }
}

/// One wheel's job of [`Pipeline::read_wheels`]: which posed robot it
/// belongs to (the order given), the wheel (robot and wheel index), what to
/// read and the reader.
struct WheelTask<'a> {
    entry: usize,
    at: (usize, usize),
    job: WheelJob<'a>,
    reader: &'a mut WheelReader,
}

/// The error of a pipeline whose tag tracker went with a frame that
/// panicked while the search beside it had the tracker.
fn tracker_lost() -> Error {
    Error::Internal("the tag tracker was lost to a failed frame".into())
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
