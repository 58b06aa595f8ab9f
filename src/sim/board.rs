//! Renders a calibration board ([`crate::calibration::Board`]) seen by a
//! camera: a plane carrying the board's drawing, a white quiet zone of one
//! square around it, on a grey background; by ray casting through the
//! camera's distortion with supersampling (pixel-area averages, like the
//! robot renderer). Noise is added with [`super::noise::apply`].

use crate::calibration::Board;
use crate::camera::Camera;
use crate::error::Result;
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

/// Reflectance around the board and its quiet zone.
pub const BACKGROUND: f32 = 0.35;
/// Texture resolution of the board drawing (pixels per metre).
const TEXELS_PER_M: f64 = 8000.0;

/// A board ready to render: its drawing and where its corner points sit on it.
pub struct BoardScene {
    texture: image::GrayImage,
    /// Board-frame coordinates (metres) of the drawing's top-left corner.
    origin: (f64, f64),
    quiet: f64,
}

impl BoardScene {
    /// The scene of `board`.
    ///
    /// # Errors
    /// When OpenCV cannot draw the board.
    pub fn new(board: &Board) -> Result<Self> {
        let texture = board.draw(TEXELS_PER_M)?;
        Ok(BoardScene { texture, origin: board.drawing_origin(), quiet: board.square() })
    }

    fn reflectance(&self, x: f64, y: f64) -> f32 {
        let (u, v) = ((x - self.origin.0) * TEXELS_PER_M, (y - self.origin.1) * TEXELS_PER_M);
        let (w, h) = (f64::from(self.texture.width()), f64::from(self.texture.height()));
        if u >= 0.0 && v >= 0.0 && u < w && v < h {
            f32::from(self.texture.get_pixel(u as u32, v as u32).0[0]) / 255.0
        } else {
            let q = self.quiet * TEXELS_PER_M;
            if u >= -q && v >= -q && u < w + q && v < h + q {
                1.0
            } else {
                BACKGROUND
            }
        }
    }

    /// The clean image (`[0, 1]`, row major) of the board at
    /// `camera_from_board`, `supersample` x `supersample` rays a pixel.
    pub fn render(&self, camera: &Camera, camera_from_board: &Isometry3<f64>, supersample: u32) -> Vec<f32> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let ss = supersample.max(1);
        let board_from_camera = camera_from_board.inverse();
        let eye = board_from_camera * Point3::origin();
        let mut out = vec![0.0f32; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, px) in row.iter_mut().enumerate() {
                let mut sum = 0.0;
                for sy in 0..ss {
                    for sx in 0..ss {
                        let u = x as f64 - 0.5 + (f64::from(sx) + 0.5) / f64::from(ss);
                        let v = y as f64 - 0.5 + (f64::from(sy) + 0.5) / f64::from(ss);
                        let d = board_from_camera * camera.ray(u, v);
                        sum += if d.z.abs() < 1e-12 {
                            BACKGROUND
                        } else {
                            let t = -eye.z / d.z;
                            if t <= 0.0 {
                                BACKGROUND
                            } else {
                                self.reflectance(eye.x + t * d.x, eye.y + t * d.y)
                            }
                        };
                    }
                }
                *px = sum / (ss * ss) as f32;
            }
        });
        out
    }
}

/// A random pose of `board` in front of `camera` with every corner point
/// and the quiet zone's corners in the image (10 px from its edges): the
/// board 0.3 to 0.8 m away, turned any way about its normal and tilted 15
/// to 50 degrees (tilted views pin the focal length and principal point
/// down), anywhere in the view. `None` after 500 draws.
pub fn random_pose(camera: &Camera, board: &Board, rng: &mut impl rand::Rng) -> Option<Isometry3<f64>> {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    let (bw, bh) = board.size_m();
    let (ox, oy) = board.drawing_origin();
    let centre = Vector3::new(ox + bw / 2.0, oy + bh / 2.0, 0.0);
    let q = board.square();
    let outline = [(-q, -q), (bw + q, -q), (bw + q, bh + q), (-q, bh + q)].map(|(x, y)| Vector3::new(ox + x, oy + y, 0.0));
    for _ in 0..500 {
        let z = rng.gen_range(0.3..0.8);
        let (nx, ny) = (rng.gen_range(-0.4..0.4), rng.gen_range(-0.3..0.3));
        let spin = rng.gen_range(0.0..std::f64::consts::TAU);
        let tilt = rng.gen_range(15f64.to_radians()..50f64.to_radians());
        let tilt_dir = rng.gen_range(0.0..std::f64::consts::TAU);
        // The board frame (x right, y down the drawing, z into it) starts
        // aligned with the camera's, so the camera sees the printed face
        // unmirrored; then spun about its normal and tilted.
        let tilted =
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::new(tilt_dir.cos(), tilt_dir.sin(), 0.0)), tilt);
        let rotation = tilted * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spin);
        let translation = Vector3::new(nx * z, ny * z, z) - rotation * centre;
        let pose = Isometry3::from_parts(Translation3::from(translation), rotation);
        let inside = |p: Vector3<f64>| {
            let c = pose * Point3::from(p);
            c.z > 0.05
                && camera.project(&c.coords).is_some_and(|q| {
                    q.x >= 10.0 && q.y >= 10.0 && q.x <= f64::from(camera.width) - 11.0 && q.y <= f64::from(camera.height) - 11.0
                })
        };
        if outline.iter().all(|p| inside(*p)) {
            return Some(pose);
        }
    }
    None
}
