//! Calibration boards: a chessboard or a ChArUco board, its spec
//! (`chessboard:COLSxROWS:SQUARE_M`, `charuco:COLSxROWS:SQUARE_M:MARKER_M`),
//! its corner points and their detection in an image. Printing a board's
//! page is [`crate::artwork::board`]'s.

use crate::error::{Error, Result};
use opencv::core::{Mat, Point2f, Ptr, Size, TermCriteria, Vector};
use opencv::prelude::*;

/// Fewest ChArUco corners for a view to count.
pub const MIN_CHARUCO_CORNERS: usize = 8;
/// Most inner corners a side of a chessboard: calibration boards have tens
/// (OpenCV's own example 9 x 6), and 100 x 100 is already 10^4 corners to
/// find in every view.
pub const MAX_BOARD_CORNERS: usize = 100;
/// Largest side of a board's printed page (metres, quiet zone included):
/// the widest roll printers take about 3 m, and a board must be flat.
pub const MAX_BOARD_PAGE_M: f64 = 3.0;
/// Detected corners: (index into [`Board::object_points`], pixel).
pub type BoardCorners = Vec<(usize, [f64; 2])>;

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
                    .ok_or_else(|| Error::Internal("board drawing size".into()))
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

    /// The board's spec, as `--board` takes it (`chessboard:9x6:0.025`).
    pub fn spec(&self) -> String {
        match *self {
            Board::Chessboard { cols, rows, square } => format!("chessboard:{cols}x{rows}:{square}"),
            Board::Charuco { cols, rows, square, marker } => format!("charuco:{cols}x{rows}:{square}:{marker}"),
        }
    }

    /// Where the board's corners are in a grey `image`: (index into
    /// [`Board::object_points`], pixel) pairs, `None` when the board is not
    /// found (a ChArUco view needs [`MIN_CHARUCO_CORNERS`]).
    pub fn detect(&self, image: &image::GrayImage) -> Result<Option<BoardCorners>> {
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
