//! The rig: which robots exist, their tags, and where each wheel sits in the
//! tag (robot) frame, with its codebook (`docs/design.md`, `codewheel-rig/2`). The
//! tread point at body angle `alpha` and axial offset `x` is
//! `P(alpha, x) = c + x a + R (cos(alpha) u + sin(alpha) f)`, `f = u x a`;
//! code coordinate `s` sits at `alpha = 2 pi s / K - theta`.
//!
//! Extension (README): a robot may give its `body` as an axis-aligned box
//! `{ "min": [x,y,z], "max": [x,y,z] }` in the tag frame, which the
//! simulator renders and the reader uses for occlusion; without it the body
//! is a box from the tag plane down to the ground, as wide as the wheels allow.

use crate::codebook::Codebook;
use crate::error::{Error, Result};
use crate::number::Limits;
use nalgebra::{Point3, Unit, Vector3};
use serde::Deserialize;
use std::collections::{HashMap, HashSet};
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The `format` tag of rig files: wheels in the tag frame of AprilTag's own
/// tag images (x to the printed right, y to the printed top).
pub const FORMAT: &str = "codewheel-rig/2";
/// The `format` tag of rig files written for the tag frame before 0.2,
/// turned by 180 degrees about z (see [`convert_old_tag_frame`]).
pub const OLD_FRAME_FORMAT: &str = "codewheel-rig/1";
/// Gap between a default body and the inner face of a wheel.
const BODY_CLEARANCE_M: f64 = 0.003;
/// Outer edge of a tag36h11 with its white border, relative to the tag size
/// (the black square is 8 of the 10 cells).
pub const TAG_WHITE_BORDER: f64 = 10.0 / 8.0;
/// A wheel's radius (a rig's `radius`, `print --radius`): 1 mm to 10 m.
pub const RADIUS_M: Limits = Limits::new(1e-3, 10.0, "m");
/// A tread's width (a rig's `width`, `print --width`): 0.1 mm to 10 m.
pub const WIDTH_M: Limits = Limits::new(1e-4, 10.0, "m");
/// A tag's size (a rig's `tag_size`, `--tag-size`, `print --size`): 1 mm to 10 m.
pub const TAG_SIZE_M: Limits = Limits::new(1e-3, 10.0, "m");
/// A coordinate in the tag frame (a wheel's centre, a body's corners).
pub const COORDINATE_M: Limits = Limits::new(-100.0, 100.0, "m");
/// A wheel's zero offset: at most a turn either way.
pub const ZERO_OFFSET_RAD: Limits = Limits::new(-TAU, TAU, "radians");
/// The length of an axle or up vector as written (it is normalised):
/// within six orders of magnitude of 1, so that its square neither
/// overflows nor vanishes.
pub const DIRECTION_LENGTH: Limits = Limits::new(1e-6, 1e6, "");

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    format: String,
    tag_family: String,
    robots: Vec<RobotFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    name: String,
    tag_id: i32,
    tag_size: f64,
    wheels: Vec<WheelFile>,
    #[serde(default)]
    body: Option<BodyFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BodyFile {
    min: [f64; 3],
    max: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WheelFile {
    name: String,
    center: [f64; 3],
    axle: [f64; 3],
    up: [f64; 3],
    radius: f64,
    width: f64,
    codebook: String,
    #[serde(default)]
    zero_offset: f64,
}

/// A wheel in its robot's tag frame.
#[derive(Clone, Debug)]
pub struct Wheel {
    /// Name, unique within the robot.
    pub name: String,
    /// Centre `c` (metres, tag frame).
    pub center: Vector3<f64>,
    /// Unit axle `a`.
    pub axle: Unit<Vector3<f64>>,
    /// Unit up `u` (perpendicular to `a`): the reading point's direction.
    pub up: Unit<Vector3<f64>>,
    /// Forward `f = u x a`.
    pub forward: Unit<Vector3<f64>>,
    /// Radius `R` (metres).
    pub radius: f64,
    /// Width `w` (metres).
    pub width: f64,
    /// The codebook printed on the tread.
    pub codebook: Arc<Codebook>,
    /// Where the codebook came from.
    pub codebook_path: PathBuf,
    /// The angle (radians, in `[0, 2 pi)`) reported when the strip's code 0
    /// is at the reading point: the reader reports `theta - zero_offset`
    /// (taken into `[0, 2 pi)`), so angles count from the user's own
    /// mechanical zero. 0 by default.
    pub zero_offset: f64,
}

impl Wheel {
    /// Tread point at body angle `alpha` (radians) and axial offset `x` (metres).
    #[inline]
    pub fn point(&self, alpha: f64, x: f64) -> Point3<f64> {
        self.point_on(&self.normal(alpha), x)
    }

    /// Outward tread normal at body angle `alpha`: `cos alpha up + sin alpha forward`.
    #[inline]
    pub fn normal(&self, alpha: f64) -> Vector3<f64> {
        let (sin, cos) = alpha.sin_cos();
        cos * self.up.into_inner() + sin * self.forward.into_inner()
    }

    /// Tread point where the normal is `normal` ([`Wheel::normal`]), at
    /// axial offset `x`: the points across the tread share one normal.
    #[inline]
    pub fn point_on(&self, normal: &Vector3<f64>, x: f64) -> Point3<f64> {
        Point3::from(self.center + self.axle.into_inner() * x + self.radius * normal)
    }

    /// Body angle at which code coordinate `s` (bits) sits when the wheel angle is `theta`.
    #[inline]
    pub fn body_angle(&self, s: f64, theta: f64) -> f64 {
        TAU * s / self.codebook.length() as f64 - theta
    }

    /// The angle the reader reports for wheel angle `theta` (radians, in
    /// `[0, 2 pi)`): `theta - zero_offset`.
    #[inline]
    pub fn reported_angle(&self, theta: f64) -> f64 {
        (theta - self.zero_offset).rem_euclid(TAU)
    }

    /// Code coordinate in `[0, K)` at body angle `alpha` for wheel angle `theta`.
    #[inline]
    pub fn code_coordinate(&self, alpha: f64, theta: f64) -> f64 {
        let k = self.codebook.length() as f64;
        ((alpha + theta) / TAU * k).rem_euclid(k)
    }

    /// Strip (0-based) covering axial offset `x`, `None` off the tread.
    #[inline]
    pub fn strip_at(&self, x: f64) -> Option<usize> {
        let m = self.codebook.strips();
        let t = (x + self.width / 2.0) / self.width * m as f64;
        (t >= 0.0 && t < m as f64).then_some(t as usize)
    }

    /// Half extents (tag frame axes) of the wheel's axis-aligned bounding
    /// box: a disc of radius `R` across the axle, `w/2` along it.
    pub fn half_extent(&self) -> Vector3<f64> {
        let a = self.axle.into_inner();
        Vector3::from_fn(|i, _| self.radius * (1.0 - a[i] * a[i]).max(0.0).sqrt() + self.width / 2.0 * a[i].abs())
    }

    /// Axial offset of the centre line of strip `l`.
    pub fn strip_center(&self, l: usize) -> f64 {
        let m = self.codebook.strips() as f64;
        -self.width / 2.0 + (l as f64 + 0.5) * self.width / m
    }
}

/// An axis-aligned box in the tag frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyBox {
    /// Lower corner.
    pub min: Vector3<f64>,
    /// Upper corner.
    pub max: Vector3<f64>,
}

/// A robot: its tag and wheels.
#[derive(Clone, Debug)]
pub struct Robot {
    /// Name, unique in the rig.
    pub name: String,
    /// AprilTag 36h11 id.
    pub tag_id: i32,
    /// Edge of the tag's outer black square (metres).
    pub tag_size: f64,
    /// Wheels.
    pub wheels: Vec<Wheel>,
    /// The body box (tag frame).
    pub body: BodyBox,
}

impl Robot {
    /// Height of the tag plane above the ground when the robot stands on its
    /// wheels with the tag facing up (each wheel's lowest point on the ground).
    pub fn ride_height(&self) -> f64 {
        self.wheels.iter().map(|w| w.radius - w.center.z).fold(0.0, f64::max)
    }
}

/// A validated rig.
#[derive(Clone, Debug)]
pub struct Rig {
    /// Tag family (`tag36h11`).
    pub tag_family: String,
    /// Robots.
    pub robots: Vec<Robot>,
}

fn vec3(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// The unit vector along `v`, a direction as a rig writes it: its
/// components finite and its length within [`DIRECTION_LENGTH`]. The
/// length is taken of `v` scaled by its largest component, so that no
/// square overflows to infinity or vanishes to 0 on the way.
fn direction(v: [f64; 3]) -> std::result::Result<Unit<Vector3<f64>>, String> {
    let shown = || format!("[{}]", v.map(crate::number::shown).join(", "));
    if !v.iter().all(|c| c.is_finite()) {
        return Err(format!("{} must be three finite numbers", shown()));
    }
    let largest = v.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
    if largest == 0.0 {
        return Err("is zero".into());
    }
    let scaled = vec3(v) / largest;
    let length = scaled.norm() * largest;
    DIRECTION_LENGTH.check(length).map_err(|e| format!("{}: its length {e} (write it with a length near 1)", shown()))?;
    Ok(Unit::new_normalize(scaled))
}

impl Rig {
    /// The code length `K` of wheel `wheel` of robot `robot` (bits a
    /// turn; 170, the demo codebook's, when the rig has no such wheel).
    pub fn bits_of(&self, robot: &str, wheel: &str) -> usize {
        self.robots
            .iter()
            .find(|r| r.name == robot)
            .and_then(|r| r.wheels.iter().find(|w| w.name == wheel))
            .map_or(170, |w| w.codebook.length())
    }

    /// Reads a rig (JSON, or YAML by extension `.yaml`/`.yml`) and the codebooks it names.
    ///
    /// # Errors
    /// When the file or a codebook cannot be read, or a value is unusable.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bad = |r: String| Error::rig(path, r);
        let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES, "rig")?;
        let yaml = matches!(path.extension().and_then(|e| e.to_str()), Some("yaml" | "yml"));
        let file: RigFile = if yaml {
            serde_yaml_ng::from_str(&text).map_err(|e| bad(format!("malformed YAML: {e}")))?
        } else {
            serde_json::from_str(&text).map_err(|e| bad(format!("malformed JSON: {e}")))?
        };
        if file.format == OLD_FRAME_FORMAT {
            return Err(bad(format!(
                "format {OLD_FRAME_FORMAT:?} puts the wheels in the old tag frame, turned by 180 degrees against the printed tag; \
                 `codewheel rig convert-frame {} --out NEW.json` rewrites it for {FORMAT:?} (x -> -x, y -> -y)",
                path.display()
            )));
        }
        if file.format != FORMAT {
            return Err(bad(format!("format is {:?}, expected {FORMAT:?}", file.format)));
        }
        if file.tag_family != "tag36h11" {
            return Err(bad(format!("tag_family {:?} is not supported (only tag36h11)", file.tag_family)));
        }
        if file.robots.is_empty() {
            return Err(bad("no robots".into()));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let mut names = HashSet::new();
        let mut ids = HashSet::new();
        let mut codebooks: HashMap<PathBuf, Arc<Codebook>> = HashMap::new();
        let mut robots = Vec::new();
        for r in file.robots {
            if !names.insert(r.name.clone()) {
                return Err(bad(format!("robot name {:?} appears twice", r.name)));
            }
            let family = crate::fiducial::tag36h11_count();
            if !u32::try_from(r.tag_id).is_ok_and(|id| id < family) {
                return Err(bad(format!("robot {:?}: tag_id {} is outside 0..{family}", r.name, r.tag_id)));
            }
            if !ids.insert(r.tag_id) {
                return Err(bad(format!("robot {:?}: tag_id {} is used twice (each robot needs a tag of its own)", r.name, r.tag_id)));
            }
            TAG_SIZE_M.check(r.tag_size).map_err(|e| bad(format!("robot {:?}: tag_size {e}", r.name)))?;
            let mut wheel_names = HashSet::new();
            let mut wheels = Vec::new();
            for w in r.wheels {
                let ctx = format!("robot {:?} wheel {:?}", r.name, w.name);
                if !wheel_names.insert(w.name.clone()) {
                    return Err(bad(format!("{ctx}: the name appears twice")));
                }
                let axle = direction(w.axle).map_err(|e| bad(format!("{ctx}: axle {e}")))?;
                let up_unit = direction(w.up).map_err(|e| bad(format!("{ctx}: up {e}")))?;
                if up_unit.dot(&axle).abs() > 1e-3 {
                    return Err(bad(format!("{ctx}: up must be perpendicular to the axle")));
                }
                // Remove the tiny parallel part so the frame is exactly orthonormal.
                let up = Unit::new_normalize(up_unit.into_inner() - axle.into_inner() * up_unit.dot(&axle));
                let forward = Unit::new_normalize(up.cross(&axle));
                RADIUS_M.check(w.radius).map_err(|e| bad(format!("{ctx}: radius {e}")))?;
                WIDTH_M.check(w.width).map_err(|e| bad(format!("{ctx}: width {e}")))?;
                for c in w.center {
                    COORDINATE_M.check(c).map_err(|e| bad(format!("{ctx}: center {e}")))?;
                }
                ZERO_OFFSET_RAD.check(w.zero_offset).map_err(|e| bad(format!("{ctx}: zero_offset {e}")))?;
                let codebook_path = base.join(&w.codebook);
                // Each codebook file is read and checked once, however many wheels print it.
                let codebook = match codebooks.get(&codebook_path) {
                    Some(c) => Arc::clone(c),
                    None => {
                        // The error names the rig and the wheel as well as the codebook.
                        let c = Arc::new(Codebook::load(&codebook_path).map_err(|e| bad(format!("{ctx}: {e}")))?);
                        codebooks.insert(codebook_path.clone(), Arc::clone(&c));
                        c
                    }
                };
                wheels.push(Wheel {
                    name: w.name,
                    center: vec3(w.center),
                    axle,
                    up,
                    forward,
                    radius: w.radius,
                    width: w.width,
                    codebook,
                    codebook_path,
                    zero_offset: w.zero_offset.rem_euclid(TAU),
                });
            }
            let body = match r.body {
                Some(b) => {
                    for c in b.min.iter().chain(&b.max) {
                        COORDINATE_M.check(*c).map_err(|e| bad(format!("robot {:?}: body {e}", r.name)))?;
                    }
                    if (0..3).any(|i| b.min[i].partial_cmp(&b.max[i]) != Some(std::cmp::Ordering::Less)) {
                        return Err(bad(format!("robot {:?}: body min must be below max in x, y and z", r.name)));
                    }
                    BodyBox { min: vec3(b.min), max: vec3(b.max) }
                }
                None => default_body(r.tag_size, &wheels),
            };
            robots.push(Robot { name: r.name, tag_id: r.tag_id, tag_size: r.tag_size, wheels, body });
        }
        Ok(Rig { tag_family: file.tag_family, robots })
    }

    /// The robot with this tag id.
    pub fn robot_by_tag(&self, id: i32) -> Option<&Robot> {
        self.robots.iter().find(|r| r.tag_id == id)
    }
}

/// Rewrites the rig at `input`, written for the tag frame before 0.2
/// ([`OLD_FRAME_FORMAT`]), as a rig in today's frame at `output` (JSON, or
/// YAML by the extension `.yaml`/`.yml`). The old frame is today's turned
/// by 180 degrees about z, so every point and direction of the tag frame
/// goes from `(x, y, z)` to `(-x, -y, z)`: each wheel's `center`, `axle`
/// and `up`, and a `body` box (whose corners swap in x and y). Codebook
/// paths are rewritten to resolve from the output's folder; every other
/// field is kept.
///
/// # Errors
/// When the input is not an old-frame rig, a value is malformed, the
/// output cannot be written, or the converted rig does not load.
pub fn convert_old_tag_frame(input: &Path, output: &Path) -> Result<()> {
    let bad = |r: String| Error::rig(input, r);
    let text = crate::files::read_text(input, crate::files::MAX_INPUT_BYTES, "rig")?;
    let is_yaml = |p: &Path| matches!(p.extension().and_then(|e| e.to_str()), Some("yaml" | "yml"));
    let mut v: serde_json::Value = if is_yaml(input) {
        serde_yaml_ng::from_str(&text).map_err(|e| bad(format!("malformed YAML: {e}")))?
    } else {
        serde_json::from_str(&text).map_err(|e| bad(format!("malformed JSON: {e}")))?
    };
    match v.get("format").and_then(|f| f.as_str()) {
        Some(OLD_FRAME_FORMAT) => {}
        Some(FORMAT) => return Err(bad(format!("is already {FORMAT:?}, in the tag frame of AprilTag's own images"))),
        other => return Err(bad(format!("format is {other:?}, expected {OLD_FRAME_FORMAT:?}"))),
    }
    v["format"] = FORMAT.into();
    let turn = |w: &mut serde_json::Value, key: &str, what: &str| -> Result<()> {
        let a = w
            .get_mut(key)
            .and_then(|a| a.as_array_mut())
            .filter(|a| a.len() == 3)
            .ok_or_else(|| bad(format!("{what}: {key} is not a list of 3 numbers")))?;
        for c in a.iter_mut().take(2) {
            let x = c.as_f64().ok_or_else(|| bad(format!("{what}: {key} is not a list of 3 numbers")))?;
            *c = (-x).into();
        }
        Ok(())
    };
    let from = input.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let to = output.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let robots = v.get_mut("robots").and_then(|r| r.as_array_mut()).ok_or_else(|| bad("no robots list".into()))?;
    for (i, r) in robots.iter_mut().enumerate() {
        let robot = r.get("name").and_then(|n| n.as_str()).map_or(format!("robot {i}"), |n| format!("robot {n:?}"));
        if let Some(body) = r.get_mut("body") {
            let corner = |b: &serde_json::Value, k: &str| -> Option<[f64; 3]> {
                let a = b.get(k)?.as_array()?;
                Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?, a.get(2)?.as_f64()?])
            };
            let (Some(lo), Some(hi)) = (corner(body, "min"), corner(body, "max")) else {
                return Err(bad(format!("{robot}: body needs min and max of 3 numbers")));
            };
            body["min"] = serde_json::json!([-hi[0], -hi[1], lo[2]]);
            body["max"] = serde_json::json!([-lo[0], -lo[1], hi[2]]);
        }
        let wheels = r.get_mut("wheels").and_then(|w| w.as_array_mut()).ok_or_else(|| bad(format!("{robot}: no wheels list")))?;
        for (j, w) in wheels.iter_mut().enumerate() {
            let what = w.get("name").and_then(|n| n.as_str()).map_or(format!("{robot} wheel {j}"), |n| format!("{robot} wheel {n:?}"));
            for key in ["center", "axle", "up"] {
                turn(w, key, &what)?;
            }
            if let Some(book) = w.get("codebook").and_then(|c| c.as_str()) {
                w["codebook"] = relative_to(&from.join(book), to).to_string_lossy().into_owned().into();
            }
        }
    }
    let text = if is_yaml(output) {
        serde_yaml_ng::to_string(&v).map_err(|e| Error::rig(output, format!("cannot write YAML: {e}")))?
    } else {
        serde_json::to_string_pretty(&v).map_err(|e| Error::rig(output, format!("cannot write JSON: {e}")))? + "\n"
    };
    std::fs::write(output, text).map_err(|e| Error::io(output, e))?;
    Rig::load(output).map(|_| ())
}

/// `path` as seen from the folder `base`: relative when both resolve
/// (`..` where needed), else `path` itself made absolute when it can be.
pub(crate) fn relative_to(path: &Path, base: &Path) -> PathBuf {
    let (Ok(p), Ok(b)) = (path.canonicalize(), base.canonicalize()) else { return path.to_path_buf() };
    let (pc, bc): (Vec<_>, Vec<_>) = (p.components().collect(), b.components().collect());
    let common = pc.iter().zip(&bc).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..bc.len() {
        out.push("..");
    }
    for c in &pc[common..] {
        out.push(c);
    }
    out
}

/// A box under the tag: from the tag plane down to the ground, covering the
/// tag's white border, as long as the wheels and as wide as their inner faces allow.
fn default_body(tag_size: f64, wheels: &[Wheel]) -> BodyBox {
    let half_tag = tag_size * TAG_WHITE_BORDER / 2.0;
    let height = wheels.iter().map(|w| w.radius - w.center.z).fold(0.0, f64::max).max(tag_size);
    // Half extents along the tag's x and y: stop short of each wheel's inner face.
    let mut half = [f64::INFINITY, f64::INFINITY];
    let mut reach = [half_tag, half_tag];
    for w in wheels {
        for (i, axis) in [Vector3::x(), Vector3::y()].iter().enumerate() {
            let along = w.axle.dot(axis).abs();
            if along > 0.7 {
                half[i] = half[i].min(w.center.dot(axis).abs() - w.width / 2.0 - BODY_CLEARANCE_M);
            } else {
                reach[i] = reach[i].max(w.center.dot(axis).abs() + w.radius * 0.6);
            }
        }
    }
    let hx = if half[0].is_finite() { half[0].max(half_tag) } else { reach[0] };
    let hy = if half[1].is_finite() { half[1].max(half_tag) } else { reach[1] };
    BodyBox { min: Vector3::new(-hx, -hy, -height), max: Vector3::new(hx, hy, 0.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_rig(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
        let book = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/codebooks/2x10-2.json");
        let mut v = serde_json::json!({ "format": FORMAT, "tag_family": "tag36h11", "robots": [ {
            "name": "a", "tag_id": 3, "tag_size": 0.05, "wheels": [
              { "name": "left", "center": [0.0, 0.06, -0.03], "axle": [0.0, 1.0, 0.0], "up": [0.0, 0.0, 1.0],
                "radius": 0.055, "width": 0.012, "codebook": book } ] } ] });
        edit(&mut v);
        let p = dir.join("rig.json");
        std::fs::write(&p, v.to_string()).unwrap();
        p
    }

    #[test]
    fn default_body_clears_the_wheels_and_the_tag_rides_at_wheel_height() {
        let dir = tempfile::tempdir().unwrap();
        let rig = Rig::load(write_rig(dir.path(), |_| {})).unwrap();
        let r = &rig.robots[0];
        assert!(r.body.max.y < 0.06 - 0.006 && r.body.max.y >= 0.05 * TAG_WHITE_BORDER / 2.0);
        assert_eq!(r.body.max.z, 0.0);
        assert!((r.ride_height() - 0.085).abs() < 1e-12);
        let w = &r.wheels[0];
        // Reading point: straight up from the centre, at the radius.
        assert!((w.point(0.0, 0.0).coords - Vector3::new(0.0, 0.06, 0.025)).norm() < 1e-12);
        assert_eq!(w.strip_at(-0.0059), Some(0));
        assert_eq!(w.strip_at(0.0059), Some(1));
        assert_eq!(w.strip_at(0.0061), None);
    }

    #[test]
    fn bad_rigs_are_refused_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        type Edit = Box<dyn Fn(&mut serde_json::Value)>;
        let cases: [(&str, Edit); 4] = [
            ("perpendicular", Box::new(|v| v["robots"][0]["wheels"][0]["up"] = serde_json::json!([0.0, 1.0, 0.0]))),
            ("tag_id", Box::new(|v| v["robots"][0]["tag_id"] = serde_json::json!(9999))),
            ("tag_family", Box::new(|v| v["tag_family"] = serde_json::json!("tag16h5"))),
            ("radius", Box::new(|v| v["robots"][0]["wheels"][0]["radius"] = serde_json::json!(-1.0))),
        ];
        for (needle, edit) in cases {
            let e = Rig::load(write_rig(dir.path(), edit)).unwrap_err().to_string();
            assert!(e.contains("rig.json") && e.contains(needle), "{needle}: {e}");
        }
    }
}
