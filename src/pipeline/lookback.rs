//! Looking back (a file's frames): the reading loop holds the last frames
//! read before it writes them, and a robot found again after frames it was
//! missing in is followed back through them.
//!
//! A tag that AprilTag cannot find (a cable over it) is followed by its
//! pattern from its last pose and motion ([`crate::fiducial::PoseEstimator::follow_hidden`]),
//! so a robot already seen is kept under the cable. One never seen, or seen
//! for a single frame (no motion yet), is lost until its tag comes clear.
//! Read forwards, those frames have nothing to follow from; read backwards
//! from where the robot is found, they do. When a robot is posed in the
//! newest [`FOUND_FRAMES`] frames and not in the one before them, a
//! pipeline of that robot alone, with the forward pipeline's settings (its
//! exposure and floor once known), reads the held frames from the newest
//! back, with time running backwards, and each frame it poses the robot in
//! gets that reading. It stops at the first frame it loses the robot in,
//! at one the forward pass posed it in, at a frame that could not be read,
//! or at the oldest frame held.
//!
//! The forward pass is not changed by it: every reading it makes is
//! written as it was made, and the lookback only adds robots to frames
//! that had none of them.

use super::motion::Exposure;
use super::Pipeline;
use crate::camera::Camera;
use crate::error::Result;
use crate::fiducial::pose::tag_corner_points;
use crate::fiducial::Floor;
use crate::geometry::CameraFromTag;
use crate::readings::{FrameRead, RobotReading};
use crate::rig::{Rig, Robot};
use image::GrayImage;
use std::collections::VecDeque;

/// Frames `codewheel read` holds back by default (2 s at 30 frames/s): a
/// robot found again is followed back through up to this many frames.
pub const DEFAULT_LOOKBACK_FRAMES: usize = 60;
/// Most bytes of frames held back: a large frame holds fewer (1080p's 60
/// frames take 124 MB; 4K holds 16 frames).
pub const MAX_HELD_BYTES: usize = 128 << 20;
/// Frames in a row a robot is posed in, after a frame without it, before
/// it is followed back from them: the second gives the motion that a tag
/// followed hidden needs.
pub const FOUND_FRAMES: usize = 2;

/// A frame read and not yet written.
#[derive(Debug)]
pub struct Held {
    /// The frame's number.
    pub frame: u64,
    /// Its time, seconds.
    pub time_s: f64,
    /// Its image; `None` for a frame that could not be read.
    pub image: Option<GrayImage>,
    /// What the pipeline read in it, and what the lookback added.
    pub read: FrameRead,
}

/// The frames to hold for `asked` frames of `width` x `height` pixels:
/// `asked`, or fewer when they would take more than [`MAX_HELD_BYTES`].
pub fn frames_to_hold(asked: usize, width: u32, height: u32) -> usize {
    let bytes = (width as usize).saturating_mul(height as usize).max(1);
    asked.min(MAX_HELD_BYTES / bytes)
}

/// Whether `held` has a reading of the robot with tag `tag_id`.
fn has_robot(held: &Held, tag_id: i32) -> bool {
    held.read.readings.robots.iter().any(|r| r.tag_id == tag_id)
}

/// After `held`'s newest frame was read by `pipeline`: every robot of its
/// rig posed in the newest [`FOUND_FRAMES`] frames and not in the one
/// before them is followed back (the module's text). Each held frame
/// carries something of its own (`E`) that this leaves alone. Returns the
/// robot-frames added.
///
/// # Errors
/// When the robot's own pipeline cannot be made.
pub fn look_back<E>(pipeline: &Pipeline, held: &mut VecDeque<(Held, E)>) -> Result<u64> {
    let n = held.len();
    if n <= FOUND_FRAMES {
        return Ok(0);
    }
    let before = &held[n - FOUND_FRAMES - 1].0;
    if before.image.is_none() {
        return Ok(0);
    }
    let mut added = 0;
    for k in 0..pipeline.rig().robots.len() {
        let id = pipeline.rig().robots[k].tag_id;
        let found = (n - FOUND_FRAMES..n).all(|i| has_robot(&held[i].0, id));
        if found && !has_robot(&held[n - FOUND_FRAMES - 1].0, id) {
            added += follow_back(pipeline, k, held)?;
        }
    }
    Ok(added)
}

/// Follows robot `k` of `pipeline`'s rig back through `held` from its
/// newest frame, adding its readings to the frames without it. Returns
/// how many it added.
fn follow_back<E>(pipeline: &Pipeline, k: usize, held: &mut VecDeque<(Held, E)>) -> Result<u64> {
    let rig = pipeline.rig();
    let robot = &rig.robots[k];
    let alone = Rig { tag_family: rig.tag_family.clone(), robots: vec![robot.clone()] };
    let mut config = pipeline.config().clone();
    config.threads = 1;
    if let Some(e) = pipeline.exposure_s() {
        config.exposure = Exposure::Given(e);
    }
    if let Some(f) = pipeline.floor_prior() {
        config.floor = Floor::Given(f.normal);
    }
    let mut back = Pipeline::new(pipeline.camera().clone(), alone, config)?;
    let n = held.len();
    let (mut added, mut posed_run) = (0, 0);
    for i in (0..n).rev() {
        let h = &mut held[i].0;
        let Some(image) = h.image.as_ref() else { break };
        // Time runs backwards: the motion between frames is the same, reversed.
        let Ok(read) = back.process(h.frame, -h.time_s, image) else { break };
        if i >= n - FOUND_FRAMES {
            continue;
        }
        // Through a frame the forward pass posed the robot in (a single
        // sighting between hidden stretches), on to the frames before it;
        // not past frames where it was posed in a row, from which the
        // frames before were looked back through already.
        if has_robot(h, robot.tag_id) {
            posed_run += 1;
            if posed_run >= FOUND_FRAMES {
                break;
            }
            continue;
        }
        posed_run = 0;
        // A tag that reaches the image's edge is a robot coming into view,
        // not one hidden: what is left of it poses it poorly.
        let Some(reading) = read.readings.robots.into_iter().next().filter(|r| tag_in_image(pipeline.camera(), robot, r)) else { break };
        insert_robot(rig, h, reading, read.windows, k);
        added += 1;
    }
    Ok(added)
}

/// Whether the tag of `robot`, where `reading` poses it, lies wholly
/// inside `camera`'s image, a pixel in from its edges.
fn tag_in_image(camera: &Camera, robot: &Robot, reading: &RobotReading) -> bool {
    let pose = CameraFromTag::from_rvec_tvec(reading.rvec, reading.tvec);
    let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
    tag_corner_points(robot.tag_size)
        .iter()
        .all(|c| camera.project(&pose.apply(c).coords).is_some_and(|p| p.x >= 1.0 && p.y >= 1.0 && p.x <= w - 1.0 && p.y <= h - 1.0))
}

/// Adds robot `k`'s `reading` and its wheels' `windows` (numbered as the
/// robot alone's) to `held`, in rig order.
fn insert_robot(rig: &Rig, held: &mut Held, reading: RobotReading, windows: Vec<crate::readings::WheelWindow>, k: usize) {
    let index_of = |r: &RobotReading| rig.robots.iter().position(|x| x.tag_id == r.tag_id).unwrap_or(usize::MAX);
    let robots = &mut held.read.readings.robots;
    let at = robots.iter().position(|r| index_of(r) > k).unwrap_or(robots.len());
    robots.insert(at, reading);
    let all = &mut held.read.windows;
    all.extend(windows.into_iter().map(|w| crate::readings::WheelWindow { robot: k, ..w }));
    all.sort_by_key(|w| (w.robot, w.wheel));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_large_frame_holds_fewer() {
        assert_eq!(frames_to_hold(60, 640, 480), 60);
        assert_eq!(frames_to_hold(0, 640, 480), 0);
        assert_eq!(frames_to_hold(60, 3840, 2160), MAX_HELD_BYTES / (3840 * 2160));
        assert!(frames_to_hold(60, 3840, 2160) > FOUND_FRAMES);
    }
}
