//! What the simulator renders in each frame: where every robot stands, how
//! its wheels are turned, how it moves during the exposure, and what hides
//! parts of it. Frames come from a seeded random generator (positions in
//! view, any yaw, small tilt), from a smooth trajectory (robots driving
//! circles, wheels rolling without slip), or from a scene file.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::geometry::{CameraFromWorld, WorldFromTag};
use crate::rig::Rig;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use serde::Deserialize;
use std::collections::HashMap;
use std::f64::consts::TAU;
use std::path::Path;

/// Largest tilt of a random robot away from upright (radians): "small tilt".
pub const MAX_TILT_RAD: f64 = 0.07;
/// Pixels kept clear between a robot's outline and the image border.
const BORDER_PX: f64 = 6.0;
/// Attempts at placing the robots before giving up.
const PLACEMENT_TRIES: usize = 2000;

/// A sphere (tag frame) standing in for anything that hides part of a wheel.
#[derive(Clone, Debug, PartialEq)]
pub struct Sphere {
    /// Centre in the tag frame (metres).
    pub center: Vector3<f64>,
    /// Radius (metres).
    pub radius: f64,
}

/// Height of a cable over the floor unless told (metres): above the
/// robots, below the camera.
pub const CABLE_HEIGHT_M: f64 = 0.25;
/// Thickness of a cable (metres): a mains or USB lead.
pub const CABLE_DIAMETER_M: f64 = 0.008;

/// A straight cable strung across the arena (world frame), hiding whatever
/// passes under it: the tag, the treads, the floor.
#[derive(Clone, Debug, PartialEq)]
pub struct Cable {
    /// A point on its axis (metres).
    pub point: Point3<f64>,
    /// Its direction (horizontal).
    pub direction: nalgebra::Unit<Vector3<f64>>,
    /// Its radius (metres).
    pub radius: f64,
}

impl Cable {
    /// A cable of `diameter` strung level at `height` over the floor point
    /// `(x, y)`, running along `heading` (radians from the world's x axis).
    pub fn across(x: f64, y: f64, heading: f64, height: f64, diameter: f64) -> Self {
        Cable {
            point: Point3::new(x, y, height),
            direction: nalgebra::Unit::new_normalize(Vector3::new(heading.cos(), heading.sin(), 0.0)),
            radius: diameter / 2.0,
        }
    }

    /// Where the ray `o + t d` (world frame) enters the cable: `t > 0`.
    pub fn hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        crate::geometry::ray_cylinder(&(o - self.point), d, &self.direction, self.radius).filter(|&t| t > 0.0)
    }

    /// Whether the ray `o + t d` passes within `radius + slack * t |d|` of
    /// the cable's axis: `slack` is an angle (radians), a few pixels' worth,
    /// so that every pixel the cable may touch is looked at closely.
    pub fn passes_near(&self, o: &Point3<f64>, d: &Vector3<f64>, slack: f64) -> bool {
        let u = self.direction.into_inner();
        let w0 = o - self.point;
        let (a, b, dd, e) = (d.dot(d), d.dot(&u), d.dot(&w0), u.dot(&w0));
        let denom = a - b * b;
        if denom <= 1e-18 {
            return (w0 - u * e).norm() <= self.radius;
        }
        let t = ((b * e - dd) / denom).max(0.0);
        let s = (a * e - b * dd) / denom;
        (w0 + d * t - u * s).norm() <= self.radius + slack * t * a.sqrt()
    }
}

/// One robot at one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotState {
    /// Index into the rig's robots.
    pub robot: usize,
    /// Pose at the frame time.
    pub world_from_tag: WorldFromTag,
    /// Wheel angles (radians), in the rig's wheel order.
    pub wheel_angles: Vec<f64>,
    /// Velocity of the tag origin in the world (m/s), for motion blur.
    pub velocity: Vector3<f64>,
    /// Turn rate about the world's vertical (rad/s).
    pub yaw_rate: f64,
    /// Wheel angle rates (rad/s).
    pub wheel_rates: Vec<f64>,
    /// Occluders over the wheels.
    pub occluders: Vec<Sphere>,
}

impl RobotState {
    /// The pose `dt` seconds after the frame time, moving with the state's velocities.
    pub fn world_from_tag_at(&self, dt: f64) -> WorldFromTag {
        if dt == 0.0 || (self.velocity.norm() == 0.0 && self.yaw_rate == 0.0) {
            return self.world_from_tag;
        }
        let iso = self.world_from_tag.isometry();
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw_rate * dt);
        let t = iso.translation.vector + self.velocity * dt;
        WorldFromTag::from_isometry(Isometry3::from_parts(Translation3::from(t), turn * iso.rotation))
    }
}

/// One frame's scene.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameState {
    /// Time (seconds).
    pub time_s: f64,
    /// Robots in view.
    pub robots: Vec<RobotState>,
}

/// Camera looking at the world origin from `height` metres, tilted by
/// `tilt_rad` from straight down (about the camera's x axis); with no tilt
/// the image's x runs along the world's x and its y against the world's y.
pub fn camera_pose(height: f64, tilt_rad: f64) -> CameraFromWorld {
    let centre = Vector3::new(0.0, -height * tilt_rad.sin(), height * tilt_rad.cos());
    let forward = (-centre).normalize();
    let right = Vector3::x();
    let down = forward.cross(&right);
    // Rows of R (camera from world) are the camera axes in world coordinates.
    let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]));
    CameraFromWorld::from_rotation(r, -(r * centre))
}

/// Whether the robot's outline (body and wheels), posed as given, projects
/// inside the image with a margin.
pub fn in_view(camera: &Camera, cfw: &CameraFromWorld, rig: &Rig, robot: usize, pose: &WorldFromTag) -> bool {
    let r = &rig.robots[robot];
    outline(rig, robot).iter().all(|p| {
        let _ = r;
        camera.project(&cfw.apply(&pose.apply(p)).coords).is_some_and(|q| {
            q.x >= BORDER_PX
                && q.y >= BORDER_PX
                && q.x <= f64::from(camera.width) - 1.0 - BORDER_PX
                && q.y <= f64::from(camera.height) - 1.0 - BORDER_PX
        })
    })
}

/// Corners of a box around the robot's body and wheels (tag frame).
fn outline(rig: &Rig, robot: usize) -> Vec<Point3<f64>> {
    let r = &rig.robots[robot];
    let (mut lo, mut hi) = (r.body.min, r.body.max);
    for w in &r.wheels {
        lo = lo.inf(&(w.center - Vector3::repeat(w.radius)));
        hi = hi.sup(&(w.center + Vector3::repeat(w.radius)));
    }
    (0..8)
        .map(|c| {
            Point3::new(if c & 1 == 0 { lo.x } else { hi.x }, if c & 2 == 0 { lo.y } else { hi.y }, if c & 4 == 0 { lo.z } else { hi.z })
        })
        .collect()
}

/// Footprint radius of robot `robot` on the ground (metres, from its tag's
/// centre): how far its body and wheels reach at any heading (for keeping
/// robots apart).
pub fn footprint(rig: &Rig, robot: usize) -> f64 {
    outline(rig, robot).iter().map(|p| (p.x * p.x + p.y * p.y).sqrt()).fold(0.0, f64::max)
}

/// The ground region the camera sees: the bounding box of the image
/// corners' rays on the ground plane.
fn ground_box(camera: &Camera, cfw: &CameraFromWorld) -> (f64, f64, f64, f64) {
    let wfc = cfw.inverse();
    let o = wfc.apply(&Point3::origin());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (u, v) in
        [(0.0, 0.0), (f64::from(camera.width), 0.0), (0.0, f64::from(camera.height)), (f64::from(camera.width), f64::from(camera.height))]
    {
        let d = wfc.apply_vector(&camera.ray(u, v));
        let t = if d.z < -1e-6 { -o.z / d.z } else { 10.0 };
        let p = o + d * t.min(10.0);
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        y0 = y0.min(p.y);
        y1 = y1.max(p.y);
    }
    (x0, x1, y0, y1)
}

/// A pose standing on the ground at `(x, y)` with heading `yaw` and a tilt
/// of `tilt` about the horizontal direction `tilt_dir`.
pub(crate) fn standing_pose(rig: &Rig, robot: usize, x: f64, y: f64, yaw: f64, tilt: f64, tilt_dir: f64) -> WorldFromTag {
    tilted_pose(rig, robot, x, y, yaw, tilt_about(tilt, tilt_dir))
}

/// A tilt of `tilt` (radians) about the horizontal direction `dir` (radians from the world's x).
fn tilt_about(tilt: f64, dir: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::new(dir.cos(), dir.sin(), 0.0)), tilt)
}

/// A pose standing on the ground at `(x, y)` with heading `yaw`, then
/// turned by `tilt` (world frame) about its place.
fn tilted_pose(rig: &Rig, robot: usize, x: f64, y: f64, yaw: f64, tilt: UnitQuaternion<f64>) -> WorldFromTag {
    let yaw_q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let z = rig.robots[robot].ride_height();
    WorldFromTag::from_isometry(Isometry3::from_parts(Translation3::new(x, y, z), tilt * yaw_q))
}

/// How far a random frame's robots tilt from upright.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tilt {
    /// Up to this angle (radians, uniform) about a random horizontal axis.
    Cone(f64),
    /// Up to this angle (radians, uniform from minus to plus) about each of
    /// the floor's x and y axes: an uneven floor, a ramp's edge, a cable
    /// under a wheel. The whole tilt reaches the angle times the square
    /// root of two.
    PerAxis(f64),
}

impl std::fmt::Display for Tilt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Tilt::Cone(max) => write!(f, "up to {:.1} degrees about a random axis", max.to_degrees()),
            Tilt::PerAxis(max) => write!(f, "up to {:.1} degrees about each axis", max.to_degrees()),
        }
    }
}

impl Tilt {
    /// A tilt drawn from `rng` (two draws either way).
    fn draw(self, rng: &mut impl Rng) -> UnitQuaternion<f64> {
        match self {
            Tilt::Cone(max) => {
                let tilt = rng.gen_range(0.0..=max);
                tilt_about(tilt, rng.gen_range(0.0..TAU))
            }
            Tilt::PerAxis(max) => {
                let (about_x, about_y) = (rng.gen_range(-max..=max), rng.gen_range(-max..=max));
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), about_x) * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), about_y)
            }
        }
    }
}

/// Options of the random and trajectory scenes.
#[derive(Clone, Debug)]
pub struct SceneOptions {
    /// Probability that a wheel gets an occluder.
    pub occlusion: f64,
    /// Random frames: how far the robots tilt.
    pub tilt: Tilt,
    /// Trajectories: the largest tilt of the robots' wobble as they drive
    /// (radians; 0 = driving flat). Each robot rocks with its own amplitude
    /// (half to all of this), period (1 to 3 s) and slowly turning direction.
    pub wobble: f64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        SceneOptions { occlusion: 0.0, tilt: Tilt::Cone(MAX_TILT_RAD), wobble: 0.0 }
    }
}

fn occluders(rig: &Rig, robot: usize, p: f64, rng: &mut impl Rng) -> Vec<Sphere> {
    let mut out = Vec::new();
    for w in &rig.robots[robot].wheels {
        if p > 0.0 && rng.gen_bool(p.min(1.0)) {
            // Above the tread, a little off the reading point: hides up to about a third of the window.
            let along = rng.gen_range(-0.5..0.5) * w.radius;
            let radius = rng.gen_range(0.15..0.35) * w.radius;
            let lift = w.radius + radius + rng.gen_range(0.005..0.02);
            let center = w.center + w.up.into_inner() * lift + w.forward.into_inner() * along;
            out.push(Sphere { center, radius });
        }
    }
    out
}

/// A random frame: every robot of the rig at a random place in view, any
/// yaw, a small tilt, random wheel angles, not overlapping.
///
/// # Errors
/// When the robots cannot be fitted into the view.
pub fn random_frame(
    camera: &Camera,
    cfw: &CameraFromWorld,
    rig: &Rig,
    options: &SceneOptions,
    time_s: f64,
    rng: &mut impl Rng,
) -> Result<FrameState> {
    let (x0, x1, y0, y1) = ground_box(camera, cfw);
    let mut robots: Vec<RobotState> = Vec::new();
    let mut placed: Vec<(f64, f64, f64)> = Vec::new();
    for k in 0..rig.robots.len() {
        let radius = footprint(rig, k);
        let mut found = None;
        for _ in 0..PLACEMENT_TRIES {
            let (x, y) = (rng.gen_range(x0..x1), rng.gen_range(y0..y1));
            let yaw = rng.gen_range(0.0..TAU);
            let tilt = options.tilt.draw(rng);
            if placed.iter().any(|&(px, py, pr)| ((px - x).powi(2) + (py - y).powi(2)).sqrt() < pr + radius) {
                continue;
            }
            let pose = tilted_pose(rig, k, x, y, yaw, tilt);
            if in_view(camera, cfw, rig, k, &pose) {
                found = Some(pose);
                placed.push((x, y, radius));
                break;
            }
        }
        let pose = found.ok_or_else(|| {
            Error::InvalidParameter(format!(
                "cannot fit robot {:?} into the view with the others; use fewer robots or a wider view",
                rig.robots[k].name
            ))
        })?;
        let n = rig.robots[k].wheels.len();
        robots.push(RobotState {
            robot: k,
            world_from_tag: pose,
            wheel_angles: (0..n).map(|_| rng.gen_range(0.0..TAU)).collect(),
            velocity: Vector3::zeros(),
            yaw_rate: 0.0,
            wheel_rates: vec![0.0; n],
            occluders: occluders(rig, k, options.occlusion, rng),
        });
    }
    Ok(FrameState { time_s, robots })
}

/// One robot's circle on a trajectory: centre and radius (metres, world
/// ground), phase at time 0 and angular rate (radians, rad/s), the wheel
/// angles at time 0.
struct Circle {
    cx: f64,
    cy: f64,
    rho: f64,
    phi0: f64,
    omega: f64,
    angles0: Vec<f64>,
}

/// Headings along a circle checked to be in view.
const CIRCLE_CHECKS: u32 = 16;

/// Whether robot `k` driving the circle of radius `rho` about `(cx, cy)`
/// stays in view at every point of it, at the heading it has there.
fn circle_in_view(camera: &Camera, cfw: &CameraFromWorld, rig: &Rig, k: usize, cx: f64, cy: f64, rho: f64) -> bool {
    (0..CIRCLE_CHECKS).all(|i| {
        let phi = TAU * f64::from(i) / f64::from(CIRCLE_CHECKS);
        let pose = standing_pose(rig, k, cx + rho * phi.cos(), cy + rho * phi.sin(), phi + TAU / 4.0, 0.0, 0.0);
        in_view(camera, cfw, rig, k, &pose)
    })
}

fn circle(rig: &Rig, k: usize, cx: f64, cy: f64, rho: f64, speed_m_s: f64, rng: &mut impl Rng) -> Circle {
    let dir = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
    let n = rig.robots[k].wheels.len();
    Circle {
        cx,
        cy,
        rho,
        phi0: rng.gen_range(0.0..TAU),
        omega: dir * speed_m_s / rho,
        angles0: (0..n).map(|_| rng.gen_range(0.0..TAU)).collect(),
    }
}

/// Circles at random places and of random sizes (a tenth to three tenths of
/// the view's shorter side), apart from each other: `None` when one robot
/// finds no place in [`PLACEMENT_TRIES`] (a crowded view).
fn random_circles(camera: &Camera, cfw: &CameraFromWorld, rig: &Rig, speed_m_s: f64, rng: &mut impl Rng) -> Option<Vec<Circle>> {
    let (x0, x1, y0, y1) = ground_box(camera, cfw);
    let span = (x1 - x0).min(y1 - y0);
    let mut circles: Vec<Circle> = Vec::new();
    for k in 0..rig.robots.len() {
        let foot = footprint(rig, k);
        let mut found = None;
        for _ in 0..PLACEMENT_TRIES {
            let rho = rng.gen_range(0.1..0.3) * span;
            let (cx, cy) = (rng.gen_range(x0..x1), rng.gen_range(y0..y1));
            if circles.iter().any(|c| ((c.cx - cx).powi(2) + (c.cy - cy).powi(2)).sqrt() < c.rho + rho + 2.0 * foot) {
                continue;
            }
            if circle_in_view(camera, cfw, rig, k, cx, cy, rho) {
                found = Some(circle(rig, k, cx, cy, rho, speed_m_s, rng));
                break;
            }
        }
        circles.push(found?);
    }
    Some(circles)
}

/// Room kept between the footprints of robots in neighbouring cells of
/// [`grid_circles`], as a fraction of the footprint radius (the wobble's
/// lean and the outline's corners).
const GRID_GAP: f64 = 0.05;
/// Least circle radius in a grid cell, as a fraction of the footprint
/// radius: below it a robot would spin about its own wheels.
const GRID_MIN_RHO: f64 = 0.15;
/// Insets of the ground box (in footprint radii) tried for the grid: a
/// robot's outline stands above the ground and reaches the image's edge
/// before its footprint does.
const GRID_INSETS: [f64; 6] = [0.0, 0.25, 0.5, 1.0, 1.5, 2.5];

/// The columns and rows of a grid of at least `n` cells over a box of
/// `w` x `h` whose smaller cell side is largest.
fn grid_shape(n: usize, w: f64, h: f64) -> (usize, usize) {
    (1..=n.max(1))
        .map(|cols| (cols, n.max(1).div_ceil(cols)))
        .max_by(|a, b| (w / a.0 as f64).min(h / a.1 as f64).total_cmp(&(w / b.0 as f64).min(h / b.1 as f64)))
        .unwrap_or((1, 1))
}

/// Circles in the cells of a grid over the view, one robot a cell (row by
/// row): each circle's footprint stays inside its cell, so no two robots
/// ever meet, however many there are. The grid's box is inset from the
/// view until every circle is in view.
///
/// # Errors
/// When the cells are too small for the robots (the camera too low, or too
/// many robots for the view).
fn grid_circles(camera: &Camera, cfw: &CameraFromWorld, rig: &Rig, speed_m_s: f64, rng: &mut impl Rng) -> Result<Vec<Circle>> {
    let n = rig.robots.len();
    let (bx0, bx1, by0, by1) = ground_box(camera, cfw);
    let foot = (0..n).map(|k| footprint(rig, k)).fold(0.0, f64::max);
    let mut need = f64::INFINITY;
    for inset in GRID_INSETS {
        let (x0, x1, y0, y1) = (bx0 + inset * foot, bx1 - inset * foot, by0 + inset * foot, by1 - inset * foot);
        if x1 <= x0 || y1 <= y0 {
            break;
        }
        let (cols, rows) = grid_shape(n, x1 - x0, y1 - y0);
        let (cw, ch) = ((x1 - x0) / cols as f64, (y1 - y0) / rows as f64);
        let rho = cw.min(ch) / 2.0 - foot * (1.0 + GRID_GAP);
        need = need.min(2.0 * foot * (1.0 + GRID_GAP + GRID_MIN_RHO) - cw.min(ch));
        if rho < GRID_MIN_RHO * foot {
            continue;
        }
        let centres: Vec<(f64, f64)> = (0..n).map(|k| (x0 + cw * ((k % cols) as f64 + 0.5), y0 + ch * ((k / cols) as f64 + 0.5))).collect();
        if centres.iter().enumerate().all(|(k, &(cx, cy))| circle_in_view(camera, cfw, rig, k, cx, cy, rho)) {
            return Ok(centres.into_iter().enumerate().map(|(k, (cx, cy))| circle(rig, k, cx, cy, rho, speed_m_s, rng)).collect());
        }
    }
    Err(Error::InvalidParameter(format!(
        "cannot fit trajectories for {n} robots into the view: each needs a cell of {:.2} m (its footprint, {:.2} m across, and room to drive), {}",
        2.0 * foot * (1.0 + GRID_GAP + GRID_MIN_RHO),
        2.0 * foot,
        if need.is_finite() { format!("{need:.2} m more than the view gives; raise the camera or use fewer robots") } else { "and the view is smaller than one robot".into() }
    )))
}

/// A smooth trajectory: each robot drives a circle at constant speed, its
/// wheels rolling without slip; `frames` frames at `fps`. The circles are
/// drawn at random places in the view, apart; when the view is too crowded
/// for that, each robot drives in a cell of its own of a grid over the view
/// (up to 16 robots and more, as the view allows). Either way no two
/// robots' footprints ever meet.
///
/// # Errors
/// When the circles cannot be fitted into the view.
#[allow(clippy::too_many_arguments)] // a scene is all of these
pub fn trajectory(
    camera: &Camera,
    cfw: &CameraFromWorld,
    rig: &Rig,
    options: &SceneOptions,
    frames: usize,
    fps: f64,
    speed_m_s: f64,
    rng: &mut impl Rng,
) -> Result<Vec<FrameState>> {
    let circles = match random_circles(camera, cfw, rig, speed_m_s, rng) {
        Some(c) => c,
        None => grid_circles(camera, cfw, rig, speed_m_s, rng)?,
    };
    let occl: Vec<Vec<Sphere>> = (0..rig.robots.len()).map(|k| occluders(rig, k, options.occlusion, rng)).collect();
    // Per robot: wobble amplitude, angular rate and phase, and the rate and
    // phase of its direction (drawn only with a wobble, so that flat drives
    // keep their draws).
    let wobbles: Vec<[f64; 5]> = (0..rig.robots.len())
        .map(|_| {
            if options.wobble > 0.0 {
                [
                    rng.gen_range(0.5..=1.0) * options.wobble,
                    TAU / rng.gen_range(1.0..3.0),
                    rng.gen_range(0.0..TAU),
                    rng.gen_range(-0.5..0.5),
                    rng.gen_range(0.0..TAU),
                ]
            } else {
                [0.0; 5]
            }
        })
        .collect();
    Ok((0..frames)
        .map(|f| {
            let t = f as f64 / fps;
            let robots = circles
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let phi = c.phi0 + c.omega * t;
                    // Heading along the direction of travel.
                    let yaw = phi + c.omega.signum() * TAU / 4.0;
                    let [amp, rate, phase, dir_rate, dir_phase] = wobbles[k];
                    let tilt = amp * (rate * t + phase).sin();
                    let pose =
                        standing_pose(rig, k, c.cx + c.rho * phi.cos(), c.cy + c.rho * phi.sin(), yaw, tilt, dir_phase + dir_rate * t);
                    let v = c.rho * c.omega * Vector3::new(-phi.sin(), phi.cos(), 0.0);
                    // Rolling without slip: theta' = (v_wheel . (a x z)) / R in the tag frame.
                    let v_tag = pose.inverse().apply_vector(&v);
                    let rates: Vec<f64> = rig.robots[k]
                        .wheels
                        .iter()
                        .map(|w| {
                            let vw = v_tag + Vector3::new(0.0, 0.0, c.omega).cross(&w.center);
                            vw.dot(&w.axle.cross(&Vector3::z())) / w.radius
                        })
                        .collect();
                    RobotState {
                        robot: k,
                        world_from_tag: pose,
                        wheel_angles: c.angles0.iter().zip(&rates).map(|(a, r)| (a + r * t).rem_euclid(TAU)).collect(),
                        velocity: v,
                        yaw_rate: c.omega,
                        wheel_rates: rates,
                        occluders: occl[k].clone(),
                    }
                })
                .collect();
            FrameState { time_s: t, robots }
        })
        .collect())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    format: String,
    frames: Vec<SceneFrame>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFrame {
    time_s: f64,
    robots: Vec<SceneRobot>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneRobot {
    name: String,
    position: [f64; 2],
    #[serde(default)]
    yaw: f64,
    #[serde(default)]
    wheels: HashMap<String, f64>,
}

/// Reads a scene file (`codewheel-scene/1`): per frame, each robot's ground
/// position `[x, y]` (metres, world), `yaw` (radians) and wheel angles by name.
///
/// # Errors
/// When the file cannot be read or names a robot or wheel the rig lacks.
pub fn load_scene(path: &Path, rig: &Rig) -> Result<Vec<FrameState>> {
    let bad = |r: String| Error::InvalidParameter(format!("scene {}: {r}", path.display()));
    let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES, "scene")?;
    let file: SceneFile = serde_json::from_str(&text).map_err(|error| Error::Json { path: path.to_path_buf(), error })?;
    if file.format != "codewheel-scene/1" {
        return Err(bad(format!("format is {:?}, expected \"codewheel-scene/1\"", file.format)));
    }
    file.frames
        .iter()
        .enumerate()
        .map(|(f, frame)| {
            let robots = frame
                .robots
                .iter()
                .map(|r| {
                    let k = rig
                        .robots
                        .iter()
                        .position(|x| x.name == r.name)
                        .ok_or_else(|| bad(format!("frame {f}: no robot {:?} in the rig", r.name)))?;
                    let wheels = &rig.robots[k].wheels;
                    if let Some(name) = r.wheels.keys().find(|n| !wheels.iter().any(|w| &w.name == *n)) {
                        return Err(bad(format!("frame {f}: robot {:?} has no wheel {name:?}", r.name)));
                    }
                    Ok(RobotState {
                        robot: k,
                        world_from_tag: standing_pose(rig, k, r.position[0], r.position[1], r.yaw, 0.0, 0.0),
                        wheel_angles: wheels.iter().map(|w| r.wheels.get(&w.name).copied().unwrap_or(0.0)).collect(),
                        velocity: Vector3::zeros(),
                        yaw_rate: 0.0,
                        wheel_rates: vec![0.0; wheels.len()],
                        occluders: Vec::new(),
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(FrameState { time_s: frame.time_s, robots })
        })
        .collect()
}
