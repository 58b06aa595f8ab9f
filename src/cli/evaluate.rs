//! `codewheel evaluate`: the accuracy sweep of the paper's Fig. 7 and the
//! readers past it, written as CSV, Markdown and SVG/PNG charts.

use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::analysis::evaluate::{self, breakdown, Cell, Encoder, EvalConfig, Mode};
use codewheel::analysis::motion_map;
use codewheel::analysis::plot::{self, Chart, Series};
use codewheel::camera::Camera;
use codewheel::output::lock::OutputLock;
use codewheel::pipeline::{ReaderOptions, READERS};
use codewheel::rig::Rig;
use codewheel::sim::{scene::camera_pose, DEFAULT_SUPERSAMPLE};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::numbers::{number, CAMERA_HEIGHT_M, EXPOSURE_MS, FRACTION, NOISE_COEFFICIENT, POSE_DEG, POSE_M, SPEED_M_S, TILT_DEG};
use super::read::tree_path;

/// The paper's six encoders (Fig. 5), in its order.
const PAPER_ENCODERS: [&str; 6] = ["10-1", "8-1", "10-2", "2x8-1", "3x8-1", "2x10-2"];

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// Codebooks to compare (default: the paper's six in fixtures/codebooks).
    #[arg(long, num_args = 1..)]
    encoders: Vec<PathBuf>,
    /// Noise coefficients: A:B:STEP or a list (0,0.5,1).
    #[arg(long, default_value = "0:1.5:0.1")]
    noise: String,
    /// Random poses per encoder and noise level (the same for every encoder).
    #[arg(long, default_value_t = 300)]
    trials: usize,
    /// Seed of every draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// paper: the reader is given the true pose with pose noise, only the
    /// wheel's region is rendered (Section 6); pipeline: whole frames,
    /// tag detection and pose included; video: short videos of a driving
    /// robot read like paper mode, for the temporal readers (track, motion).
    #[arg(long, default_value = "paper")]
    mode: String,
    /// Readers to compare, comma-separated (default: all, each adding one
    /// improvement to the one before): paper, robust, ncc, wide, long, blur,
    /// and in video mode track and motion.
    #[arg(long)]
    readers: Option<String>,
    /// Pipeline mode: the pose methods to compare, comma-separated: corners
    /// (IPPE on the four corners), junctions (+ the tag's cross junctions),
    /// photometric (+ the whole tag aligned to the image), apriltag
    /// (AprilTag's own estimate_tag_pose, a baseline).
    #[arg(long, default_value = "junctions,photometric")]
    poses: String,
    /// Confidence below which a reading counts as low_confidence (for the ok precision).
    #[arg(long, default_value_t = codewheel::decode::LOW_CONFIDENCE, value_parser = number(FRACTION))]
    low_confidence: f64,
    /// Probability that a trial's wheel is partly hidden by an occluder the reader does not know about.
    #[arg(long, default_value_t = 0.0, value_parser = number(FRACTION))]
    occlusion: f64,
    /// Pipeline and paper modes: the robot tilted by up to DEG about each of
    /// the floor's two axes (uniform from -DEG to DEG). Unless given, by up
    /// to 4 degrees about one random axis.
    #[arg(long, value_name = "DEG", value_parser = number(TILT_DEG))]
    tilt: Option<f64>,
    /// Rig whose first robot's wheels carry each encoder in turn.
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Camera calibration.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Camera height above the ground, metres (0.8: about 1 px per mm on the tread, as in the paper).
    #[arg(long, default_value_t = 0.8, value_parser = number(CAMERA_HEIGHT_M))]
    camera_height: f64,
    #[command(flatten)]
    image_noise: super::simulate::ImageNoiseArgs,
    /// Pose noise at C = 1 given to the paper-mode reader: translation
    /// sigma, metres ("minor", as in the paper; see the README for why it
    /// is smaller than `simulate`'s).
    #[arg(long, default_value_t = evaluate::DEFAULT_POSE_M, value_parser = number(POSE_M))]
    pose_m_max: f64,
    /// Pose noise at C = 1: rotation sigma, degrees.
    #[arg(long, default_value_t = evaluate::DEFAULT_POSE_DEG, value_parser = number(POSE_DEG))]
    pose_deg_max: f64,
    /// Renderer samples per pixel side.
    #[arg(long, default_value_t = DEFAULT_SUPERSAMPLE)]
    supersample: u32,
    /// Video mode: frames per trial (30 frames/s; every frame is counted).
    #[arg(long, default_value_t = 10)]
    frames: usize,
    /// Video mode: the robot's speed, m/s (0.1: the wheels turn about 1.6 bits a frame).
    #[arg(long, default_value_t = 0.1, value_parser = number(SPEED_M_S))]
    speed: f64,
    /// Video mode: the camera's exposure, milliseconds (motion blur; at
    /// most the frame interval, 33.3 ms).
    #[arg(long, default_value_t = 0.0, value_parser = number(EXPOSURE_MS))]
    exposure: f64,
    /// Video mode: a speed x exposure map instead of one drive. The
    /// speeds, m/s: A:B:STEP or a list; with --exposures. Writes
    /// motion.csv, motion.md and motion.svg.
    #[arg(long, requires = "exposures")]
    speeds: Option<String>,
    /// Video mode: the exposures of the map, milliseconds: A:B:STEP or a list.
    #[arg(long, requires = "speeds")]
    exposures: Option<String>,
    /// Output directory: results.csv, results.md, fig7.svg/png, readers.svg/png.
    #[arg(long, default_value = "evaluation")]
    out: PathBuf,
}

fn readers(spec: Option<&str>, mode: Mode) -> Result<Vec<(String, ReaderOptions)>> {
    match spec {
        None => {
            Ok(READERS.iter().filter(|r| mode == Mode::Video || !r.options.temporal).map(|r| (r.name.to_string(), r.options)).collect())
        }
        Some(s) => s
            .split(',')
            .map(|name| {
                let name = name.trim();
                Ok((name.to_string(), ReaderOptions::parse(name)?))
            })
            .collect(),
    }
}

pub fn run(a: &EvaluateArgs) -> Result<()> {
    let mode: Mode = a.mode.parse()?;
    let levels = evaluate::parse_levels(&a.noise, "--noise", NOISE_COEFFICIENT)?;
    let encoder_paths: Vec<PathBuf> = if a.encoders.is_empty() {
        PAPER_ENCODERS.iter().map(|e| tree_path(&format!("fixtures/codebooks/{e}.json"))).collect()
    } else {
        a.encoders.clone()
    };
    let encoders = encoder_paths.iter().map(|p| Encoder::load(p)).collect::<codewheel::error::Result<Vec<_>>>()?;
    let camera = Camera::load(a.calib.clone().unwrap_or_else(|| tree_path("calib/sim-640x480.yaml")))?;
    let rig = Rig::load(a.rig.clone().unwrap_or_else(|| tree_path("fixtures/demo/rig.json")))?;
    let config = EvalConfig {
        camera,
        camera_from_world: camera_pose(a.camera_height, 0.0),
        rig,
        encoders,
        readers: readers(a.readers.as_deref(), mode)?,
        poses: a.poses.split(',').map(|p| p.trim().parse()).collect::<codewheel::error::Result<_>>()?,
        low_confidence: a.low_confidence,
        levels,
        noise: a.image_noise.noise(1.0, a.pose_m_max, a.pose_deg_max),
        trials: a.trials,
        seed: a.seed,
        mode,
        occlusion: a.occlusion,
        tilt: super::simulate::tilt(a.tilt),
        supersample: a.supersample,
        video_frames: a.frames,
        speed_m_s: a.speed,
        exposure_s: a.exposure / 1000.0,
    };
    if let (Some(speeds), Some(exposures)) = (&a.speeds, &a.exposures) {
        return run_map(a, &config, speeds, exposures);
    }
    // A second run into the same folder is refused, not mixed into this one's.
    let _lock = OutputLock::acquire(&a.out, true)?;
    let total = (config.encoders.len() * config.trials) as u64;
    let bar = ProgressBar::new(total);
    if mode == Mode::Video {
        bar.set_message(format!("x {} frames", a.frames));
    }
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} trials (encoder x trial) {msg}, {per_sec}, eta {eta}")
            .unwrap_or(ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let cells = evaluate::run(&config, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    write_outputs(&a.out, &config, &cells, secs)?;
    outln!(
        "{} encoders x {} readers x {} levels x {} trials ({} mode) in {:.1} s",
        config.encoders.len(),
        config.readers.len(),
        config.levels.len(),
        config.trials,
        a.mode,
        secs
    );
    outln!("{}", breakdown_table(&config, &cells));
    outln!("wrote {}/results.csv, results.md, fig7.svg/png, readers.svg/png", a.out.display());
    Ok(())
}

/// The speed x exposure map (`--speeds`, `--exposures`).
fn run_map(a: &EvaluateArgs, config: &EvalConfig, speeds: &str, exposures: &str) -> Result<()> {
    if config.mode != Mode::Video {
        bail!("--speeds and --exposures need --mode video");
    }
    let speeds = evaluate::parse_levels(speeds, "--speeds", SPEED_M_S)?;
    let exposures = evaluate::parse_levels(exposures, "--exposures", EXPOSURE_MS)?;
    // A second run into the same folder is refused, not mixed into this one's.
    let _lock = OutputLock::acquire(&a.out, true)?;
    let total = (speeds.len() * exposures.len() * config.encoders.len() * config.trials) as u64;
    let bar = ProgressBar::new(total);
    bar.set_message(format!("x {} frames", a.frames));
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} trials (speed x exposure x encoder x trial) {msg}, {per_sec}, eta {eta}")
            .unwrap_or(ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let cells = motion_map::run(config, &speeds, &exposures, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let write = |name: &str, text: String| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))
    };
    let markdown = motion_map::to_markdown(&cells);
    write("motion.csv", motion_map::to_csv(&cells))?;
    write(
        "motion.md",
        format!(
            "# Within one bit against speed and exposure\n\n{} trials of {} frames per point, seed {}, {:.1} s.\n\n{markdown}",
            config.trials,
            config.video_frames,
            config.seed,
            started.elapsed().as_secs_f64()
        ),
    )?;
    write("motion.svg", motion_map::svg(&cells))?;
    outln!(
        "{} speeds x {} exposures x {} readers x {} trials of {} frames in {:.1} s",
        speeds.len(),
        exposures.len(),
        config.readers.len(),
        config.trials,
        config.video_frames,
        started.elapsed().as_secs_f64()
    );
    for line in markdown.lines().filter(|l| l.starts_with("Area") || l.starts_with("## ")) {
        outln!("{line}");
    }
    outln!("wrote {}/motion.csv, motion.md, motion.svg", a.out.display());
    Ok(())
}

/// Per encoder and pose, the noise level where each reader falls below 95%.
fn breakdown_table(config: &EvalConfig, cells: &[Cell]) -> String {
    let top = config.levels.iter().copied().fold(0.0, f64::max);
    let mut s = String::from("below 95% correct at noise (> = never, within the levels):\n");
    s += &format!("{:<10} {:<12}", "encoder", "pose");
    for (r, _) in &config.readers {
        s += &format!(" {r:>8}");
    }
    s += "\n";
    let poses = evaluate::distinct(cells, |c| c.pose.clone());
    for e in &config.encoders {
        for p in &poses {
            s += &format!("{:<10} {p:<12}", e.name);
            for (r, _) in &config.readers {
                match breakdown(cells, &e.name, p, r) {
                    Some(b) => s += &format!(" {b:>8.2}"),
                    None => s += &format!(" {:>8}", format!(">{top:.1}")),
                }
            }
            s += "\n";
        }
    }
    s
}

/// The curve of one encoder and reader, with the last pose method (the best, by default).
fn curve(cells: &[Cell], encoder: &str, reader: &str) -> Vec<(f64, f64)> {
    let pose = cells.iter().rev().find(|c| c.encoder == encoder).map(|c| c.pose.clone()).unwrap_or_default();
    cells.iter().filter(|c| c.encoder == encoder && c.reader == reader && c.pose == pose).map(|c| (c.noise, 100.0 * c.fraction())).collect()
}

fn write_outputs(out: &Path, config: &EvalConfig, cells: &[Cell], secs: f64) -> Result<()> {
    let write = |name: &str, text: String| -> Result<()> {
        let p = out.join(name);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))
    };
    write("results.csv", evaluate::to_csv(cells))?;
    let readers_desc: String =
        config.readers.iter().map(|(r, _)| format!("- `{r}`: {}\n", READERS.iter().find(|x| x.name == r).map_or("", |x| x.adds))).collect();
    write(
        "results.md",
        format!(
            "# Percent correct within one bit (+-2pi/K)\n\n{} trials per cell, seed {}, {:?} mode, occlusion {}, tilt {}, {:.1} s.\nNoise at C = 1: blur {} px, AWGN {}, range loss {}, pose {} m and {:.3} deg.\n\nReaders:\n{}\n{}\n```\n{}```\n",
            config.trials,
            config.seed,
            config.mode,
            config.occlusion,
            config.tilt,
            secs,
            config.noise.blur_px,
            config.noise.awgn,
            config.noise.range_loss,
            config.noise.pose_m,
            config.noise.pose_rad.to_degrees(),
            readers_desc,
            evaluate::to_markdown(cells),
            breakdown_table(config, cells)
        ),
    )?;
    let x_range =
        (config.levels.iter().copied().fold(f64::INFINITY, f64::min), config.levels.iter().copied().fold(0.0, f64::max).max(1e-3));
    let x_range = if x_range.1 > x_range.0 { x_range } else { (x_range.0, x_range.0 + 1.0) };
    let first = &config.readers[0].0;
    let last = &config.readers[config.readers.len() - 1].0;
    let mut series = Vec::new();
    for (i, e) in config.encoders.iter().enumerate() {
        series.push(Series { label: format!("{} ({first})", e.name), points: curve(cells, &e.name, first), colour: i, dashed: false });
        if last != first {
            series.push(Series { label: format!("{} ({last})", e.name), points: curve(cells, &e.name, last), colour: i, dashed: true });
        }
    }
    let fig7 = Chart {
        title: format!("Correct readings (within one bit) against noise: {first} and {last} readers"),
        x_label: "noise coefficient".into(),
        y_label: "% correct".into(),
        x_range,
        y_range: (0.0, 100.0),
        series,
    };
    plot::save(&fig7, &out.join("fig7"))?;
    // Every reader on the last encoder (the paper's best, two (10,2), by default).
    let e = &config.encoders[config.encoders.len() - 1].name;
    let series = config
        .readers
        .iter()
        .enumerate()
        .map(|(i, (r, _))| Series { label: r.clone(), points: curve(cells, e, r), colour: i, dashed: false })
        .collect();
    let readers = Chart {
        title: format!("Readers on {e}"),
        x_label: "noise coefficient".into(),
        y_label: "% correct".into(),
        x_range,
        y_range: (0.0, 100.0),
        series,
    };
    plot::save(&readers, &out.join("readers"))?;
    Ok(())
}
