//! Annotated frames: each frame drawn with its tags, wheels and sample
//! points, written as a video ([`super::video`]) or a folder of PNGs.

use super::video::{is_video, VideoFile, VIDEO_EXTENSIONS};
use super::{FrameReadings, Sink, SinkFrame};
use crate::error::{Error, Result};
use crate::fiducial::tag_corner_points;
use crate::geometry::CameraFromTag;
use crate::pipeline::Pipeline;
use nalgebra::Point3;
use opencv::core::{Mat, Point, Scalar};
use std::path::{Path, PathBuf};

/// `image` (grey) drawn in colour with its readings: each tag's outline and
/// axes (x red, y green, z blue), each wheel's angle, status and
/// confidence, and every sample point of the last reading windows (yellow
/// used, red masked; the pipeline must keep its windows).
///
/// # Errors
/// When an OpenCV call fails.
pub fn draw(image: &image::GrayImage, readings: &FrameReadings, pipe: &Pipeline) -> Result<Mat> {
    let grey = Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.as_raw())?;
    let mut img = Mat::default();
    opencv::imgproc::cvt_color(&grey, &mut img, opencv::imgproc::COLOR_GRAY2BGR, 0)?;
    let camera = pipe.camera();
    let pt = |p: &nalgebra::Point2<f64>| Point::new(p.x.round() as i32, p.y.round() as i32);
    for r in &readings.robots {
        let Some(robot) = pipe.rig().robot_by_tag(r.tag_id) else { continue };
        let pose = CameraFromTag::from_rvec_tvec(r.rvec, r.tvec);
        let s = robot.tag_size;
        let proj = |x: f64, y: f64, z: f64| camera.project(&pose.apply(&Point3::new(x, y, z)).coords);
        let corners: Vec<_> = tag_corner_points(s).iter().filter_map(|p| proj(p.x, p.y, p.z)).collect();
        for i in 0..corners.len() {
            opencv::imgproc::line(
                &mut img,
                pt(&corners[i]),
                pt(&corners[(i + 1) % corners.len()]),
                Scalar::new(0.0, 255.0, 0.0, 0.0),
                1,
                opencv::imgproc::LINE_AA,
                0,
            )?;
        }
        if let Some(o) = proj(0.0, 0.0, 0.0) {
            for (axis, colour) in
                [((s, 0.0, 0.0), (0.0, 0.0, 255.0)), ((0.0, s, 0.0), (0.0, 255.0, 0.0)), ((0.0, 0.0, s), (255.0, 0.0, 0.0))]
            {
                if let Some(e) = proj(axis.0, axis.1, axis.2) {
                    opencv::imgproc::line(
                        &mut img,
                        pt(&o),
                        pt(&e),
                        Scalar::new(colour.0, colour.1, colour.2, 0.0),
                        2,
                        opencv::imgproc::LINE_AA,
                        0,
                    )?;
                }
            }
        }
        for (i, w) in r.wheels.iter().enumerate() {
            let text = match w.angle_deg {
                Some(a) => format!("{} {a:.1} deg {:?} {:.2}", w.name, w.status, w.confidence),
                None => format!("{} not visible", w.name),
            };
            let anchor = corners.first().map(pt).unwrap_or(Point::new(5, 15));
            opencv::imgproc::put_text(
                &mut img,
                &text,
                Point::new(anchor.x, anchor.y - 8 - 14 * i as i32),
                opencv::imgproc::FONT_HERSHEY_SIMPLEX,
                0.4,
                Scalar::new(0.0, 255.0, 255.0, 0.0),
                1,
                opencv::imgproc::LINE_AA,
                false,
            )?;
        }
    }
    for window in pipe.windows().iter().map(|w| &w.window) {
        for (p, ok) in window.points.iter().zip(&window.valid) {
            if p.x.is_finite() && p.y.is_finite() {
                let colour = if *ok { Scalar::new(0.0, 220.0, 255.0, 0.0) } else { Scalar::new(0.0, 0.0, 255.0, 0.0) };
                opencv::imgproc::circle(&mut img, pt(p), 0, colour, -1, opencv::imgproc::LINE_8, 0)?;
            }
        }
    }
    Ok(img)
}

/// Where annotated frames go.
pub struct AnnotatedOutput {
    video: Option<VideoFile>,
    dir: Option<PathBuf>,
    target: PathBuf,
}

impl AnnotatedOutput {
    /// A video at `target` (by its extension) of `width x height` frames at
    /// `fps`, or, for a path without an extension, a folder of PNGs.
    ///
    /// # Errors
    /// On another extension, or when the video or folder cannot be made.
    pub fn create(target: &Path, fps: f64, width: u32, height: u32) -> Result<Self> {
        if is_video(target) {
            return Ok(AnnotatedOutput { video: Some(VideoFile::create(target, fps, width, height)?), dir: None, target: target.into() });
        }
        if target.extension().is_some() {
            return Err(Error::io(target, std::io::Error::other(format!("annotated output is a video ({VIDEO_EXTENSIONS}) or a folder"))));
        }
        std::fs::create_dir_all(target).map_err(|e| Error::io(target, e))?;
        Ok(AnnotatedOutput { video: None, dir: Some(target.into()), target: target.into() })
    }
}

impl Sink for AnnotatedOutput {
    fn wants_annotation(&self) -> bool {
        true
    }

    fn write(&mut self, frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> Result<()> {
        let Some(img) = frame.annotated else { return Ok(()) };
        if let Some(v) = self.video.as_mut() {
            v.write(img)?;
        } else if let Some(dir) = &self.dir {
            let path = dir.join(format!("frame_{:06}.png", frame.readings.frame));
            if !opencv::imgcodecs::imwrite(&path, img, &opencv::core::Vector::new())? {
                return Err(Error::io(&path, std::io::Error::other("OpenCV could not write the PNG")));
            }
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<Option<String>> {
        if let Some(v) = self.video.as_mut() {
            v.finish()?;
        }
        Ok(Some(format!("annotated frames: {}", self.target.display())))
    }
}
