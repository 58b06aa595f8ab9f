//! The reader catalogue: how each wheel is read once its tag's pose is
//! known (the window and the decoder), and the named readers that
//! `codewheel evaluate` compares, each adding one thing to the one before.

use super::motion::{Exposure, WheelMotion};
use super::wheel::{WheelReader, WheelState};
use crate::decode::temporal::AngleFilter;
use crate::decode::{DecodeOptions, Decoder, Normalise};
use crate::error::{Error, Result};
use crate::projection::WindowOptions;
use crate::rig::{Rig, Wheel};

/// Default samples per bit (the paper's `p`).
pub const DEFAULT_SAMPLES_PER_BIT: usize = 5;
/// Bits per strip of the long window (about 42 degrees either side of the
/// reading point on a wheel of K = 170, where the tread is still
/// foreshortened by less than 0.75), when the codebook's `n` is shorter.
pub const LONG_WINDOW_BITS: usize = 40;
/// Most sample lines across each strip of the wide window (fewer where a
/// strip is narrow in the image: [`crate::projection::MAX_LINE_SPACING_PX`]).
pub const WIDE_LINES: usize = 7;
/// Samples per bit of the long window: 3 measured as good as 5 (a bit is
/// about two pixels), and the correlation costs `p^2`.
pub const LONG_SAMPLES_PER_BIT: usize = 3;

/// How each wheel is read once its pose is known: the window and the decoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReaderOptions {
    /// Window layout.
    pub window: WindowOptions,
    /// Decoder options.
    pub decode: DecodeOptions,
    /// Filter each wheel's angle over the frames of a video ([`AngleFilter`]);
    /// needs NCC. Only for frames that follow one another.
    pub temporal: bool,
    /// Model the smear of each sample over the exposure from the robot's
    /// and the wheel's motion between frames ([`super::motion`]); needs NCC. Only
    /// for frames that follow one another.
    pub motion: bool,
}

/// A named reader.
#[derive(Clone, Copy, Debug)]
pub struct Reader {
    /// The name `--reader` takes.
    pub name: &'static str,
    /// What it adds to the reader before it.
    pub adds: &'static str,
    /// Its window and decoder.
    pub options: ReaderOptions,
}

const fn reader(name: &'static str, adds: &'static str, options: ReaderOptions) -> Reader {
    Reader { name, adds, options }
}

/// The readers `codewheel evaluate` compares, each adding one thing to the
/// one before.
pub const READERS: [Reader; 8] = [
    reader("paper", "the paper's decoder: n bits of the centre line, min-max normalisation, best whole shift", ReaderOptions::PAPER),
    reader(
        "robust",
        "+ percentile normalisation and parabolic peak refinement",
        ReaderOptions::with(
            WindowOptions::paper(DEFAULT_SAMPLES_PER_BIT),
            DecodeOptions { normalise: Normalise::Percentile, ncc: false, refine: true, blur_aware: false },
        ),
    ),
    reader(
        "ncc",
        "+ normalised cross-correlation (centred samples, per-shift template norms)",
        ReaderOptions::with(
            WindowOptions::paper(DEFAULT_SAMPLES_PER_BIT),
            DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: false },
        ),
    ),
    reader(
        "wide",
        "+ up to seven sample lines across each strip (a pixel apart at most), averaged",
        ReaderOptions::with(
            WindowOptions { per_bit: DEFAULT_SAMPLES_PER_BIT, bits: 0, lines: WIDE_LINES, fixed_lines: false },
            DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: false },
        ),
    ),
    reader(
        "long",
        "+ a window of 40 bits instead of n (3 samples a bit)",
        ReaderOptions::with(
            WindowOptions { per_bit: LONG_SAMPLES_PER_BIT, bits: LONG_WINDOW_BITS, lines: WIDE_LINES, fixed_lines: false },
            DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: false },
        ),
    ),
    reader("blur", "+ blur-aware matching (the best of six blurred templates)", ReaderOptions::BEST),
    reader(
        "track",
        "+ temporal filtering over a video's frames (forward HMM over the scores; videos only)",
        ReaderOptions { temporal: true, ..ReaderOptions::BEST },
    ),
    reader(
        "motion",
        "+ templates smeared by each sample's motion over the exposure (videos only)",
        ReaderOptions { temporal: true, motion: true, ..ReaderOptions::BEST },
    ),
];

impl ReaderOptions {
    /// The paper's reader.
    pub const PAPER: ReaderOptions = ReaderOptions::with(WindowOptions::paper(DEFAULT_SAMPLES_PER_BIT), DecodeOptions::PAPER);
    /// Every improvement: the default of `read`.
    pub const BEST: ReaderOptions = ReaderOptions::with(
        WindowOptions { per_bit: LONG_SAMPLES_PER_BIT, bits: LONG_WINDOW_BITS, lines: WIDE_LINES, fixed_lines: false },
        DecodeOptions { normalise: Normalise::Percentile, ncc: true, refine: true, blur_aware: true },
    );

    /// A single-frame reader of `window` and `decode`.
    pub const fn with(window: WindowOptions, decode: DecodeOptions) -> Self {
        ReaderOptions { window, decode, temporal: false, motion: false }
    }

    /// The reader of [`READERS`] called `name`.
    pub fn named(name: &str) -> Option<Self> {
        READERS.iter().find(|r| r.name == name).map(|r| r.options)
    }

    /// The reader of [`READERS`] called `name`, or an error listing them.
    ///
    /// # Errors
    /// When no reader has that name.
    pub fn parse(name: &str) -> Result<Self> {
        Self::named(name).ok_or_else(|| Error::Unknown { what: "reader", given: name.into(), choices: READERS.map(|r| r.name).join(", ") })
    }

    /// A decoder for `wheel` with these options.
    pub fn decoder(&self, wheel: &Wheel) -> Decoder {
        Decoder::with_options(&wheel.codebook, self.window.per_bit, self.window.bits_for(&wheel.codebook), self.decode)
    }

    /// A fresh reading state for `wheel`.
    pub fn wheel_state(&self, wheel: &Wheel) -> WheelState {
        self.wheel_state_with(wheel, self.decoder(wheel))
    }

    /// Fresh reading states for every wheel of `rig`, by robot: the wheels
    /// of one codebook share one decoder's tables (built once, cloned), so
    /// a rig of thousands of wheels starts in the time of its codebooks.
    pub fn rig_states(&self, rig: &Rig) -> Vec<Vec<WheelState>> {
        let mut decoders: Vec<(*const crate::codebook::Codebook, Decoder)> = Vec::new();
        let mut state = |w: &Wheel| {
            let key = std::sync::Arc::as_ptr(&w.codebook);
            let decoder = match decoders.iter().find(|(k, _)| *k == key) {
                Some((_, d)) => d.clone(),
                None => {
                    let d = self.decoder(w);
                    decoders.push((key, d.clone()));
                    d
                }
            };
            self.wheel_state_with(w, decoder)
        };
        rig.robots.iter().map(|r| r.wheels.iter().map(&mut state).collect()).collect()
    }

    /// A reader of `wheel` with these options, whose readings are `ok` from
    /// `low_confidence` up.
    pub fn wheel_reader(&self, wheel: &Wheel, low_confidence: f64) -> WheelReader {
        WheelReader::new(self.window, self.wheel_state(wheel), low_confidence)
    }

    fn wheel_state_with(&self, wheel: &Wheel, decoder: Decoder) -> WheelState {
        let p = self.window.per_bit.max(1);
        let filter = (self.temporal && self.decode.ncc)
            .then(|| AngleFilter::new(p * wheel.codebook.length(), p * TRACK_MAX_STEP_BITS, p * TRACK_MAX_ACCEL_BITS));
        let motion = (self.motion && self.decode.ncc).then(|| WheelMotion::new(Exposure::Auto));
        WheelState { decoder, filter, motion, blur: None }
    }
}

/// Largest wheel movement between frames before its rate is known: 8 bits
/// (about 0.3 rad; 9 rad/s at 30 frames/s).
pub const TRACK_MAX_STEP_BITS: usize = 8;
/// Largest change of movement between frames once the rate is known: 1 bit.
pub const TRACK_MAX_ACCEL_BITS: usize = 1;
