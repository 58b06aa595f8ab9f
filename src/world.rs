//! One world for several cameras: the floor tags of an arena
//! (`codewheel-world/1`), a camera's pose in it (`codewheel-camera-pose/1`),
//! and the camera located from the floor tags it sees ([`locate`]).
//!
//! The world frame is the arena's: z up, the floor at z = 0 where the floor
//! is level (docs/design.md, "Several cameras"). A floor tag's frame is the
//! tag frame of every tag (x to the printed right, y to the printed top, z
//! out of the printed face): a tag lying face up with `rotation` zero has
//! its printed top towards the world's +y.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::fiducial::tag_corner_points;
use crate::fiducial::Corners;
use crate::geometry::{CameraFrame, CameraFromWorld, Transform, WorldFrame, WorldFromTag};
use crate::number::Limits;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Point3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The world file's format name.
pub const FORMAT: &str = "codewheel-world/1";
/// The camera pose file's format name.
pub const CAMERA_POSE_FORMAT: &str = "codewheel-camera-pose/1";
/// A coordinate of a floor tag or camera, metres: an arena, not a planet.
pub const COORDINATE_M: Limits = Limits::new(-1e4, 1e4, "m");
/// A component of a rotation vector, radians (two turns either way at most).
pub const ROTATION_RAD: Limits = Limits::new(-2.0 * std::f64::consts::TAU, 2.0 * std::f64::consts::TAU, "radians");
/// A floor tag's size: the edge of its outer black square.
pub const FLOOR_TAG_SIZE_M: Limits = Limits::new(0.005, 10.0, "m");
/// An uncertainty or an error of a camera pose file.
pub const UNCERTAINTY: Limits = Limits::new(0.0, 1e6, "");

/// A camera's pose in the world: camera coordinates to world coordinates.
pub type WorldFromCamera = Transform<WorldFrame, CameraFrame>;

/// One camera of several, as its readers name and place it: its name (the
/// readings' `camera`, the ROS 2 camera frame and the transforms'
/// children `NAME/ROBOT`) and, when it was located (`world locate`), its
/// pose in the world.
#[derive(Clone, Debug)]
pub struct CameraPlace {
    /// The camera's name.
    pub name: String,
    /// Camera to world, when the camera was located.
    pub world_from_camera: Option<WorldFromCamera>,
}

/// One tag fixed in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct FloorTag {
    /// Tag id (tag36h11).
    pub id: i32,
    /// Edge of the outer black square, metres.
    pub size: f64,
    /// The tag's pose in the world.
    pub world_from_tag: WorldFromTag,
}

impl FloorTag {
    /// The tag's outer corners in the world, in the printed order
    /// (top-left, top-right, bottom-right, bottom-left).
    pub fn corners(&self) -> [Point3<f64>; 4] {
        tag_corner_points(self.size).map(|c| self.world_from_tag.apply(&c))
    }

    /// The tag's centre in the world.
    pub fn centre(&self) -> Point3<f64> {
        self.world_from_tag.apply(&Point3::origin())
    }
}

/// The floor tags of an arena (`world.yaml`).
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    /// The tags, by id.
    pub tags: BTreeMap<i32, FloorTag>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldFile {
    format: String,
    tag_family: String,
    tags: Vec<TagEntry>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TagEntry {
    id: i32,
    size: f64,
    position: [f64; 3],
    rotation: [f64; 3],
}

/// Checks a position and a rotation vector as a file gives them.
fn check_pose(position: &[f64; 3], rotation: &[f64; 3]) -> std::result::Result<(), String> {
    for v in position {
        COORDINATE_M.check(*v).map_err(|e| format!("position: {e}"))?;
    }
    for v in rotation {
        ROTATION_RAD.check(*v).map_err(|e| format!("rotation (a rotation vector, axis times angle): {e}"))?;
    }
    Ok(())
}

impl World {
    /// Reads a world file (YAML; JSON is YAML too).
    ///
    /// # Errors
    /// When the file cannot be read, is malformed, has another format or
    /// family, names a tag twice, or gives a size, position or rotation
    /// that is not a number of sense.
    pub fn load(path: impl AsRef<Path>) -> Result<World> {
        let path = path.as_ref();
        let bad = |reason: String| Error::InvalidWorld { path: path.into(), reason };
        let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES, "world")?;
        let file: WorldFile = serde_yaml_ng::from_str(&text).map_err(|e| bad(format!("malformed YAML: {e}")))?;
        World::from_file(file).map_err(bad)
    }

    /// A world from its file's text.
    ///
    /// # Errors
    /// As [`World::load`], the reason alone.
    pub fn from_yaml(text: &str) -> std::result::Result<World, String> {
        let file: WorldFile = serde_yaml_ng::from_str(text).map_err(|e| format!("malformed YAML: {e}"))?;
        World::from_file(file)
    }

    fn from_file(file: WorldFile) -> std::result::Result<World, String> {
        if file.format != FORMAT {
            return Err(format!("format is {:?}, expected {FORMAT:?}", file.format));
        }
        if file.tag_family != "tag36h11" {
            return Err(format!("tag_family {:?}: only tag36h11 is read", file.tag_family));
        }
        if file.tags.is_empty() {
            return Err("lists no tags".into());
        }
        let count = crate::fiducial::tag36h11_count() as i32;
        let mut tags = BTreeMap::new();
        for t in file.tags {
            let at = format!("tag {}", t.id);
            if !(0..count).contains(&t.id) {
                return Err(format!("{at}: tag36h11 ids are 0..{}", count - 1));
            }
            FLOOR_TAG_SIZE_M.check(t.size).map_err(|e| format!("{at}: size: {e}"))?;
            check_pose(&t.position, &t.rotation).map_err(|e| format!("{at}: {e}"))?;
            let tag = FloorTag { id: t.id, size: t.size, world_from_tag: WorldFromTag::from_rvec_tvec(t.rotation, t.position) };
            if tags.insert(t.id, tag).is_some() {
                return Err(format!("{at} is listed twice"));
            }
        }
        Ok(World { tags })
    }

    /// The file's text (YAML, one tag a line).
    pub fn to_yaml(&self) -> String {
        let mut s = format!("format: {FORMAT}\ntag_family: tag36h11\ntags:\n");
        for t in self.tags.values() {
            let (r, p) = t.world_from_tag.rvec_tvec();
            s += &format!(
                "  - {{id: {}, size: {}, position: [{}, {}, {}], rotation: [{}, {}, {}]}}\n",
                t.id,
                t.size,
                round(p[0]),
                round(p[1]),
                round(p[2]),
                round(r[0]),
                round(r[1]),
                round(r[2])
            );
        }
        s
    }
}

/// A number as files write it: to the nanometre (or nanoradian), no `-0`.
fn round(v: f64) -> f64 {
    let r = (v * 1e9).round() / 1e9;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

/// A camera's pose in the world, as `world locate` found it.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraPose {
    /// The camera's name (the calibration's `camera_name` unless given).
    pub camera_name: String,
    /// Image size the pose was found at (the calibration's).
    pub image_size: (u32, u32),
    /// Camera to world.
    pub world_from_camera: WorldFromCamera,
    /// One-sigma uncertainty of the camera's centre, metres (the square
    /// root of the covariance's trace).
    pub position_sigma_m: f64,
    /// One-sigma uncertainty of its rotation, degrees.
    pub rotation_sigma_deg: f64,
    /// RMS reprojection error of the floor tags' corners, pixels.
    pub reprojection_error_px: f64,
    /// The floor tags it was found from.
    pub tags: Vec<i32>,
    /// Frames the tags were seen in.
    pub frames: usize,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraPoseFile {
    format: String,
    camera_name: String,
    image_width: u32,
    image_height: u32,
    /// The camera's centre in the world, metres.
    position: [f64; 3],
    /// Rotation vector of the camera frame in the world.
    rotation: [f64; 3],
    position_sigma_m: f64,
    rotation_sigma_deg: f64,
    reprojection_error_px: f64,
    tags: Vec<i32>,
    frames: usize,
}

impl CameraPose {
    /// World to camera (the transform that projects world points).
    pub fn camera_from_world(&self) -> CameraFromWorld {
        self.world_from_camera.inverse()
    }

    /// Reads a camera pose file.
    ///
    /// # Errors
    /// When the file cannot be read, is malformed or of another format, or
    /// its numbers make no pose.
    pub fn load(path: impl AsRef<Path>) -> Result<CameraPose> {
        let path = path.as_ref();
        let bad = |reason: String| Error::InvalidCameraPose { path: path.into(), reason };
        let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES, "camera pose")?;
        let f: CameraPoseFile = serde_yaml_ng::from_str(&text).map_err(|e| bad(format!("malformed YAML: {e}")))?;
        if f.format != CAMERA_POSE_FORMAT {
            return Err(bad(format!("format is {:?}, expected {CAMERA_POSE_FORMAT:?} (written by `codewheel world locate`)", f.format)));
        }
        check_pose(&f.position, &f.rotation).map_err(bad)?;
        if f.camera_name.trim().is_empty() {
            return Err(bad("camera_name is empty".into()));
        }
        for (v, what) in [
            (f.position_sigma_m, "position_sigma_m"),
            (f.rotation_sigma_deg, "rotation_sigma_deg"),
            (f.reprojection_error_px, "reprojection_error_px"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(format!("{what} {v} must be a number >= 0")));
            }
        }
        if f.image_width == 0 || f.image_height == 0 {
            return Err(bad("image_width and image_height must be above 0".into()));
        }
        Ok(CameraPose {
            camera_name: f.camera_name,
            image_size: (f.image_width, f.image_height),
            world_from_camera: WorldFromCamera::from_rvec_tvec(f.rotation, f.position),
            position_sigma_m: f.position_sigma_m,
            rotation_sigma_deg: f.rotation_sigma_deg,
            reprojection_error_px: f.reprojection_error_px,
            tags: f.tags,
            frames: f.frames,
        })
    }

    /// The file's text (YAML).
    pub fn to_yaml(&self) -> String {
        let (r, p) = self.world_from_camera.rvec_tvec();
        let f = CameraPoseFile {
            format: CAMERA_POSE_FORMAT.into(),
            camera_name: self.camera_name.clone(),
            image_width: self.image_size.0,
            image_height: self.image_size.1,
            position: p.map(round),
            rotation: r.map(round),
            position_sigma_m: round(self.position_sigma_m),
            rotation_sigma_deg: round(self.rotation_sigma_deg),
            reprojection_error_px: (self.reprojection_error_px * 1e4).round() / 1e4,
            tags: self.tags.clone(),
            frames: self.frames,
        };
        let body = serde_yaml_ng::to_string(&f).unwrap_or_default();
        format!(
            "# The camera's pose in the world of its floor tags (codewheel world locate).\n\
             # position: the camera's centre (metres); rotation: the rotation vector of the\n\
             # camera frame (x right, y down, z forward) in the world frame.\n{body}"
        )
    }

    /// Checks that the pose was found for a camera of `camera`'s image size.
    ///
    /// # Errors
    /// When the sizes differ (another camera's pose, or another calibration).
    pub fn check_camera(&self, camera: &Camera, path: &Path) -> Result<()> {
        if self.image_size != (camera.width, camera.height) {
            return Err(Error::InvalidCameraPose {
                path: path.into(),
                reason: format!(
                    "found for {}x{} images, the calibration is {}x{}",
                    self.image_size.0, self.image_size.1, camera.width, camera.height
                ),
            });
        }
        Ok(())
    }
}

/// A tag seen in one frame: its id and corners (pixels, printed order).
#[derive(Clone, Debug, PartialEq)]
pub struct Sighting {
    /// Tag id.
    pub id: i32,
    /// Corners, pixels, top-left, top-right, bottom-right, bottom-left of the printed tag.
    pub corners: Corners,
}

/// How strict [`locate`] is.
#[derive(Clone, Copy, Debug)]
pub struct LocateOptions {
    /// Fewest distinct floor tags to locate from: 3 lets a moved tag be
    /// named; 2 notices only a large move (two small tags fit each other's
    /// error by tilting the pose).
    pub min_tags: usize,
    /// Largest RMS error of one tag's corners against the pose the other
    /// tags give, pixels: above it the tag is taken to have moved.
    pub max_error_px: f64,
}

impl Default for LocateOptions {
    fn default() -> Self {
        LocateOptions { min_tags: 3, max_error_px: 2.0 }
    }
}

/// One floor tag's corners, averaged over the frames it was seen in.
struct Seen<'a> {
    tag: &'a FloorTag,
    corners: Corners,
    frames: usize,
}

/// Locates the camera from the floor tags of `world` seen in `frames`
/// (each frame's sightings; the camera stands still). Each tag's corners
/// are averaged over the frames it is seen in, the pose is fitted to all
/// tags' corners at once (Gauss-Newton on the reprojection error, started
/// from the most seen tag's own pose), and its uncertainty is the fit's
/// covariance at the residuals' spread.
///
/// # Errors
/// When fewer than `options.min_tags` of the world's tags are seen, or a
/// tag's corners disagree with the pose the others give by more than
/// `options.max_error_px` (the tag is named, with where it seems to be).
pub fn locate(camera: &Camera, world: &World, frames: &[Vec<Sighting>], options: &LocateOptions) -> Result<CameraPose> {
    let mut sums: BTreeMap<i32, ([[f64; 2]; 4], usize)> = BTreeMap::new();
    for frame in frames {
        for s in frame.iter().filter(|s| world.tags.contains_key(&s.id)) {
            let e = sums.entry(s.id).or_insert(([[0.0; 2]; 4], 0));
            for (acc, c) in e.0.iter_mut().zip(&s.corners) {
                acc[0] += c[0];
                acc[1] += c[1];
            }
            e.1 += 1;
        }
    }
    let seen: Vec<Seen> = sums
        .iter()
        .filter_map(|(id, (sum, n))| {
            let tag = world.tags.get(id)?;
            let corners = Corners(sum.map(|c| [c[0] / *n as f64, c[1] / *n as f64]));
            Some(Seen { tag, corners, frames: *n })
        })
        .collect();
    let min_tags = options.min_tags.max(1);
    if seen.len() < min_tags {
        let ids: Vec<String> = seen.iter().map(|s| s.tag.id.to_string()).collect();
        return Err(Error::Locate(format!(
            "{} of the world's {} floor tags seen in {} frames ({}); at least {min_tags} are needed",
            seen.len(),
            world.tags.len(),
            frames.len(),
            if ids.is_empty() { "none".to_string() } else { format!("tag {}", ids.join(", ")) }
        )));
    }
    let all: Vec<&Seen> = seen.iter().collect();
    let fit = fit_pose(camera, &all)?;
    // A moved tag: its corners against the pose of the others.
    if seen.len() >= 3 {
        // The tag whose leaving out makes the others agree best is the suspect.
        let mut best: Option<(usize, f64, f64, CameraFromWorld)> = None;
        for k in 0..seen.len() {
            let others: Vec<&Seen> = seen.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, s)| s).collect();
            let Ok(f) = fit_pose(camera, &others) else { continue };
            if best.as_ref().is_none_or(|b| f.rms_px < b.2) {
                best = Some((k, rms(camera, &f.pose, &[&seen[k]]), f.rms_px, f.pose));
            }
        }
        if fit.rms_px > options.max_error_px && best.as_ref().is_none_or(|b| b.2 > options.max_error_px) {
            return Err(Error::Locate(format!(
                "the floor tags disagree ({:.1} px RMS, at most {} px), and no one tag explains it: several have moved, or the calibration is not this camera's",
                fit.rms_px, options.max_error_px
            )));
        }
        let worst = best.filter(|b| b.1 > options.max_error_px).map(|b| (b.0, b.1, b.3));
        if let Some((k, e, pose)) = worst {
            let s = &seen[k];
            let found = seen_centre(camera, &pose, s)
                .map(|p| {
                    let d = p - s.tag.centre();
                    format!(
                        "; the others put it at [{:.3}, {:.3}, {:.3}] m, {:.3} m from where the world file has it",
                        p.x,
                        p.y,
                        p.z,
                        d.norm()
                    )
                })
                .unwrap_or_default();
            return Err(Error::Locate(format!(
                "floor tag {} has moved: its corners are {e:.1} px off the pose the other tags give (at most {} px){found}",
                s.tag.id, options.max_error_px
            )));
        }
    } else if seen.len() == 2 {
        let e = seen.iter().map(|s| rms(camera, &fit.pose, &[s])).fold(0.0, f64::max);
        if e > options.max_error_px {
            return Err(Error::Locate(format!(
                "floor tags {} and {} disagree ({e:.1} px, at most {} px): one of them has moved, or its entry is wrong; with a third tag in view the moved one is named",
                seen[0].tag.id, seen[1].tag.id, options.max_error_px
            )));
        }
    }
    Ok(CameraPose {
        camera_name: camera.name.clone(),
        image_size: (camera.width, camera.height),
        world_from_camera: fit.pose.inverse(),
        position_sigma_m: fit.position_sigma_m,
        rotation_sigma_deg: fit.rotation_sigma_rad.to_degrees(),
        reprojection_error_px: fit.rms_px,
        tags: seen.iter().map(|s| s.tag.id).collect(),
        frames: seen.iter().map(|s| s.frames).max().unwrap_or(0),
    })
}

/// Where the tag's corners, seen from `pose`, put its centre: the mean of
/// the corners' rays on the tag's own plane.
fn seen_centre(camera: &Camera, pose: &CameraFromWorld, s: &Seen) -> Option<Point3<f64>> {
    let wfc = pose.inverse();
    let origin = wfc.apply(&Point3::origin());
    let normal = s.tag.world_from_tag.apply_vector(&Vector3::z());
    let on_plane = s.tag.centre();
    let mut sum = Vector3::zeros();
    for c in &s.corners {
        let d = wfc.apply_vector(&camera.ray(c[0], c[1]));
        let t = (on_plane - origin).dot(&normal) / d.dot(&normal);
        if !(t.is_finite() && t > 0.0) {
            return None;
        }
        sum += (origin + d * t).coords;
    }
    Some(Point3::from(sum / 4.0))
}

struct Fit {
    pose: CameraFromWorld,
    rms_px: f64,
    position_sigma_m: f64,
    rotation_sigma_rad: f64,
}

/// The residuals (pixels) of the tags' corners at `pose`; `None` where a
/// corner falls behind the camera.
fn residuals(camera: &Camera, pose: &CameraFromWorld, seen: &[&Seen]) -> Option<DVector<f64>> {
    let mut r = Vec::with_capacity(seen.len() * 8);
    for s in seen {
        for (w, c) in s.tag.corners().iter().zip(&s.corners) {
            let p = camera.project(&pose.apply(w).coords)?;
            r.push(p.x - c[0]);
            r.push(p.y - c[1]);
        }
    }
    Some(DVector::from_vec(r))
}

fn rms(camera: &Camera, pose: &CameraFromWorld, seen: &[&Seen]) -> f64 {
    residuals(camera, pose, seen).map_or(f64::INFINITY, |r| (r.norm_squared() / (r.len() / 2) as f64).sqrt())
}

/// `pose` moved by `d`: rotation vector `d[0..3]` applied on the left, translation added.
fn nudge(pose: &CameraFromWorld, d: &Vector6<f64>) -> CameraFromWorld {
    let iso = pose.isometry();
    let rot = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])) * iso.rotation;
    let t = iso.translation.vector + Vector3::new(d[3], d[4], d[5]);
    CameraFromWorld::from_isometry(nalgebra::Isometry3::from_parts(t.into(), rot))
}

/// The residuals' Jacobian by central differences.
fn jacobian(camera: &Camera, pose: &CameraFromWorld, seen: &[&Seen], m: usize) -> Option<DMatrix<f64>> {
    let mut j = DMatrix::zeros(m, 6);
    for k in 0..6 {
        let h = if k < 3 { 1e-7 } else { 1e-7 * pose.translation().norm().max(1.0) };
        let mut d = Vector6::zeros();
        d[k] = h;
        let plus = residuals(camera, &nudge(pose, &d), seen)?;
        let minus = residuals(camera, &nudge(pose, &(-d)), seen)?;
        j.set_column(k, &((plus - minus) / (2.0 * h)));
    }
    Some(j)
}

/// The pose that fits the tags' corners best, with its uncertainty.
fn fit_pose(camera: &Camera, seen: &[&Seen]) -> Result<Fit> {
    // Start from the most seen (then largest) tag's own pose.
    let first = seen
        .iter()
        .max_by(|a, b| (a.frames, a.tag.size).partial_cmp(&(b.frames, b.tag.size)).unwrap_or(std::cmp::Ordering::Equal))
        .ok_or_else(|| Error::Locate("no floor tag seen".into()))?;
    let start = crate::fiducial::tag_pose(camera, &first.corners, first.tag.size)?;
    let mut pose: CameraFromWorld = start.pose * first.tag.world_from_tag.inverse();
    let unusable = || Error::Locate("the floor tags' corners give no pose in front of the camera".into());
    let mut r = residuals(camera, &pose, seen).ok_or_else(unusable)?;
    let m = r.len();
    let mut lambda = 1e-3;
    for _ in 0..50 {
        let j = jacobian(camera, &pose, seen, m).ok_or_else(unusable)?;
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..10 {
            let a: Matrix6<f64> = Matrix6::from_iterator(jtj.iter().copied())
                + Matrix6::from_diagonal(&Vector6::from_iterator(jtj.diagonal().iter().map(|v| v * lambda + 1e-12)));
            let Some(step) = a.lu().solve(&-Vector6::from_iterator(g.iter().copied())) else { break };
            let trial = nudge(&pose, &step);
            if let Some(rt) = residuals(camera, &trial, seen) {
                if rt.norm_squared() < r.norm_squared() {
                    let small = step.norm() < 1e-12;
                    pose = trial;
                    r = rt;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = !small;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let j = jacobian(camera, &pose, seen, m).ok_or_else(unusable)?;
    let jtj = Matrix6::from_iterator((j.transpose() * &j).iter().copied());
    let dof = m.saturating_sub(6).max(1) as f64;
    // The residuals' spread, at least a hundredth of a pixel (corners are
    // never known better), gives the covariance of the six parameters.
    let sigma2 = (r.norm_squared() / dof).max(1e-4);
    let cov = jtj.try_inverse().map(|c| c * sigma2).unwrap_or_else(|| Matrix6::from_element(f64::INFINITY));
    // The centre -R^T t, moved by each parameter.
    let centre = |p: &CameraFromWorld| p.inverse().translation();
    let mut jc = nalgebra::Matrix3x6::zeros();
    for k in 0..6 {
        let mut d = Vector6::zeros();
        d[k] = 1e-7;
        jc.set_column(k, &((centre(&nudge(&pose, &d)) - centre(&nudge(&pose, &(-d)))) / 2e-7));
    }
    let cov_c: Matrix3<f64> = jc * cov * jc.transpose();
    let rot_trace = cov[(0, 0)] + cov[(1, 1)] + cov[(2, 2)];
    Ok(Fit {
        pose,
        rms_px: (r.norm_squared() / (m / 2) as f64).sqrt(),
        position_sigma_m: cov_c.trace().max(0.0).sqrt(),
        rotation_sigma_rad: rot_trace.max(0.0).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world_text(tags: &str) -> String {
        format!("format: {FORMAT}\ntag_family: tag36h11\ntags:\n{tags}")
    }

    fn parse(text: &str) -> std::result::Result<World, String> {
        let f: WorldFile = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
        World::from_file(f)
    }

    #[test]
    fn the_issues_example_reads() {
        let w = parse(&world_text("  - {id: 10, size: 0.08, position: [0.40, 0.25, 0.0], rotation: [0.0, 0.0, 0.0]}\n")).unwrap();
        let t = &w.tags[&10];
        assert!((t.centre() - Point3::new(0.4, 0.25, 0.0)).norm() < 1e-12);
        // Printed top-left corner: -x, +y of the tag, which lies face up.
        let c = t.corners();
        assert!((c[0] - Point3::new(0.36, 0.29, 0.0)).norm() < 1e-12, "{:?}", c[0]);
        assert_eq!(parse(&w.to_yaml()).unwrap(), w);
    }

    #[test]
    fn bad_worlds_are_refused_with_why() {
        let one = |e: &str| world_text(&format!("  - {e}\n"));
        for (text, why) in [
            (one("{id: 10, size: 0.08, position: [0, 0, 0], rotation: [0, 0, 0]}").replace("world/1", "world/2"), "expected"),
            (one("{id: 10, size: 0.08, position: [0, 0, 0], rotation: [0, 0, 0]}").replace("36h11", "25h9"), "tag36h11"),
            (one("{id: 10, size: -0.08, position: [0, 0, 0], rotation: [0, 0, 0]}"), "size"),
            (one("{id: 10, size: .nan, position: [0, 0, 0], rotation: [0, 0, 0]}"), "size"),
            (one("{id: 10, size: 0.08, position: [1e300, 0, 0], rotation: [0, 0, 0]}"), "position"),
            (one("{id: 10, size: 0.08, position: [0, 0, 0], rotation: [.inf, 0, 0]}"), "rotation"),
            (one("{id: 9999, size: 0.08, position: [0, 0, 0], rotation: [0, 0, 0]}"), "ids"),
            (one("{id: 10, size: 0.08, position: [0, 0], rotation: [0, 0, 0]}"), "length 3"),
            (one("{id: 10, size: 0.08, position: [0, 0, 0], rotation: [0, 0, 0], colour: red}"), "colour"),
            (world_text("  - {id: 1, size: 0.08, position: [0, 0, 0], rotation: [0, 0, 0]}\n  - {id: 1, size: 0.08, position: [1, 0, 0], rotation: [0, 0, 0]}\n"), "twice"),
            (world_text("  []\n").replace("tags:\n  []", "tags: []"), "no tags"),
        ] {
            let e = parse(&text).expect_err(&text);
            assert!(e.contains(why), "{text}: {e}");
        }
    }

    /// A camera 1 m over a square of four tags, turned a little.
    fn scene() -> (Camera, World, CameraFromWorld) {
        let camera = Camera::centred(640, 480, 600.0, [0.0; 5]);
        let mut text = String::new();
        for (i, (x, y)) in [(-0.3, -0.2), (0.3, -0.2), (0.3, 0.2), (-0.3, 0.2)].iter().enumerate() {
            text += &format!("  - {{id: {}, size: 0.06, position: [{x}, {y}, 0.0], rotation: [0.0, 0.0, {}]}}\n", 20 + i, 0.3 * i as f64);
        }
        let world = parse(&world_text(&text)).unwrap();
        let down = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let wfc =
            WorldFromCamera::from_rotation(nalgebra::Rotation3::from_euler_angles(0.03, -0.02, 0.4) * down, Vector3::new(0.05, -0.03, 1.0));
        (camera, world, wfc.inverse())
    }

    fn sightings(camera: &Camera, world: &World, cfw: &CameraFromWorld, moved: Option<(i32, Vector3<f64>)>) -> Vec<Sighting> {
        world
            .tags
            .values()
            .map(|t| {
                let shift = moved.filter(|m| m.0 == t.id).map_or(Vector3::zeros(), |m| m.1);
                let corners = t.corners().map(|w| {
                    let p = camera.project(&cfw.apply(&(w + shift)).coords).unwrap();
                    [p.x, p.y]
                });
                Sighting { id: t.id, corners: Corners(corners) }
            })
            .collect()
    }

    #[test]
    fn locates_a_camera_from_exact_corners() {
        let (camera, world, cfw) = scene();
        let frames = vec![sightings(&camera, &world, &cfw, None)];
        let pose = locate(&camera, &world, &frames, &LocateOptions::default()).unwrap();
        let truth = cfw.inverse();
        assert!((pose.world_from_camera.translation() - truth.translation()).norm() < 1e-6);
        assert!(pose.world_from_camera.rotation_angle_to(&truth) < 1e-6);
        assert_eq!(pose.tags, vec![20, 21, 22, 23]);
        assert!(pose.reprojection_error_px < 1e-3);
        // The file keeps it.
        let dir = std::env::temp_dir().join(format!("codewheel-world-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cam.yaml");
        std::fs::write(&path, pose.to_yaml()).unwrap();
        let back = CameraPose::load(&path).unwrap();
        assert!((back.world_from_camera.translation() - truth.translation()).norm() < 1e-6);
        assert_eq!(back.tags, pose.tags);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn noisy_corners_give_an_uncertainty_that_covers_the_error() {
        use rand::{Rng, SeedableRng};
        let (camera, world, cfw) = scene();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let frames: Vec<Vec<Sighting>> = (0..5)
            .map(|_| {
                sightings(&camera, &world, &cfw, None)
                    .into_iter()
                    .map(|mut s| {
                        for c in &mut s.corners {
                            c[0] += rng.gen_range(-0.5..0.5);
                            c[1] += rng.gen_range(-0.5..0.5);
                        }
                        s
                    })
                    .collect()
            })
            .collect();
        let pose = locate(&camera, &world, &frames, &LocateOptions::default()).unwrap();
        let err = (pose.world_from_camera.translation() - cfw.inverse().translation()).norm();
        assert!(pose.position_sigma_m > 0.0 && err < 4.0 * pose.position_sigma_m, "error {err} sigma {}", pose.position_sigma_m);
        assert!(err < 0.005, "{err}");
        assert_eq!(pose.frames, 5);
    }

    #[test]
    fn a_moved_tag_is_named_and_too_few_are_refused() {
        let (camera, world, cfw) = scene();
        let moved = vec![sightings(&camera, &world, &cfw, Some((22, Vector3::new(0.05, 0.0, 0.0))))];
        let e = locate(&camera, &world, &moved, &LocateOptions::default()).unwrap_err().to_string();
        assert!(e.contains("floor tag 22 has moved"), "{e}");
        assert!(e.contains("0.050 m from where"), "{e}");
        let two = LocateOptions { min_tags: 2, ..LocateOptions::default() };
        let far = sightings(&camera, &world, &cfw, Some((22, Vector3::new(0.2, 0.0, 0.0))));
        let pair: Vec<Sighting> = far.iter().filter(|s| s.id >= 22).cloned().collect();
        let e = locate(&camera, &world, &[pair], &two).unwrap_err().to_string();
        assert!(e.contains("22 and 23 disagree"), "{e}");
        let exact: Vec<Sighting> = sightings(&camera, &world, &cfw, None).into_iter().filter(|s| s.id >= 22).collect();
        assert!(locate(&camera, &world, std::slice::from_ref(&exact), &two).is_ok());
        let e = locate(&camera, &world, &[exact], &LocateOptions::default()).unwrap_err().to_string();
        assert!(e.contains("2 of the world's 4 floor tags") && e.contains("tag 22, 23") && e.contains("at least 3"), "{e}");
    }
}
