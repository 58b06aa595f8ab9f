//! OpenCV 4.6's aruco detector with `DICT_APRILTAG_36h11` and default
//! parameters: the baseline the native detector is measured against.

use super::{Corners, Detection, Detector, DetectorEntry, MinContrast};
use crate::error::Result;
use opencv::core::{Mat, Point2f, Vector};

/// Index into aruco's corners of our corners 0..4. OpenCV 4.6's
/// `DICT_APRILTAG_36h11` holds every tag turned by 180 degrees against
/// AprilTag's own images, so aruco's first corner is the printed
/// bottom-right of a real tag: ours are two places on.
const ARUCO_ORDER: [usize; 4] = [2, 3, 0, 1];

/// The back end's entry of [`super::DETECTORS`].
pub const DETECTOR: DetectorEntry =
    DetectorEntry { name: "aruco", about: "OpenCV's aruco, the baseline", apriltag_settings: false, make: |_| Ok(Box::new(Aruco::new()?)) };

/// The aruco detector: its dictionary and parameters.
pub(super) struct Aruco {
    dictionary: opencv::core::Ptr<opencv::aruco::Dictionary>,
    parameters: opencv::core::Ptr<opencv::aruco::DetectorParameters>,
}

impl Aruco {
    /// The dictionary with default parameters (the baseline measured in `docs/performance.md`).
    pub(super) fn new() -> Result<Self> {
        let dictionary = opencv::aruco::get_predefined_dictionary(opencv::aruco::PREDEFINED_DICTIONARY_NAME::DICT_APRILTAG_36h11)?;
        let parameters = opencv::aruco::DetectorParameters::create()?;
        Ok(Aruco { dictionary, parameters })
    }

    /// Tags in an 8-bit image of `width x height` (checked by the caller).
    fn find(&self, pixels: &[u8], width: u32, height: u32) -> Result<Vec<Detection>> {
        let img = Mat::new_rows_cols_with_data(height as i32, width as i32, pixels)?;
        let mut corners: Vector<Vector<Point2f>> = Vector::new();
        let mut ids: Vector<i32> = Vector::new();
        let mut rejected: Vector<Vector<Point2f>> = Vector::new();
        opencv::aruco::detect_markers(&img, &self.dictionary, &mut corners, &mut ids, &self.parameters, &mut rejected)?;
        Ok(ids
            .iter()
            .zip(corners.iter())
            .map(|(id, c)| {
                let mut theirs = [[0.0; 2]; 4];
                for (k, p) in c.iter().take(4).enumerate() {
                    theirs[k] = [f64::from(p.x), f64::from(p.y)];
                }
                Detection { id, corners: Corners(ARUCO_ORDER.map(|k| theirs[k])), hamming: 0, margin: 0.0 }
            })
            .collect())
    }
}

impl Detector for Aruco {
    fn detect(&mut self, pixels: &[u8], width: u32, height: u32, _min_contrast: MinContrast) -> Result<Vec<Detection>> {
        self.find(pixels, width, height)
    }
}
