//! Rigid transforms that name their frames, so a wrong composition does not
//! compile: `Transform<To, From>` maps coordinates in `From` to `To`, and
//! `CameraFromWorld * WorldFromTag` is a `CameraFromTag`. Poses follow
//! solvePnP: `X_cam = R(rvec) X_tag + tvec`.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::marker::PhantomData;
use std::ops::Mul;

/// The camera frame: x right, y down, z forward (docs/design.md).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraFrame;
/// The tag frame = robot frame: origin at the tag centre, x right, y up as
/// printed, z out of the printed face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TagFrame;
/// The simulator's world: z up, the ground at z = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldFrame;

/// A rigid transform from frame `From` to frame `To`.
#[derive(Debug, PartialEq)]
pub struct Transform<To, From> {
    iso: Isometry3<f64>,
    _frames: PhantomData<(To, From)>,
}

impl<To, From> Clone for Transform<To, From> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<To, From> Copy for Transform<To, From> {}

/// Tag (robot) pose seen by the camera.
pub type CameraFromTag = Transform<CameraFrame, TagFrame>;
/// Camera pose in the world, inverted: world points to camera coordinates.
pub type CameraFromWorld = Transform<CameraFrame, WorldFrame>;
/// Robot pose in the world.
pub type WorldFromTag = Transform<WorldFrame, TagFrame>;

impl<To, From> Transform<To, From> {
    /// From an isometry.
    pub fn from_isometry(iso: Isometry3<f64>) -> Self {
        Transform { iso, _frames: PhantomData }
    }

    /// From a rotation vector (axis times angle, radians) and a translation (metres).
    pub fn from_rvec_tvec(rvec: [f64; 3], tvec: [f64; 3]) -> Self {
        let rot = UnitQuaternion::from_scaled_axis(Vector3::from(rvec));
        Self::from_isometry(Isometry3::from_parts(Translation3::from(Vector3::from(tvec)), rot))
    }

    /// From a rotation matrix and a translation.
    pub fn from_rotation(r: Rotation3<f64>, t: Vector3<f64>) -> Self {
        Self::from_isometry(Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&r)))
    }

    /// Rotation vector and translation.
    pub fn rvec_tvec(&self) -> ([f64; 3], [f64; 3]) {
        let r = self.iso.rotation.scaled_axis();
        let t = self.iso.translation.vector;
        ([r.x, r.y, r.z], [t.x, t.y, t.z])
    }

    /// The isometry.
    pub fn isometry(&self) -> &Isometry3<f64> {
        &self.iso
    }

    /// Rotation part as a matrix.
    pub fn rotation(&self) -> Rotation3<f64> {
        self.iso.rotation.to_rotation_matrix()
    }

    /// Translation part.
    pub fn translation(&self) -> Vector3<f64> {
        self.iso.translation.vector
    }

    /// Maps a point of `From` into `To`.
    #[inline]
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        self.iso.transform_point(p)
    }

    /// Maps a direction of `From` into `To`.
    #[inline]
    pub fn apply_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.iso.transform_vector(v)
    }

    /// The angle (radians) of the rotation between this transform's rotation and `other`'s.
    pub fn rotation_angle_to(&self, other: &Self) -> f64 {
        self.iso.rotation.angle_to(&other.iso.rotation)
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Transform<From, To> {
        Transform::from_isometry(self.iso.inverse())
    }
}

impl<A, B, C> Mul<Transform<B, C>> for Transform<A, B> {
    type Output = Transform<A, C>;
    fn mul(self, rhs: Transform<B, C>) -> Transform<A, C> {
        Transform::from_isometry(self.iso * rhs.iso)
    }
}

/// Where the ray `rel + t d` enters the infinite cylinder of `radius` about
/// the line through the origin along the unit `axis` (the ray's start
/// given relative to a point of the axis): the nearer root, `None` when the
/// ray misses it or runs along it. The caller decides what counts (in
/// front, within a width).
pub fn ray_cylinder(rel: &Vector3<f64>, d: &Vector3<f64>, axis: &Vector3<f64>, radius: f64) -> Option<f64> {
    let rp = rel - axis * rel.dot(axis);
    let dp = d - axis * d.dot(axis);
    let qa = dp.dot(&dp);
    if qa <= 1e-18 {
        return None;
    }
    let qb = 2.0 * rp.dot(&dp);
    let qc = rp.dot(&rp) - radius * radius;
    let disc = qb * qb - 4.0 * qa * qc;
    (disc >= 0.0).then(|| (-qb - disc.sqrt()) / (2.0 * qa))
}

/// Slab test of the ray `o + t d` against the axis-aligned box `[min, max]`:
/// `(t_enter, t_exit, axis of the entry face)`, or `None` when the line
/// misses the box. The caller decides what counts (in front, inside).
pub fn ray_box(o: &Point3<f64>, d: &Vector3<f64>, min: &Vector3<f64>, max: &Vector3<f64>) -> Option<(f64, f64, usize)> {
    let (mut t0, mut t1, mut axis) = (f64::NEG_INFINITY, f64::INFINITY, 0);
    for i in 0..3 {
        if d[i].abs() < 1e-15 {
            if o[i] < min[i] || o[i] > max[i] {
                return None;
            }
            continue;
        }
        let (a, b) = ((min[i] - o[i]) / d[i], (max[i] - o[i]) / d[i]);
        let (near, far) = if a <= b { (a, b) } else { (b, a) };
        if near > t0 {
            t0 = near;
            axis = i;
        }
        t1 = t1.min(far);
    }
    (t0 <= t1).then_some((t0, t1, axis))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rvec_round_trip_and_composition() {
        let a = CameraFromWorld::from_rvec_tvec([0.1, -0.2, 0.3], [0.5, 0.0, 0.8]);
        let (r, t) = a.rvec_tvec();
        let b = CameraFromWorld::from_rvec_tvec(r, t);
        let p = Point3::new(0.1, 0.2, 0.3);
        assert!((a.apply(&p) - b.apply(&p)).norm() < 1e-12);
        let w = WorldFromTag::from_rvec_tvec([0.0, 0.0, 1.0], [0.1, 0.1, 0.0]);
        let c: CameraFromTag = a * w;
        assert!((c.apply(&p) - a.apply(&w.apply(&p))).norm() < 1e-12);
        assert!((a.inverse().apply(&a.apply(&p)) - p).norm() < 1e-12);
    }
}
