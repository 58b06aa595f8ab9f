//! Ray casting of the scene: ground plane, robot bodies (boxes carrying the
//! tag on top), wheels (finite cylinders whose tread carries the codebook's
//! strips), occluders (spheres) and cables strung across the arena. Each pixel averages `S x S` stratified
//! samples; with motion blur each sample also has its own instant in the
//! exposure, so moving edges smear as they would on a sensor.

use super::scene::{Cable, FrameState, RobotState};
use crate::camera::Camera;
use crate::geometry::{CameraFromWorld, TagFrame, Transform, WorldFrame};
use crate::rig::{Rig, Robot, TAG_WHITE_BORDER};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

/// Reflectances of the scene's materials, 0 black .. 1 white.
pub mod reflectance {
    /// Black ink (tag cells, code bits of symbol 0).
    pub const INK: f32 = 0.08;
    /// White paper (tag border and cells, code bits of the top symbol).
    pub const PAPER: f32 = 0.85;
    /// The floor.
    pub const GROUND: f32 = 0.5;
    /// The robot body's top around the tag.
    pub const BODY_TOP: f32 = 0.35;
    /// The robot body's sides.
    pub const BODY_SIDE: f32 = 0.28;
    /// Wheel side faces (hubs).
    pub const WHEEL_SIDE: f32 = 0.15;
    /// Occluding objects.
    pub const OCCLUDER: f32 = 0.6;
    /// Cables (black insulation).
    pub const CABLE: f32 = 0.1;
    /// Above the horizon (oblique views).
    pub const SKY: f32 = 0.2;
}

/// Most robots whose boxes may overlap at one pixel (more are not drawn there).
const MAX_NEAR: usize = 8;

/// A robot's geometry and state at one instant, in its tag frame.
struct Instant {
    tag_from_world: Transform<TagFrame, WorldFrame>,
    wheel_angles: Vec<f64>,
}

/// Everything the renderer needs for one robot in one frame.
struct RobotView<'a> {
    robot: &'a Robot,
    state: &'a RobotState,
    instants: Vec<Instant>,
    bitmap: &'a [u8],
    /// Pixel box `[x0, x1) x [y0, y1)` that the robot can cover.
    bbox: (u32, u32, u32, u32),
}

/// A tag lying on the floor (a world file's): printed paper on the ground.
#[derive(Clone, Debug)]
pub(super) struct FloorPaint {
    pub tag_from_world: Transform<TagFrame, WorldFrame>,
    pub size: f64,
    pub bitmap: Vec<u8>,
}

impl FloorPaint {
    /// Reflectance at world point `p` on the ground, if the tag covers it.
    fn at(&self, p: &Point3<f64>) -> Option<f32> {
        let q = self.tag_from_world.apply(p);
        let half = self.size * TAG_WHITE_BORDER / 2.0;
        (q.x.abs() < half && q.y.abs() < half && q.z.abs() < 1e-6)
            .then(|| tag_pattern(self.size, &self.bitmap, q.x, q.y, reflectance::GROUND))
    }

    /// Pixels the tag may cover, grown by two pixels.
    fn bbox(&self, camera: &Camera, cfw: &CameraFromWorld) -> (u32, u32, u32, u32) {
        let half = self.size * TAG_WHITE_BORDER / 2.0;
        let wft = self.tag_from_world.inverse();
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            match camera.project(&cfw.apply(&wft.apply(&Point3::new(sx * half, sy * half, 0.0))).coords) {
                Some(q) => {
                    x0 = x0.min(q.x);
                    x1 = x1.max(q.x);
                    y0 = y0.min(q.y);
                    y1 = y1.max(q.y);
                }
                None => return (0, 0, 0, 0),
            }
        }
        let clamp = |v: f64, hi: u32| v.max(0.0).min(f64::from(hi)) as u32;
        (clamp(x0 - 2.0, camera.width), clamp(x1 + 3.0, camera.width), clamp(y0 - 2.0, camera.height), clamp(y1 + 3.0, camera.height))
    }
}

/// What stands in the arena apart from the robots: tags on the floor and
/// cables over it.
#[derive(Clone, Debug, Default)]
pub(super) struct Surroundings {
    pub floor: Vec<FloorPaint>,
    pub cables: Vec<Cable>,
}

/// Pixels either side of a cable's outline that are ray cast closely.
const CABLE_SLACK_PX: f64 = 2.0;

/// The ground's reflectance at world point `p`: a floor tag's where one lies.
fn ground_at(floor: &[&FloorPaint], p: &Point3<f64>) -> f32 {
    floor.iter().find_map(|f| f.at(p)).unwrap_or(reflectance::GROUND)
}

/// Draws a frame (clean: no image noise) into `out` (row major, `[0, 1]`).
#[allow(clippy::too_many_arguments)] // the renderer's inputs, each used once
pub(super) fn render(
    camera: &Camera,
    camera_from_world: &CameraFromWorld,
    rig: &Rig,
    bitmaps: &[Vec<u8>],
    surroundings: &Surroundings,
    frame: &FrameState,
    supersample: u32,
    exposure_s: f64,
    out: &mut [f32],
) {
    let (floor, cables) = (&surroundings.floor, &surroundings.cables[..]);
    let floor_boxes: Vec<(u32, u32, u32, u32)> = floor.iter().map(|f| f.bbox(camera, camera_from_world)).collect();
    let w = camera.width as usize;
    let world_from_camera = camera_from_world.inverse();
    let origin = world_from_camera.apply(&Point3::origin());
    let bins = (supersample * supersample) as usize;
    // Sample times: stratified over the exposure, centred on the frame time.
    let times: Vec<f64> = (0..bins).map(|j| exposure_s * ((j as f64 + 0.5) / bins as f64 - 0.5)).collect();
    let views: Vec<RobotView> = frame
        .robots
        .iter()
        .map(|state| {
            let robot = &rig.robots[state.robot];
            let instants: Vec<Instant> = times
                .iter()
                .map(|&t| Instant {
                    tag_from_world: state.world_from_tag_at(t).inverse(),
                    wheel_angles: state.wheel_angles.iter().zip(&state.wheel_rates).map(|(a, r)| a + r * t).collect(),
                })
                .collect();
            let bbox = pixel_bbox(camera, camera_from_world, robot, state, &instants);
            let idx = rig.robots.iter().position(|r| std::ptr::eq(r, robot)).unwrap_or(0);
            RobotView { robot, state, instants, bitmap: &bitmaps[idx], bbox }
        })
        .collect();
    // Overhead views see the ground everywhere; only an oblique one needs a
    // per-pixel look at the horizon.
    let sees_ground = |x: u32, y: u32| world_from_camera.apply_vector(&camera.ray(f64::from(x), f64::from(y))).z < 0.0;
    let (wc, hc) = (camera.width - 1, camera.height - 1);
    let all_ground =
        [(0, 0), (wc, 0), (0, hc), (wc, hc), (wc / 2, 0), (wc / 2, hc), (0, hc / 2), (wc, hc / 2)].iter().all(|&(x, y)| sees_ground(x, y));
    // A pixel's angle (radians) at the image centre: how far a cable's
    // outline may reach past a pixel's centre ray.
    let (a, b) = (camera.ray(camera.cx, camera.cy), camera.ray(camera.cx + 1.0, camera.cy));
    let pixel_rad = a.angle(&b);
    let near_cable = |x: u32, y: u32| {
        if cables.is_empty() {
            return false;
        }
        let dir = world_from_camera.apply_vector(&camera.ray(f64::from(x), f64::from(y)));
        cables.iter().any(|c| c.passes_near(&origin, &dir, CABLE_SLACK_PX * pixel_rad))
    };
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let y = y as u32;
        for (x, px) in row.iter_mut().enumerate() {
            let x = x as u32;
            // The robots whose box holds this pixel (on the stack: rigs are small).
            let mut near: [Option<&RobotView>; MAX_NEAR] = [None; MAX_NEAR];
            let mut count = 0;
            for v in views.iter().filter(|v| x >= v.bbox.0 && x < v.bbox.1 && y >= v.bbox.2 && y < v.bbox.3) {
                if count < MAX_NEAR {
                    near[count] = Some(v);
                    count += 1;
                }
            }
            let near = &near[..count];
            let mut papers: [Option<&FloorPaint>; MAX_NEAR] = [None; MAX_NEAR];
            let mut on_floor = 0;
            for (f, b) in floor.iter().zip(&floor_boxes) {
                if on_floor < MAX_NEAR && x >= b.0 && x < b.1 && y >= b.2 && y < b.3 {
                    papers[on_floor] = Some(f);
                    on_floor += 1;
                }
            }
            let papers: Vec<&FloorPaint> = papers[..on_floor].iter().flatten().copied().collect();
            if near.is_empty() && papers.is_empty() && !near_cable(x, y) {
                *px = if all_ground || sees_ground(x, y) { reflectance::GROUND } else { reflectance::SKY };
                continue;
            }
            let mut acc = 0.0f32;
            // Rotate the time bins per pixel so that the sub-pixel pattern of
            // instants does not repeat from pixel to pixel.
            let shift = (x as usize * 7 + y as usize * 13) % bins;
            for j in 0..supersample {
                for i in 0..supersample {
                    let u = f64::from(x) - 0.5 + (f64::from(i) + 0.5) / f64::from(supersample);
                    let v = f64::from(y) - 0.5 + (f64::from(j) + 0.5) / f64::from(supersample);
                    let dir = world_from_camera.apply_vector(&camera.ray(u, v));
                    let bin = ((j * supersample + i) as usize + shift) % bins;
                    acc += shade(&origin, &dir, near, &papers, cables, bin);
                }
            }
            *px = acc / bins as f32;
        }
    });
}

/// The reflectance seen along one ray.
fn shade(
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    near: &[Option<&RobotView>],
    floor: &[&FloorPaint],
    cables: &[Cable],
    bin: usize,
) -> f32 {
    let mut best_t = if dir.z < 0.0 { -origin.z / dir.z } else { f64::INFINITY };
    let mut value = if best_t.is_finite() { ground_at(floor, &(origin + dir * best_t)) } else { reflectance::SKY };
    for t in cables.iter().filter_map(|c| c.hit(origin, dir)) {
        if t < best_t {
            best_t = t;
            value = reflectance::CABLE;
        }
    }
    for view in near.iter().flatten() {
        let inst = &view.instants[bin];
        let o = inst.tag_from_world.apply(origin);
        let d = inst.tag_from_world.apply_vector(dir);
        if let Some((t, v)) = hit_robot(&o, &d, view, inst, best_t) {
            best_t = t;
            value = v;
        }
    }
    value
}

/// Nearest hit on one robot closer than `limit`, with its reflectance.
fn hit_robot(o: &Point3<f64>, d: &Vector3<f64>, view: &RobotView, inst: &Instant, limit: f64) -> Option<(f64, f32)> {
    let robot = view.robot;
    let mut best: Option<(f64, f32)> = None;
    let take = |t: f64, v: f32, best: &mut Option<(f64, f32)>| {
        if t > 1e-9 && t < limit && best.is_none_or(|(bt, _)| t < bt) {
            *best = Some((t, v));
        }
    };
    if let Some((t, axis)) = hit_box(o, d, &robot.body.min, &robot.body.max) {
        let p = o + d * t;
        let v = if axis == 2 && p.z > robot.body.max.z - 1e-7 { tag_top(robot, view.bitmap, p.x, p.y) } else { reflectance::BODY_SIDE };
        take(t, v, &mut best);
    }
    for (k, wheel) in robot.wheels.iter().enumerate() {
        if let Some((t, on_tread)) = hit_wheel(o, d, wheel) {
            let v = if on_tread {
                let p = o + d * t;
                tread_value(wheel, &p, inst.wheel_angles[k])
            } else {
                reflectance::WHEEL_SIDE
            };
            take(t, v, &mut best);
        }
    }
    for s in &view.state.occluders {
        if let Some(t) = hit_sphere(o, d, &s.center, s.radius) {
            take(t, reflectance::OCCLUDER, &mut best);
        }
    }
    best
}

/// Reflectance of the body's top face at tag coordinates `(x, y)`: the tag
/// (black square with the dictionary's bits) inside its white border, body
/// colour outside.
fn tag_top(robot: &Robot, bitmap: &[u8], x: f64, y: f64) -> f32 {
    tag_pattern(robot.tag_size, bitmap, x, y, reflectance::BODY_TOP)
}

/// Reflectance of a tag of edge `s` at tag coordinates `(x, y)`, `outside`
/// beyond its white border.
fn tag_pattern(s: f64, bitmap: &[u8], x: f64, y: f64, outside: f32) -> f32 {
    let half = s * TAG_WHITE_BORDER / 2.0;
    if x.abs() >= half || y.abs() >= half {
        return outside;
    }
    let cell = s / 8.0;
    let col = ((x + half) / cell).floor() as i32;
    let row = ((half - y) / cell).floor() as i32;
    if !(1..=8).contains(&col) || !(1..=8).contains(&row) {
        return reflectance::PAPER;
    }
    let bit = bitmap[((row - 1) * 8 + (col - 1)) as usize];
    if bit > 127 {
        reflectance::PAPER
    } else {
        reflectance::INK
    }
}

/// Reflectance of the tread at tag-frame point `p` for wheel angle `theta`.
fn tread_value(wheel: &crate::rig::Wheel, p: &Point3<f64>, theta: f64) -> f32 {
    let rel = p.coords - wheel.center;
    let x = rel.dot(&wheel.axle);
    let alpha = rel.dot(&wheel.forward).atan2(rel.dot(&wheel.up));
    let Some(strip) = wheel.strip_at(x) else { return reflectance::WHEEL_SIDE };
    let s = wheel.code_coordinate(alpha, theta);
    let book = &wheel.codebook;
    let bit = (s as usize).min(book.length() - 1);
    let symbol = book.sequences()[strip].symbols()[bit];
    let top = f32::from(book.alphabet_size() - 1);
    reflectance::INK + (reflectance::PAPER - reflectance::INK) * f32::from(symbol) / top
}

/// Entry distance (in front of the origin) and the axis of the entry face.
fn hit_box(o: &Point3<f64>, d: &Vector3<f64>, min: &Vector3<f64>, max: &Vector3<f64>) -> Option<(f64, usize)> {
    crate::geometry::ray_box(o, d, min, max).filter(|&(t0, _, _)| t0 > 0.0).map(|(t0, _, axis)| (t0, axis))
}

/// Nearest hit on a wheel: `(t, true)` on the tread, `(t, false)` on a side face.
fn hit_wheel(o: &Point3<f64>, d: &Vector3<f64>, wheel: &crate::rig::Wheel) -> Option<(f64, bool)> {
    let a = wheel.axle.into_inner();
    let rel = o.coords - wheel.center;
    let (ra, da) = (rel.dot(&a), d.dot(&a));
    let rp = rel - a * ra;
    let dp = d - a * da;
    let half = wheel.width / 2.0;
    let r2 = wheel.radius * wheel.radius;
    // The tread: the cylinder's surface within the wheel's width.
    let mut best =
        crate::geometry::ray_cylinder(&rel, d, &a, wheel.radius).filter(|&t| t > 0.0 && (ra + t * da).abs() <= half).map(|t| (t, true));
    if da.abs() > 1e-15 {
        for side in [-half, half] {
            let t = (side - ra) / da;
            if t > 0.0 && (rp + dp * t).norm_squared() <= r2 && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, false));
            }
        }
    }
    best
}

fn hit_sphere(o: &Point3<f64>, d: &Vector3<f64>, c: &Vector3<f64>, r: f64) -> Option<f64> {
    let oc = o.coords - c;
    let a = d.dot(d);
    let b = 2.0 * oc.dot(d);
    let cc = oc.dot(&oc) - r * r;
    let disc = b * b - 4.0 * a * cc;
    (disc >= 0.0).then(|| (-b - disc.sqrt()) / (2.0 * a)).filter(|&t| t > 0.0)
}

/// Pixels the robot may cover over the exposure: the projected corners of a
/// box around body, wheels and occluders, grown by two pixels.
fn pixel_bbox(camera: &Camera, cfw: &CameraFromWorld, robot: &Robot, state: &RobotState, instants: &[Instant]) -> (u32, u32, u32, u32) {
    let mut lo = robot.body.min;
    let mut hi = robot.body.max;
    for wh in &robot.wheels {
        let ext = wh.half_extent();
        lo = lo.inf(&(wh.center - ext));
        hi = hi.sup(&(wh.center + ext));
    }
    for s in &state.occluders {
        lo = lo.inf(&(s.center - Vector3::repeat(s.radius)));
        hi = hi.sup(&(s.center + Vector3::repeat(s.radius)));
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for inst in instants {
        let world_from_tag = inst.tag_from_world.inverse();
        for c in 0..8 {
            let p = Point3::new(
                if c & 1 == 0 { lo.x } else { hi.x },
                if c & 2 == 0 { lo.y } else { hi.y },
                if c & 4 == 0 { lo.z } else { hi.z },
            );
            match camera.project(&cfw.apply(&world_from_tag.apply(&p)).coords) {
                Some(q) => {
                    x0 = x0.min(q.x);
                    x1 = x1.max(q.x);
                    y0 = y0.min(q.y);
                    y1 = y1.max(q.y);
                }
                // A corner behind the camera: the robot may cover anything.
                None => return (0, camera.width, 0, camera.height),
            }
        }
    }
    let clamp = |v: f64, hi: u32| v.max(0.0).min(f64::from(hi)) as u32;
    (clamp(x0 - 2.0, camera.width), clamp(x1 + 3.0, camera.width), clamp(y0 - 2.0, camera.height), clamp(y1 + 3.0, camera.height))
}

/// Whether the tag-frame point `p_tag` of robot `robot` is seen by the
/// camera at the frame time: in the image, facing the camera along the
/// tread normal `normal_tag`, and not hidden by any body or wheel
/// (occluders do not count: they hide, but the truth stays defined).
pub(super) fn visible(
    camera: &Camera,
    cfw: &CameraFromWorld,
    rig: &Rig,
    frame: &FrameState,
    robot: usize,
    p_tag: &Point3<f64>,
    normal_tag: &Vector3<f64>,
) -> bool {
    let Some(state) = frame.robots.iter().find(|s| s.robot == robot) else { return false };
    let world_from_tag = state.world_from_tag;
    let p_world = world_from_tag.apply(p_tag);
    let p_cam = cfw.apply(&p_world);
    let Some(px) = camera.project(&p_cam.coords) else { return false };
    if !camera.contains(&px) {
        return false;
    }
    let n_cam = cfw.apply_vector(&world_from_tag.apply_vector(normal_tag));
    if n_cam.dot(&(-p_cam.coords)) <= 0.0 {
        return false;
    }
    let origin = cfw.inverse().apply(&Point3::origin());
    let dir = p_world - origin;
    // Anything nearer than the point (by more than a micrometre) hides it.
    let limit = 1.0 - 1e-6 / dir.norm();
    frame.robots.iter().all(|s| {
        let r = &rig.robots[s.robot];
        let tfw = s.world_from_tag.inverse();
        let (o, d) = (tfw.apply(&origin), tfw.apply_vector(&dir));
        let body = hit_box(&o, &d, &r.body.min, &r.body.max).is_some_and(|(t, _)| t < limit);
        let wheel = r.wheels.iter().any(|w| hit_wheel(&o, &d, w).is_some_and(|(t, _)| t < limit));
        !body && !wheel
    })
}
