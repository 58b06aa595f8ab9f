//! The wheel reader: one wheel of a posed robot in one frame, from its
//! reading window in the image to its angle, with what it keeps between
//! frames (the decoder's tables, the temporal filter, the motion model and
//! the buffers).

use super::motion::{Exposure, WheelMotion, MAX_READABLE_SMEAR_BITS};
use crate::camera::Camera;
use crate::decode::occlusion::Occlusion;
use crate::decode::temporal::AngleFilter;
use crate::decode::{Decoded, Decoder};
use crate::fiducial::occluder::Band;
use crate::fiducial::TagPose;
use crate::geometry::CameraFromTag;
use crate::projection::{reading_window_with, Window, WindowOptions, MIN_FACING_COS};
use crate::readings::{WheelReading, WheelStatus};
use crate::rig::{Robot, Wheel};
use crate::sampling::sample;
use image::GrayImage;
use std::f64::consts::TAU;

/// Least fraction of usable samples for a wheel to be read at all.
pub const MIN_VALID_FRACTION: f64 = 0.5;
/// Least correlation of a wheel's samples with its code at the decoded
/// shift ([`Decoded::fit`]) for an NCC reading to be `ok`.
/// The margin alone ([`crate::decode::LOW_CONFIDENCE`]) lets noise through: past the
/// decoder's breakdown a wrong peak can stand well clear of the others while
/// matching the samples no better than chance. Calibrated in paper mode on
/// two (10,2) sequences, noise 1.0 to 2.6, 200 trials a level: with 0.35
/// every `ok` reading was within one bit at every level (0.25 let 82% and
/// then 0% through past C = 1.8), and at C = 1.6, the breakdown, 179 of the
/// 197 correct readings stay `ok`.
pub const MIN_FIT: f64 = 0.35;

/// Most of a window's usable samples an occluder may be taken to cover: past
/// it, what is left is too little to trust the hypothesis that found it.
pub const MAX_COVERED_FRACTION: f64 = 0.4;
/// Most of the known samples outside an occluder that may contradict the
/// hypothesis for the window to be read from what it leaves: a wrong shift
/// contradicts about half of them, the right one at noise 1.0 a few in a
/// hundred.
pub const MAX_STRAY_FRACTION: f64 = 0.15;

/// What reading one wheel keeps between frames: its decoder and, with
/// temporal filtering, its filter.
#[derive(Clone, Debug)]
pub struct WheelState {
    /// The decoder.
    pub decoder: Decoder,
    /// The angle filter (temporal readers).
    pub filter: Option<AngleFilter>,
    /// The motion between frames (motion-aware readers).
    pub motion: Option<WheelMotion>,
    /// The blur candidate ([`crate::decode::BLUR_CANDIDATES`]) the wheel
    /// last read matched, while it is followed (temporal readers): its
    /// decodes try the blurs next to it only.
    pub blur: Option<usize>,
}

impl WheelState {
    /// Sets the exposure of a motion-aware reader (nothing otherwise).
    pub fn set_exposure(&mut self, exposure: Exposure) {
        if let Some(m) = self.motion.as_mut() {
            *m = WheelMotion::new(exposure);
        }
    }

    /// Forgets what follows from earlier frames (the robot was lost).
    fn reset(&mut self) {
        self.blur = None;
        if let Some(f) = self.filter.as_mut() {
            f.reset();
        }
        if let Some(m) = self.motion.as_mut() {
            m.reset();
        }
    }
}

/// The buffers of one wheel's reading, kept between frames.
#[derive(Default)]
struct Scratch {
    values: Vec<f32>,
    mask: Vec<bool>,
    likelihood: Vec<f32>,
    rolled: Vec<f32>,
    smear: Vec<f32>,
    covered: Vec<bool>,
    other_covered: Vec<bool>,
    kept: Vec<bool>,
}

/// One wheel to read in one frame: the robot's pose and the frame.
#[derive(Clone, Copy)]
pub struct WheelJob<'a> {
    /// The camera that took the frame.
    pub camera: &'a Camera,
    /// The robot's tag pose in the frame.
    pub pose: &'a CameraFromTag,
    /// The robot.
    pub robot: &'a Robot,
    /// The wheel, one of the robot's.
    pub wheel: &'a Wheel,
    /// The frame.
    pub image: &'a GrayImage,
    /// The frame's time, seconds.
    pub time_s: f64,
    /// A straight occluder over the frame (a cable seen over the hidden
    /// tag): the window's samples under it are left out.
    pub occluder: Option<&'a Band>,
}

/// Reads one wheel, frame after frame: the part of the pipeline after the
/// tag. It owns what it keeps between frames ([`WheelState`]) and its
/// buffers; one reader a wheel, made for it by
/// [`super::ReaderOptions::wheel_reader`] (or [`WheelReader::new`]).
pub struct WheelReader {
    state: WheelState,
    scratch: Scratch,
    window: WindowOptions,
    low_confidence: f64,
}

impl WheelReader {
    /// A reader through windows laid out as `window`, starting from
    /// `state` (made by [`super::ReaderOptions::wheel_state`] or
    /// [`super::ReaderOptions::rig_states`] for the wheel), whose readings
    /// are `ok` from `low_confidence` up.
    pub fn new(window: WindowOptions, state: WheelState, low_confidence: f64) -> Self {
        WheelReader { state, scratch: Scratch::default(), window, low_confidence }
    }

    /// What it keeps between frames.
    pub fn state(&self) -> &WheelState {
        &self.state
    }

    /// The same, to change (the exposure of a motion-aware reader).
    pub fn state_mut(&mut self) -> &mut WheelState {
        &mut self.state
    }

    /// How well `job`'s tread, where its pose puts it, fits the wheel's
    /// code at its best turn: the NCC decoder's correlation at its peak
    /// (1 a perfect match, about 0 for noise alone). A pose that puts the
    /// reading window off the tread fits worse, whatever the wheel's angle:
    /// the treads stand off the tag's plane, so they tell apart poses that
    /// fit the tag alike (its planar flip). The window is decoded plainly;
    /// what the reader keeps between frames is not touched. `None` when
    /// the wheel faces away, too little of its window is in the image, or
    /// the decoder is not NCC's. A followed wheel decodes with the blurs
    /// next to its last ([`WheelState::blur`]), for every pose alike.
    pub fn tread_fit(&mut self, job: &WheelJob<'_>) -> Option<f64> {
        let WheelReader { state, scratch, window, .. } = self;
        let (_, usable) = sample_job(job, window, scratch);
        if usable? < MIN_VALID_FRACTION {
            return None;
        }
        state.decoder.set_blurs_near(state.blur);
        state.decoder.decode(&scratch.values, &scratch.mask).map(|d| d.fit).filter(|f| f.is_finite())
    }

    /// Reads `job`'s wheel. Returns the reading and its window. A wheel
    /// that cannot be read resets its filter.
    pub fn read(&mut self, job: &WheelJob<'_>) -> (WheelReading, Window) {
        let WheelJob { pose, wheel, time_s, .. } = *job;
        let WheelReader { state, scratch, window, low_confidence } = self;
        let low_confidence = *low_confidence;
        let (window, usable) = sample_job(job, window, scratch);
        let Some(usable) = usable else {
            state.reset();
            return (WheelReading::not_visible(&wheel.name), window);
        };
        state.decoder.set_blurs_near(state.blur);
        let (decoded, smear_bits, smeared) = decode_window(wheel, &window, pose, time_s, state, scratch);
        // The filter's expectation, on the decoder's shifts (its bins are
        // the shifts rolled by the window's start, as below).
        let pk = state.decoder.scores().len() as f64;
        let expected =
            state.filter.as_ref().and_then(AngleFilter::predicted).map(|bin| (bin + window.alpha_start * pk / TAU).rem_euclid(pk));
        let decoded =
            decoded.filter(|_| usable >= MIN_VALID_FRACTION).map(|d| read_past_occluder(d, expected, smeared, &mut state.decoder, scratch));
        let blur = decoded.is_some().then(|| state.decoder.blur_index());
        let decoder = &mut state.decoder;
        // `ok` needs the margin and, for NCC decoders, a match that noise alone
        // does not make, from samples not smeared past reading.
        let fit_ok = decoded.is_none_or(|d| d.fit.is_nan() || d.fit >= MIN_FIT) && smear_bits <= MAX_READABLE_SMEAR_BITS;
        let status = |confidence: f64| if confidence < low_confidence || !fit_ok { WheelStatus::LowConfidence } else { WheelStatus::Ok };
        // The blur is followed while the filter follows the wheel.
        state.blur = None;
        let reading = match (decoded, state.filter.as_mut()) {
            // Only NCC scores are likelihoods (the pipeline refuses temporal
            // readers without NCC); without one the filter cannot go on.
            (Some(d), Some(filter)) if decoder.log_likelihood(&mut scratch.likelihood).is_some() => {
                // The scores over shifts rolled onto the wheel-angle grid:
                // theta = 2 pi shift / (p K) - alpha_start.
                let pk = decoder.scores().len();
                let exact = window.alpha_start * pk as f64 / TAU;
                let offset = exact.round();
                let off = (offset as i64).rem_euclid(pk as i64) as usize;
                scratch.rolled.clear();
                scratch.rolled.extend((0..pk).map(|i| scratch.likelihood[(i + off) % pk]));
                let Some((bin, confidence)) = filter.update(&scratch.rolled) else {
                    filter.reset();
                    return (
                        WheelReading::with_angle(
                            &wheel.name,
                            status(d.confidence),
                            wheel.reported_angle(decoder.angle(&d, window.alpha_start)),
                            d.confidence,
                        ),
                        window,
                    );
                };
                state.blur = blur;
                let theta = (TAU * (bin + offset - exact) / pk as f64).rem_euclid(TAU);
                let confidence = confidence.max(d.confidence);
                // An estimate that left the motion's prediction is the
                // frame's evidence against the frames before: not `ok`.
                let status = if filter.jumped() { WheelStatus::LowConfidence } else { status(confidence) };
                WheelReading::with_angle(&wheel.name, status, wheel.reported_angle(theta), confidence)
            }
            (decoded, filter) => {
                if let Some(f) = filter {
                    f.reset();
                }
                match decoded {
                    Some(d) => WheelReading::with_angle(
                        &wheel.name,
                        status(d.confidence),
                        wheel.reported_angle(decoder.angle(&d, window.alpha_start)),
                        d.confidence,
                    ),
                    None => WheelReading::not_visible(&wheel.name),
                }
            }
        };
        (reading, window)
    }
}

/// `job`'s reading window laid out as `options`, and when it faces the
/// camera its samples (into `scratch`) and the fraction of them in the
/// image; `None` for a window facing away, which is not sampled.
fn sample_job(job: &WheelJob<'_>, options: &WindowOptions, scratch: &mut Scratch) -> (Window, Option<f64>) {
    let WheelJob { camera, pose, robot, wheel, image, occluder, .. } = *job;
    let mut window = reading_window_with(camera, pose, robot, wheel, options);
    if window.facing < MIN_FACING_COS {
        return (window, None);
    }
    if let Some(band) = occluder {
        for (v, p) in window.valid.iter_mut().zip(&window.points) {
            *v = *v && !band.covers_pixel(camera, p);
        }
    }
    sample(image, &mut window, &mut scratch.values, &mut scratch.mask, camera.response);
    let usable = scratch.mask.iter().filter(|&&v| v).count() as f64 / scratch.mask.len().max(1) as f64;
    (window, Some(usable))
}

/// Least gain of the treads' fit ([`WheelReader::tread_fit`], summed over
/// the wheels) for a tag's rival pose to replace its own: about four
/// times the spread of that sum between two poses a degree apart on noisy
/// frames (0.01), where a planar flip 8 to 30 degrees off loses 0.05 to 0.9
/// (docs/accuracy.md, "Tilted robots").
pub const RIVAL_TREAD_GAIN: f64 = 0.04;

/// The rival of `pose`'s alignment ([`crate::fiducial::PhotometricFit::rival`])
/// when `robot`'s treads, read by `readers` (one a wheel, in the rig's
/// order), fit their codes better where it puts them ([`treads_prefer`]);
/// `None` to keep `pose`.
pub fn pick_by_treads(
    readers: &mut [WheelReader],
    camera: &Camera,
    robot: &Robot,
    image: &GrayImage,
    pose: &TagPose,
) -> Option<CameraFromTag> {
    let rival = pose.fit.and_then(|f| f.rival)?;
    treads_prefer(readers, camera, robot, image, &pose.pose, &rival).then_some(rival)
}

/// Whether `robot`'s treads, read by `readers` (one a wheel, in the rig's
/// order), fit their codes better where `rival` puts them than where
/// `pose` does, by [`RIVAL_TREAD_GAIN`] a pair of wheels (the noise of the
/// sum grows with the root of their number) over the wheels seen under
/// both. The readers' decoders must be NCC's ([`WheelReader::tread_fit`]);
/// what they keep between frames is not touched.
pub fn treads_prefer(
    readers: &mut [WheelReader],
    camera: &Camera,
    robot: &Robot,
    image: &GrayImage,
    pose: &CameraFromTag,
    rival: &CameraFromTag,
) -> bool {
    let mut gain = 0.0;
    let mut seen = 0u32;
    for (reader, wheel) in readers.iter_mut().zip(&robot.wheels) {
        let fit = |reader: &mut WheelReader, pose: &CameraFromTag| {
            reader.tread_fit(&WheelJob { camera, pose, robot, wheel, image, time_s: 0.0, occluder: None })
        };
        if let (Some(a), Some(b)) = (fit(reader, pose), fit(reader, rival)) {
            gain += b - a;
            seen += 1;
        }
    }
    seen > 0 && gain > RIVAL_TREAD_GAIN * (f64::from(seen) / 2.0).sqrt()
}

/// Smears (bits, even along the window) a motion-aware reader tries when
/// the motion is not known yet: from none to what 0.4 m/s gives over 20 ms
/// on the demo's wheels.
const UNKNOWN_MOTION_SMEARS_BITS: [f64; 6] = [0.0, 2.0, 4.0, 6.0, 9.0, 12.0];

/// Decodes the sampled window: plainly, or with a motion-aware reader
/// against templates smeared by the frame's motion (with every exposure
/// still in the running while the auto exposure is being found, the best
/// fitting one decoded last). Returns the decoded window and the smear at
/// its centre (bits; 0 without a motion model).
fn decode_window(
    wheel: &Wheel,
    window: &Window,
    pose: &CameraFromTag,
    time_s: f64,
    state: &mut WheelState,
    scratch: &mut Scratch,
) -> (Option<Decoded>, f64, bool) {
    let WheelState { decoder, filter, motion, .. } = state;
    let pk = (decoder.scores().len()).max(1) as f64;
    let filter_rate = filter.as_ref().and_then(AngleFilter::rate).map(|bins| bins * TAU / pk);
    let Some(m) = motion.as_mut() else { return (decoder.decode(&scratch.values, &scratch.mask), 0.0, false) };
    let Some(frame) = m.frame(wheel, window, time_s, pose, filter_rate) else {
        // An exposure of zero smears nothing.
        if m.exposure_s() == Some(0.0) {
            return (decoder.decode(&scratch.values, &scratch.mask), 0.0, false);
        }
        // No motion known yet (the first frame, or after a gap): the best
        // of a few smears even along the window, none among them.
        let len = decoder.samples_per_strip();
        let mut best: Option<(Decoded, f64)> = None;
        for &l in &UNKNOWN_MOTION_SMEARS_BITS {
            scratch.smear.clear();
            scratch.smear.resize(len, l as f32);
            if let Some(d) = decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear) {
                if best.as_ref().is_none_or(|(b, _)| d.fit > b.fit) {
                    best = Some((d, l));
                }
            }
        }
        let Some((d, l)) = best else { return (None, 0.0, false) };
        if l != UNKNOWN_MOTION_SMEARS_BITS[UNKNOWN_MOTION_SMEARS_BITS.len() - 1] {
            scratch.smear.iter_mut().for_each(|s| *s = l as f32);
            return (decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear), l, true);
        }
        return (Some(d), l, true);
    };
    let smear_at = |e: f64, out: &mut Vec<f32>| {
        out.clear();
        out.extend(frame.rates.iter().map(|r| r * e as f32));
    };
    let mut best: Option<(usize, Decoded)> = None;
    let mut fits = Vec::with_capacity(frame.exposures.len());
    for (i, &e) in frame.exposures.iter().enumerate() {
        smear_at(e, &mut scratch.smear);
        let decoded = decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear);
        let fit = decoded.map_or(f64::NAN, |d| d.fit);
        fits.push(fit);
        if let Some(d) = decoded.filter(|d| d.fit.is_finite() && best.is_none_or(|(_, b)| d.fit > b.fit)) {
            best = Some((i, d));
        }
    }
    if frame.counts {
        m.add_fits(&fits);
    }
    let Some((i, mut decoded)) = best else { return (None, 0.0, false) };
    smear_at(frame.exposures[i], &mut scratch.smear);
    if i + 1 != frame.exposures.len() {
        // Decoded again so that the decoder's scores (the filter's
        // likelihood) are the best exposure's.
        match decoder.decode_smeared(&scratch.values, &scratch.mask, &scratch.smear) {
            Some(d) => decoded = d,
            None => return (None, 0.0, false),
        }
    }
    let centre = scratch.smear.get(scratch.smear.len() / 2).map_or(0.0, |s| f64::from(s.abs()));
    (Some(decoded), centre, true)
}

/// Reads a window past an occluder ([`crate::decode::occlusion`]): the
/// decoded peak and the temporal filter's `expected` shift are checked
/// against the samples, and when the one that fits better leaves runs of
/// contradictions, the window is decoded again without them, as it was
/// decoded (`smeared`: over `scratch.smear`). That reading is kept when it
/// lands within a bit of the hypothesis and either moves the reading there
/// or is surer than `decoded`; otherwise `decoded` stands, and the
/// decoder's scores are its again.
fn read_past_occluder(decoded: Decoded, expected: Option<f64>, smeared: bool, decoder: &mut Decoder, scratch: &mut Scratch) -> Decoded {
    let Scratch { values, mask, smear, covered, other_covered, kept, .. } = scratch;
    let smear = smeared.then_some(&smear[..]);
    let Some(mut best) = decoder.occlusion(values, mask, decoded.shift, smear, covered) else { return decoded };
    if best.contradictions == 0 {
        return decoded;
    }
    if let Some(shift) = expected {
        match decoder.occlusion(values, mask, shift, smear, other_covered) {
            // An expectation judged on half the samples or fewer is not judged.
            Some(o) if 2 * o.known >= best.known && o.contradicted() < best.contradicted() => {
                best = o;
                std::mem::swap(covered, other_covered);
            }
            _ => {}
        }
    }
    let usable = mask.iter().filter(|&&v| v).count();
    let Occlusion { shift, masked, .. } = best;
    if masked == 0 || masked as f64 > MAX_COVERED_FRACTION * usable as f64 || best.stray_fraction() > MAX_STRAY_FRACTION {
        return decoded;
    }
    kept.clear();
    kept.extend(mask.iter().zip(covered.iter()).map(|(&v, &c)| v && !c));
    let decode = |decoder: &mut Decoder, valid: &[bool]| match smear {
        Some(s) => decoder.decode_smeared(values, valid, s),
        None => decoder.decode(values, valid),
    };
    let (pk, p) = (decoder.scores().len() as f64, decoder.samples_per_bit() as f64);
    let apart = |a: f64, b: f64| {
        let off = (a - b).rem_euclid(pk);
        off.min(pk - off)
    };
    match decode(decoder, kept) {
        // Kept when it lands on the hypothesis, and either moves the
        // reading there (the occluder had pulled the peak off it) or reads
        // the same place more surely than with the covered samples.
        Some(d) if apart(d.shift, shift) <= p && (apart(shift, decoded.shift) > p || d.confidence >= decoded.confidence) => d,
        _ => decode(decoder, mask).unwrap_or(decoded),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::ReaderOptions;
    use crate::sim::scene::{camera_pose, trajectory};
    use crate::sim::{NoiseConfig, SceneOptions, SimConfig, Simulator};
    use nalgebra::{Point2, Vector2};
    use rand::SeedableRng;

    #[test]
    fn the_samples_under_an_occluders_band_are_left_out() {
        let root = |p: &str| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(p);
        let camera = Camera::load(root("calib/sim-640x480.yaml")).unwrap();
        let rig = crate::rig::Rig::load(root("fixtures/demo/rig.json")).unwrap();
        let config = SimConfig { noise: NoiseConfig::paper(0.3), ..SimConfig::default() };
        let mut sim = Simulator::new(camera.clone(), camera_pose(0.8, 0.0), rig.clone(), config).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let states =
            trajectory(sim.camera(), sim.camera_from_world(), sim.rig(), &SceneOptions::default(), 1, 30.0, 0.1, &mut rng).unwrap();
        let frame = sim.render(0, &states[0], &mut rng).unwrap();
        let (robot, pose) = (&rig.robots[0], frame.reader_poses[0]);
        let wheel = &robot.wheels[0];
        let job = WheelJob { camera: &camera, pose: &pose, robot, wheel, image: &frame.image, time_s: 0.0, occluder: None };
        let read = |band: Option<&Band>| {
            let mut reader = ReaderOptions::BEST.wheel_reader(wheel, 0.2);
            reader.read(&WheelJob { occluder: band, ..job })
        };
        let (plain, window) = read(None);
        assert_eq!(plain.status, WheelStatus::Ok);
        // A band across the window's middle, a quarter of its length wide.
        let (a, b) = (window.points[0], window.points[window.points.len() - 1]);
        let along = (b - a).normalize();
        let centre = crate::fiducial::occluder::ideal_pixel(&camera, &Point2::from((a.coords + b.coords) / 2.0));
        let band = Band { centre, across: along, half_width: (b - a).norm() / 8.0 };
        let (masked, masked_window) = read(Some(&band));
        let left_out = window.valid.iter().zip(&masked_window.valid).filter(|(&w, &m)| w && !m).count();
        let usable = window.valid.iter().filter(|&&v| v).count();
        assert!(left_out * 6 >= usable && left_out * 3 <= usable, "{left_out} of {usable} points left out");
        for (p, (&w, &m)) in window.points.iter().zip(window.valid.iter().zip(&masked_window.valid)) {
            assert_eq!(w && !band.covers_pixel(&camera, p), m, "{p:?}");
        }
        // Read from the rest, where the plain window reads.
        let (x, y) = (plain.angle_rad.unwrap(), masked.angle_rad.unwrap());
        let bit = TAU / wheel.codebook.length() as f64;
        assert!(((x - y + TAU / 2.0).rem_euclid(TAU) - TAU / 2.0).abs() < 0.5 * bit, "{x} against {y}");
        // A band over all of it leaves nothing to read.
        let all = Band { centre, across: Vector2::new(1.0, 0.0), half_width: 1e4 };
        assert_eq!(read(Some(&all)).0.status, WheelStatus::NotVisible);
    }
}
