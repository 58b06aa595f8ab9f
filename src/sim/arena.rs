//! Several cameras over one arena (`simulate --cameras N`): overhead
//! cameras in a grid whose views overlap, floor tags along the arena's
//! border (a world file), and robots driving one ellipse that crosses every
//! view, so that each robot passes from one camera to the next.

use super::scene::{footprint, standing_pose, FrameState, RobotState};
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::geometry::CameraFromWorld;
use crate::rig::{Rig, TAG_WHITE_BORDER};
use crate::world::{World, WorldFromCamera};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use std::f64::consts::TAU;

/// The arena's layout.
#[derive(Clone, Debug)]
pub struct ArenaOptions {
    /// Cameras (1..=16), in a grid of rows x columns (one row up to 3, then two rows, ...).
    pub cameras: usize,
    /// Their height over the floor, metres.
    pub height: f64,
    /// How far neighbouring views overlap on the floor, metres.
    pub overlap: f64,
    /// Edge of the floor tags, metres.
    pub floor_tag_size: f64,
    /// First floor tag id.
    pub first_floor_id: i32,
}

/// The cameras' poses and the floor tags of an arena.
#[derive(Clone, Debug)]
pub struct Arena {
    /// Each camera's pose (world to camera).
    pub cameras: Vec<CameraFromWorld>,
    /// The floor tags.
    pub world: World,
    /// Half extents of the arena's floor (x, y), metres: the union of the views.
    pub half_extent: (f64, f64),
}

/// Rows and columns of `n` cameras.
fn grid(n: usize) -> (usize, usize) {
    let rows = if n <= 3 { 1 } else { (n as f64).sqrt().floor() as usize };
    (rows, n.div_ceil(rows))
}

/// The floor a camera straight over the origin sees for certain: the half
/// width and height of the rectangle inside its image's edges on the ground.
fn view_half(camera: &Camera, cfw: &CameraFromWorld) -> (f64, f64) {
    let wfc = cfw.inverse();
    let o = wfc.apply(&Point3::origin());
    let ground = |u: f64, v: f64| {
        let d = wfc.apply_vector(&camera.ray(u, v));
        o + d * (-o.z / d.z)
    };
    let (w, h) = (f64::from(camera.width) - 1.0, f64::from(camera.height) - 1.0);
    let steps = 16;
    let (mut hx, mut hy) = (f64::INFINITY, f64::INFINITY);
    for i in 0..=steps {
        let f = f64::from(i) / f64::from(steps);
        hx = hx.min(ground(0.0, f * h).x.abs()).min(ground(w, f * h).x.abs());
        hy = hy.min(ground(f * w, 0.0).y.abs()).min(ground(f * w, h).y.abs());
    }
    (hx, hy)
}

impl Arena {
    /// Lays out the cameras (each seeing what `camera` sees from straight
    /// overhead) and the floor tags.
    ///
    /// # Errors
    /// When the numbers make no arena: no cameras or too many, an overlap
    /// as large as a view, floor tags that do not fit.
    pub fn new(camera: &Camera, options: &ArenaOptions) -> Result<Arena> {
        let n = options.cameras;
        if !(1..=16).contains(&n) {
            return Err(Error::InvalidParameter(format!("{n} cameras: an arena has 1 to 16")));
        }
        let over = super::scene::camera_pose(options.height, 0.0);
        let (hx, hy) = view_half(camera, &over);
        if !(options.overlap >= 0.0 && options.overlap < hx.min(hy)) {
            return Err(Error::InvalidParameter(format!(
                "an overlap of {} m: the views are {:.3} x {:.3} m at {} m, so it must lie in 0..{:.3}",
                options.overlap,
                2.0 * hx,
                2.0 * hy,
                options.height,
                hx.min(hy)
            )));
        }
        let (rows, cols) = grid(n);
        let step = (2.0 * hx - options.overlap, 2.0 * hy - options.overlap);
        let wfc0 = over.inverse();
        let cameras = (0..n)
            .map(|k| {
                let (r, c) = (k / cols, k % cols);
                let shift =
                    Vector3::new((c as f64 - (cols as f64 - 1.0) / 2.0) * step.0, ((rows as f64 - 1.0) / 2.0 - r as f64) * step.1, 0.0);
                let iso = Isometry3::from_parts(Translation3::from(wfc0.translation() + shift), wfc0.isometry().rotation);
                WorldFromCamera::from_isometry(iso).inverse()
            })
            .collect();
        let half_extent = (hx + (cols as f64 - 1.0) / 2.0 * step.0, hy + (rows as f64 - 1.0) / 2.0 * step.1);
        let world = border_tags(half_extent, options)?;
        Ok(Arena { cameras, world, half_extent })
    }

    /// How far in from the arena's edge the robots keep: the floor tags'
    /// band (each tag with its white ring, and a margin).
    fn tag_band(&self, options: &ArenaOptions) -> f64 {
        inset(options) + options.floor_tag_size * TAG_WHITE_BORDER / 2.0 + 0.01
    }

    /// The robots driving one ellipse inside the floor tags' band, evenly
    /// apart, at `speed_m_s` on average; `frames` frames at `fps`.
    ///
    /// # Errors
    /// When the ellipse is too small for the robots, or they do not fit on it apart.
    pub fn drive(&self, rig: &Rig, options: &ArenaOptions, frames: usize, fps: f64, speed_m_s: f64) -> Result<Vec<FrameState>> {
        let reach = (0..rig.robots.len()).map(|k| footprint(rig, k)).fold(0.0, f64::max);
        let band = self.tag_band(options) + reach;
        let (a, b) = (self.half_extent.0 - band, self.half_extent.1 - band);
        if a <= 0.02 || b <= 0.02 {
            return Err(Error::InvalidParameter(format!(
                "the arena ({:.3} x {:.3} m) leaves no room for the robots inside its floor tags; raise the cameras or add some",
                2.0 * self.half_extent.0,
                2.0 * self.half_extent.1
            )));
        }
        // Ramanujan's perimeter, and the robots' spacing along it.
        let h = ((a - b) / (a + b)).powi(2);
        let perimeter = std::f64::consts::PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()));
        let n = rig.robots.len();
        let place = |phi: f64| Vector3::new(a * phi.cos(), b * phi.sin(), 0.0);
        for i in 0..n {
            for j in 0..i {
                let (pi, pj) = (TAU * i as f64 / n as f64, TAU * j as f64 / n as f64);
                if (place(pi) - place(pj)).norm() < 2.0 * reach + 0.02 {
                    return Err(Error::InvalidParameter(format!(
                        "{n} robots do not fit apart on the arena's ellipse ({perimeter:.2} m around)"
                    )));
                }
            }
        }
        let omega = TAU * speed_m_s / perimeter;
        Ok((0..frames)
            .map(|f| {
                let t = f as f64 / fps;
                let robots = (0..n)
                    .map(|k| {
                        let phi = TAU * k as f64 / n as f64 + omega * t;
                        let p = place(phi);
                        let v = omega * Vector3::new(-a * phi.sin(), b * phi.cos(), 0.0);
                        let yaw = v.y.atan2(v.x);
                        let yaw_rate = a * b * omega / (a * a * phi.sin().powi(2) + b * b * phi.cos().powi(2));
                        let pose = standing_pose(rig, k, p.x, p.y, yaw, 0.0, 0.0);
                        let v_tag = pose.inverse().apply_vector(&v);
                        let rates: Vec<f64> = rig.robots[k]
                            .wheels
                            .iter()
                            .map(|w| {
                                let vw = v_tag + Vector3::new(0.0, 0.0, yaw_rate).cross(&w.center);
                                vw.dot(&w.axle.cross(&Vector3::z())) / w.radius
                            })
                            .collect();
                        // The angle rolled so far: the rate integrated over the lap (by steps of the frame interval).
                        let angles = rolled(rig, k, a, b, omega, TAU * k as f64 / n as f64, t);
                        RobotState {
                            robot: k,
                            world_from_tag: pose,
                            wheel_angles: angles,
                            velocity: v,
                            yaw_rate,
                            wheel_rates: rates,
                            occluders: Vec::new(),
                        }
                    })
                    .collect();
                FrameState { time_s: t, robots }
            })
            .collect())
    }
}

/// Wheel angles after `t` seconds on the ellipse from phase `phi0`
/// (integrated by Simpson's rule, 64 steps a second at least).
fn rolled(rig: &Rig, k: usize, a: f64, b: f64, omega: f64, phi0: f64, t: f64) -> Vec<f64> {
    let steps = ((t * 64.0).ceil() as usize).max(2).next_multiple_of(2);
    let robot = &rig.robots[k];
    let rate = |s: f64| -> Vec<f64> {
        let phi = phi0 + omega * s;
        let speed = omega * (a * a * phi.sin().powi(2) + b * b * phi.cos().powi(2)).sqrt();
        let yaw_rate = a * b * omega / (a * a * phi.sin().powi(2) + b * b * phi.cos().powi(2));
        // In the robot's frame the ground moves at `speed` along its heading (the tag's x, as `standing_pose` turns it).
        robot
            .wheels
            .iter()
            .map(|w| {
                let vw = Vector3::new(speed, 0.0, 0.0) + Vector3::new(0.0, 0.0, yaw_rate).cross(&w.center);
                vw.dot(&w.axle.cross(&Vector3::z())) / w.radius
            })
            .collect()
    };
    let hstep = t / steps as f64;
    let mut sum = vec![0.0; robot.wheels.len()];
    for i in 0..=steps {
        let wgt = if i == 0 || i == steps {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        for (s, r) in sum.iter_mut().zip(rate(i as f64 * hstep)) {
            *s += wgt * r;
        }
    }
    sum.into_iter().map(|s| (s * hstep / 3.0).rem_euclid(TAU)).collect()
}

/// Centre of the border's floor tags from the arena's edge.
fn inset(options: &ArenaOptions) -> f64 {
    options.floor_tag_size * TAG_WHITE_BORDER / 2.0 + 0.01
}

/// Floor tags along the arena's border, about 0.15 m apart, printed top
/// towards +y, ids from `first_floor_id`.
fn border_tags(half: (f64, f64), options: &ArenaOptions) -> Result<World> {
    let d = inset(options);
    let (x, y) = (half.0 - d, half.1 - d);
    let along = |len: f64| ((2.0 * len / 0.15).ceil() as usize).max(1);
    let mut places = Vec::new();
    let nx = along(x);
    for i in 0..=nx {
        let px = -x + 2.0 * x * i as f64 / nx as f64;
        places.push((px, y));
        places.push((px, -y));
    }
    let ny = along(y);
    for j in 1..ny {
        let py = -y + 2.0 * y * j as f64 / ny as f64;
        places.push((-x, py));
        places.push((x, py));
    }
    let mut text = format!("format: {}\ntag_family: tag36h11\ntags:\n", crate::world::FORMAT);
    for (k, (px, py)) in places.iter().enumerate() {
        text += &format!(
            "  - {{id: {}, size: {}, position: [{px}, {py}, 0.0], rotation: [0.0, 0.0, 0.0]}}\n",
            options.first_floor_id + k as i32,
            options.floor_tag_size
        );
    }
    World::from_yaml(&text).map_err(Error::InvalidParameter)
}
