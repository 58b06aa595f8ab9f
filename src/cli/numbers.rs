//! The number flags' ranges and their clap parser: every `f64` flag of
//! every subcommand parses through [`number`], which checks the value with
//! the library's one check ([`codewheel::number::Limits`]), so NaN, the
//! infinities, `1e300` and values that mean nothing (a negative speed, a
//! probability above 1) are refused by clap with the flag named. Ranges
//! that the files share (a radius, a tag size) are the library's own.

use codewheel::number::Limits;

/// A clap value parser of a number within `limits`.
pub(super) fn number(limits: Limits) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text| limits.parse(text).map_err(|e| e.to_string())
}

/// Frame rates: from one frame in 1000 s to a million frames a second (a
/// subnormal such as 1e-320 would make every frame time infinite).
pub(super) const FPS: Limits = Limits::new(1e-3, 1e6, "frames per second");
/// A probability or a fraction.
pub(super) const FRACTION: Limits = Limits::new(0.0, 1.0, "");
/// A robot's speed (10 m/s is far past any robot a camera reads).
pub(super) const SPEED_M_S: Limits = Limits::new(0.0, 10.0, "m/s");
/// An exposure time, milliseconds (a second at most; the frame interval
/// is checked against the frame rate where both are known).
pub(super) const EXPOSURE_MS: Limits = Limits::new(0.0, 1000.0, "ms");
/// The camera's height above the ground.
pub(super) const CAMERA_HEIGHT_M: Limits = Limits::new(0.01, 100.0, "m");
/// A cable's height over the floor.
pub(super) const CABLE_HEIGHT_M: Limits = Limits::new(0.01, 100.0, "m");
/// The camera's tilt from straight down.
pub(super) const CAMERA_TILT_DEG: Limits = Limits::new(-80.0, 80.0, "degrees");
/// The noise coefficient C (1 = every source at its maximum).
pub(super) const NOISE_COEFFICIENT: Limits = Limits::new(0.0, 10.0, "");
/// A blur sigma, pixels.
pub(super) const BLUR_PX: Limits = Limits::new(0.0, 100.0, "px");
/// An additive noise sigma (1 = the full range of grey).
pub(super) const AWGN: Limits = Limits::new(0.0, 10.0, "");
/// A pose's translation noise, metres.
pub(super) const POSE_M: Limits = Limits::new(0.0, 1.0, "m");
/// A pose's rotation noise or a tilt, degrees.
pub(super) const POSE_DEG: Limits = Limits::new(0.0, 90.0, "degrees");
/// How far the tags tilt about the floor's normal (0 is refused: the
/// floor prior needs a spread).
pub(super) const TILT_SIGMA_DEG: Limits = Limits::new(1e-3, 90.0, "degrees");
/// A random robot's tilt about each of the floor's axes.
pub(super) const TILT_DEG: Limits = Limits::new(0.0, 20.0, "degrees");
/// The robots' wobble on a trajectory.
pub(super) const WOBBLE_DEG: Limits = Limits::new(0.0, 20.0, "degrees");
/// A tolerance in bits of a code.
pub(super) const TOLERANCE_BITS: Limits = Limits::new(0.0, 1e6, "bits");
/// A time limit (about 31 years at most).
pub(super) const TIME_LIMIT_S: Limits = Limits::new(1e-3, 1e9, "s");
/// How long a live stream may send nothing before it counts as stalled.
pub(super) const STALL_TIMEOUT_S: Limits = Limits::new(0.1, 3600.0, "s");
/// How long `echo` listens.
pub(super) const TIMEOUT_S: Limits = Limits::new(1e-3, 1e7, "s");
/// `rig perturb`: the largest move of a wheel's centre.
pub(super) const PERTURB_MM: Limits = Limits::new(0.0, 1000.0, "mm");
/// `rig perturb`: the largest change of a radius (below 100%, so a radius stays positive).
pub(super) const PERTURB_PERCENT: Limits = Limits::new(0.0, 50.0, "%");
/// The margin around a printed strip.
pub(super) const MARGIN_M: Limits = Limits::new(0.0, 1.0, "m");
/// The resolution of a PNG.
pub(super) const DPI: Limits = Limits::new(10.0, 2400.0, "dpi");
/// How far neighbouring cameras' views overlap on the floor.
pub(super) const OVERLAP_M: Limits = Limits::new(0.0, 5.0, "m");
/// A floor tag's size (the edge of its outer black square).
pub(super) const FLOOR_TAG_M: Limits = Limits::new(0.01, 1.0, "m");
/// An error of corners against a pose, pixels.
pub(super) const ERROR_PX: Limits = Limits::new(0.01, 1000.0, "px");
/// How long a camera may send nothing before `fuse` counts it silent.
pub(super) const SILENCE_S: Limits = Limits::new(0.05, 3600.0, "s");
/// How close two cameras' stamps are to be one moment.
pub(super) const MOMENT_S: Limits = Limits::new(1e-4, 10.0, "s");
