//! Annotated frames: each frame drawn with its tags, wheels and sample
//! points, written as a video ([`super::video`]) or a folder of PNGs.

use super::video::{is_video, VideoFile, VIDEO_EXTENSIONS};
use super::{Sink, SinkFrame};
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::fiducial::tag_corner_points;
use crate::geometry::CameraFromTag;
use crate::readings::{FrameReadings, WheelWindow};
use crate::rig::Rig;
use image::ImageEncoder;
use nalgebra::Point3;
use opencv::core::{Mat, Point, Scalar};
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// `image` (grey) drawn in colour with its readings: each tag's outline
/// (green, or orange for a tag followed hidden, `tag_hidden`) and
/// axes (x red, y green, z blue), each wheel's angle, status and
/// confidence, and every sample point of its reading `windows` (yellow
/// used, red masked): the frame as [`SinkFrame`] has it, taken by `camera`
/// and read for `rig`.
///
/// # Errors
/// When an OpenCV call fails.
pub fn draw(image: &image::GrayImage, readings: &FrameReadings, camera: &Camera, rig: &Rig, windows: &[WheelWindow]) -> Result<Mat> {
    let grey = Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.as_raw())?;
    let mut img = Mat::default();
    opencv::imgproc::cvt_color(&grey, &mut img, opencv::imgproc::COLOR_GRAY2BGR, 0)?;
    let pt = |p: &nalgebra::Point2<f64>| Point::new(p.x.round() as i32, p.y.round() as i32);
    for r in &readings.robots {
        let Some(robot) = rig.robot_by_tag(r.tag_id) else { continue };
        let pose = CameraFromTag::from_rvec_tvec(r.rvec, r.tvec);
        let s = robot.tag_size;
        let proj = |x: f64, y: f64, z: f64| camera.project(&pose.apply(&Point3::new(x, y, z)).coords);
        let corners: Vec<_> = tag_corner_points(s).iter().filter_map(|p| proj(p.x, p.y, p.z)).collect();
        let outline = if r.tag_hidden { Scalar::new(0.0, 165.0, 255.0, 0.0) } else { Scalar::new(0.0, 255.0, 0.0, 0.0) };
        for i in 0..corners.len() {
            opencv::imgproc::line(
                &mut img,
                pt(&corners[i]),
                pt(&corners[(i + 1) % corners.len()]),
                outline,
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
        let texts: Vec<String> = r
            .wheels
            .iter()
            .map(|w| match w.angle_deg {
                Some(a) => format!("{} {a:.1} deg {:?} {:.2}", w.name, w.status, w.confidence),
                None => format!("{} not visible", w.name),
            })
            .collect();
        let mut sizes = Vec::with_capacity(texts.len());
        for t in &texts {
            let mut baseline = 0;
            let s = opencv::imgproc::get_text_size(t, LABEL_FONT, LABEL_SCALE, 1, &mut baseline)?;
            sizes.push((s.width, s.height + baseline));
        }
        // The robot's extent: its tag and the sample points of its wheels.
        let index = rig.robots.iter().position(|x| x.name == r.name);
        let samples = windows.iter().filter(|w| Some(w.robot) == index).flat_map(|w| &w.window.points);
        let outline: Vec<(f64, f64)> = corners.iter().chain(samples).map(|p| (p.x, p.y)).collect();
        let boxes = label_boxes(&outline, &sizes, (image.width() as i32, image.height() as i32));
        for (text, b) in texts.iter().zip(&boxes) {
            opencv::imgproc::put_text(
                &mut img,
                text,
                Point::new(b.x, b.y + b.height - LABEL_BASELINE),
                LABEL_FONT,
                LABEL_SCALE,
                Scalar::new(0.0, 255.0, 255.0, 0.0),
                1,
                opencv::imgproc::LINE_AA,
                false,
            )?;
        }
    }
    for window in windows.iter().map(|w| &w.window) {
        for (p, ok) in window.points.iter().zip(&window.valid) {
            if p.x.is_finite() && p.y.is_finite() {
                let colour = if *ok { Scalar::new(0.0, 220.0, 255.0, 0.0) } else { Scalar::new(0.0, 0.0, 255.0, 0.0) };
                opencv::imgproc::circle(&mut img, pt(p), 0, colour, -1, opencv::imgproc::LINE_8, 0)?;
            }
        }
    }
    Ok(img)
}

/// The labels' font, its scale and the room kept below the text's baseline (pixels).
const LABEL_FONT: i32 = opencv::imgproc::FONT_HERSHEY_SIMPLEX;
const LABEL_SCALE: f64 = 0.4;
const LABEL_BASELINE: i32 = 4;
/// Gap between the tag's outline and its labels, and between labels (pixels).
const LABEL_GAP: i32 = 6;

/// Where a robot's wheel labels go: boxes of `sizes` (width, height in
/// pixels), one under the other, beside the robot's `outline` (its tag's
/// corners and its wheels' sample points, in pixels) - right of it, or left where the right has no room - and moved
/// inside the `image` (width, height) as far as they fit. Without an
/// outline they start at the top left corner.
pub fn label_boxes(outline: &[(f64, f64)], sizes: &[(i32, i32)], image: (i32, i32)) -> Vec<opencv::core::Rect> {
    let (w, h) = image;
    let finite: Vec<_> = outline.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    let (x0, x1, y0) = if finite.is_empty() {
        (0, 0, 0)
    } else {
        let clamp = |v: f64| v.round().clamp(-1e6, 1e6) as i32;
        let xs: Vec<i32> = finite.iter().map(|p| clamp(p.0)).collect();
        let ys: Vec<i32> = finite.iter().map(|p| clamp(p.1)).collect();
        (*xs.iter().min().unwrap_or(&0), *xs.iter().max().unwrap_or(&0), *ys.iter().min().unwrap_or(&0))
    };
    let widest = sizes.iter().map(|s| s.0).max().unwrap_or(0);
    let total: i32 = sizes.iter().map(|s| s.1 + 2).sum();
    let x = if finite.is_empty() {
        LABEL_GAP
    } else if x1 + LABEL_GAP + widest <= w {
        x1 + LABEL_GAP
    } else if x0 - LABEL_GAP - widest >= 0 {
        x0 - LABEL_GAP - widest
    } else {
        w - widest
    };
    let x = x.min(w - widest).max(0);
    let mut y = y0.min(h - total).max(0);
    sizes
        .iter()
        .map(|&(bw, bh)| {
            let r = opencv::core::Rect::new(x, y, bw, bh);
            y += bh + 2;
            r
        })
        .collect()
}

/// An annotated frame (8-bit BGR, as [`draw`] makes it, or grey) as RGB
/// pixels: the layout the PNG and JPEG encoders take.
///
/// # Errors
/// For another pixel type, or when OpenCV cannot give the pixels.
pub fn rgb_pixels(mat: &Mat) -> Result<image::RgbImage> {
    let (w, h) = (mat.cols().max(0) as u32, mat.rows().max(0) as u32);
    let owned;
    let mat = if mat.is_continuous() {
        mat
    } else {
        owned = mat.try_clone()?;
        &owned
    };
    let bytes = mat.data_bytes()?;
    let rgb: Vec<u8> = match mat.typ() {
        opencv::core::CV_8UC3 => bytes.chunks_exact(3).flat_map(|p| [p[2], p[1], p[0]]).collect(),
        opencv::core::CV_8UC1 => bytes.iter().flat_map(|&v| [v, v, v]).collect(),
        t => return Err(Error::InvalidParameter(format!("an annotated frame of OpenCV type {t}: only 8-bit BGR or grey is encoded"))),
    };
    image::RgbImage::from_raw(w, h, rgb).ok_or_else(|| Error::Internal(format!("a {w}x{h} frame without its pixels")))
}

/// Writes an annotated frame as a PNG at `path`: encoded in memory, then
/// written whole, so a full disk or a folder gone is reported, not left as
/// a short file.
fn write_png(path: &Path, img: &Mat) -> Result<()> {
    let rgb = rgb_pixels(img)?;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(rgb.as_raw(), rgb.width(), rgb.height(), image::ExtendedColorType::Rgb8)
        .map_err(|error| Error::Image { path: path.into(), error })?;
    std::fs::write(path, &png).map_err(|e| Error::io(path, e))
}

/// Where annotated frames go.
pub struct AnnotatedOutput {
    video: Option<VideoFile>,
    dir: Option<PathBuf>,
    target: PathBuf,
    /// Frames written.
    frames: u64,
    /// A warning still to give (a codec fallback), at the first frame.
    warning: Option<String>,
}

impl AnnotatedOutput {
    /// A video at `target` (by its extension) of `width x height` frames at
    /// `fps`, or, for a path without an extension, a folder of PNGs.
    ///
    /// # Errors
    /// On another extension, or when the video or folder cannot be made.
    pub fn create(target: &Path, fps: f64, width: u32, height: u32) -> Result<Self> {
        if is_video(target) {
            let video = VideoFile::create(target, fps, width, height)?;
            let warning = video.fallback().map(String::from);
            return Ok(AnnotatedOutput { video: Some(video), dir: None, target: target.into(), frames: 0, warning });
        }
        if target.extension().is_some() {
            return Err(Error::io(target, std::io::Error::other(format!("annotated output is a video ({VIDEO_EXTENSIONS}) or a folder"))));
        }
        std::fs::create_dir_all(target).map_err(|e| Error::io(target, e))?;
        Ok(AnnotatedOutput { video: None, dir: Some(target.into()), target: target.into(), frames: 0, warning: None })
    }
}

impl Sink for AnnotatedOutput {
    fn wants_annotation(&self) -> bool {
        true
    }

    fn write(&mut self, frame: &SinkFrame<'_>, warn: &mut dyn FnMut(&str)) -> Result<()> {
        if let Some(w) = self.warning.take() {
            warn(&w);
        }
        let Some(img) = frame.annotated else { return Ok(()) };
        if let Some(v) = self.video.as_mut() {
            v.write(img)?;
        } else if let Some(dir) = &self.dir {
            let path = dir.join(format!("frame_{:06}.png", frame.readings.frame));
            write_png(&path, img)?;
        }
        self.frames += 1;
        Ok(())
    }

    fn finish(&mut self) -> Result<Option<String>> {
        if let Some(v) = self.video.as_mut() {
            v.finish()?;
        }
        let what = match &self.video {
            Some(v) => format!("{} frames ({})", self.frames, v.codec()),
            None => format!("{} PNG frames", self.frames),
        };
        Ok(Some(format!("annotated frames: {what} in {}", self.target.display())))
    }
}

#[cfg(test)]
mod tests {
    use super::label_boxes;
    use opencv::core::Rect;

    fn inside(r: &Rect, (w, h): (i32, i32)) -> bool {
        r.x >= 0 && r.y >= 0 && r.x + r.width <= w && r.y + r.height <= h
    }

    fn overlaps(r: &Rect, outline: &[(f64, f64)]) -> bool {
        let (x0, x1) = outline.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = outline.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
        (r.x as f64) < x1 && ((r.x + r.width) as f64) > x0 && (r.y as f64) < y1 && ((r.y + r.height) as f64) > y0
    }

    fn square(cx: f64, cy: f64, half: f64) -> Vec<(f64, f64)> {
        vec![(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half), (cx - half, cy + half)]
    }

    #[test]
    fn labels_sit_beside_the_tag_inside_the_frame() {
        let image = (640, 480);
        let sizes = [(190, 14), (170, 14)];
        // Anywhere in the frame, also at its edges and corners: inside the
        // image, and beside the tag rather than on it.
        for cx in [10.0, 100.0, 320.0, 560.0, 630.0] {
            for cy in [5.0, 240.0, 475.0] {
                let outline = square(cx, cy, 25.0);
                let boxes = label_boxes(&outline, &sizes, image);
                assert_eq!(boxes.len(), 2);
                for b in &boxes {
                    assert!(inside(b, image), "tag at ({cx}, {cy}): {b:?} leaves the frame");
                    assert!(!overlaps(b, &outline), "tag at ({cx}, {cy}): {b:?} covers the tag");
                }
                assert!(boxes[0].y + boxes[0].height <= boxes[1].y, "one under the other: {boxes:?}");
            }
        }
        // A tag with room on its right gets its labels there, on its level.
        let boxes = label_boxes(&square(200.0, 200.0, 20.0), &sizes, image);
        assert!(boxes[0].x > 220 && boxes[0].y == 180, "{boxes:?}");
        // Near the right edge they go to its left.
        let boxes = label_boxes(&square(600.0, 200.0, 20.0), &sizes, image);
        assert!(boxes[0].x + boxes[0].width < 580, "{boxes:?}");
        // With no outline at all, still inside.
        assert!(label_boxes(&[], &sizes, image).iter().all(|b| inside(b, image)));
    }
}
