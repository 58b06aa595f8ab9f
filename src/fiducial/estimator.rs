//! The tag pose by one of several methods ([`PoseMethod`]), each the one
//! before it plus one thing, with AprilTag's own estimator beside them as
//! the outside baseline.

use super::photometric::{AlignOptions, Aligner, FloorPrior, PhotometricFit, TagTemplate};
use super::pose::{apriltag_tag_pose, best_solution, refine_pose, reprojection_error, tag_junctions, tag_pose_solutions, TagPose};
use super::Corners;
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::geometry::CameraFromTag;
use crate::workers::Workers;
use image::GrayImage;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::collections::VecDeque;
use std::str::FromStr;

/// How a tag's pose is found from its detection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseMethod {
    /// The better of IPPE's two solutions for the four corners.
    Corners,
    /// Corners plus the tag's cross junctions found near where the pose
    /// puts them, the pose re-solved over all of them ([`refine_pose`]).
    Junctions,
    /// Junctions, then the whole tag aligned to the image from both IPPE
    /// starts ([`super::photometric`]), kept when it fits the pixels better.
    Photometric,
    /// The photometric alignment with the floor prior: the tag's tilt held
    /// softly to the floor ([`FloorPrior`]), once the floor is known ([`Floor`]).
    Floor,
    /// AprilTag 3's `estimate_tag_pose` on the same corners (a baseline).
    Apriltag,
}

/// Every method, in the order each adds to the one before (the baseline last).
pub const POSE_METHODS: [PoseMethod; 5] =
    [PoseMethod::Corners, PoseMethod::Junctions, PoseMethod::Photometric, PoseMethod::Floor, PoseMethod::Apriltag];

impl PoseMethod {
    /// The name `--pose` takes.
    pub fn name(self) -> &'static str {
        match self {
            PoseMethod::Corners => "corners",
            PoseMethod::Junctions => "junctions",
            PoseMethod::Photometric => "photometric",
            PoseMethod::Floor => "floor",
            PoseMethod::Apriltag => "apriltag",
        }
    }
}

impl FromStr for PoseMethod {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        POSE_METHODS.into_iter().find(|m| m.name() == s).ok_or_else(|| Error::Unknown {
            what: "pose method",
            given: s.into(),
            choices: POSE_METHODS.map(PoseMethod::name).join(", "),
        })
    }
}

impl std::fmt::Display for PoseMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where the floor comes from (for [`PoseMethod::Floor`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Floor {
    /// Estimated from the tags' own confident poses: the median of their z
    /// axes, used once [`FLOOR_MIN_POSES`] agree within [`FLOOR_MAX_SPREAD_DEG`].
    Auto,
    /// Given: the floor's up direction in the camera frame.
    Given(Vector3<f64>),
}

/// Default spread of the tags' tilt about the floor's normal, degrees (the
/// simulator's robots tilt by up to 4).
pub const DEFAULT_TILT_SIGMA_DEG: f64 = 3.0;
/// Poses the automatic floor needs before it is used.
pub const FLOOR_MIN_POSES: usize = 10;
/// Largest median angle (degrees) between the poses and the estimated
/// floor for it to be used: a tag mounted at a slant sweeps a cone as the
/// robot turns, and then there is no floor prior.
pub const FLOOR_MAX_SPREAD_DEG: f64 = 5.0;
/// Least photometric fit of a pose the automatic floor learns from.
pub const FLOOR_MIN_NCC: f64 = 0.7;
/// Poses the automatic floor remembers.
const FLOOR_WINDOW: usize = 300;

/// The floor as the poses have it.
#[derive(Clone, Debug, Default)]
struct FloorEstimate {
    normals: VecDeque<Vector3<f64>>,
    current: Option<Vector3<f64>>,
}

impl FloorEstimate {
    /// Learns the normals `zs` (one frame's), in order.
    fn add(&mut self, zs: impl IntoIterator<Item = Vector3<f64>>) {
        let mut added = false;
        for z in zs {
            if self.normals.len() == FLOOR_WINDOW {
                self.normals.pop_front();
            }
            self.normals.push_back(z);
            added = true;
        }
        // One median a frame: the floor is read between frames only.
        if added {
            self.update();
        }
    }

    /// The latest normal equal to `old` becomes `new` (a pose given up for
    /// its rival); nothing when `old` was not learned.
    fn replace(&mut self, old: &Vector3<f64>, new: Vector3<f64>) {
        if let Some(z) = self.normals.iter_mut().rev().find(|z| *z == old) {
            *z = new;
            self.update();
        }
    }

    fn update(&mut self) {
        self.current = None;
        if self.normals.len() < FLOOR_MIN_POSES {
            return;
        }
        let median = |f: fn(&Vector3<f64>) -> f64| {
            let mut v: Vec<f64> = self.normals.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let n = Vector3::new(median(|v| v.x), median(|v| v.y), median(|v| v.z));
        let Some(n) = n.try_normalize(1e-9) else { return };
        let mut angles: Vec<f64> = self.normals.iter().map(|z| z.angle(&n).to_degrees()).collect();
        angles.sort_by(f64::total_cmp);
        if angles[angles.len() / 2] <= FLOOR_MAX_SPREAD_DEG {
            self.current = Some(n);
        }
    }
}

/// One tag the estimator knows.
struct Known {
    size: f64,
    junctions: Vec<[f64; 3]>,
    template: TagTemplate,
}

/// Poses of a fixed list of tags by one method, with the buffers kept between frames.
pub struct PoseEstimator {
    method: PoseMethod,
    tags: Vec<Known>,
    /// Per tag: its alignment's buffers (tags are posed in parallel).
    aligners: Vec<Aligner>,
    floor: Floor,
    tilt_sigma_rad: f64,
    estimate: FloorEstimate,
    /// Frames follow one another: each tag's last fit seeds the next.
    temporal: bool,
    /// Per tag: its last fit, if the frame before had one.
    previous: Vec<Option<Previous>>,
    /// The time of the frame being posed (seconds) and the camera's
    /// exposure, when known (seconds): followed tags are aligned with
    /// their motion blur.
    frame: (f64, Option<f64>),
}

/// A tag's fit in the frame before.
#[derive(Clone, Copy, Debug)]
struct Previous {
    pose: CameraFromTag,
    /// Its frame's time, seconds.
    time_s: f64,
    blur_px: f64,
    /// Frames since every start and the blur were last searched.
    since_full: u32,
    /// Its motion since the fit before (camera frame): translation, m/s,
    /// and rotation vector, rad/s; `None` after a gap.
    velocity: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The tag's contrast then (grey levels).
    contrast: f64,
    /// When its tag was last found (seconds); later fits followed it hidden.
    seen_s: f64,
}

impl Previous {
    /// The fit `fit` at `time_s`, following `last` (the fit before it, if any).
    fn after(last: Option<Previous>, fit: &PhotometricFit, time_s: f64, since_full: u32, seen_s: f64) -> Self {
        let velocity = last.filter(|p| time_s - p.time_s > 1e-6 && time_s - p.time_s <= MAX_MOTION_GAP_S).map(|p| {
            let dt = time_s - p.time_s;
            let turn = fit.pose.isometry().rotation * p.pose.isometry().rotation.inverse();
            ((fit.pose.translation() - p.pose.translation()) / dt, turn.scaled_axis() / dt)
        });
        Previous { pose: fit.pose, time_s, blur_px: fit.blur_px, since_full, velocity, contrast: fit.contrast, seen_s }
    }

    /// The pose `dt` seconds on, at its last motion (where it was without one).
    fn predicted(&self, dt: f64) -> CameraFromTag {
        let Some((v, w)) = self.velocity else { return self.pose };
        let iso = self.pose.isometry();
        let rotation = UnitQuaternion::from_scaled_axis(w * dt) * iso.rotation;
        CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::from(iso.translation.vector + v * dt), rotation))
    }
}

/// Longest a tag is followed hidden (seconds since it was last found): a
/// cable or a hand over it for a second.
pub const MAX_HIDDEN_S: f64 = 1.0;
/// Iterations of a hidden tag's alignment from its predicted pose.
const HIDDEN_ITERATIONS: usize = 6;
/// Least contrast of a hidden tag's fit, as a fraction of its last one:
/// below it the pattern is not where the prediction put it.
pub const HIDDEN_MIN_CONTRAST: f64 = 0.6;
/// Largest robust spread of a hidden tag's residuals, as a fraction of its
/// contrast: the spread is the median's, so up to half the tag may be
/// covered, and a pattern aligned to anything else leaves it large.
pub const HIDDEN_MAX_SPREAD: f64 = 0.2;

/// Frames between full alignments (every IPPE start, the blur estimated) while a tag is followed.
pub const FULL_ALIGN_EVERY: u32 = 30;
/// Tilt (degrees) from the last frame's pose within which a start counts as the same pose.
const SAME_POSE_DEG: f64 = 5.0;
/// Iterations of a followed tag's alignment from its start: past three
/// the pose no longer improves on simulated drives (docs/performance.md).
const FOLLOWED_ITERATIONS: usize = 3;
/// Longest gap between a tag's fits (seconds) over which its motion is taken as steady.
pub const MAX_MOTION_GAP_S: f64 = 0.25;

impl PoseEstimator {
    /// An estimator of the tags `(id, edge in metres)`, indexed as given.
    ///
    /// # Errors
    /// When an id is not in tag36h11.
    pub fn new(method: PoseMethod, tags: &[(i32, f64)]) -> Result<Self> {
        let tags: Vec<Known> = tags
            .iter()
            .map(|&(id, size)| {
                Ok(Known { size, junctions: tag_junctions(&super::tag_bitmap(id)?, size), template: TagTemplate::new(id, size)? })
            })
            .collect::<Result<_>>()?;
        let n = tags.len();
        Ok(PoseEstimator {
            method,
            tags,
            aligners: (0..n).map(|_| Aligner::new()).collect(),
            floor: Floor::Auto,
            tilt_sigma_rad: DEFAULT_TILT_SIGMA_DEG.to_radians(),
            estimate: FloorEstimate::default(),
            temporal: false,
            previous: vec![None; n],
            frame: (0.0, None),
        })
    }

    /// The frame about to be posed: its time (seconds) and the camera's
    /// exposure if known (seconds). With frames that follow one another,
    /// a followed tag's motion since its last fit smears its template over
    /// the exposure.
    pub fn set_frame(&mut self, time_s: f64, exposure_s: Option<f64>) {
        self.frame = (time_s, exposure_s.filter(|e| e.is_finite() && *e > 0.0));
    }

    /// Frames follow one another (a video, a stream): each tag's last fit
    /// seeds the next frame's, which then tries fewer starts, keeps the
    /// blur and stops sooner, with a full alignment every [`FULL_ALIGN_EVERY`] frames.
    pub fn set_temporal(&mut self, temporal: bool) {
        self.temporal = temporal;
        self.previous.iter_mut().for_each(|p| *p = None);
    }

    /// Sets where the floor comes from and the tilt's spread about it (degrees).
    ///
    /// # Errors
    /// When the spread is not positive or a given normal is zero or not finite.
    pub fn set_floor(&mut self, floor: Floor, tilt_sigma_deg: f64) -> Result<()> {
        if !(tilt_sigma_deg > 0.0 && tilt_sigma_deg <= 90.0) {
            return Err(Error::InvalidParameter(format!("tilt spread {tilt_sigma_deg} degrees must be above 0 and at most 90")));
        }
        if let Floor::Given(n) = floor {
            if !(n.iter().all(|v| v.is_finite()) && n.norm() > 1e-9) {
                return Err(Error::InvalidParameter(format!("floor normal {:?} must be a non-zero direction", n.as_slice())));
            }
        }
        self.floor = floor;
        self.tilt_sigma_rad = tilt_sigma_deg.to_radians();
        Ok(())
    }

    /// The floor prior in use now, if any.
    pub fn floor_prior(&self) -> Option<FloorPrior> {
        if self.method != PoseMethod::Floor {
            return None;
        }
        let normal = match self.floor {
            Floor::Given(n) => Some(n.normalize()),
            Floor::Auto => self.estimate.current,
        }?;
        Some(FloorPrior { normal, sigma_rad: self.tilt_sigma_rad, heavy_tail: true })
    }

    /// The method.
    pub fn method(&self) -> PoseMethod {
        self.method
    }

    /// The pose of tag `k` (the order given to [`PoseEstimator::new`]) with these corners in `image`.
    ///
    /// # Errors
    /// When the solver finds no pose or an OpenCV call fails.
    ///
    /// # Panics
    /// When `k` is not one of the estimator's tags.
    pub fn estimate(&mut self, k: usize, camera: &Camera, image: &GrayImage, corners: &Corners) -> Result<TagPose> {
        let mut poses = self.estimate_all(&[(k, *corners)], camera, image, &Workers::new(1)?)?;
        poses.pop().ok_or_else(|| Error::Internal(format!("no pose of tag {k}")))
    }

    /// The poses of the tags `(k, corners)` of one frame, a job a tag on
    /// `workers`, in the order given. Every tag is posed with the floor as
    /// it stood before the frame; the frame's confident poses then teach
    /// the automatic floor in the order given, so the poses are the same
    /// for any number of workers.
    ///
    /// # Errors
    /// When the solver finds no pose or an OpenCV call fails (the first
    /// such tag's error; the other tags' fits are kept).
    ///
    /// # Panics
    /// When a `k` is not one of the estimator's tags.
    pub fn estimate_all(
        &mut self,
        jobs: &[(usize, Corners)],
        camera: &Camera,
        image: &GrayImage,
        workers: &Workers,
    ) -> Result<Vec<TagPose>> {
        if jobs.windows(2).any(|w| w[0].0 >= w[1].0) {
            // Not in increasing order, or a tag twice: one after another.
            return jobs.iter().map(|(k, c)| self.estimate(*k, camera, image, c)).collect();
        }
        let frame = self.frame_shared();
        let mut slots: Vec<Slot<'_>> = Vec::with_capacity(jobs.len());
        let mut wanted = jobs.iter().peekable();
        for (k, ((tag, aligner), previous)) in self.tags.iter().zip(self.aligners.iter_mut()).zip(self.previous.iter_mut()).enumerate() {
            if let Some((_, corners)) = wanted.next_if(|(j, _)| *j == k) {
                slots.push((tag, aligner, previous, *corners));
            }
        }
        assert!(wanted.next().is_none(), "a tag index past the estimator's {} tags", self.tags.len());
        let poses =
            workers.map(slots, |(tag, aligner, previous, corners)| pose_one(&frame, tag, aligner, previous, camera, image, &corners));
        if self.method == PoseMethod::Floor && self.floor == Floor::Auto {
            let confident = poses.iter().flatten().filter(|p| p.fit.is_some_and(|f| f.ncc >= FLOOR_MIN_NCC));
            self.estimate.add(confident.map(|p| p.pose.isometry().rotation * Vector3::z()));
        }
        poses.into_iter().collect()
    }
}

impl PoseEstimator {
    /// What posing the frame under way shares between its tags.
    fn frame_shared(&self) -> Frame {
        Frame { method: self.method, temporal: self.temporal, time_s: self.frame.0, exposure_s: self.frame.1, floor: self.floor_prior() }
    }

    /// Tag `k`'s pose in the frame just posed is `pose` after all (its
    /// fit's rival, which something off the tag told apart): the next frame
    /// follows it from there (with no motion known), and the automatic
    /// floor, if it learned the pose given up, learns this one instead.
    ///
    /// # Panics
    /// When `k` is not one of the estimator's tags.
    pub fn adopt(&mut self, k: usize, pose: &CameraFromTag) {
        let normal = |p: &CameraFromTag| p.isometry().rotation * Vector3::z();
        if let Some(p) = self.previous[k].as_mut() {
            self.estimate.replace(&normal(&p.pose), normal(pose));
            p.pose = *pose;
            p.velocity = None;
        }
    }

    /// The straight occluder (a cable) over tag `k` (rig order) where it
    /// was last followed hidden ([`PoseEstimator::follow_hidden`]), when
    /// the points its alignment took as covered lie along a band across
    /// it ([`super::occluder::Band::fit`]). Only for a tag followed hidden
    /// in the frame just posed.
    pub fn hidden_band(&self, k: usize) -> Option<super::occluder::Band> {
        self.aligners.get(k)?.covered_band()
    }

    /// The poses of the tags `ks` (increasing), followed though their
    /// detection was missed in this frame: each from its last fit, while
    /// it was fitted in the frame before and found within [`MAX_HIDDEN_S`],
    /// its pattern aligned from where its motion puts it (a cable or a hand
    /// over part of it is outvoted by the rest). A job a tag on `workers`,
    /// in the order given; `None` for a tag not followed (which then needs
    /// to be found again). Only the aligning methods with frames that
    /// follow one another ([`PoseEstimator::set_temporal`]) follow tags.
    pub fn follow_hidden(&mut self, ks: &[usize], camera: &Camera, image: &GrayImage, workers: &Workers) -> Vec<Option<TagPose>> {
        let aligns = matches!(self.method, PoseMethod::Photometric | PoseMethod::Floor);
        if !aligns || !self.temporal || ks.windows(2).any(|w| w[0] >= w[1]) {
            return ks.iter().map(|_| None).collect();
        }
        let frame = self.frame_shared();
        let mut slots = Vec::with_capacity(ks.len());
        let mut wanted = ks.iter().peekable();
        for (k, ((tag, aligner), previous)) in self.tags.iter().zip(self.aligners.iter_mut()).zip(self.previous.iter_mut()).enumerate() {
            if wanted.next_if(|&&j| j == k).is_some() {
                slots.push((tag, aligner, previous));
            }
        }
        let mut poses = workers.map(slots, |(tag, aligner, previous)| follow_hidden(&frame, tag, aligner, previous, camera, image));
        poses.resize(ks.len(), None);
        poses
    }
}

/// The angle (radians) between the tag's normal under `pose` and `normal` (camera frame, unit).
fn tilt_to(pose: &CameraFromTag, normal: &Vector3<f64>) -> f64 {
    (pose.isometry().rotation * Vector3::z()).angle(normal)
}

/// `pose` tilted by the least rotation about its centre that turns its
/// normal onto `normal` (its turn about the normal kept); `None` when the
/// two point opposite ways.
fn with_normal(pose: &CameraFromTag, normal: &Vector3<f64>) -> Option<CameraFromTag> {
    let iso = pose.isometry();
    let tilt = nalgebra::UnitQuaternion::rotation_between(&(iso.rotation * Vector3::z()), normal)?;
    Some(CameraFromTag::from_isometry(nalgebra::Isometry3::from_parts(iso.translation, tilt * iso.rotation)))
}

/// One tag's job of [`PoseEstimator::estimate_all`]: the tag, its
/// alignment's buffers, its last fit and its corners in this frame.
type Slot<'a> = (&'a Known, &'a mut Aligner, &'a mut Option<Previous>, Corners);

/// What posing a frame's tags shares: the method, the frame and the floor.
struct Frame {
    method: PoseMethod,
    temporal: bool,
    time_s: f64,
    exposure_s: Option<f64>,
    floor: Option<FloorPrior>,
}

/// The pose of `tag` with these corners in `image`, its last fit
/// `previous` (updated) and its alignment's buffers.
fn pose_one(
    frame: &Frame,
    tag: &Known,
    aligner: &mut Aligner,
    previous: &mut Option<Previous>,
    camera: &Camera,
    image: &GrayImage,
    corners: &Corners,
) -> Result<TagPose> {
    if frame.method == PoseMethod::Apriltag {
        return apriltag_tag_pose(camera, corners, tag.size);
    }
    let solutions = tag_pose_solutions(camera, corners, tag.size)?;
    let corner_pose = best_solution(&solutions);
    if frame.method == PoseMethod::Corners {
        return Ok(corner_pose);
    }
    let refined = refine_pose(camera, image, &tag.junctions, corners, tag.size, &corner_pose)?;
    if frame.method == PoseMethod::Junctions {
        return Ok(refined);
    }
    let floor = frame.floor;
    let mut starts = vec![refined.pose];
    // The tag's slide over a fixed pixel during the exposure: its
    // velocity relative to the camera in its own plane, since its last fit.
    let smear_m = match (previous.filter(|_| frame.temporal), frame.exposure_s) {
        (Some(prev), Some(e)) if frame.time_s - prev.time_s > 1e-6 && frame.time_s - prev.time_s <= MAX_MOTION_GAP_S => {
            let dt = frame.time_s - prev.time_s;
            let v = refined.pose.inverse().apply_vector(&(refined.pose.translation() - prev.pose.translation())) / dt;
            [v.x * e, v.y * e]
        }
        _ => [0.0; 2],
    };
    let mut options = AlignOptions { floor, smear_m, ..AlignOptions::FRAME };
    match previous.filter(|p| frame.temporal && p.since_full < FULL_ALIGN_EVERY) {
        Some(prev) => {
            // Followed: the last pose's tilt picks between the flips. The
            // corners pin the turn about the tag's normal (a robot may
            // turn by degrees a frame); a small tag's tilt is what they
            // leave loose, and the last fit's is the better start.
            let normal = prev.pose.isometry().rotation * Vector3::z();
            if tilt_to(&refined.pose, &normal).to_degrees() > SAME_POSE_DEG {
                starts.extend(solutions.iter().map(|s| s.0).filter(|p| tilt_to(p, &normal).to_degrees() <= SAME_POSE_DEG));
                starts.extend(with_normal(&refined.pose, &normal));
            }
            options = AlignOptions {
                estimate_blur: false,
                blur_px: prev.blur_px,
                start_iterations: FOLLOWED_ITERATIONS,
                iterations: 0,
                // The last fit has picked the tilt's basin: the Gaussian
                // holds the loose tilt against the noise better (on the
                // drives of docs/accuracy.md), and no flip is left to rule out.
                floor: floor.map(|f| FloorPrior { heavy_tail: false, ..f }),
                smear_m,
                covered: false,
            };
        }
        None => {
            // IPPE's other solution too, unless the floor rules it out:
            // on a small noisy tag the corners often fit the flip several
            // times better than the truth. Where the two alignments both
            // fit, the fit's rival is the other, and the treads pick.
            let plausible = |p: &CameraFromTag| floor.is_none_or(|f| tilt_to(p, &f.normal) <= (4.0 * f.sigma_rad).max(10f64.to_radians()));
            starts.extend(solutions.iter().enumerate().filter(|&(i, s)| i == 0 || plausible(&s.0)).map(|(_, s)| s.0));
        }
    }
    // The alignment is kept only when it fits the pixels better than the junction pose.
    let pose = match aligner.align(camera, image, &tag.template, &starts, &options) {
        Some(fit) if fit.start_cost >= fit.cost => TagPose {
            pose: fit.pose,
            reprojection_error_px: reprojection_error(camera, &fit.pose, corners, tag.size),
            ambiguous: refined.ambiguous,
            fit: Some(fit),
        },
        _ => refined,
    };
    let since_full = previous.filter(|_| !options.estimate_blur).map_or(0, |p| p.since_full + 1);
    *previous = pose.fit.map(|f| Previous::after(*previous, &f, frame.time_s, since_full, frame.time_s));
    Ok(pose)
}

/// The pose of `tag`, not found in `image`, from its last fit `previous`
/// (updated when it is followed): its pattern aligned from where its
/// motion puts it, kept when what is seen of it fits ([`HIDDEN_MIN_CONTRAST`],
/// [`HIDDEN_MAX_SPREAD`]); `None`, `previous` as it was, otherwise.
fn follow_hidden(
    frame: &Frame,
    tag: &Known,
    aligner: &mut Aligner,
    previous: &mut Option<Previous>,
    camera: &Camera,
    image: &GrayImage,
) -> Option<TagPose> {
    let prev = (*previous)?;
    let dt = frame.time_s - prev.time_s;
    if !(frame.temporal && dt > 1e-6 && dt <= MAX_MOTION_GAP_S && frame.time_s - prev.seen_s <= MAX_HIDDEN_S) {
        return None;
    }
    let start = prev.predicted(dt);
    let smear_m = match (prev.velocity, frame.exposure_s) {
        (Some((v, _)), Some(e)) => {
            let v = start.inverse().apply_vector(&v);
            [v.x * e, v.y * e]
        }
        _ => [0.0; 2],
    };
    let options = AlignOptions {
        estimate_blur: false,
        blur_px: prev.blur_px,
        start_iterations: HIDDEN_ITERATIONS,
        iterations: 0,
        floor: frame.floor.map(|f| FloorPrior { heavy_tail: false, ..f }),
        smear_m,
        covered: true,
    };
    let fit = aligner.align(camera, image, &tag.template, &[start], &options)?;
    let fits = fit.contrast >= HIDDEN_MIN_CONTRAST * prev.contrast && fit.sigma <= HIDDEN_MAX_SPREAD * fit.contrast;
    if !fits {
        return None;
    }
    *previous = Some(Previous::after(Some(prev), &fit, frame.time_s, prev.since_full, prev.seen_s));
    Some(TagPose { pose: fit.pose, reprojection_error_px: 0.0, ambiguous: false, fit: Some(fit) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    #[test]
    fn a_start_with_the_last_normal_keeps_its_turn_about_it() {
        // A tag turned 8 degrees about its normal and tilted 3 degrees since
        // the last frame: the start keeps the turn and takes the last tilt.
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let last = CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::new(0.1, 0.0, 1.0), down));
        let turned = down * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 8f64.to_radians());
        let tilted = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 3f64.to_radians()) * turned;
        let now = CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::new(0.12, 0.01, 1.0), tilted));
        let normal = last.isometry().rotation * Vector3::z();
        assert!((tilt_to(&now, &normal).to_degrees() - 3.0).abs() < 1e-9);
        let start = with_normal(&now, &normal).unwrap();
        assert!(tilt_to(&start, &normal) < 1e-9, "the start takes the last normal");
        assert!(
            (start
                .rotation_angle_to(&CameraFromTag::from_isometry(Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), turned)))
                .to_degrees())
                < 1e-6,
            "and keeps the turn"
        );
        assert_eq!(start.translation(), now.translation());
        assert!(with_normal(&now, &-(now.isometry().rotation * Vector3::z())).is_none(), "no least rotation to the opposite normal");
    }
}
