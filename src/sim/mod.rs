//! The imaging simulator (the paper's Section 6, for whole scenes): renders
//! what the reader sees — ground, robots with their tags, wheels with their
//! codebooks on the tread — by ray casting with supersampling, adds the
//! noise of [`noise`], and gives the exact truth in the readings schema.
//!
//! Frames: [`scene`]. Geometry and shading: `render` (private). The same
//! conventions as everywhere (docs/design.md): wheel angle `theta`, code
//! coordinate `s` at body angle `2 pi s / K - theta`, strip 0 at `x = -w/2`.

pub mod arena;
pub mod board;
pub mod noise;
mod render;
pub mod scene;

pub use noise::NoiseConfig;
pub use render::reflectance;
pub use scene::{Cable, FrameState, RobotState, SceneOptions, Tilt};

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::fiducial::Corners;
use crate::geometry::{CameraFromTag, CameraFromWorld};
use crate::readings::{FrameReadings, RobotReading, WheelReading, WheelStatus};
use crate::rig::Rig;
use image::GrayImage;
use rand::Rng;

/// Default samples per pixel side: 4 x 4 = 16 samples, so a bit edge inside
/// a pixel gives its mixed intensity to within 1/16.
pub const DEFAULT_SUPERSAMPLE: u32 = 4;

/// Renderer settings.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Samples per pixel side.
    pub supersample: u32,
    /// Image and pose noise.
    pub noise: NoiseConfig,
    /// Exposure time for motion blur (seconds); 0 renders every sample at the frame time.
    pub exposure_s: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig { supersample: DEFAULT_SUPERSAMPLE, noise: NoiseConfig::paper(0.0), exposure_s: 0.0 }
    }
}

/// One rendered frame.
#[derive(Clone, Debug)]
pub struct SimFrame {
    /// The 8-bit grey image.
    pub image: GrayImage,
    /// The truth, in the readings schema.
    pub truth: FrameReadings,
    /// Per robot (in `truth.robots` order), the pose a paper-mode reader is
    /// given: the true pose with pose noise.
    pub reader_poses: Vec<CameraFromTag>,
}

/// Renders frames of one rig seen by one camera.
pub struct Simulator {
    camera: Camera,
    camera_from_world: CameraFromWorld,
    rig: Rig,
    bitmaps: Vec<Vec<u8>>,
    config: SimConfig,
    clean: Vec<f32>,
    surroundings: render::Surroundings,
}

pub use crate::fiducial::tag_bitmap;

impl Simulator {
    /// A simulator for `rig` seen by `camera` posed at `camera_from_world`.
    ///
    /// # Errors
    /// When a tag bitmap cannot be drawn or the settings are unusable.
    pub fn new(camera: Camera, camera_from_world: CameraFromWorld, rig: Rig, config: SimConfig) -> Result<Self> {
        if !(1..=16).contains(&config.supersample) {
            return Err(Error::InvalidParameter(format!("supersample {} must be in 1..=16", config.supersample)));
        }
        if !(config.noise.coefficient >= 0.0 && config.noise.coefficient.is_finite()) {
            return Err(Error::InvalidParameter(format!("noise {} must be >= 0", config.noise.coefficient)));
        }
        let bitmaps = rig.robots.iter().map(|r| tag_bitmap(r.tag_id)).collect::<Result<Vec<_>>>()?;
        let clean = vec![0.0; camera.width as usize * camera.height as usize];
        Ok(Simulator { camera, camera_from_world, rig, bitmaps, config, clean, surroundings: render::Surroundings::default() })
    }

    /// Lays the floor tags of `world` on the ground from now on.
    ///
    /// # Errors
    /// When a tag's image cannot be drawn.
    pub fn set_floor(&mut self, world: &crate::world::World) -> Result<()> {
        self.surroundings.floor = world
            .tags
            .values()
            .map(|t| Ok(render::FloorPaint { tag_from_world: t.world_from_tag.inverse(), size: t.size, bitmap: tag_bitmap(t.id)? }))
            .collect::<Result<Vec<_>>>()?;
        Ok(())
    }

    /// Strings `cables` across the arena from now on (they hide what
    /// passes under them; the truth does not change).
    pub fn set_cables(&mut self, cables: Vec<scene::Cable>) {
        self.surroundings.cables = cables;
    }

    /// Renders through `camera` from now on (same pose; e.g. a crop of the first).
    pub fn set_camera(&mut self, camera: Camera) {
        self.clean.resize(camera.width as usize * camera.height as usize, 0.0);
        self.camera = camera;
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    /// The camera pose.
    pub fn camera_from_world(&self) -> &CameraFromWorld {
        &self.camera_from_world
    }
    /// The rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Renders frame `index` of `state`; `rng` draws the noise.
    ///
    /// # Errors
    /// When an OpenCV call of the noise stage fails.
    pub fn render(&mut self, index: u64, state: &FrameState, rng: &mut impl Rng) -> Result<SimFrame> {
        self.render_clean(state);
        let c = &self.camera;
        let pixels = noise::apply(&self.clean, c.width, c.height, &self.config.noise, c.response, rng)?;
        let image = GrayImage::from_raw(c.width, c.height, pixels).ok_or_else(|| Error::Internal("image buffer size mismatch".into()))?;
        let (truth, reader_poses) = self.truth(index, state, rng);
        Ok(SimFrame { image, truth, reader_poses })
    }

    /// Renders `state` without noise: intensities in `[0, 1]`, row major.
    /// With [`noise::apply`] this is [`Simulator::render`]'s image; apart, one
    /// clean render serves many noise levels (the evaluation).
    pub fn render_clean(&mut self, state: &FrameState) -> &[f32] {
        render::render(
            &self.camera,
            &self.camera_from_world,
            &self.rig,
            &self.bitmaps,
            &self.surroundings,
            state,
            self.config.supersample,
            self.config.exposure_s,
            &mut self.clean,
        );
        &self.clean
    }

    fn truth(&self, index: u64, state: &FrameState, rng: &mut impl Rng) -> (FrameReadings, Vec<CameraFromTag>) {
        let cfw = &self.camera_from_world;
        let noise = &self.config.noise;
        let mut poses = Vec::new();
        let robots = state
            .robots
            .iter()
            .map(|rs| {
                let robot = &self.rig.robots[rs.robot];
                let pose: CameraFromTag = *cfw * rs.world_from_tag;
                let (rvec, tvec) = pose.rvec_tvec();
                let corners = crate::fiducial::tag_corner_points(robot.tag_size).map(|c| {
                    let p = self.camera.project(&pose.apply(&c).coords).unwrap_or(nalgebra::Point2::new(f64::NAN, f64::NAN));
                    [p.x, p.y]
                });
                let wheels = robot
                    .wheels
                    .iter()
                    .zip(&rs.wheel_angles)
                    .map(|(w, &body)| {
                        // The scene's angles turn the wheel; the truth is what the reader reports.
                        let theta = w.reported_angle(body);
                        let p = w.point(0.0, 0.0);
                        if render::visible(&self.camera, cfw, &self.rig, state, rs.robot, &p, &w.up.into_inner()) {
                            WheelReading::with_angle(&w.name, WheelStatus::Ok, theta, 1.0)
                        } else {
                            WheelReading {
                                angle_rad: Some(theta.rem_euclid(std::f64::consts::TAU)),
                                angle_deg: Some(theta.rem_euclid(std::f64::consts::TAU).to_degrees()),
                                ..WheelReading::not_visible(&w.name)
                            }
                        }
                    })
                    .collect();
                let reader = noise::perturb_pose(&pose, noise, rng);
                poses.push(reader);
                let noisy = noise.coefficient > 0.0 && (noise.pose_m > 0.0 || noise.pose_rad > 0.0);
                let (rr, rt) = reader.rvec_tvec();
                RobotReading {
                    tag_corners_px: Some(Corners(corners)),
                    reader_rvec: noisy.then_some(rr),
                    reader_tvec: noisy.then_some(rt),
                    ..RobotReading::posed(&robot.name, robot.tag_id, rvec, tvec, wheels)
                }
            })
            .collect();
        (FrameReadings { frame: index, time_s: state.time_s, robots, ..FrameReadings::default() }, poses)
    }
}
