//! `codewheel rig`: rig files.

use super::numbers::{number, FPS, PERTURB_MM, PERTURB_PERCENT, POSE_DEG};
use super::refuse_overwrite;
use anyhow::{bail, Context, Result};
use clap::Subcommand;
use codewheel::camera::Camera;
use codewheel::geometry::CameraFromTag;
use codewheel::pipeline::{Pipeline, PipelineConfig, ReaderOptions};
use codewheel::readings::FrameReadings;
use codewheel::rig::Rig;
use codewheel::rig_fit::report::{Accuracy, FitReport};
use codewheel::rig_fit::{self, FitConfig, PosedFrame, PARAMETERS};
use codewheel::source::{DeviceRequest, Input, Source};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum RigCommand {
    /// Rewrites a rig made before codewheel 0.2 for the tag frame of AprilTag's own images.
    ///
    /// Before 0.2 the tag frame was turned by 180 degrees about z against the
    /// printed tag (x to the printed left, y to the printed bottom). The
    /// same wheels in today's frame have x -> -x and y -> -y in `center`,
    /// `axle` and `up`, and a `body` box mirrored the same way. Every other
    /// field is kept as it was.
    ///
    /// Example: codewheel rig convert-frame old-rig.json --out rig.json
    ConvertFrame {
        /// The rig written for the old frame (JSON, or YAML by extension).
        input: PathBuf,
        /// Where to write the converted rig (JSON, or YAML by extension); not the input.
        #[arg(long)]
        out: PathBuf,
    },
    /// Measures the rig from a recording: each wheel's centre, axle and radius.
    ///
    /// Each frame's tag pose is found with the rough rig; then, per wheel,
    /// the geometry that makes the decoder's correlation peak highest over
    /// the frames (the wheel angles free) is searched for: a coarse scan,
    /// then Nelder-Mead. The centre's move along the axle is the strip's
    /// axial offset on the tread. Record the robot driving so that every
    /// wheel turns (10 s is plenty). The fitted rig keeps the rough file's
    /// layout, field order and YAML comments (only the numbers change), and
    /// is read back and validated. Prints each value with its uncertainty
    /// (the spread of fits on quarters of the frames), the change from the
    /// rough rig, and the accuracy before and after (the decoder's `ok`
    /// share and confidence; against --truth when given). Refuses a wheel
    /// seen in too few frames, one that does not turn, or a parameter the
    /// recording does not constrain.
    ///
    /// Example: codewheel rig fit drive.mp4 --rig rough.json --calib cam.yaml --out fitted.json
    Fit(FitArgs),
    /// Writes a copy of a rig with every wheel's centre, axle and radius
    /// moved at random (seeded): for trying `rig fit` on simulated frames.
    ///
    /// Each centre coordinate moves by up to --center-mm, each axle tilts by
    /// up to --axle-deg about a random direction across it (up tilts with
    /// it), each radius changes by up to --radius-percent, all drawn
    /// uniformly.
    ///
    /// Example: codewheel rig perturb fixtures/demo/rig.json --out rough.json --seed 1
    Perturb {
        /// The rig to perturb.
        input: PathBuf,
        /// Where to write the perturbed rig (the input's format); not the input.
        #[arg(long)]
        out: PathBuf,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Largest move of each centre coordinate, mm.
        #[arg(long, default_value_t = 3.0, value_parser = number(PERTURB_MM))]
        center_mm: f64,
        /// Largest tilt of each axle, degrees.
        #[arg(long, default_value_t = 3.0, value_parser = number(POSE_DEG))]
        axle_deg: f64,
        /// Largest change of each radius, percent.
        #[arg(long, default_value_t = 2.0, value_parser = number(PERTURB_PERCENT))]
        radius_percent: f64,
    },
}

#[derive(clap::Args, Debug)]
pub struct FitArgs {
    /// The recording: a video file, or an image file, directory or glob of images.
    input: String,
    /// The rough rig, as measured (JSON, or YAML by extension).
    #[arg(long)]
    rig: PathBuf,
    /// Camera calibration.
    #[arg(long)]
    calib: PathBuf,
    /// Where to write the fitted rig (the rough rig's format); not an input.
    #[arg(long)]
    out: PathBuf,
    /// The wheels to fit, as robot/wheel, comma separated (default: all).
    #[arg(long, value_delimiter = ',')]
    wheels: Vec<String>,
    /// Keep each radius as measured (fit only the centre and the axle).
    #[arg(long)]
    keep_radius: bool,
    /// Set each fitted wheel's zero_offset so that it reads 0 in this frame
    /// (put the wheels at their mechanical zero when the recording starts
    /// and give 0). Without it the rough rig's zero_offset is kept.
    #[arg(long, value_name = "FRAME")]
    zero_frame: Option<u64>,
    /// Most frames per wheel in the fit, spread evenly over those that show it.
    #[arg(long, default_value_t = 48)]
    frames: usize,
    /// Frames per second of an image sequence.
    #[arg(long, default_value_t = 30.0, value_parser = number(FPS))]
    fps: f64,
    /// The truth (JSON Lines, e.g. from `simulate`): the accuracy before and
    /// after is scored against it too.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// A JSON summary of the fit (values, uncertainties, accuracy).
    #[arg(long)]
    json: Option<PathBuf>,
    /// A self-contained HTML report of the fit: per wheel the changes and
    /// their uncertainty, the values before and after, and the confidence
    /// (and the error against --truth) per frame with each rig.
    #[arg(long, value_name = "HTML")]
    report: Option<PathBuf>,
}

/// Runs a rig subcommand.
pub fn run(command: RigCommand) -> Result<()> {
    match command {
        RigCommand::ConvertFrame { input, out } => {
            refuse_overwrite(&[&input], &[&out])?;
            codewheel::rig::convert_old_tag_frame(&input, &out)?;
            outln!("wrote {} (the wheels of {} in the tag frame of AprilTag's own images)", out.display(), input.display());
            Ok(())
        }
        RigCommand::Fit(a) => fit(a),
        RigCommand::Perturb { input, out, seed, center_mm, axle_deg, radius_percent } => {
            refuse_overwrite(&[&input], &[&out])?;
            let rig = Rig::load(&input)?;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut moved = rig.clone();
            for w in moved.robots.iter_mut().flat_map(|r| r.wheels.iter_mut()) {
                let c = center_mm / 1000.0;
                let shift = nalgebra::Vector3::from_fn(|_, _| rng.gen_range(-c..=c));
                let (tilt, dir) = (rng.gen_range(0.0..=axle_deg), rng.gen_range(0.0..std::f64::consts::TAU));
                let scale = 1.0 + rng.gen_range(-radius_percent..=radius_percent) / 100.0;
                let across = nalgebra::Unit::new_normalize(dir.cos() * w.up.into_inner() + dir.sin() * w.forward.into_inner());
                let turn = nalgebra::Rotation3::from_axis_angle(&across, tilt.to_radians());
                w.center += shift;
                w.axle = nalgebra::Unit::new_normalize(turn * w.axle.into_inner());
                w.up = nalgebra::Unit::new_normalize(turn * w.up.into_inner());
                w.forward = nalgebra::Unit::new_normalize(w.up.cross(&w.axle));
                w.radius *= scale;
            }
            rig_fit::write::write_rig(&input, &out, &rig_fit::updates(&moved))?;
            outln!(
                "wrote {} (the wheels of {} moved by up to {center_mm} mm, {axle_deg} deg and {radius_percent}%, seed {seed})",
                out.display(),
                input.display()
            );
            Ok(())
        }
    }
}

/// Reads the whole recording with `rig`; with `keep`, also keeps the frames and their poses.
fn read_all(input: &Input, fps: f64, camera: &Camera, rig: &Rig, keep: bool, label: &str) -> Result<(Vec<FrameReadings>, Vec<PosedFrame>)> {
    let reader = if matches!(input, Input::Images(_)) { "blur" } else { "motion" };
    let config = PipelineConfig { reader: ReaderOptions::parse(reader)?, ..PipelineConfig::default() };
    let mut pipe = Pipeline::new(camera.clone(), rig.clone(), config)?;
    let source = Source::open(input, fps, DeviceRequest::default())?;
    let bar = match source.len_hint() {
        Some(n) => ProgressBar::new(n),
        None => ProgressBar::new_spinner(),
    };
    bar.set_style(ProgressStyle::with_template("{msg:24} {bar:40} {pos}/{len} frames").unwrap_or(ProgressStyle::default_bar()));
    bar.set_message(label.to_string());
    let (mut readings, mut kept) = (Vec::new(), Vec::new());
    for frame in source {
        bar.inc(1);
        let image = match frame.image {
            Ok(i) => i,
            Err(e) => {
                bar.suspend(|| eprintln!("warning: frame {}: {e}", frame.index));
                continue;
            }
        };
        let r = pipe.process(frame.index, frame.time_s, &image)?.readings;
        if keep {
            let poses = r
                .robots
                .iter()
                .filter_map(|rr| {
                    rig.robots.iter().position(|x| x.name == rr.name).map(|k| (k, CameraFromTag::from_rvec_tvec(rr.rvec, rr.tvec)))
                })
                .collect();
            kept.push(PosedFrame { index: frame.index, image, poses });
        }
        readings.push(r);
    }
    bar.finish_and_clear();
    Ok((readings, kept))
}

fn fit(a: FitArgs) -> Result<()> {
    let input_files = super::input_files(&a.input);
    let mut inputs: Vec<&Path> = input_files.iter().map(PathBuf::as_path).chain([a.rig.as_path(), a.calib.as_path()]).collect();
    if let Some(t) = &a.truth {
        inputs.push(t);
    }
    let outputs: Vec<&Path> = [Some(&a.out), a.json.as_ref(), a.report.as_ref()].into_iter().flatten().map(PathBuf::as_path).collect();
    refuse_overwrite(&inputs, &outputs)?;
    let is_yaml = |p: &Path| matches!(p.extension().and_then(|e| e.to_str()), Some("yaml" | "yml"));
    if is_yaml(&a.rig) != is_yaml(&a.out) {
        bail!("{}: the fitted rig is written in the rough rig's format ({}): give it the same extension", a.out.display(), a.rig.display());
    }
    if a.frames < rig_fit::MIN_FRAMES {
        bail!("--frames {} is fewer than the {} a fit needs", a.frames, rig_fit::MIN_FRAMES);
    }
    let rig = Rig::load(&a.rig)?;
    let camera = Camera::load(&a.calib)?;
    let input = Input::resolve(&a.input)?;
    if matches!(input, Input::Device(_)) {
        bail!("{}: rig fit reads a recording, not a live device: record first (codewheel read --mcap, or any video)", a.input);
    }
    let truth = a.truth.as_deref().map(codewheel::output::read_json_lines).transpose()?;
    let mut which = Vec::new();
    for (r, robot) in rig.robots.iter().enumerate() {
        for (w, wheel) in robot.wheels.iter().enumerate() {
            if a.wheels.is_empty() || a.wheels.contains(&format!("{}/{}", robot.name, wheel.name)) {
                which.push((r, w));
            }
        }
    }
    for name in &a.wheels {
        if !rig.robots.iter().any(|r| r.wheels.iter().any(|w| format!("{}/{}", r.name, w.name) == *name)) {
            bail!("--wheels: {} has no wheel {name:?} (give robot/wheel)", a.rig.display());
        }
    }
    let t0 = std::time::Instant::now();
    let (before, frames) =
        read_all(&input, a.fps, &camera, &rig, true, "poses, rough rig").with_context(|| format!("reading {}", a.input))?;
    let config = FitConfig { radius: !a.keep_radius, max_frames: a.frames, zero_frame: a.zero_frame, ..FitConfig::default() };
    let bar = ProgressBar::new_spinner();
    bar.set_style(ProgressStyle::with_template("{spinner} {msg}").unwrap_or(ProgressStyle::default_spinner()));
    let progress = |wheel: &str, stage: &str, n: usize| bar.set_message(format!("fitting {wheel}: {stage}, {n} evaluations"));
    let fits = rig_fit::fit_wheels(&camera, &rig, &frames, &which, &config, &progress)?;
    bar.finish_and_clear();
    drop(frames);
    let fitted = rig_fit::fitted_rig(&rig, &fits);
    rig_fit::write::write_rig(&a.rig, &a.out, &rig_fit::updates(&fitted))?;
    let fitted = Rig::load(&a.out)?;
    let (after, _) = read_all(&input, a.fps, &camera, &fitted, false, "reading, fitted rig")?;
    let elapsed = t0.elapsed().as_secs_f64();
    let (mut summary, mut accuracy) = (Vec::new(), Vec::new());
    for f in &fits {
        let (robot, wheel) = (&rig.robots[f.robot], &rig.robots[f.robot].wheels[f.wheel]);
        outln!(
            "{}: {} frames, turning over {:.0} deg, {} evaluations; mean decoder fit {:.3} -> {:.3}",
            f.name,
            f.frames,
            f.turn_deg,
            f.evaluations,
            f.objective.0,
            f.objective.1
        );
        for (i, (p, unit)) in PARAMETERS.iter().enumerate() {
            if f.fitted_mask[i] {
                outln!("  {p:8} {:+7.2} +- {:.2} {unit}", f.change[i], f.sigma[i]);
            }
        }
        let c = f.fitted.center;
        let ax = f.fitted.axle;
        outln!(
            "  center [{:.5}, {:.5}, {:.5}] m (was [{:.5}, {:.5}, {:.5}]), axle [{:.5}, {:.5}, {:.5}] ({:.2} deg from the rough), radius {:.5} m (was {:.5}), zero_offset {:.4} rad",
            c.x, c.y, c.z, wheel.center.x, wheel.center.y, wheel.center.z, ax.x, ax.y, ax.z,
            rig_fit::axle_error_deg(&ax, &wheel.axle), f.fitted.radius, wheel.radius, f.fitted.zero_offset
        );
        let b = Accuracy::of(&before, truth.as_deref(), &rig, &robot.name, &wheel.name);
        let af = Accuracy::of(&after, truth.as_deref(), &fitted, &robot.name, &wheel.name);
        accuracy.push((b, af));
        let show = |x: &Accuracy| {
            format!(
                "{}/{} ok, confidence {:.3}{}",
                x.ok,
                x.read,
                x.confidence,
                x.within_bit.map_or(String::new(), |v| format!(", {:.1}% within one bit of the truth", 100.0 * v))
            )
        };
        outln!("  rough rig:  {}", show(&b));
        outln!("  fitted rig: {}", show(&af));
        summary.push(serde_json::json!({
            "wheel": f.name, "frames": f.frames, "turn_deg": f.turn_deg, "evaluations": f.evaluations,
            "objective_rough": f.objective.0, "objective_fitted": f.objective.1,
            "parameters": PARAMETERS.iter().enumerate().filter(|(i, _)| f.fitted_mask[*i]).map(|(i, (p, u))| serde_json::json!({"name": p, "unit": u, "change": f.change[i], "sigma": f.sigma[i]})).collect::<Vec<_>>(),
            "center": [c.x, c.y, c.z], "axle": [ax.x, ax.y, ax.z], "radius": f.fitted.radius, "zero_offset": f.fitted.zero_offset,
            "rough": { "center": [wheel.center.x, wheel.center.y, wheel.center.z], "axle": [wheel.axle.x, wheel.axle.y, wheel.axle.z], "radius": wheel.radius },
            "accuracy_rough": { "ok": b.ok, "read": b.read, "confidence": b.confidence, "within_one_bit": b.within_bit },
            "accuracy_fitted": { "ok": af.ok, "read": af.read, "confidence": af.confidence, "within_one_bit": af.within_bit },
        }));
    }
    outln!("wrote {} ({:.1} s)", a.out.display(), elapsed);
    if let Some(j) = &a.json {
        let text =
            serde_json::to_string_pretty(&serde_json::json!({ "rig": a.out, "rough": a.rig, "seconds": elapsed, "wheels": summary }))?
                + "\n";
        std::fs::write(j, text).with_context(|| format!("{}: cannot write", j.display()))?;
    }
    if let Some(path) = &a.report {
        let report = FitReport {
            input: &a.input,
            rough: &rig,
            fitted: &fitted,
            fits: &fits,
            accuracy: &accuracy,
            before: &before,
            after: &after,
            truth: truth.as_deref(),
        };
        std::fs::write(path, report.html()?).with_context(|| format!("{}: cannot write", path.display()))?;
        outln!("wrote {}", path.display());
    }
    Ok(())
}
