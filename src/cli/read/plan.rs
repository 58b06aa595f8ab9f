//! `read`'s flags checked and resolved into what the run needs, before any
//! frame is read or any output opened: a bad flag, file or name is refused
//! here, with nothing written.

use super::{tree_path, ReadArgs};
use anyhow::{bail, Context, Result};
use codewheel::camera::Camera;
use codewheel::fiducial::tracker::TagSearch;
use codewheel::fiducial::{DetectorKind, Floor, MinContrast, PoseMethod};
use codewheel::output::ros2::Ros2Options;
use codewheel::pipeline::motion::Exposure;
use codewheel::pipeline::{PipelineConfig, ReaderOptions};
use codewheel::readings::FrameReadings;
use codewheel::rig::Rig;
use codewheel::source::clock::parse_start_time;
use codewheel::source::live::{LiveOptions, Reconnect};
use codewheel::source::{DeviceRequest, Input};
use codewheel::world::{CameraPlace, CameraPose};
use std::path::{Path, PathBuf};

/// What a `read` run is asked to do, checked.
pub struct ReadPlan<'a> {
    /// The flags (the output paths are taken from them as given).
    pub args: &'a ReadArgs,
    /// No INPUT: the committed demo, scored against its truth.
    pub demo: bool,
    /// The input as given (or the demo's path), for messages.
    pub input_spec: String,
    /// The input, recognised.
    pub input: Input,
    /// Whether it is a live source (a device, a stream, a pipeline).
    pub live: bool,
    /// The calibration.
    pub camera: Camera,
    /// The rig.
    pub rig: Rig,
    /// The pipeline's settings.
    pub config: PipelineConfig,
    /// The wheel reader's name (given, or the input's default).
    pub reader_name: String,
    /// The truth to score against at the end, read and checked now.
    pub truth: Option<(PathBuf, Vec<FrameReadings>)>,
    /// `--start-time`, nanoseconds since the Unix epoch.
    pub start_time: Option<u64>,
    /// One camera of several: its name and, when located, its pose.
    pub place: Option<CameraPlace>,
    /// The ROS 2 node's settings (`--ros2`), names and endpoints checked.
    pub ros2: Option<Ros2Options>,
    /// How the source is opened and kept.
    pub source: LiveOptions,
}

impl<'a> ReadPlan<'a> {
    /// Checks `args` and loads the files they name (calibration, rig,
    /// camera pose, truth); refuses an output that is one of the inputs.
    pub fn new(args: &'a ReadArgs) -> Result<Self> {
        let a = args;
        if a.max_frames == Some(0) {
            bail!("--max-frames 0 would read nothing: give at least 1, or leave it out to read every frame");
        }
        let demo = a.input.is_none();
        let input_spec = a.input.clone().unwrap_or_else(|| tree_path("fixtures/demo/demo.mp4").to_string_lossy().into_owned());
        let rig_path = match (&a.rig, demo) {
            (Some(r), _) => r.clone(),
            (None, true) => tree_path("fixtures/demo/rig.json"),
            (None, false) => bail!("--rig is needed with an INPUT"),
        };
        let calib_path = match (&a.calib, demo) {
            (Some(c), _) => c.clone(),
            (None, true) => tree_path("calib/sim-640x480.yaml"),
            (None, false) => bail!("--calib is needed with an INPUT"),
        };
        let truth_path = a.truth.clone().or_else(|| demo.then(|| tree_path("fixtures/demo/truth.jsonl")));
        let camera = Camera::load(&calib_path)?;
        for w in camera.warnings() {
            eprintln!("warning: {}: {w}", calib_path.display());
        }
        let rig = Rig::load(&rig_path)?;
        let input = Input::resolve(&input_spec)?;
        let live = input.live().is_some();
        let start_time = a.start_time.as_deref().map(parse_start_time).transpose().map_err(|e| anyhow::anyhow!("--start-time {e}"))?;
        if live && start_time.is_some() {
            bail!("--start-time is for files: a live source's frames are stamped with the wall clock when they were taken");
        }
        if matches!(input, Input::Stream(_) | Input::Pipeline(_)) && (a.width.is_some() || a.height.is_some() || a.device_fps.is_some()) {
            bail!(
                "--width, --height and --device-fps ask a V4L2 device; {input_spec} sends the size and rate its camera or pipeline makes"
            );
        }
        if a.lookback.is_some_and(|f| f > 0 && f < codewheel::pipeline::lookback::MIN_LOOKBACK_FRAMES) {
            bail!(
                "--lookback {}: 0 (none) or at least {} frames (the two a robot is found in and one before them)",
                a.lookback.unwrap_or(0),
                codewheel::pipeline::lookback::MIN_LOOKBACK_FRAMES
            );
        }
        if live && a.lookback.is_some_and(|f| f > 0) {
            bail!("--lookback is for files: a live source's frames are written as they are read, never held back");
        }
        let reconnect = a.reconnect.parse::<Reconnect>()?;
        let place = camera_place(a, &camera)?;
        // The node's names and endpoints are checked before any frame is read.
        let node_camera = place.as_ref().map_or(camera.name.as_str(), |p| p.name.as_str());
        let ros2 = a.ros2.options(node_camera, a.annotate.is_some())?.map(|o| Ros2Options { placement: place.clone(), ..o });
        // Frames of a video or a stream follow one another; images need not.
        let reader_name = a.reader.clone().unwrap_or_else(|| if matches!(input, Input::Images(_)) { "blur" } else { "motion" }.into());
        let config = pipeline_config(a, &reader_name)?;
        let input_files = crate::cli::input_files(&input_spec);
        let inputs: Vec<&Path> = input_files
            .iter()
            .map(PathBuf::as_path)
            .chain([Some(rig_path.as_path()), Some(calib_path.as_path()), truth_path.as_deref()].into_iter().flatten())
            .collect();
        crate::cli::refuse_overwrite(&inputs, &args.outputs())?;
        // The truth is read and checked before the first frame, not after the run.
        let truth = truth_path.map(|p| crate::cli::compare::load_truth(&p).map(|t| (p, t))).transpose()?;
        let source = LiveOptions {
            device: DeviceRequest { width: a.width, height: a.height, fps: a.device_fps },
            reconnect,
            stall_timeout: std::time::Duration::from_secs_f64(a.stall_timeout),
        };
        Ok(ReadPlan { args, demo, input_spec, input, live, camera, rig, config, reader_name, truth, start_time, place, ros2, source })
    }
}

impl ReadArgs {
    /// Every output file or folder given.
    pub fn outputs(&self) -> Vec<&Path> {
        [&self.out, &self.csv, &self.mcap, &self.annotate].into_iter().flatten().map(PathBuf::as_path).collect()
    }
}

/// `--camera-name` and `--camera-pose`: the camera's name (given, or the
/// pose file's) and its pose, checked against the calibration.
fn camera_place(a: &ReadArgs, camera: &Camera) -> Result<Option<CameraPlace>> {
    let pose =
        a.camera_pose.as_ref().map(|p| CameraPose::load(p).and_then(|pose| pose.check_camera(camera, p).map(|()| pose))).transpose()?;
    Ok(match (&a.camera_name, pose) {
        (Some(n), _) if codewheel::ros2::names::validate_node_name(n).is_err() => {
            bail!("--camera-name {n:?}: letters, digits and _, not starting with a digit (it names ROS 2 frames)")
        }
        (Some(n), pose) => Some(CameraPlace { name: n.clone(), world_from_camera: pose.map(|p| p.world_from_camera) }),
        (None, Some(pose)) => Some(CameraPlace { name: pose.camera_name, world_from_camera: Some(pose.world_from_camera) }),
        (None, None) => None,
    })
}

/// The pipeline's settings from the flags, with the reader `reader_name`.
fn pipeline_config(a: &ReadArgs, reader_name: &str) -> Result<PipelineConfig> {
    let mut reader = ReaderOptions::parse(reader_name).context("--reader")?;
    reader.window.per_bit = a.samples_per_bit;
    let min_contrast = a.min_contrast.parse::<MinContrast>().context("--min-contrast")?;
    let tags = TagSearch { detector: a.detector.parse::<DetectorKind>()?, ..TagSearch::default() }.with_min_contrast(min_contrast);
    Ok(PipelineConfig {
        tags,
        reader,
        pose: a.pose.parse::<PoseMethod>().context("--pose")?,
        floor: parse_floor(&a.floor)?,
        tilt_sigma_deg: a.tilt_sigma,
        exposure: a.exposure.parse::<Exposure>().context("--exposure")?,
        threads: a.threads,
        ..PipelineConfig::default()
    })
}

/// `--floor`: `auto` or X,Y,Z.
fn parse_floor(text: &str) -> Result<Floor> {
    if text == "auto" {
        return Ok(Floor::Auto);
    }
    let v: Vec<f64> = text.split(',').map(|p| p.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| {
        anyhow::anyhow!("--floor {text:?}: expected auto or the floor's up direction in the camera frame as X,Y,Z (e.g. 0,0,-1)")
    })?;
    match v[..] {
        [x, y, z] => Ok(Floor::Given(nalgebra::Vector3::new(x, y, z))),
        _ => bail!("--floor {text:?}: expected three numbers X,Y,Z"),
    }
}
