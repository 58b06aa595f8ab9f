//! Camera calibration from views of a board: a chessboard (OpenCV's
//! `findChessboardCornersSB`, sub-pixel by construction) or a ChArUco board
//! (OpenCV's aruco: markers, then the chessboard corners between them),
//! `calibrateCamera` over every view, rejection of views whose reprojection
//! error is an outlier, and a recalibration without them.
//!
//! Board specs (also for `codewheel print --board`):
//! - `chessboard:COLSxROWS:SQUARE_M`: COLS x ROWS inner corners (OpenCV's
//!   pattern size), squares of SQUARE_M metres; the board has COLS+1 x
//!   ROWS+1 squares, the top-left one black;
//! - `charuco:COLSxROWS:SQUARE_M:MARKER_M`: COLS x ROWS squares (OpenCV's
//!   CharucoBoard), markers of MARKER_M metres from DICT_4X4_50.

use crate::camera::Camera;
use crate::error::{Error, Result};
use opencv::core::{Mat, Point2f, Point3f, Ptr, Size, TermCriteria, Vector};
use opencv::prelude::*;

/// Fewest views with the board that a calibration accepts.
pub const MIN_VIEWS: usize = 6;
/// A view is rejected when its RMS reprojection error exceeds this many
/// times the median of the views, and [`REJECT_FLOOR_PX`].
pub const REJECT_FACTOR: f64 = 3.0;
/// Errors under this (pixels) are never outliers.
pub const REJECT_FLOOR_PX: f64 = 0.3;
/// The largest standard deviation of a focal length, as a fraction of it,
/// that a calibration is written with: views that barely differ in pose
/// (seven copies of one view) leave the focal lengths undetermined, with a
/// deviation of tens of percent, where a good set gives well under 1%.
pub const MAX_FOCAL_SD_FRACTION: f64 = 0.05;
/// Two views whose common corners lie within this many pixels of each
/// other on average are one view twice (the same image, a camera and a
/// board that did not move).
pub const SAME_VIEW_PX: f64 = 1.0;
/// The least spread of the board's orientation over the views, degrees:
/// boards that all face the camera the same way (parallel planes) do not
/// determine the focal lengths (Zhang's degenerate case).
pub const MIN_TILT_SPREAD_DEG: f64 = 5.0;
/// Fewest ChArUco corners for a view to count.
pub const MIN_CHARUCO_CORNERS: usize = 8;
/// Most inner corners a side of a chessboard: calibration boards have tens
/// (OpenCV's own example 9 x 6), and 100 x 100 is already 10^4 corners to
/// find in every view.
pub const MAX_BOARD_CORNERS: usize = 100;
/// Largest side of a board's printed page (metres, quiet zone included):
/// the widest roll printers take about 3 m, and a board must be flat.
pub const MAX_BOARD_PAGE_M: f64 = 3.0;
/// Largest side of a board page rasterised for PNG or PDF (pixels), as a
/// tag page's: the page, the board drawing and OpenCV's copy of it are a
/// byte a pixel each, so this keeps a page under 1 GB. 600 dpi fits a page
/// of 0.67 m; larger pages print at lower dpi (the error says which).
pub const MAX_BOARD_PAGE_PX: f64 = 16000.0;

/// Detected corners: (index into [`Board::object_points`], pixel).
pub type Corners = Vec<(usize, [f64; 2])>;

/// A calibration board.
#[derive(Clone, Debug, PartialEq)]
pub enum Board {
    /// Inner corners `cols x rows`, square edge in metres.
    Chessboard {
        /// Inner corners along x.
        cols: usize,
        /// Inner corners along y.
        rows: usize,
        /// Square edge (metres).
        square: f64,
    },
    /// ChArUco: squares `cols x rows`, square and marker edges in metres (DICT_4X4_50).
    Charuco {
        /// Squares along x.
        cols: usize,
        /// Squares along y.
        rows: usize,
        /// Square edge (metres).
        square: f64,
        /// Marker edge (metres).
        marker: f64,
    },
}

impl std::str::FromStr for Board {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::InvalidParameter(format!(
                "board {s:?}: {why} (expected chessboard:COLSxROWS:SQUARE_M or charuco:COLSxROWS:SQUARE_M:MARKER_M)"
            ))
        };
        let parts: Vec<&str> = s.split(':').collect();
        let size = |t: &str| -> Result<(usize, usize)> {
            let (c, r) = t.split_once(['x', 'X']).ok_or_else(|| bad("the size is not COLSxROWS"))?;
            Ok((
                c.trim().parse().map_err(|_| bad("the columns are not a number"))?,
                r.trim().parse().map_err(|_| bad("the rows are not a number"))?,
            ))
        };
        let metres = |t: &str| -> Result<f64> {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| *v > 0.0 && v.is_finite())
                .ok_or_else(|| bad("a length is not a positive number of metres"))
        };
        let board = match parts.as_slice() {
            ["chessboard", sz, sq] => {
                let (cols, rows) = size(sz)?;
                if cols < 2 || rows < 2 {
                    return Err(bad("a chessboard needs at least 2 x 2 inner corners"));
                }
                if cols > MAX_BOARD_CORNERS || rows > MAX_BOARD_CORNERS {
                    return Err(bad(&format!("a chessboard has at most {MAX_BOARD_CORNERS} x {MAX_BOARD_CORNERS} inner corners")));
                }
                Board::Chessboard { cols, rows, square: metres(sq)? }
            }
            ["charuco", sz, sq, mk] => {
                let (cols, rows) = size(sz)?;
                let (square, marker) = (metres(sq)?, metres(mk)?);
                if cols < 3 || rows < 3 {
                    return Err(bad("a ChArUco board needs at least 3 x 3 squares"));
                }
                if marker >= square {
                    return Err(bad("the marker must be smaller than the square"));
                }
                if cols.saturating_mul(rows) / 2 > 50 {
                    return Err(bad("DICT_4X4_50 has 50 markers: at most 100 squares"));
                }
                Board::Charuco { cols, rows, square, marker }
            }
            _ => return Err(bad("unknown layout")),
        };
        let (w, h) = board.page_m();
        if w.max(h) > MAX_BOARD_PAGE_M {
            return Err(bad(&format!("its page would be {w:.3} x {h:.3} m, at most {MAX_BOARD_PAGE_M} m a side")));
        }
        Ok(board)
    }
}

impl Board {
    /// The board's corner points (metres, board frame z = 0), in the order
    /// (and, for ChArUco, with the ids) the detector reports them.
    pub fn object_points(&self) -> Result<Vec<[f64; 3]>> {
        match *self {
            Board::Chessboard { cols, rows, square } => {
                Ok((0..rows).flat_map(|r| (0..cols).map(move |c| [c as f64 * square, r as f64 * square, 0.0])).collect())
            }
            Board::Charuco { .. } => {
                let b = self.charuco()?;
                Ok(b.chessboard_corners().iter().map(|p| [f64::from(p.x), f64::from(p.y), 0.0]).collect())
            }
        }
    }

    /// The printed extent (metres): every square.
    pub fn size_m(&self) -> (f64, f64) {
        match *self {
            Board::Chessboard { cols, rows, square } => ((cols + 1) as f64 * square, (rows + 1) as f64 * square),
            Board::Charuco { cols, rows, square, .. } => (cols as f64 * square, rows as f64 * square),
        }
    }

    fn charuco(&self) -> Result<Ptr<opencv::aruco::CharucoBoard>> {
        let Board::Charuco { cols, rows, square, marker } = *self else {
            return Err(Error::InvalidParameter("not a ChArUco board".into()));
        };
        let dict = opencv::aruco::get_predefined_dictionary(opencv::aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50)?;
        Ok(opencv::aruco::CharucoBoard::create(cols as i32, rows as i32, square as f32, marker as f32, &dict)?)
    }

    /// The board drawn by OpenCV at `px_per_m` (ChArUco), white outside; for
    /// a chessboard the squares. Grey, row 0 at the board's y = 0.
    pub fn draw(&self, px_per_m: f64) -> Result<image::GrayImage> {
        let (w, h) = self.size_m();
        let (wp, hp) = ((w * px_per_m).round().max(1.0) as u32, (h * px_per_m).round().max(1.0) as u32);
        match *self {
            Board::Chessboard { square, .. } => Ok(image::GrayImage::from_fn(wp, hp, |x, y| {
                let (i, j) = (((f64::from(x) + 0.5) / px_per_m / square) as usize, ((f64::from(y) + 0.5) / px_per_m / square) as usize);
                image::Luma([if (i + j) % 2 == 0 { 0 } else { 255 }])
            })),
            Board::Charuco { .. } => {
                let mut b = self.charuco()?;
                let mut img = Mat::default();
                b.draw(Size::new(wp as i32, hp as i32), &mut img, 0, 1)?;
                let data = img.data_typed::<u8>()?.to_vec();
                image::GrayImage::from_raw(img.cols() as u32, img.rows() as u32, data)
                    .ok_or_else(|| Error::InvalidParameter("board drawing size".into()))
            }
        }
    }

    /// The printed page (metres): the board and a white quiet zone of one square around it.
    pub fn page_m(&self) -> (f64, f64) {
        let (w, h) = self.size_m();
        let q = self.square();
        (w + 2.0 * q, h + 2.0 * q)
    }

    /// The square edge (metres).
    pub fn square(&self) -> f64 {
        match *self {
            Board::Chessboard { square, .. } | Board::Charuco { square, .. } => square,
        }
    }

    /// Board-frame coordinates (metres) of the top-left corner of
    /// [`Board::draw`]'s drawing: a chessboard's corner points start at its
    /// first inner corner, one square in; a ChArUco board's at the drawing's corner.
    pub fn drawing_origin(&self) -> (f64, f64) {
        match *self {
            Board::Chessboard { square, .. } => (-square, -square),
            Board::Charuco { .. } => (0.0, 0.0),
        }
    }

    /// The least distance between neighbouring detected chessboard corners (pixels).
    fn min_corner_spacing(&self, corners: &Vector<Point2f>) -> f64 {
        let Board::Chessboard { cols, rows, .. } = *self else { return 10.0 };
        let at = |r: usize, c: usize| corners.get(r * cols + c).map(|p| (f64::from(p.x), f64::from(p.y))).unwrap_or((0.0, 0.0));
        let mut least = f64::INFINITY;
        for r in 0..rows {
            for c in 0..cols {
                let (x, y) = at(r, c);
                if c + 1 < cols {
                    let (x2, y2) = at(r, c + 1);
                    least = least.min((x2 - x).hypot(y2 - y));
                }
                if r + 1 < rows {
                    let (x2, y2) = at(r + 1, c);
                    least = least.min((x2 - x).hypot(y2 - y));
                }
            }
        }
        least
    }

    /// The page rasterised at `dpi`.
    ///
    /// # Errors
    /// When `dpi` is unusable, the page would exceed [`MAX_BOARD_PAGE_PX`]
    /// a side (the error gives the dpi that fits), or OpenCV cannot draw the board.
    pub fn page_image(&self, dpi: f64) -> Result<image::GrayImage> {
        if !(dpi > 0.0 && dpi <= 2400.0) {
            return Err(Error::InvalidParameter(format!("dpi {dpi} must be in (0, 2400]")));
        }
        let px_per_m = dpi / 0.0254;
        let (pw, ph) = self.page_m();
        let (wf, hf) = ((pw * px_per_m).round(), (ph * px_per_m).round());
        if wf.max(hf) > MAX_BOARD_PAGE_PX {
            let most = (MAX_BOARD_PAGE_PX / pw.max(ph) * 0.0254).floor();
            return Err(Error::InvalidParameter(format!(
                "a board page of {wf}x{hf} pixels at {dpi} dpi is too large for a PNG or PDF (at most {MAX_BOARD_PAGE_PX} a side: \
                 {most} dpi or less for this page, or SVG for a chessboard)"
            )));
        }
        let board = self.draw(px_per_m)?;
        let (wp, hp) = (wf as u32, hf as u32);
        let q = (self.square() * px_per_m).round() as i64;
        let mut page = image::GrayImage::from_pixel(wp, hp, image::Luma([255]));
        image::imageops::overlay(&mut page, &board, q, q);
        Ok(page)
    }

    /// The page as SVG in millimetres (chessboards: their squares as rectangles).
    ///
    /// # Errors
    /// For a ChArUco board (print it as PDF or PNG).
    pub fn page_svg(&self) -> Result<String> {
        let (pw, ph) = self.page_m();
        Ok(crate::artwork::svg_document(pw, ph, &crate::artwork::Printable::svg_elements(self)?))
    }

    /// A chessboard's black squares as SVG rectangles, in millimetres.
    fn svg_squares(&self, cols: usize, rows: usize, square: f64) -> String {
        let mm = |v: f64| v * 1e3;
        let mut svg = "<g shape-rendering=\"crispEdges\" fill=\"black\">\n".to_string();
        for j in 0..=rows {
            for i in 0..=cols {
                if (i + j) % 2 == 0 {
                    svg += &format!(
                        "<rect x=\"{:.4}\" y=\"{:.4}\" width=\"{:.4}\" height=\"{:.4}\"/>\n",
                        mm((i + 1) as f64 * square),
                        mm((j + 1) as f64 * square),
                        mm(square),
                        mm(square)
                    );
                }
            }
        }
        svg += "</g>\n";
        svg
    }

    /// Writes the page to `path` in the format its extension names (`.svg`
    /// for chessboards, `.pdf`, `.png`; `dpi` for the raster ones).
    ///
    /// # Errors
    /// On an unknown extension or a failed write.
    pub fn save_page(&self, path: &std::path::Path, dpi: f64) -> Result<()> {
        crate::artwork::save_printable(self, path, dpi)
    }

    /// The board's spec, as `--board` takes it (`chessboard:9x6:0.025`).
    pub fn spec(&self) -> String {
        match *self {
            Board::Chessboard { cols, rows, square } => format!("chessboard:{cols}x{rows}:{square}"),
            Board::Charuco { cols, rows, square, marker } => format!("charuco:{cols}x{rows}:{square}:{marker}"),
        }
    }

    /// The board with its squares (and markers) shrunk so that its page fits
    /// `paper`, the square rounded down to a tenth of a millimetre; the board
    /// itself when it fits already.
    ///
    /// # Errors
    /// When even a 2 mm square would not fit.
    pub fn shrunk_to_fit(&self, paper: &crate::artwork::Paper) -> Result<Board> {
        let (w, h) = self.page_m();
        if paper.fits(w, h) {
            return Ok(self.clone());
        }
        let square = ((self.square() * paper.fit_scale(w, h)) * 1e4).floor() / 1e4;
        if square < 0.002 {
            return Err(Error::InvalidParameter(format!(
                "board {}: its squares would be under 2 mm to fit {}",
                self.spec(),
                paper.describe_area()
            )));
        }
        let scale = square / self.square();
        Ok(match *self {
            Board::Chessboard { cols, rows, .. } => Board::Chessboard { cols, rows, square },
            Board::Charuco { cols, rows, marker, .. } => {
                Board::Charuco { cols, rows, square, marker: (marker * scale * 1e5).floor() / 1e5 }
            }
        })
    }

    /// Where the board's corners are in a grey `image`: (index into
    /// [`Board::object_points`], pixel) pairs, `None` when the board is not
    /// found (a ChArUco view needs [`MIN_CHARUCO_CORNERS`]).
    pub fn detect(&self, image: &image::GrayImage) -> Result<Option<Corners>> {
        let mat = Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.as_raw())?;
        match *self {
            Board::Chessboard { cols, rows, .. } => {
                let mut corners = Vector::<Point2f>::new();
                let flags =
                    opencv::calib3d::CALIB_CB_NORMALIZE_IMAGE | opencv::calib3d::CALIB_CB_EXHAUSTIVE | opencv::calib3d::CALIB_CB_ACCURACY;
                let found = opencv::calib3d::find_chessboard_corners_sb(&mat, Size::new(cols as i32, rows as i32), &mut corners, flags)?;
                if !found || corners.len() != cols * rows {
                    return Ok(None);
                }
                // Sub-pixel refinement on the image gradients: the SB detector's
                // corners are off by up to tenths of a pixel on oblique views.
                let win = (self.min_corner_spacing(&corners) * 0.4).clamp(2.0, 11.0) as i32;
                let criteria = TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 50, 1e-4)?;
                opencv::imgproc::corner_sub_pix(&mat, &mut corners, Size::new(win, win), Size::new(-1, -1), criteria)?;
                Ok(Some(corners.iter().enumerate().map(|(i, p)| (i, [f64::from(p.x), f64::from(p.y)])).collect()))
            }
            Board::Charuco { .. } => {
                let board = self.charuco()?;
                let dict = opencv::aruco::get_predefined_dictionary(opencv::aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50)?;
                let mut marker_corners = Vector::<Vector<Point2f>>::new();
                let mut marker_ids = Vector::<i32>::new();
                let params = opencv::aruco::DetectorParameters::create()?;
                let mut rejected = Vector::<Vector<Point2f>>::new();
                opencv::aruco::detect_markers(&mat, &dict, &mut marker_corners, &mut marker_ids, &params, &mut rejected)?;
                if marker_ids.is_empty() {
                    return Ok(None);
                }
                let mut corners = Vector::<Point2f>::new();
                let mut ids = Vector::<i32>::new();
                opencv::aruco::interpolate_corners_charuco(
                    &marker_corners,
                    &marker_ids,
                    &mat,
                    &board,
                    &mut corners,
                    &mut ids,
                    &opencv::core::no_array(),
                    &opencv::core::no_array(),
                    2,
                )?;
                if (ids.len()) < MIN_CHARUCO_CORNERS {
                    return Ok(None);
                }
                Ok(Some(ids.iter().zip(corners.iter()).map(|(id, p)| (id as usize, [f64::from(p.x), f64::from(p.y)])).collect()))
            }
        }
    }
}

impl crate::artwork::Printable for Board {
    fn page_m(&self) -> (f64, f64) {
        Board::page_m(self)
    }
    fn svg_elements(&self) -> Result<String> {
        let Board::Chessboard { cols, rows, square } = *self else {
            return Err(Error::InvalidParameter("a ChArUco board prints as PDF or PNG, not SVG".into()));
        };
        Ok(self.svg_squares(cols, rows, square))
    }
    fn pdf_content(&self, dpi: f64) -> Result<(String, Option<image::GrayImage>)> {
        let pt = |v: f64| v / 0.0254 * 72.0;
        let (pw, ph) = Board::page_m(self);
        Ok((crate::artwork::image_pdf_content(pt(pw), pt(ph)), Some(self.page_image(dpi)?)))
    }
    fn raster(&self, dpi: f64) -> Result<image::GrayImage> {
        self.page_image(dpi)
    }
    fn spec(&self) -> String {
        format!("calibration board {} (calibrate --board {})", self.spec(), self.spec())
    }
}

/// One view's detected corners.
#[derive(Clone, Debug)]
pub struct View {
    /// Where it came from (a file name, a frame number).
    pub name: String,
    /// (object point index, pixel).
    pub corners: Corners,
}

/// A calibration's outcome.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The camera.
    pub camera: Camera,
    /// RMS reprojection error over the views used, pixels.
    pub rms_px: f64,
    /// Per view, in input order: how it fitted.
    pub views: Vec<ViewFit>,
    /// Image corners (top-left, top-right, bottom-right, bottom-left) that
    /// no view's board reached (the outer ninth of the image on both axes).
    pub uncovered: Vec<&'static str>,
}

/// How one view fitted the calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewFit {
    /// The view's name (its file, or its frame).
    pub name: String,
    /// Its RMS reprojection error in the first calibration, pixels.
    pub rms_px: f64,
    /// Whether it was kept for the final calibration.
    pub used: bool,
}

/// One run of OpenCV's calibration.
struct Fit {
    camera: Camera,
    /// RMS reprojection error, pixels.
    rms: f64,
    /// Each view's RMS reprojection error, pixels.
    per_view: Vec<f64>,
    /// The intrinsics' standard deviations (fx, fy, cx, cy, k1, ...).
    sd: Vec<f64>,
    /// Each view's board normal in the camera frame.
    normals: Vec<[f64; 3]>,
}

/// Calibrates a `width x height` camera from `views` of `board`; `fix_k3`
/// keeps k3 at 0 (the usual choice for lenses of moderate distortion).
///
/// # Errors
/// Too few views, or an OpenCV failure.
pub fn calibrate(board: &Board, views: &[View], width: u32, height: u32, fix_k3: bool, name: &str) -> Result<Calibration> {
    if views.len() < MIN_VIEWS {
        return Err(Error::InvalidParameter(format!(
            "only {} views with the board found; a calibration needs at least {MIN_VIEWS}",
            views.len()
        )));
    }
    refuse_repeated_views(views)?;
    let object = board.object_points()?;
    let run = |use_view: &[bool]| -> Result<Fit> {
        let mut obj = Vector::<Vector<Point3f>>::new();
        let mut img = Vector::<Vector<Point2f>>::new();
        for (v, _) in views.iter().zip(use_view).filter(|(_, &u)| u) {
            obj.push(v.corners.iter().map(|(i, _)| Point3f::new(object[*i][0] as f32, object[*i][1] as f32, 0.0)).collect());
            img.push(v.corners.iter().map(|(_, p)| Point2f::new(p[0] as f32, p[1] as f32)).collect());
        }
        let mut k = Mat::default();
        let mut dist = Mat::default();
        let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
        let (mut sd_i, mut sd_e, mut per_view) = (Mat::default(), Mat::default(), Mat::default());
        let flags = if fix_k3 { opencv::calib3d::CALIB_FIX_K3 } else { 0 };
        let criteria = TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 100, 1e-12)?;
        let rms = opencv::calib3d::calibrate_camera_extended(
            &obj,
            &img,
            Size::new(width as i32, height as i32),
            &mut k,
            &mut dist,
            &mut rvecs,
            &mut tvecs,
            &mut sd_i,
            &mut sd_e,
            &mut per_view,
            flags,
            criteria,
        )?;
        let kv = |r: i32, c: i32| -> Result<f64> { Ok(*k.at_2d::<f64>(r, c)?) };
        let d: Vec<f64> = dist.data_typed::<f64>()?.to_vec();
        let dist5 = [
            d.first().copied().unwrap_or(0.0),
            d.get(1).copied().unwrap_or(0.0),
            d.get(2).copied().unwrap_or(0.0),
            d.get(3).copied().unwrap_or(0.0),
            d.get(4).copied().unwrap_or(0.0),
        ];
        let camera = Camera {
            width,
            height,
            name: name.to_string(),
            fx: kv(0, 0)?,
            fy: kv(1, 1)?,
            cx: kv(0, 2)?,
            cy: kv(1, 2)?,
            dist: dist5,
            dist_rational: [0.0; 3],
        };
        let errs = per_view.data_typed::<f64>()?.to_vec();
        // Each view's board normal in the camera frame (the board's z axis).
        let mut normals = Vec::with_capacity(rvecs.len());
        for r in &rvecs {
            let r = r.data_typed::<f64>()?;
            let axis_angle = nalgebra::Vector3::new(
                r.first().copied().unwrap_or(0.0),
                r.get(1).copied().unwrap_or(0.0),
                r.get(2).copied().unwrap_or(0.0),
            );
            let n = nalgebra::Rotation3::new(axis_angle) * nalgebra::Vector3::z();
            normals.push([n.x, n.y, n.z]);
        }
        Ok(Fit { camera, rms, per_view: errs, sd: sd_i.data_typed::<f64>()?.to_vec(), normals })
    };
    let all = vec![true; views.len()];
    let Fit { mut camera, mut rms, per_view: first, mut sd, normals } = run(&all)?;
    refuse_parallel_boards(&normals)?;
    let mut sorted = first.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let keep: Vec<bool> = first.iter().map(|&e| e <= (REJECT_FACTOR * median).max(REJECT_FLOOR_PX)).collect();
    if keep.iter().any(|k| !k) && keep.iter().filter(|k| **k).count() >= MIN_VIEWS {
        Fit { camera, rms, sd, .. } = run(&keep)?;
    }
    refuse_undetermined(&camera, &sd)?;
    let used: Vec<bool> = if keep.iter().filter(|k| **k).count() >= MIN_VIEWS { keep } else { all };
    // Coverage: did any corner land in each outer corner region of the image?
    let (w, h) = (f64::from(width), f64::from(height));
    let region = |x: f64, y: f64| -> Option<usize> {
        let (left, right, top, bottom) = (x < w / 9.0 * 2.0, x > w * 7.0 / 9.0, y < h / 9.0 * 2.0, y > h * 7.0 / 9.0);
        match (left, right, top, bottom) {
            (true, _, true, _) => Some(0),
            (_, true, true, _) => Some(1),
            (_, true, _, true) => Some(2),
            (true, _, _, true) => Some(3),
            _ => None,
        }
    };
    let mut seen = [false; 4];
    for v in views {
        for (_, p) in &v.corners {
            if let Some(r) = region(p[0], p[1]) {
                seen[r] = true;
            }
        }
    }
    let names = ["top-left", "top-right", "bottom-right", "bottom-left"];
    let uncovered = names.iter().zip(seen).filter(|(_, s)| !s).map(|(n, _)| *n).collect();
    let views = views.iter().zip(first).zip(used).map(|((v, e), u)| ViewFit { name: v.name.clone(), rms_px: e, used: u }).collect();
    Ok(Calibration { camera, rms_px: rms, views, uncovered })
}

/// Refuses views of which fewer than [`MIN_VIEWS`] differ: a view whose
/// corners lie within [`SAME_VIEW_PX`] of an earlier one's repeats it.
fn refuse_repeated_views(views: &[View]) -> Result<()> {
    let same = |a: &Corners, b: &Corners| {
        let (mut sum, mut n) = (0.0, 0usize);
        for (i, p) in a {
            if let Some((_, q)) = b.iter().find(|(j, _)| j == i) {
                sum += (p[0] - q[0]).hypot(p[1] - q[1]);
                n += 1;
            }
        }
        n > 0 && sum / (n as f64) < SAME_VIEW_PX
    };
    let mut distinct: Vec<&View> = Vec::new();
    for v in views {
        if !distinct.iter().any(|d| same(&d.corners, &v.corners)) {
            distinct.push(v);
        }
    }
    if distinct.len() < MIN_VIEWS {
        return Err(Error::InvalidParameter(format!(
            "the views do not determine the camera: only {} of the {} views differ (the others repeat one, the board within \
             {SAME_VIEW_PX} px of where it was: the same image twice, or a board and a camera that did not move); \
             a calibration needs at least {MIN_VIEWS} views of different poses",
            distinct.len(),
            views.len()
        )));
    }
    Ok(())
}

/// Refuses views whose boards all face the same way: the largest angle
/// between two views' board normals below [`MIN_TILT_SPREAD_DEG`].
fn refuse_parallel_boards(normals: &[[f64; 3]]) -> Result<()> {
    let mut spread = 0.0_f64;
    for (i, a) in normals.iter().enumerate() {
        for b in &normals[i + 1..] {
            let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0);
            spread = spread.max(dot.acos().to_degrees());
        }
    }
    if spread < MIN_TILT_SPREAD_DEG {
        return Err(Error::InvalidParameter(format!(
            "the views do not determine the camera: the board faces the same way in every view (within {spread:.1} degrees, \
             at least {MIN_TILT_SPREAD_DEG} are needed); take views with the board tilted by different angles"
        )));
    }
    Ok(())
}

/// Refuses a calibration its views do not determine: OpenCV's standard
/// deviation of fx or fy (`sd`, in the order fx, fy, cx, cy, ...) above
/// [`MAX_FOCAL_SD_FRACTION`] of the value, or not finite.
fn refuse_undetermined(camera: &Camera, sd: &[f64]) -> Result<()> {
    for (i, (f, what)) in [(camera.fx, "fx"), (camera.fy, "fy")].into_iter().enumerate() {
        let s = sd.get(i).copied().unwrap_or(f64::NAN);
        if !(s.is_finite() && f.is_finite() && s <= MAX_FOCAL_SD_FRACTION * f.abs()) {
            return Err(Error::InvalidParameter(format!(
                "the views do not determine the camera: {what} = {f:.1} px with a standard deviation of {s:.1} px \
                 ({:.0}%, at most {:.0}% is taken); their poses do not differ enough (the same view more than once?): \
                 take views with the board tilted by different angles and in different parts of the image",
                100.0 * s / f.abs(),
                100.0 * MAX_FOCAL_SD_FRACTION
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_specs_parse_and_refuse() {
        assert_eq!("chessboard:9x6:0.025".parse::<Board>().unwrap(), Board::Chessboard { cols: 9, rows: 6, square: 0.025 });
        assert_eq!("charuco:5x7:0.04:0.03".parse::<Board>().unwrap(), Board::Charuco { cols: 5, rows: 7, square: 0.04, marker: 0.03 });
        for bad in [
            "chessboard:9x6",
            "chessboard:9:0.025",
            "chessboard:1x6:0.025",
            "chessboard:9x6:-1",
            "charuco:5x7:0.04:0.05",
            "hexagon:3x3:1",
            "charuco:20x20:0.01:0.005",
            "chessboard:200x200:0.025",
            "chessboard:9x6:0.5",
            "charuco:5x7:1:0.5",
        ] {
            let err = bad.parse::<Board>().unwrap_err().to_string();
            assert!(err.contains(bad), "{bad}: {err}");
        }
        let b: Board = "chessboard:4x3:0.02".parse().unwrap();
        let pts = b.object_points().unwrap();
        assert_eq!(pts.len(), 12);
        assert_eq!(pts[5], [0.02, 0.02, 0.0]);
        let (w, h) = b.size_m();
        assert!((w - 0.1).abs() < 1e-12 && (h - 0.08).abs() < 1e-12, "{w} {h}");
    }

    #[test]
    fn board_limits_are_refused_with_the_limit() {
        let e = "chessboard:200x200:0.025".parse::<Board>().unwrap_err().to_string();
        assert!(e.contains(&format!("at most {MAX_BOARD_CORNERS} x {MAX_BOARD_CORNERS}")), "{e}");
        let e = "chessboard:9x6:0.5".parse::<Board>().unwrap_err().to_string();
        assert!(e.contains("6.000 x 4.500 m") && e.contains(&format!("at most {MAX_BOARD_PAGE_M} m")), "{e}");
        // 0.825 x 0.575 m: 19488 pixels wide at 600 dpi, 492 dpi fits.
        let big: Board = "chessboard:30x20:0.025".parse().unwrap();
        let e = big.page_image(600.0).unwrap_err().to_string();
        assert!(e.contains("19488x13583") && e.contains("492 dpi or less"), "{e}");
        assert!(big.page_svg().is_ok());
        let small: Board = "chessboard:4x3:0.02".parse().unwrap();
        assert!(small.page_image(600.0).is_ok());
    }

    #[test]
    fn boards_facing_one_way_and_focal_lengths_of_large_deviation_are_refused() {
        let tilted = |deg: f64| [deg.to_radians().sin(), 0.0, deg.to_radians().cos()];
        let e = refuse_parallel_boards(&[tilted(0.0), tilted(1.0), tilted(2.0)]).unwrap_err().to_string();
        assert!(e.contains("faces the same way") && e.contains("within 2.0 degrees"), "{e}");
        assert!(refuse_parallel_boards(&[tilted(0.0), tilted(20.0)]).is_ok());
        let camera = Camera::load(concat!(env!("CARGO_MANIFEST_DIR"), "/calib/sim-640x480.yaml")).unwrap();
        let e = refuse_undetermined(&camera, &[1.0, 140.0, 1.0, 1.0]).unwrap_err().to_string();
        assert!(e.contains("fy = 700.0 px with a standard deviation of 140.0 px (20%"), "{e}");
        assert!(refuse_undetermined(&camera, &[f64::NAN, 1.0]).is_err());
        assert!(refuse_undetermined(&camera, &[3.0, 3.0, 1.0, 1.0]).is_ok());
    }

    #[test]
    fn charuco_corners_come_from_opencv() {
        let b: Board = "charuco:5x7:0.04:0.03".parse().unwrap();
        assert_eq!(b.object_points().unwrap().len(), 4 * 6);
        let img = b.draw(2000.0).unwrap();
        assert_eq!((img.width(), img.height()), (400, 560));
    }
}
