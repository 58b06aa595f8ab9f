//! `codewheel calibrate`: a camera calibration from views of a board, or the
//! conversion of an OpenCV FileStorage calibration to the ROS layout.

use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::calibration::{calibrate, Board, BoardCorners, View, MIN_VIEWS};
use codewheel::camera::Camera;
use codewheel::source::{DeviceRequest, Input, Source};
use std::path::{Path, PathBuf};

/// Mean corner motion (pixels) between two frames under which a board counts as held steady.
const STEADY_PX: f64 = 1.0;
/// Least mean corner distance from every view already taken, as a fraction
/// of the image diagonal, for a video frame to be a new view.
const DISTINCT_FRACTION: f64 = 0.04;
/// Frames of a video or device between two progress lines (a board search
/// of a frame without a board takes about 0.3 s at 640 x 480).
const PROGRESS_FRAMES: u64 = 10;

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// Views: image files, directories or globs of images, videos, or a
    /// V4L2 device (/dev/videoN). From videos and devices a frame is taken
    /// when the board is held steady and seen from a new place.
    inputs: Vec<String>,
    /// The board: chessboard:COLSxROWS:SQUARE_M (inner corners) or
    /// charuco:COLSxROWS:SQUARE_M:MARKER_M (squares; DICT_4X4_50).
    #[arg(long)]
    board: Option<String>,
    /// Convert this OpenCV FileStorage calibration to the ROS layout instead.
    #[arg(long, conflicts_with = "board")]
    convert: Option<PathBuf>,
    /// The calibration to write (ROS camera_info YAML).
    #[arg(long)]
    out: PathBuf,
    /// camera_name in the file.
    #[arg(long, default_value = "camera")]
    name: String,
    /// Estimate k3 too (by default it stays 0, the usual choice for lenses of moderate distortion).
    #[arg(long)]
    k3: bool,
    /// Views to take from a video or device, at most (at least the calibration's minimum).
    #[arg(long, default_value_t = 30)]
    max_views: usize,
    /// V4L2: requested frame width.
    #[arg(long)]
    width: Option<u32>,
    /// V4L2: requested frame height.
    #[arg(long)]
    height: Option<u32>,
    /// The camera's response, written as the file's camera_response: srgb
    /// (nearly every USB, IP and phone camera: the default, and a
    /// converted file's unless it says) or linear (a machine-vision camera
    /// sending raw values). The tag's pose is fitted to the light it decodes.
    #[arg(long, value_parser = codewheel::camera::Response::parse)]
    response: Option<codewheel::camera::Response>,
}

fn mean_distance(a: &BoardCorners, b: &BoardCorners) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for (i, p) in a {
        if let Some((_, q)) = b.iter().find(|(j, _)| j == i) {
            sum += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            n += 1;
        }
    }
    if n == 0 {
        f64::INFINITY
    } else {
        sum / n as f64
    }
}

pub fn run(a: CalibrateArgs) -> Result<()> {
    // A folder or a glob of views is checked as its images.
    let files: Vec<PathBuf> = a.inputs.iter().flat_map(|spec| super::input_files(spec)).chain(a.convert.clone()).collect();
    super::refuse_overwrite(&files.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &[&a.out])?;
    if let Some(src) = &a.convert {
        return convert(&a, src);
    }
    let Some(spec) = &a.board else { bail!("give --board SPEC and the views, or --convert FILE") };
    let board: Board = spec.parse()?;
    if a.inputs.is_empty() {
        bail!("no views: give image files, a directory, a glob, a video or a device");
    }
    if a.max_views < MIN_VIEWS {
        bail!("--max-views {} is below the {MIN_VIEWS} views a calibration needs", a.max_views);
    }
    let mut found = Found::default();
    for input in &a.inputs {
        found.take_views(input, &a, &board)?;
    }
    let Found { views, size, looked, unreadable } = found;
    let Some((width, height, _)) = size else { bail!("no image could be read from {} (unreadable: {unreadable})", a.inputs.join(" ")) };
    if views.is_empty() {
        bail!("no board ({spec}) found in any of the {looked} images or frames");
    }
    if views.len() < MIN_VIEWS {
        bail!(
            "the board ({spec}) was found in only {} of {looked} images or frames; a calibration needs at least {MIN_VIEWS}",
            views.len()
        );
    }
    let mut cal = calibrate(&board, &views, width, height, !a.k3, &a.name)?;
    cal.camera.response = a.response.unwrap_or_default();
    print_calibration(&cal, views.len(), looked)?;
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    cal.camera.save(&a.out)?;
    outln!("wrote {}", a.out.display());
    Ok(())
}

/// `--convert`: a calibration of another format written as ours.
fn convert(a: &CalibrateArgs, src: &Path) -> Result<()> {
    if !a.inputs.is_empty() {
        bail!("--convert takes no INPUT");
    }
    let mut camera = Camera::load(src)?;
    camera.response = a.response.unwrap_or(camera.response);
    for w in camera.warnings() {
        eprintln!("warning: {}: {w}", src.display());
    }
    camera.save(&a.out)?;
    outln!("wrote {} (from {})", a.out.display(), src.display());
    Ok(())
}

/// The views found so far, over every input.
#[derive(Default)]
struct Found {
    views: Vec<View>,
    /// The first image's size and name (every image must have it).
    size: Option<(u32, u32, String)>,
    /// Images and frames looked at.
    looked: usize,
    /// Images and frames that could not be read.
    unreadable: usize,
}

impl Found {
    /// Takes the views of one input: every image of a file list, or of a
    /// video or device the frames where the board is steady and not where
    /// it was in a view taken before.
    fn take_views(&mut self, spec: &str, a: &CalibrateArgs, board: &Board) -> Result<()> {
        let input = Input::resolve(spec)?;
        let names: Option<Vec<String>> = match &input {
            Input::Images(files) => Some(files.iter().map(|f| f.display().to_string()).collect()),
            _ => None,
        };
        let stream = names.is_none();
        let live = matches!(input, Input::Device(_));
        let mut source = Source::open(&input, 30.0, DeviceRequest { width: a.width, height: a.height, fps: None })?;
        let mut previous: Option<BoardCorners> = None;
        let (mut taken, mut frames, mut with_board) = (0, 0u64, 0u64);
        let total = source.len_hint().map(|n| format!(" of {n}")).unwrap_or_default();
        for frame in source.by_ref() {
            frames += 1;
            // A video or device says how far it is, board or not.
            if stream && frames % PROGRESS_FRAMES == 0 {
                eprintln!("{spec}: frame {frames}{total}, board seen in {with_board}, {taken} views taken");
            }
            let name = names
                .as_ref()
                .and_then(|n| n.get(frame.index as usize).cloned())
                .unwrap_or_else(|| format!("{spec} frame {}", frame.index));
            let image = match frame.image {
                Ok(i) => i,
                Err(e) => {
                    eprintln!("warning: {name}: skipped: {e}");
                    self.unreadable += 1;
                    continue;
                }
            };
            self.check_size(&image, &name)?;
            self.looked += 1;
            let Some(corners) = board.detect(&image)? else {
                previous = None;
                continue;
            };
            with_board += 1;
            let take = if stream {
                let diag = f64::from(image.width()).hypot(f64::from(image.height()));
                let steady = previous.as_ref().is_some_and(|p| mean_distance(p, &corners) < STEADY_PX);
                let distinct = self.views.iter().all(|v| mean_distance(&v.corners, &corners) > DISTINCT_FRACTION * diag);
                steady && distinct
            } else {
                true
            };
            previous = Some(corners.clone());
            if take {
                taken += 1;
                if live || stream {
                    eprintln!("view {} taken ({name}, {} corners)", self.views.len() + 1, corners.len());
                }
                self.views.push(View { name, corners });
                if stream && taken >= a.max_views {
                    break;
                }
            }
        }
        if stream {
            eprintln!("{spec}: {frames} frames read, board seen in {with_board}, {taken} views taken");
        }
        Ok(())
    }

    /// Refuses an image of another size than the first one's.
    fn check_size(&mut self, image: &image::GrayImage, name: &str) -> Result<()> {
        match &self.size {
            None => self.size = Some((image.width(), image.height(), name.to_string())),
            Some((w, h, first)) if (*w, *h) != (image.width(), image.height()) => {
                bail!(
                    "mixed image sizes: {first} is {w}x{h}, {name} is {}x{}; one calibration is for one image size",
                    image.width(),
                    image.height()
                )
            }
            _ => {}
        }
        Ok(())
    }
}

/// The calibration's summary: the views used and rejected, each view's
/// error, the camera's parameters, the corners the board never reached.
fn print_calibration(cal: &codewheel::calibration::Calibration, with_board: usize, looked: usize) -> Result<()> {
    let used = cal.views.iter().filter(|v| v.used).count();
    let c = &cal.camera;
    outln!(
        "{with_board} views with the board out of {looked} ({}x{}); {used} used, {} rejected as outliers",
        c.width,
        c.height,
        with_board - used
    );
    for codewheel::calibration::ViewFit { name, rms_px: err, used: u } in &cal.views {
        outln!("  {:>7.3} px  {}{}", err, name, if *u { "" } else { "  (rejected)" });
    }
    outln!("RMS reprojection error {:.3} px", cal.rms_px);
    outln!(
        "fx {:.2} fy {:.2} cx {:.2} cy {:.2}, k1 {:.5} k2 {:.5} p1 {:.5} p2 {:.5} k3 {:.5}",
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.dist[0],
        c.dist[1],
        c.dist[2],
        c.dist[3],
        c.dist[4]
    );
    if !cal.uncovered.is_empty() {
        eprintln!(
            "warning: the board never reached the image's {} corner{}: distortion there is extrapolated; add views with the board near them",
            cal.uncovered.join(", "),
            if cal.uncovered.len() > 1 { "s" } else { "" }
        );
    }
    Ok(())
}
