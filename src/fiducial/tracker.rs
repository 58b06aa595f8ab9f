//! Following a video's tags from frame to frame: a tag found in the last
//! frame is followed by its sides' edges from where its motion puts it,
//! its cells checked against its bitmap; where that fails, each tag of the rig is
//! looked for in a small region around its last corners (full resolution,
//! edge refinement; around them moved on by their last step when the tag
//! has left it), and the whole frame is searched (possibly at reduced
//! resolution, each tag then refined in its region) when a tag is lost,
//! after every [`UNSEEN_SCAN_EVERY`] frames followed while one is not seen,
//! and after every [`FULL_SCAN_EVERY`]. A tag lost is still looked for
//! around its last corners for [`LOST_REGION_FRAMES`].

use super::refine::{bitmap_mismatches, follow_corners};
use super::Corners;
use super::{tag_bitmap, ApriltagConfig, Detection, DetectorKind, MinContrast, TagDetector, APRILTAG_MIN_CONTRAST, MIN_IMAGE_SIDE};
use crate::error::Result;
use crate::response::Response;
use crate::workers::Workers;
use image::GrayImage;
use std::sync::Mutex;

/// One tag per robot: the most confident detection of `id`.
pub fn best_of<'a>(detections: impl Iterator<Item = &'a Detection>, id: i32) -> Option<&'a Detection> {
    detections.filter(|d| d.id == id).max_by(|a, b| a.margin.total_cmp(&b.margin))
}

/// Least distance (pixels) between a tag's corners and the edge of the
/// region it was found in: the white border must be inside.
const ROI_EDGE_PX: f64 = 4.0;

/// Frames between whole-frame tag searches while every robot is tracked.
pub const FULL_SCAN_EVERY: u32 = 90;

/// Frames a lost tag is still looked for in the region around its last
/// corners, each frame, beside the whole-frame searches: a tag hidden for a
/// moment (a hand, a highlight) is found again the frame it comes back.
pub const LOST_REGION_FRAMES: u32 = 30;

/// Frames followed by their regions between whole-frame tag searches
/// while a robot of the rig is unseen (as [`FULL_SCAN_EVERY`] while all
/// are seen): a robot coming into view is found within 11 frames, 0.37 s
/// at 30 frames/s, and one kept out of it costs a search every 11th frame.
pub const UNSEEN_SCAN_EVERY: u32 = 10;

/// The same for one camera of several ([`TagTracker::set_unseen_scan_every`]):
/// robots come into its view from the neighbouring views all the time, and
/// are found within 3 frames (0.1 s at 30 frames/s) of coming in, for a
/// whole-frame search every third frame.
pub const ARENA_UNSEEN_SCAN_EVERY: u32 = 2;

/// The search region around a tag's expected corners: the corners' box grown by
/// 0.35 tag widths each way (room for the white border, 0.125, and a change of motion,
/// while leaving out most of the wheels, whose code looks like tag cells),
/// clipped to the image.
fn roi(corners: &Corners, w: u32, h: u32) -> (u32, u32, u32, u32) {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for c in corners {
        x0 = x0.min(c[0]);
        y0 = y0.min(c[1]);
        x1 = x1.max(c[0]);
        y1 = y1.max(c[1]);
    }
    let grow = 0.35 * (x1 - x0).max(y1 - y0).max(16.0);
    let clamp = |v: f64, hi: u32| v.round().clamp(0.0, f64::from(hi)) as u32;
    // At least a pixel, inside the image, wherever the corners are (an
    // expected position may be off the image).
    let (left, top) = (clamp(x0 - grow, w.saturating_sub(1)), clamp(y0 - grow, h.saturating_sub(1)));
    (left, top, clamp(x1 + grow, w).max(left + 1), clamp(y1 + grow, h).max(top + 1))
}

/// Least edge (pixels, the shortest of the last corners') of a tag whose
/// region is searched at half resolution first: 32 pixels or more after
/// decimation, which AprilTag finds as surely as at full resolution, with
/// its corners refined on the full-resolution edges. A third of the time
/// of a full-resolution search for a 70-pixel tag (docs/performance.md).
pub const DECIMATE_ROI_MIN_EDGE_PX: f64 = 64.0;

/// Largest edge (pixels) of a tag whose region is searched again without
/// the blur when the search with it misses the tag: on AprilTag's own test
/// photos the blur of 0.8 px loses 10 of the 47 tags, all under 30 pixels.
pub const SHARP_ROI_MAX_EDGE_PX: f64 = 40.0;

/// A detector of the regions around tracked tags, with its crop buffer:
/// one at full resolution, one at half for large tags and one without the
/// blur for small ones (each made when first needed).
struct RegionSearch {
    detector: TagDetector,
    config: ApriltagConfig,
    coarse: Option<TagDetector>,
    sharp: Option<TagDetector>,
    crop: Vec<u8>,
}

impl RegionSearch {
    /// A search of `kind` with the region settings `config`.
    fn new(kind: DetectorKind, config: ApriltagConfig) -> Result<Self> {
        Ok(RegionSearch { detector: TagDetector::with_config(kind, config)?, config, coarse: None, sharp: None, crop: Vec::new() })
    }

    /// The tag `id` searched for in the region around `corners` only.
    fn near(&mut self, image: &GrayImage, corners: &Corners, id: i32) -> Result<Option<Detection>> {
        let w = image.width();
        let (x0, y0, x1, y1) = roi(corners, w, image.height());
        let (cw, ch) = (x1 - x0, y1 - y0);
        // A region cut down by the image's edge below what the detector
        // takes holds no whole tag: not found here (the caller searches the
        // whole frame, or keeps the whole-frame corners). Checked before the
        // crop: the region of an empty image is a pixel outside it.
        if cw < MIN_IMAGE_SIDE || ch < MIN_IMAGE_SIDE {
            return Ok(None);
        }
        self.crop.clear();
        for y in y0..y1 {
            let row = (y * w) as usize;
            self.crop.extend_from_slice(&image.as_raw()[row + x0 as usize..row + x1 as usize]);
        }
        // A large tag at half resolution first; at full when that misses it.
        let mut hits = Vec::new();
        if corners.shortest_edge_px() >= DECIMATE_ROI_MIN_EDGE_PX && self.detector.kind().apriltag_settings() {
            let coarse = match self.coarse.as_mut() {
                Some(d) => d,
                None => self
                    .coarse
                    .insert(TagDetector::with_config(self.detector.kind(), ApriltagConfig { quad_decimate: 2.0, ..self.config })?),
            };
            hits = coarse.detect(&self.crop, cw, ch)?;
        }
        if !hits.iter().any(|d| d.id == id) {
            hits = self.detector.detect(&self.crop, cw, ch)?;
        }
        if !hits.iter().any(|d| d.id == id)
            && self.config.quad_sigma > 0.0
            && corners.shortest_edge_px() < SHARP_ROI_MAX_EDGE_PX
            && self.detector.kind().apriltag_settings()
        {
            // A small tag's edges blur into its cells, and AprilTag's edge
            // refinement reaches into them: no blur, the corners refined
            // after the decode.
            let sharp = match self.sharp.as_mut() {
                Some(d) => d,
                None => self.sharp.insert(TagDetector::with_config(
                    self.detector.kind(),
                    ApriltagConfig { quad_sigma: 0.0, refine_after_decode: true, ..self.config },
                )?),
            };
            hits = sharp.detect(&self.crop, cw, ch)?;
        }
        // A tag cut by the region's edge gets extrapolated corners: only
        // tags well inside the region count (else the whole frame is searched).
        Ok(best_of(hits.iter().filter(|d| well_inside(&d.corners, cw as usize, ch as usize)), id)
            .map(|d| Detection { corners: d.corners.shifted(f64::from(x0), f64::from(y0)), ..d.clone() }))
    }
}

/// Whether every corner is [`ROI_EDGE_PX`] or more inside an image (or a
/// region) of `w x h` pixels: a tag cut by its edge gets extrapolated
/// corners.
fn well_inside(corners: &Corners, w: usize, h: usize) -> bool {
    let (right, bottom) = (w as f64 - 1.0 - ROI_EDGE_PX, h as f64 - 1.0 - ROI_EDGE_PX);
    corners.iter().all(|c| c[0] >= ROI_EDGE_PX && c[1] >= ROI_EDGE_PX && c[0] <= right && c[1] <= bottom)
}

/// One tag's search in a frame: AprilTag's in the region around
/// `corners`, and around `then` when the tag is not there; first, when
/// `follow` gives them, by its edges from the predicted corners, checked
/// against its bitmap ([`followed`]).
struct RegionJob<'a> {
    corners: Corners,
    then: Option<Corners>,
    id: i32,
    follow: Option<(Corners, &'a [u8])>,
}

/// Most cells of a followed tag's 64 (its border and data) that may show
/// the other way: AprilTag's own decode corrects up to 2 of the 36 data bits.
pub const FOLLOW_MAX_MISMATCHES: usize = 2;

/// Tag `id` found by its edges from the corners `predicted` for it
/// ([`follow_corners`]), when the corners found are [`well_inside`] the
/// image (as a region search's must be inside its region) and its cells
/// there show its `bitmap` but for [`FOLLOW_MAX_MISMATCHES`]. Its margin
/// is its contrast (light, the half-way level's distance to either side),
/// its hamming the cells shown the other way.
fn followed(image: &GrayImage, predicted: &Corners, id: i32, bitmap: &[u8], response: Response) -> Option<Detection> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let corners = follow_corners(image.as_raw(), w, h, predicted, response)?;
    if !well_inside(&corners, w, h) {
        return None;
    }
    let (mismatches, contrast) = bitmap_mismatches(image.as_raw(), w, h, &corners, bitmap, response)?;
    (mismatches <= FOLLOW_MAX_MISMATCHES).then_some(Detection { id, corners, hamming: mismatches as i32, margin: contrast / 2.0 })
}

/// A tag followed: its corners when last found, and how far each moved
/// from the frame before, when the tag was found in both that frame and
/// the one before.
#[derive(Clone, Copy, Debug)]
struct Track {
    corners: Corners,
    step: Option<Corners>,
    /// Frames since the tag was last found (0: in the last frame); a tag
    /// lost is looked for around its last corners for [`LOST_REGION_FRAMES`].
    lost: u32,
}

impl Track {
    /// Where the next frame's search looks: around the last corners, and,
    /// when the tag has left that region (it moves faster than about a
    /// fifth of its width a frame), around the corners moved on by their
    /// last step (steady motion). The last corners come first: a region
    /// moved elsewhere puts AprilTag's threshold tiles elsewhere, and the
    /// corners move by up to a tenth of a pixel, which a slow tag has no
    /// need of.
    fn regions(&self) -> (Corners, Option<Corners>) {
        match self.step {
            Some(step) if step != Corners::default() => (self.corners, Some(self.corners.moved_by(&step))),
            _ => (self.corners, None),
        }
    }
}

/// The rig's tags followed over a video's frames.
pub struct TagTracker {
    /// Whole-frame searches.
    detector: TagDetector,
    /// Searches around tracked tags: a detector and its crop per worker
    /// thread ([`Workers::current`]), made as the workers are.
    roi: Vec<Mutex<RegionSearch>>,
    /// The detector kind and settings of the searches around tracked tags.
    kind: DetectorKind,
    region: ApriltagConfig,
    /// The whole-frame detector's contrast floor.
    min_contrast: MinContrast,
    /// The rig's tag ids, one per robot.
    tag_ids: Vec<i32>,
    /// Look near the last corners; off, every frame is searched whole.
    tracking: bool,
    /// Per robot: its tag when last found, if found in the last
    /// [`LOST_REGION_FRAMES`] frames.
    tracks: Vec<Option<Track>>,
    /// Frames since the last whole-frame search (`u32::MAX`: none yet).
    since_full_scan: u32,
    /// Frames since the last whole-frame search with the searches again
    /// for a missing tag (`u32::MAX`: none yet).
    since_thorough: u32,
    /// The whole-frame settings, for the noisy-frame search.
    whole: ApriltagConfig,
    /// The whole-frame search with more blur ([`NOISY_QUAD_SIGMA`]), made when first needed.
    noisy: Option<TagDetector>,
    /// The whole-frame detector at full resolution, without blur (made
    /// when a thorough search first misses a rig tag).
    full: Option<TagDetector>,
    /// Frames followed between whole-frame searches while a robot is unseen.
    unseen_scan_every: u32,
    /// Per robot, its tag's bitmap, when tags are followed by their edges ([`TagSearch::follow_edges`]).
    bitmaps: Option<Vec<Vec<u8>>>,
}

/// Blur (pixels of the decimated image) of the whole-frame search that
/// runs again when a rig tag was not found: on the simulator's frames at
/// noise 1.4 it finds 37 tags of 40 where 0.8 finds 3, and it is faster on
/// noise (fewer quads); it is not the first search because it blurs tags
/// under about 30 pixels away at half resolution.
pub const NOISY_QUAD_SIGMA: f32 = 1.6;

/// How tags are searched for: the detector back end, and AprilTag's
/// settings of whole-frame searches and of the searches around followed
/// tags (for back ends that take them, [`DetectorKind::apriltag_settings`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TagSearch {
    /// The back end.
    pub detector: DetectorKind,
    /// Whole-frame searches.
    pub whole: ApriltagConfig,
    /// Searches around followed tags.
    pub region: ApriltagConfig,
    /// A tag found in the last frame is first followed by its sides' edges
    /// from where its motion puts it, its cells checked against its
    /// bitmap ([`TagTracker::detect_with`]); AprilTag searches its region
    /// only when that fails. For the native back end only (the aruco
    /// baseline's regions are always its own).
    pub follow_edges: bool,
}

impl Default for TagSearch {
    /// The reading pipeline's: whole frames at half resolution (4x faster on
    /// noisy frames, and tags of 30 px and more are still found); the small
    /// regions around tracked tags at full resolution with edge refinement,
    /// for the corners. A little blur before segmentation (0.8 px) keeps
    /// image noise from splitting into thousands of quads.
    fn default() -> Self {
        TagSearch {
            detector: DetectorKind::APRILTAG,
            whole: ApriltagConfig { quad_decimate: 2.0, quad_sigma: 0.8, refine_edges: true, ..ApriltagConfig::default() },
            region: ApriltagConfig { nthreads: 1, quad_sigma: 0.8, refine_edges: true, ..ApriltagConfig::default() },
            follow_edges: true,
        }
    }
}

impl TagSearch {
    /// The same with the contrast floor `min_contrast` in every search.
    pub fn with_min_contrast(self, min_contrast: MinContrast) -> Self {
        TagSearch { whole: ApriltagConfig { min_contrast, ..self.whole }, region: ApriltagConfig { min_contrast, ..self.region }, ..self }
    }

    /// The same for a camera of response `response` (the corners' refinement finds edges in its light).
    pub fn with_response(self, response: Response) -> Self {
        TagSearch { whole: ApriltagConfig { response, ..self.whole }, region: ApriltagConfig { response, ..self.region }, ..self }
    }
}

impl TagTracker {
    /// A tracker of the tags `tag_ids` (one per robot), searching as
    /// `search` says.
    ///
    /// # Errors
    /// When a detector cannot be created, or (following by edges) an id is not in tag36h11.
    pub fn new(search: TagSearch, tag_ids: Vec<i32>, tracking: bool) -> Result<Self> {
        let TagSearch { detector: kind, whole, region, follow_edges } = search;
        let detector = TagDetector::with_config(kind, whole)?;
        let bitmaps = match follow_edges && kind.apriltag_settings() {
            true => Some(tag_ids.iter().map(|&id| tag_bitmap(id)).collect::<Result<Vec<_>>>()?),
            false => None,
        };
        let roi = vec![Mutex::new(RegionSearch::new(kind, region)?)];
        let tracks = vec![None; tag_ids.len()];
        Ok(TagTracker {
            detector,
            roi,
            kind,
            region,
            min_contrast: whole.min_contrast,
            tag_ids,
            tracking,
            tracks,
            // Never searched: the first frame is searched whole.
            since_full_scan: u32::MAX,
            since_thorough: u32::MAX,
            whole,
            noisy: None,
            full: None,
            unseen_scan_every: UNSEEN_SCAN_EVERY,
            bitmaps,
        })
    }

    /// Frames followed between whole-frame searches while a robot of the
    /// rig is unseen (default [`UNSEEN_SCAN_EVERY`]; at least 1).
    pub fn set_unseen_scan_every(&mut self, frames: u32) {
        self.unseen_scan_every = frames.max(1);
    }

    /// Tags of the rig in `image`, the video's next frame. With tracking on, a robot seen in the
    /// last frame is looked for only in a region around its last corners
    /// (around them moved on by their last step when it is not there);
    /// the whole frame is searched when one is lost, after every
    /// [`UNSEEN_SCAN_EVERY`] frames followed while a robot is not seen, and
    /// after every [`FULL_SCAN_EVERY`] (to find newcomers).
    ///
    /// # Errors
    /// When a detector fails.
    pub fn detect(&mut self, image: &GrayImage) -> Result<Vec<Detection>> {
        self.detect_with(image, &Workers::new(1)?)
    }

    /// [`TagTracker::detect`] with the searches around the tags, a job a
    /// tag, on `workers`: the same detections for any number of them.
    ///
    /// # Errors
    /// When a detector cannot be created or fails.
    pub fn detect_with(&mut self, image: &GrayImage, workers: &Workers) -> Result<Vec<Detection>> {
        let (w, h) = (image.width(), image.height());
        while self.roi.len() < workers.threads() {
            self.roi.push(Mutex::new(RegionSearch::new(self.kind, self.region)?));
        }
        // While a rig tag is unseen (off the view, hidden), the whole frame is
        // searched for it every few frames, not every frame: the others
        // are followed by their regions meanwhile.
        let every = if self.tracks.iter().all(|t| t.is_some_and(|t| t.lost == 0)) { FULL_SCAN_EVERY } else { self.unseen_scan_every };
        // The searches again for a missing tag (at AprilTag's own contrast
        // floor, with more blur) run when a followed tag is lost, with
        // tracking off, on the first frame, and at the first whole-frame
        // search FULL_SCAN_EVERY frames or more after the last of them: a
        // tag unseen since is looked for by the whole-frame search alone
        // in between.
        self.since_thorough = self.since_thorough.saturating_add(1);
        let mut thorough = !self.tracking || self.since_thorough >= FULL_SCAN_EVERY;
        if self.tracking && self.since_full_scan < every {
            // The tags found in the last frame, and those lost a while ago
            // around their last corners.
            let bitmaps = self.bitmaps.as_deref();
            let (jobs, seen): (Vec<_>, Vec<bool>) = (self.tracks.iter().zip(&self.tag_ids).enumerate())
                .filter_map(|(k, (t, &id))| {
                    let t = t.as_ref()?;
                    let (corners, then) = t.regions();
                    // A tag found in the last frame is followed by its edges first.
                    let follow = bitmaps.filter(|_| t.lost == 0).map(|b| (then.unwrap_or(corners), b[k].as_slice()));
                    Some((RegionJob { corners, then, id, follow }, t.lost == 0))
                })
                .unzip();
            let results = self.near_all(image, jobs, workers)?;
            // A tag found in the last frame and missed in its region is lost now.
            if results.iter().zip(&seen).all(|(r, &s)| r.is_some() || !s) {
                let found: Vec<Detection> = results.into_iter().flatten().collect();
                self.since_full_scan = self.since_full_scan.saturating_add(1);
                self.update_tracks(&found);
                return Ok(found);
            }
            thorough = true;
        }
        if thorough {
            self.since_thorough = 0;
        }
        let mut found = self.detector.detect(image.as_raw(), w, h)?;
        let floor = MinContrast::Fixed(APRILTAG_MIN_CONTRAST);
        if thorough && self.detector.kind().apriltag_settings() && self.min_contrast != floor && self.misses(&found) {
            // A rig tag is missing: it may be in shadow, under the frame's
            // contrast floor. Look again at AprilTag's own floor.
            found = self.detector.detect_with_min_contrast(image.as_raw(), w, h, floor)?;
        }
        if thorough && self.detector.kind().apriltag_settings() && self.whole.quad_sigma < NOISY_QUAD_SIGMA && self.misses(&found) {
            // Still missing: a noisy frame splits the tag's edges into
            // fragments; a stronger blur before the quad search joins them.
            let noisy = match self.noisy.as_mut() {
                Some(d) => d,
                None => self
                    .noisy
                    .insert(TagDetector::with_config(self.detector.kind(), ApriltagConfig { quad_sigma: NOISY_QUAD_SIGMA, ..self.whole })?),
            };
            for d in noisy.detect(image.as_raw(), w, h)? {
                if !found.iter().any(|f| f.id == d.id) {
                    found.push(d);
                }
            }
        }
        if thorough && self.detector.kind().apriltag_settings() && self.whole.quad_decimate > 1.0 && self.misses(&found) {
            // Still missing: a tag under about 30 pixels is not found at
            // half resolution at all. Look at full resolution, at AprilTag's
            // own settings (no decimation, no blur), the corners refined
            // after the decode (a tag of 1.5 px cells is lost to AprilTag's
            // refinement).
            let full = match self.full.as_mut() {
                Some(d) => d,
                None => self.full.insert(TagDetector::with_config(
                    self.detector.kind(),
                    // One thread: libapriltag 3.3's worker pool can call a
                    // stale task as its threads start (AprilRobotics/apriltag#339),
                    // and this rare look is not worth a pool of its own.
                    ApriltagConfig { nthreads: 1, quad_decimate: 1.0, quad_sigma: 0.0, refine_after_decode: true, ..self.whole },
                )?),
            };
            for d in full.detect(image.as_raw(), w, h)? {
                if !found.iter().any(|f| f.id == d.id) {
                    found.push(d);
                }
            }
        }
        // The whole-frame search may run at reduced resolution: take each
        // rig tag's corners from a full-resolution search around it.
        let rig: Vec<usize> = (0..found.len()).filter(|&i| self.tag_ids.contains(&found[i].id)).collect();
        let jobs = rig.iter().map(|&i| RegionJob { corners: found[i].corners, then: None, id: found[i].id, follow: None }).collect();
        let fine = self.near_all(image, jobs, workers)?;
        for (i, fine) in rig.into_iter().zip(fine) {
            if let Some(fine) = fine {
                found[i] = fine;
            }
        }
        self.since_full_scan = 0;
        self.update_tracks(&found);
        Ok(found)
    }

    /// Each job's tag found, a job each on `workers`; the results in the jobs' order.
    fn near_all(&self, image: &GrayImage, jobs: Vec<RegionJob<'_>>, workers: &Workers) -> Result<Vec<Option<Detection>>> {
        let (roi, kind, region) = (&self.roi, self.kind, self.region);
        workers
            .map(jobs, |RegionJob { corners, then, id, follow }| {
                if let Some(found) = follow.and_then(|(predicted, bitmap)| followed(image, &predicted, id, bitmap, region.response)) {
                    return Ok(Some(found));
                }
                // Each worker has its own search; a lock taken by nobody else.
                let slot = &roi[workers.current() % roi.len()];
                let mut search = match slot.lock() {
                    Ok(search) => search,
                    // A search that panicked (the frame it was for failed)
                    // poisoned its lock: this one starts afresh, so the frames
                    // after it are searched.
                    Err(poisoned) => {
                        let mut search = poisoned.into_inner();
                        *search = RegionSearch::new(kind, region)?;
                        slot.clear_poison();
                        search
                    }
                };
                // The second region only when it is another box of pixels (a
                // step of under a pixel leaves it the same, and the same miss).
                let (w, h) = image.dimensions();
                match (search.near(image, &corners, id)?, then) {
                    (None, Some(then)) if self::roi(&then, w, h) != self::roi(&corners, w, h) => search.near(image, &then, id),
                    (found, _) => Ok(found),
                }
            })
            .into_iter()
            .collect()
    }

    /// Tag `id`, not found, is at `corners` all the same (its pose was
    /// followed by its pattern under a cable or a hand): its region
    /// searches look there from now on, and it stays lost, so that the
    /// whole-frame searches for it go on.
    pub fn place_hidden(&mut self, id: i32, corners: Corners) {
        let Some(k) = self.tag_ids.iter().position(|&t| t == id) else { return };
        if let Some(t) = self.tracks[k].as_mut().filter(|t| t.lost > 0) {
            t.corners = corners;
            t.step = None;
        }
    }

    /// Whether a rig tag is not among `found`.
    fn misses(&self, found: &[Detection]) -> bool {
        self.tag_ids.iter().any(|&id| !found.iter().any(|d| d.id == id))
    }

    fn update_tracks(&mut self, found: &[Detection]) {
        for (k, &id) in self.tag_ids.iter().enumerate() {
            let last = self.tracks[k];
            self.tracks[k] = match best_of(found.iter(), id) {
                // The step is known when the tag was found in the last frame too.
                Some(d) => {
                    Some(Track { corners: d.corners, step: last.filter(|t| t.lost == 0).map(|t| d.corners.step_from(&t.corners)), lost: 0 })
                }
                None => last.filter(|t| t.lost < LOST_REGION_FRAMES).map(|t| Track { step: None, lost: t.lost + 1, ..t }),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// AprilTag's own image of tag `id` drawn with `scale` pixels a cell at
    /// `(x0, y0)` on mid-grey, smoothed by a 3 x 3 box (edges between pixels).
    fn frame(id: i32, scale: u32, x0: u32, y0: u32) -> GrayImage {
        let tag = super::super::tag_image(id).unwrap();
        let (w, h) = (480, 360);
        let sharp = GrayImage::from_fn(w, h, |x, y| {
            let (cx, cy) = (x.wrapping_sub(x0) / scale, y.wrapping_sub(y0) / scale);
            if x >= x0 && y >= y0 && cx < 10 && cy < 10 {
                *tag.get_pixel(cx, cy)
            } else {
                image::Luma([128])
            }
        });
        GrayImage::from_fn(w, h, |x, y| {
            let (mut sum, mut n) = (0u32, 0u32);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (u, v) = (i64::from(x) + dx, i64::from(y) + dy);
                    if u >= 0 && v >= 0 && u < i64::from(w) && v < i64::from(h) {
                        sum += u32::from(sharp.get_pixel(u as u32, v as u32)[0]);
                        n += 1;
                    }
                }
            }
            image::Luma([((sum + n / 2) / n) as u8])
        })
    }

    /// The region search's settings of the tests' tracker.
    fn region() -> ApriltagConfig {
        // The frames are drawn in light: a linear camera's.
        ApriltagConfig { nthreads: 1, quad_sigma: 0.8, refine_edges: true, response: Response::Linear, ..ApriltagConfig::default() }
    }

    /// Whole frames at half resolution, regions at full.
    fn coarse_search() -> TagSearch {
        TagSearch {
            detector: DetectorKind::APRILTAG,
            whole: ApriltagConfig { quad_decimate: 2.0, ..region() },
            region: region(),
            follow_edges: true,
        }
    }

    fn tracker() -> TagTracker {
        TagTracker::new(coarse_search(), vec![3], true).unwrap()
    }

    /// [`tracker`] with AprilTag's region searches alone, without following tags by their edges.
    fn region_tracker() -> TagTracker {
        TagTracker::new(TagSearch { follow_edges: false, ..coarse_search() }, vec![3], true).unwrap()
    }

    #[test]
    fn a_large_tracked_tag_is_found_at_half_resolution_as_near_its_corners_as_at_full() {
        // A 9-pixel cell: the black square is 72 pixels across.
        let image = frame(3, 9, 151, 97);
        let full = TagDetector::with_config(DetectorKind::APRILTAG, region())
            .unwrap()
            .detect(image.as_raw(), image.width(), image.height())
            .unwrap();
        let full = best_of(full.iter(), 3).expect("found at full resolution").corners;
        let mut t = region_tracker();
        t.detect(&image).unwrap();
        let tracked = t.detect(&image).unwrap();
        assert_eq!(tracked.len(), 1);
        let search = t.roi[0].lock().unwrap();
        assert!(search.coarse.is_some(), "the region was searched at half resolution");
        // The black square's corners, pixel-centre coordinates (printed top-left first).
        let (a, b) = (151.0 + 9.0 - 0.5, 151.0 + 81.0 - 0.5);
        let (c, d) = (97.0 + 9.0 - 0.5, 97.0 + 81.0 - 0.5);
        let truth = Corners([[a, c], [b, c], [b, d], [a, d]]);
        let (coarse, fine) = (tracked[0].corners.largest_gap_px(&truth), full.largest_gap_px(&truth));
        assert!(coarse < 0.2 && coarse < fine + 0.05, "corners {coarse} px from the truth, at full resolution {fine}");
    }

    #[test]
    fn an_image_too_small_for_a_region_holds_no_tag() {
        // A tag followed, then a frame of no pixels, then one too small: no
        // tag, or the whole-frame search's error for the size, not a panic.
        let mut t = tracker();
        t.detect(&frame(3, 5, 60, 60)).unwrap();
        for (w, h) in [(0, 0), (0, 40), (5, 5)] {
            match t.detect(&GrayImage::new(w, h)) {
                Ok(found) => assert!(found.is_empty(), "{w}x{h}: {found:?}"),
                Err(e) => assert!(e.to_string().contains("needs at least"), "{w}x{h}: {e}"),
            }
        }
    }

    #[test]
    fn a_region_is_inside_the_image_wherever_the_corners_are() {
        let (w, h) = (640, 480);
        for (x, y) in [(-500.0, 100.0), (100.0, -500.0), (700.0, 100.0), (100.0, 900.0), (2000.0, 2000.0), (-80.0, -80.0), (320.0, 240.0)] {
            let c = Corners([[x, y], [x + 40.0, y], [x + 40.0, y + 40.0], [x, y + 40.0]]);
            let (x0, y0, x1, y1) = roi(&c, w, h);
            assert!(x0 < x1 && x1 <= w && y0 < y1 && y1 <= h, "corners at ({x}, {y}): region {x0}..{x1} x {y0}..{y1}");
        }
    }

    #[test]
    fn a_tag_leaving_the_image_fast_is_searched_inside_it() {
        // A 40-pixel tag moving 80 pixels a frame toward the right edge,
        // stopped by it: its expected corners leave the 480-pixel image.
        let mut t = tracker();
        for x in [250u32, 330, 410, 430, 430] {
            assert_eq!(t.detect(&frame(3, 5, x, 100)).unwrap().len(), 1, "the tag at x = {x}");
        }
    }

    #[test]
    fn a_tag_moving_half_its_width_a_frame_is_followed_by_its_region_alone() {
        // A 40-pixel square moving 20 pixels a frame (and 3 down): beyond
        // the region around its last corners, inside the one moved on by its
        // last step. Then it stops: the region around its last corners.
        // AprilTag's regions alone (followed by its edges, the tag would be
        // found without them).
        let mut t = region_tracker();
        let xs = [40u32, 60, 80, 100, 120, 140, 160, 160, 160];
        for (i, &x) in xs.iter().enumerate() {
            let y = 100 + 3 * u32::min(i as u32, 6);
            let found = t.detect(&frame(3, 5, x, y)).unwrap();
            assert_eq!(found.len(), 1, "frame {i}");
            let (a, c) = (f64::from(x) + 5.0 - 0.5, f64::from(y) + 5.0 - 0.5);
            let (b, d) = (a + 40.0, c + 40.0);
            let gap = found[0].corners.largest_gap_px(&Corners([[a, c], [b, c], [b, d], [a, d]]));
            assert!(gap < 0.3, "frame {i}: corners {gap} px from the truth");
            // The first frame and the second (no step known yet) search the
            // whole frame; every later one only the tag's region.
            let want = (i as u32).saturating_sub(1);
            assert_eq!(t.since_full_scan, want, "frame {i}: the frames since the last whole-frame search");
        }
        // Without the step, each frame's region misses the tag.
        let mut t = region_tracker();
        for &x in &xs[..4] {
            t.detect(&frame(3, 5, x, 100)).unwrap();
            t.tracks[0] = t.tracks[0].map(|k| Track { step: None, ..k });
        }
        assert_eq!(t.since_full_scan, 0, "a region around the last corners alone misses a tag moving this fast");
    }

    #[test]
    fn an_unseen_tag_is_looked_for_every_few_frames_while_the_others_are_followed() {
        // The rig has tags 3 and 5; only 3 is in view, then 5 comes in too.
        let with = |a: &GrayImage, b: &GrayImage| {
            GrayImage::from_fn(a.width(), a.height(), |x, y| {
                let p = *b.get_pixel(x, y);
                if p[0] != 128 {
                    p
                } else {
                    *a.get_pixel(x, y)
                }
            })
        };
        let mut t = TagTracker::new(coarse_search(), vec![3, 5], true).unwrap();
        let alone = frame(3, 5, 60, 60);
        let mut whole = Vec::new();
        for i in 0..25 {
            let found = t.detect(&alone).unwrap();
            assert!(found.iter().any(|d| d.id == 3), "frame {i}: tag 3 followed");
            if t.since_full_scan == 0 {
                whole.push(i);
            }
        }
        let every = UNSEEN_SCAN_EVERY as usize + 1;
        assert_eq!(whole, (0..25).step_by(every).collect::<Vec<_>>(), "the frames searched whole");
        // Tag 5 comes into view: found by the next whole-frame search, and
        // followed from then on with tag 3.
        let both = with(&alone, &frame(5, 5, 300, 200));
        let mut first = None;
        for i in 0..every + 3 {
            let found = t.detect(&both).unwrap();
            if first.is_none() && found.iter().any(|d| d.id == 5) {
                first = Some(i);
            }
            assert!(found.iter().any(|d| d.id == 3), "tag 3 still followed");
        }
        assert!(first.is_some_and(|f| f < every), "tag 5 found {first:?} frames after it came into view");
        assert!(t.tracks.iter().all(Option::is_some));
        assert!(t.since_full_scan >= 2, "both followed by their regions");
    }

    #[test]
    fn one_camera_of_several_searches_for_an_unseen_tag_every_third_frame() {
        let mut t = TagTracker::new(coarse_search(), vec![3, 5], true).unwrap();
        t.set_unseen_scan_every(ARENA_UNSEEN_SCAN_EVERY);
        let alone = frame(3, 5, 60, 60);
        let whole: Vec<usize> = (0..12)
            .filter(|_| {
                t.detect(&alone).unwrap();
                t.since_full_scan == 0
            })
            .collect();
        assert_eq!(whole, (0..12).step_by(ARENA_UNSEEN_SCAN_EVERY as usize + 1).collect::<Vec<_>>());
    }

    #[test]
    fn a_tag_unseen_for_long_is_searched_again_harder_only_now_and_then() {
        // Tag 5 never comes: the first frame's whole-frame search looks for it
        // again with more blur (the noisy-frame detector is made then); the
        // searches every few frames after it do not, until FULL_SCAN_EVERY
        // frames have passed.
        let mut t = TagTracker::new(coarse_search(), vec![3, 5], true).unwrap();
        let alone = frame(3, 5, 60, 60);
        t.detect(&alone).unwrap();
        assert!(t.noisy.is_some(), "the first frame searched again for the missing tag");
        t.noisy = None;
        for i in 1..FULL_SCAN_EVERY {
            t.detect(&alone).unwrap();
            assert!(t.noisy.is_none(), "frame {i} searched again");
        }
        for _ in 0..=UNSEEN_SCAN_EVERY {
            t.detect(&alone).unwrap();
        }
        assert!(t.noisy.is_some(), "searched again after {FULL_SCAN_EVERY} frames");
    }

    #[test]
    fn a_tag_hidden_for_a_moment_is_found_again_by_its_region_the_frame_it_comes_back() {
        let mut t = tracker();
        let tag = frame(3, 5, 120, 80);
        let empty = GrayImage::from_pixel(tag.width(), tag.height(), image::Luma([128]));
        for _ in 0..3 {
            assert_eq!(t.detect(&tag).unwrap().len(), 1);
        }
        // Hidden for 4 frames: lost on the first (searched whole then), and
        // not searched whole again within them.
        for i in 0..4 {
            assert!(t.detect(&empty).unwrap().is_empty());
            assert_eq!(t.since_full_scan, i, "hidden frame {i}");
        }
        // Back: found in its region, with no whole-frame search.
        assert_eq!(t.detect(&tag).unwrap().len(), 1);
        assert_eq!(t.since_full_scan, 4, "found by its region");
        assert!(t.tracks[0].is_some_and(|k| k.lost == 0));
        // A tag gone for good is dropped after LOST_REGION_FRAMES.
        for _ in 0..=LOST_REGION_FRAMES {
            t.detect(&empty).unwrap();
        }
        assert!(t.tracks[0].is_none());
    }

    #[test]
    fn a_search_that_panicked_is_made_afresh_and_the_next_frames_are_searched() {
        let mut t = region_tracker();
        let tag = frame(3, 5, 120, 80);
        assert_eq!(t.detect(&tag).unwrap().len(), 1);
        // A panic while the region search is held poisons its lock.
        let slot = &t.roi[0];
        let _ = std::thread::scope(|s| {
            s.spawn(|| {
                let _held = slot.lock().unwrap();
                panic!("a failed search");
            })
            .join()
        });
        assert!(t.roi[0].is_poisoned());
        // Found by its region, where the poisoned lock made every frame an error.
        for i in 1..=2 {
            assert_eq!(t.detect(&tag).unwrap().len(), 1);
            assert_eq!(t.since_full_scan, i, "frame {i} searched by its region");
        }
        assert!(!t.roi[0].is_poisoned());
    }

    #[test]
    fn a_small_tracked_tag_is_searched_at_full_resolution_only() {
        // A 5-pixel cell: a 40-pixel square, under the least edge.
        let image = frame(3, 5, 151, 97);
        let mut t = region_tracker();
        t.detect(&image).unwrap();
        assert_eq!(t.detect(&image).unwrap().len(), 1);
        assert!(t.roi[0].lock().unwrap().coarse.is_none());
    }

    #[test]
    fn a_followed_tag_is_found_by_its_edges_where_its_motion_puts_it() {
        // A 40-pixel tag moving 2.4 pixels right and 1 down a frame: from
        // the third frame on (its step known) its corners are its edges'
        // from the moved-on corners, as near the truth as AprilTag's.
        let (mut edges, mut apriltag) = (tracker(), region_tracker());
        let mut last: Option<Corners> = None;
        let mut step: Option<Corners> = None;
        for i in 0..6u32 {
            let (x, y) = (60 + 12 * i / 5, 80 + i);
            let image = frame(3, 5, x, y);
            let (a, c) = (f64::from(x) + 5.0 - 0.5, f64::from(y) + 5.0 - 0.5);
            let truth = Corners([[a, c], [a + 40.0, c], [a + 40.0, c + 40.0], [a, c + 40.0]]);
            let (found, theirs) = (edges.detect(&image).unwrap(), apriltag.detect(&image).unwrap());
            assert_eq!((found.len(), theirs.len()), (1, 1), "frame {i}");
            let (ours, theirs) = (found[0].corners.largest_gap_px(&truth), theirs[0].corners.largest_gap_px(&truth));
            assert!(ours < 0.3 && ours < theirs + 0.1, "frame {i}: {ours} px from the truth, AprilTag's {theirs} px");
            if let Some(last) = last {
                let predicted = step.map_or(last, |s| last.moved_by(&s));
                let want = follow_corners(image.as_raw(), image.width() as usize, image.height() as usize, &predicted, Response::Linear);
                assert_eq!(Some(found[0].corners), want, "frame {i}: not the edges' corners");
                assert_eq!(found[0].hamming, 0);
                step = Some(found[0].corners.step_from(&last));
            }
            last = Some(found[0].corners);
        }
        assert_eq!(edges.since_full_scan, 5, "a frame after the first was searched whole");
    }

    #[test]
    fn a_square_in_the_tags_place_that_is_not_the_tag_is_not_followed() {
        // Tag 3 followed, then tag 5 where it was: the edges fit, the cells
        // do not, and neither AprilTag's region search nor the whole frame's
        // finds a tag 3.
        let mut t = tracker();
        for _ in 0..3 {
            assert_eq!(t.detect(&frame(3, 5, 60, 80)).unwrap().len(), 1);
        }
        let image = frame(5, 5, 60, 80);
        let k = t.tracks[0].unwrap();
        let (w, h) = (image.width() as usize, image.height() as usize);
        assert!(follow_corners(image.as_raw(), w, h, &k.corners, Response::Linear).is_some(), "the other tag's edges fit");
        let (wrong, _) = bitmap_mismatches(image.as_raw(), w, h, &k.corners, &tag_bitmap(3).unwrap(), Response::Linear).unwrap();
        assert!(wrong > 8, "only {wrong} cells of tag 5 differ from tag 3's");
        assert!(!t.detect(&image).unwrap().iter().any(|d| d.id == 3), "tag 5 taken for tag 3");
    }

    #[test]
    fn a_tag_with_two_cells_wrong_is_followed_and_one_with_three_is_not() {
        // Data cells of tag 3 turned the other way, one at a time: the
        // edges still fit, and the count of wrong cells decides.
        let mut t = tracker();
        for _ in 0..3 {
            assert_eq!(t.detect(&frame(3, 5, 60, 80)).unwrap().len(), 1);
        }
        let bitmap = tag_bitmap(3).unwrap();
        let data: Vec<usize> = (0..64).filter(|i| (1..7).contains(&(i % 8)) && (1..7).contains(&(i / 8))).collect();
        for wrong in 0..=3usize {
            let mut image = frame(3, 5, 60, 80);
            for &cell in &data[..wrong] {
                // The cell's 5 x 5 pixels (the white ring is a cell: the square starts at 65, 85).
                let (x0, y0) = (65 + 5 * (cell % 8) as u32, 85 + 5 * (cell / 8) as u32);
                let v = if bitmap[cell] > 127 { 0 } else { 255 };
                for y in y0 + 1..y0 + 4 {
                    for x in x0 + 1..x0 + 4 {
                        image.put_pixel(x, y, image::Luma([v]));
                    }
                }
            }
            let k = t.tracks[0].unwrap();
            let (w, h) = (image.width() as usize, image.height() as usize);
            let found = followed(&image, &k.corners, 3, &bitmap, Response::Linear);
            assert_eq!(found.is_some(), wrong <= FOLLOW_MAX_MISMATCHES, "{wrong} cells wrong");
            if let Some(d) = found {
                assert_eq!(d.hamming as usize, wrong);
                assert_eq!(Some(d.corners), follow_corners(image.as_raw(), w, h, &k.corners, Response::Linear));
            }
        }
    }

    #[test]
    fn a_tag_at_the_image_edge_is_not_followed() {
        // The tag's left corners 3.5 px from the image's edge: its edges
        // are found, but the corners are not ROI_EDGE_PX inside the image.
        let drawn = frame(3, 5, 0, 80);
        let image = GrayImage::from_fn(drawn.width(), drawn.height(), |x, y| *drawn.get_pixel((x + 1).min(drawn.width() - 1), y));
        let (w, h) = (image.width() as usize, image.height() as usize);
        let corners = Corners([[3.5, 84.5], [43.5, 84.5], [43.5, 124.5], [3.5, 124.5]]);
        let found = follow_corners(image.as_raw(), w, h, &corners, Response::Linear).expect("its edges found");
        assert!(found.largest_gap_px(&corners) < 0.3);
        assert_eq!(followed(&image, &corners, 3, &tag_bitmap(3).unwrap(), Response::Linear), None);
        // Moved 2 px further in, it is followed.
        let inside = GrayImage::from_fn(drawn.width(), drawn.height(), |x, y| *drawn.get_pixel(x.saturating_sub(1), y));
        let further = Corners(corners.map(|c| [c[0] + 2.0, c[1]]));
        assert!(followed(&inside, &further, 3, &tag_bitmap(3).unwrap(), Response::Linear).is_some());
    }
}
