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
//! back, with time running backwards, and each frame without the robot that
//! it poses the robot in gets that reading. It goes on through a frame the
//! forward pass posed the robot in alone (a single sighting between two
//! hidden stretches) and stops at the first frame it loses the robot in or
//! poses its tag reaching the image's edge (a robot coming into view), at
//! [`FOUND_FRAMES`] frames in a row that the forward pass posed it in (the
//! frames before those were looked back through when they were read), at a
//! frame that could not be read, or at the oldest frame held.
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
use crate::readings::{FrameRead, RobotReading, WheelWindow};
use crate::rig::{Rig, Robot};
use image::GrayImage;
use std::collections::VecDeque;

/// Frames `codewheel read` holds by default (2 s at 30 frames/s), the
/// newest among them: a robot found again in the newest is followed back
/// through the others.
pub const DEFAULT_LOOKBACK_FRAMES: usize = 60;
/// Most bytes of frames held back: a large frame holds fewer (1080p's 60
/// frames take 124 MB; 4K holds 16 frames).
pub const MAX_HELD_BYTES: usize = 128 << 20;
/// Frames in a row a robot is posed in, after a frame without it, before
/// it is followed back from them: the second gives the motion that a tag
/// followed hidden needs.
pub const FOUND_FRAMES: usize = 2;
/// Fewest frames a lookback holds: the frames a robot is found in and one
/// before them.
pub const MIN_LOOKBACK_FRAMES: usize = FOUND_FRAMES + 1;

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

/// The frames to hold for `asked` frames of `width` x `height` pixels
/// (the newest, looked back from, among them): `asked`, or fewer when
/// they would take more than [`MAX_HELD_BYTES`].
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
fn insert_robot(rig: &Rig, held: &mut Held, reading: RobotReading, windows: Vec<WheelWindow>, k: usize) {
    let index_of = |r: &RobotReading| rig.robots.iter().position(|x| x.tag_id == r.tag_id).unwrap_or(usize::MAX);
    let robots = &mut held.read.readings.robots;
    let at = robots.iter().position(|r| index_of(r) > k).unwrap_or(robots.len());
    robots.insert(at, reading);
    let all = &mut held.read.windows;
    all.extend(windows.into_iter().map(|w| WheelWindow { robot: k, ..w }));
    all.sort_by_key(|w| (w.robot, w.wheel));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readings::FrameReadings;

    #[test]
    fn a_robot_followed_back_goes_in_rig_order_with_its_windows() {
        let demo = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/demo/rig.json")).unwrap();
        let robot = |id: i32| crate::rig::Robot { name: format!("r{id}"), tag_id: id, ..demo.robots[0].clone() };
        let rig = Rig { tag_family: demo.tag_family.clone(), robots: vec![robot(4), robot(7), robot(9)] };
        let reading = |id: i32| RobotReading::posed(&format!("r{id}"), id, [0.0; 3], [0.0, 0.0, 1.0], Vec::new());
        let window = |robot: usize, wheel: usize| WheelWindow {
            robot,
            wheel,
            window: crate::projection::Window {
                alpha_start: 0.0,
                per_bit: 3,
                len: 0,
                lines: 1,
                points: Vec::new(),
                valid: Vec::new(),
                facing: 1.0,
            },
        };
        let readings = FrameReadings { robots: vec![reading(4), reading(9)], ..FrameReadings::default() };
        let windows = vec![window(0, 0), window(0, 1), window(2, 0), window(2, 1)];
        let mut held = Held { frame: 3, time_s: 0.1, image: None, read: FrameRead { readings, windows } };
        // The robot alone numbers its windows 0.
        insert_robot(&rig, &mut held, reading(7), vec![window(0, 0), window(0, 1)], 1);
        let ids: Vec<i32> = held.read.readings.robots.iter().map(|r| r.tag_id).collect();
        assert_eq!(ids, [4, 7, 9]);
        let at: Vec<(usize, usize)> = held.read.windows.iter().map(|w| (w.robot, w.wheel)).collect();
        assert_eq!(at, [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)]);
        assert!(has_robot(&held, 7) && !has_robot(&held, 5));
    }

    #[test]
    fn a_large_frame_holds_fewer() {
        assert_eq!(frames_to_hold(60, 640, 480), 60);
        assert_eq!(frames_to_hold(0, 640, 480), 0);
        assert_eq!(frames_to_hold(60, 3840, 2160), MAX_HELD_BYTES / (3840 * 2160));
        assert!(frames_to_hold(60, 3840, 2160) > FOUND_FRAMES);
    }
}
