//! `codewheel detect`: tags of single images, with their poses when a
//! calibration and the tag size are given (docs/design.md, "Tag detections").

use super::numbers::number;
use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::camera::Camera;
use codewheel::fiducial::{ApriltagConfig, DetectorKind, MinContrast, TagDetector};
use codewheel::pipeline::detect_with_pose;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct DetectArgs {
    /// Images.
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Calibration (for poses, with --tag-size).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Tag size in metres (the outer black square).
    #[arg(long, value_parser = number(codewheel::rig::TAG_SIZE_M))]
    tag_size: Option<f64>,
    /// One JSON line per image (docs/design.md's tag-detection schema).
    #[arg(long)]
    json: bool,
    /// Tag detector.
    #[arg(long, default_value = "apriltag", help = format!("Tag detector: {}", codewheel::fiducial::DetectorKind::help()))]
    detector: String,
    /// Least tag contrast (grey levels) the apriltag detector looks for:
    /// `auto` is a quarter of each image's range (1st to 99th percentile),
    /// which skips faint texture (1.7x faster on busy photos); 5 is
    /// AprilTag's own floor, for tags in deep shadow.
    #[arg(long, default_value = "auto")]
    min_contrast: String,
    /// Leave the corners unrefined (AprilTag's reference settings; by
    /// default each side is fitted to the image's edge after the decode,
    /// which puts corners about four times as close to the truth at low noise and keeps
    /// every tag AprilTag decodes).
    #[arg(long)]
    no_refine_edges: bool,
    /// How the images encode light, for the edges the refinement finds:
    /// srgb (photos and camera frames: the default, or the calibration's
    /// camera_response) or linear (renders whose values are the light,
    /// such as `print`'s own PNG of a tag).
    #[arg(long, value_parser = codewheel::camera::Response::parse)]
    response: Option<codewheel::camera::Response>,
}

pub fn run(a: DetectArgs) -> Result<()> {
    if a.calib.is_some() != a.tag_size.is_some() {
        bail!("poses need both --calib and --tag-size");
    }
    let camera = a.calib.as_ref().map(Camera::load).transpose()?;
    if let (Some(c), Some(path)) = (&camera, &a.calib) {
        for w in c.warnings() {
            eprintln!("warning: {}: {w}", path.display());
        }
    }
    let config = ApriltagConfig {
        min_contrast: a.min_contrast.parse::<MinContrast>().context("--min-contrast")?,
        refine_edges: !a.no_refine_edges,
        refine_after_decode: true,
        // Photos are sRGB; a calibration says its camera's.
        response: a.response.or(camera.as_ref().map(|c| c.response)).unwrap_or_default(),
        ..ApriltagConfig::default()
    };
    let mut det = TagDetector::with_config(a.detector.parse::<DetectorKind>()?, config)?;
    let mut failed = 0;
    for path in &a.images {
        let name = path.to_string_lossy();
        let result = (|| -> Result<()> {
            let img = codewheel::source::still::read_grey(path)?;
            if let Some(c) = &camera {
                if (img.width(), img.height()) != (c.width, c.height) {
                    bail!("{name} is {}x{}, the calibration is {}x{}", img.width(), img.height(), c.width, c.height);
                }
            }
            let t = Instant::now();
            let found = detect_with_pose(&mut det, &img, camera.as_ref(), a.tag_size)?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            if a.json {
                let tags: Vec<serde_json::Value> = found
                    .iter()
                    .map(|(d, pose)| {
                        let mut v = serde_json::json!({ "family": "tag36h11", "id": d.id, "corners": d.corners });
                        if let Some(p) = pose {
                            let (r, t) = p.pose.rvec_tvec();
                            v["rvec"] = serde_json::json!(r);
                            v["tvec"] = serde_json::json!(t);
                            v["reprojection_error_px"] = serde_json::json!(p.reprojection_error_px);
                            v["ambiguous"] = serde_json::json!(p.ambiguous);
                        }
                        v
                    })
                    .collect();
                outln!("{}", serde_json::json!({ "image": name, "width": img.width(), "height": img.height(), "tags": tags }));
            } else {
                outln!("{name}: {} tags in {ms:.1} ms", found.len());
                for (d, pose) in &found {
                    let c = d.corners;
                    let extra = pose
                        .map(|p| {
                            format!(
                                "  t = [{:.3} {:.3} {:.3}] m, {:.2} px{}",
                                p.pose.translation().x,
                                p.pose.translation().y,
                                p.pose.translation().z,
                                p.reprojection_error_px,
                                if p.ambiguous { ", ambiguous" } else { "" }
                            )
                        })
                        .unwrap_or_default();
                    outln!(
                        "  id {:>3}  ({:.1}, {:.1}) ({:.1}, {:.1}) ({:.1}, {:.1}) ({:.1}, {:.1}){extra}",
                        d.id,
                        c[0][0],
                        c[0][1],
                        c[1][0],
                        c[1][1],
                        c[2][0],
                        c[2][1],
                        c[3][0],
                        c[3][1]
                    );
                }
            }
            Ok(())
        })();
        if let Err(e) = result {
            failed += 1;
            eprintln!("error: {e:#}");
        }
    }
    if failed > 0 {
        bail!("{failed} of {} images could not be read", a.images.len());
    }
    Ok(())
}
