//! Decoding by correlation (the paper, Section 5): the window's samples,
//! normalised and shifted by `h = -1/2`, are correlated with all `p K`
//! shifts of each strip's sequence (every bit repeated `p` times, also
//! shifted by `-1/2`), summed over the strips; the best shift `b` gives the
//! angle. Beyond the paper: a parabolic sub-sample refinement of the peak, a
//! confidence from the margin to the best peak more than one bit away, and
//! masked samples (they add nothing to any shift).
//!
//! Options past the paper ([`DecodeOptions`], each measured by `codewheel
//! evaluate`):
//! - robust normalisation by percentiles instead of the minimum and maximum;
//! - normalised cross-correlation: each strip's samples centred on their
//!   mean and each shift's score divided by its template's centred norm, so
//!   that a wrong grey offset or a window with more ones than zeros cannot
//!   favour a shift (the maximum-likelihood choice under Gaussian noise
//!   with unknown gain and offset);
//! - blur-aware matching: the score of a template blurred by a Gaussian
//!   equals the plain scores convolved with that Gaussian along the shifts
//!   (correlation commutes with convolution), so trying several blurs costs
//!   a few short convolutions; the blur whose normalised peak is highest
//!   is the one the image has.
//!
//! The templates are stored twice over (`p K + p n` values a strip) so that
//! every shift's run of the template is contiguous, and the scores of all
//! shifts are summed a sample at a time (vectorised across the shifts);
//! [`correlate_reference`] is the plain version the tests hold it to.

pub mod occlusion;
pub mod smear;
pub mod temporal;

use crate::codebook::Codebook;
use std::f64::consts::TAU;
use std::sync::Arc;

/// Confidence below which a decoded wheel is reported `low_confidence`.
pub const LOW_CONFIDENCE: f64 = 0.2;
/// Percentiles of the samples taken as black and white when normalising:
/// robust to a few outliers, and to dim or low-contrast frames.
const LOW_PERCENTILE: f64 = 0.05;
const HIGH_PERCENTILE: f64 = 0.95;
/// Least spread (grey levels) between those percentiles: below it there is no code to read.
pub const MIN_CONTRAST: f32 = 6.0;
/// Blurs tried by the blur-aware decoder: Gaussian sigma in bits.
pub const BLUR_CANDIDATES: [f64; 6] = [0.0, 0.2, 0.35, 0.5, 0.7, 0.9];

/// How samples are mapped into `[0, 1]` before `h = -1/2` is added.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Normalise {
    /// By the minimum and maximum (the paper).
    MinMax,
    /// By the 5th and 95th percentiles.
    Percentile,
}

/// Decoder settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecodeOptions {
    /// Normalisation of the samples.
    pub normalise: Normalise,
    /// Normalised cross-correlation (centred samples, scores over template norms).
    pub ncc: bool,
    /// Parabolic sub-sample refinement of the peak.
    pub refine: bool,
    /// Try the blurs of [`BLUR_CANDIDATES`] and keep the best match.
    pub blur_aware: bool,
}

impl DecodeOptions {
    /// The paper's decoder: min-max normalisation, plain correlation, the best whole shift.
    pub const PAPER: DecodeOptions = DecodeOptions { normalise: Normalise::MinMax, ncc: false, refine: false, blur_aware: false };
}

impl Default for DecodeOptions {
    /// Percentile normalisation with peak refinement (the first reader of `read`).
    fn default() -> Self {
        DecodeOptions { normalise: Normalise::Percentile, ncc: false, refine: true, blur_aware: false }
    }
}

/// The decoder of one codebook at `p` samples a bit: templates built once.
#[derive(Clone, Debug)]
pub struct Decoder {
    per_bit: usize,
    k: usize,
    bits: usize,
    options: DecodeOptions,
    /// Per strip: the upsampled sequence minus 1/2, `p K + p bits` long.
    /// Shared by the clones of a decoder (the wheels of one codebook).
    templates: Arc<Vec<Vec<f32>>>,
    /// Per blur candidate: the kernel along the shifts, and per shift the
    /// inverse norm of the blurred window templates over all strips
    /// (centred with NCC). Shared by the clones, as `templates` is.
    blurs: Arc<Vec<(Vec<f32>, Vec<f32>)>>,
    scores: Vec<f32>,
    blurred: Vec<f32>,
    /// Scratch of the smeared decode: per shift, the window templates'
    /// norms and one strip's sums and sums of squares.
    norms: [Vec<f64>; 3],
    best: Vec<f32>,
    padded: Vec<f32>,
    centred: Vec<f32>,
    /// Scratch: the usable samples, reordered by the percentile selection.
    usable: Vec<f32>,
    blur_bits: f64,
    /// The blur candidates tried: all, or those next to one
    /// ([`Decoder::set_blurs_near`]); and the one the last decode matched.
    blurs_near: Option<usize>,
    blur_index: usize,
    /// Energy and count of the last decode's usable centred samples.
    energy: f32,
    used: usize,
    /// The codebook's sequences and top symbol (for the smeared templates).
    symbols: Vec<Vec<u8>>,
    /// Per sequence, the running sums of its symbols over two cycles (the
    /// code's mean over a smear, [`occlusion`]). Shared by the clones.
    level_sums: Arc<Vec<Vec<f64>>>,
    top: f32,
    /// Smeared templates by smear length ([`smear::SMEAR_STEP_BITS`] steps),
    /// made when first needed. Shared by the clones, as `templates` is: a
    /// rig's wheels of one codebook make each length once, and hold it once.
    smeared: Arc<smear::SmearCache>,
}

/// Tempering of [`Decoder::log_likelihood`]: neighbouring samples share
/// pixels (bilinear interpolation, blur), so they are not independent and
/// the plain Gaussian likelihood would be overconfident by about this factor.
pub const LIKELIHOOD_TEMPER: f32 = 0.5;

/// A decoded window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded {
    /// Best shift, refined: fractional samples in `[0, p K)`.
    pub shift: f64,
    /// Confidence in `[0, 1]`: `(c1 - c2) / c1` with `c2` the best score more
    /// than one bit from the peak.
    pub confidence: f64,
    /// NCC decoders: the correlation of the samples with the template at
    /// the peak, over all strips (1 = a perfect match, about 0 for noise
    /// alone); NaN for the others.
    pub fit: f64,
}

/// A normalised Gaussian kernel of `sigma` samples, `2 r + 1` taps.
fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    if sigma <= 1e-6 {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as i64;
    let g: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f64 = g.iter().sum();
    g.iter().map(|v| (v / sum) as f32).collect()
}

/// `x` with `r` values wrapped on either side, into `padded`.
fn pad_cyclic(x: &[f32], r: usize, padded: &mut Vec<f32>) {
    let n = x.len();
    padded.clear();
    if r <= n {
        padded.extend_from_slice(&x[n - r..]);
        padded.extend_from_slice(x);
        padded.extend_from_slice(&x[..r]);
    } else {
        padded.extend((0..n + 2 * r).map(|i| x[(i + n - r % n) % n]));
    }
}

/// Convolution of a signal padded by `pad` ([`pad_cyclic`]) with a centred
/// odd kernel (radius at most `pad`) into `out`, `padded.len() - 2 pad`
/// values: a sum over the taps of whole shifted rows, which vectorises.
fn convolve_padded(padded: &[f32], pad: usize, kernel: &[f32], out: &mut Vec<f32>) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: this CPU has AVX (checked just above).
        return unsafe { convolve_padded_avx(padded, pad, kernel, out) };
    }
    convolve_padded_lanes(padded, pad, kernel, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn convolve_padded_avx(padded: &[f32], pad: usize, kernel: &[f32], out: &mut Vec<f32>) {
    convolve_padded_lanes(padded, pad, kernel, out);
}

#[inline(always)]
fn convolve_padded_lanes(padded: &[f32], pad: usize, kernel: &[f32], out: &mut Vec<f32>) {
    let n = padded.len() - 2 * pad;
    let start = pad - kernel.len() / 2;
    out.clear();
    out.resize(n, 0.0);
    for (t, &k) in kernel.iter().enumerate() {
        for (o, &v) in out.iter_mut().zip(&padded[start + t..start + t + n]) {
            *o += k * v;
        }
    }
}

/// Cyclic convolution of `x` with a centred odd kernel into `out`
/// (`padded` is scratch).
fn convolve_cyclic(x: &[f32], kernel: &[f32], padded: &mut Vec<f32>, out: &mut Vec<f32>) {
    let r = kernel.len() / 2;
    pad_cyclic(x, r, padded);
    convolve_padded(padded, r, kernel, out);
}

/// Adds to `energy[b]` the energy of the cyclic window of `len` values of
/// `x` that starts at `b`: the sum of squares about the window's mean with
/// `centred`, else about 0. Running sums in f64, so the cost does not grow
/// with the window.
fn add_window_energies(x: &[f32], len: usize, centred: bool, energy: &mut [f32]) {
    let n = x.len();
    let at = |i: usize| f64::from(x[i % n]);
    let (mut sum, mut squares) = (0.0f64, 0.0f64);
    for i in 0..len {
        sum += at(i);
        squares += at(i) * at(i);
    }
    for (b, e) in energy.iter_mut().enumerate().take(n) {
        let about = if centred { sum * sum / len as f64 } else { 0.0 };
        *e += (squares - about).max(0.0) as f32;
        let (gone, new) = (at(b), at(b + len));
        sum += new - gone;
        squares += new * new - gone * gone;
    }
}

impl Decoder {
    /// A decoder for `book` at `per_bit` samples a bit over the codebook's
    /// window, with the default options.
    pub fn new(book: &Codebook, per_bit: usize) -> Self {
        Self::with_options(book, per_bit, book.window(), DecodeOptions::default())
    }

    /// A decoder for windows of `bits` bits (at most `K`) decoded with `options`.
    pub fn with_options(book: &Codebook, per_bit: usize, bits: usize, options: DecodeOptions) -> Self {
        let per_bit = per_bit.max(1);
        let k = book.length();
        let bits = bits.clamp(1, k);
        let top = f32::from(book.alphabet_size() - 1);
        let templates: Vec<Vec<f32>> = book
            .sequences()
            .iter()
            .map(|s| (0..per_bit * (k + bits)).map(|t| f32::from(s.symbols()[(t / per_bit) % k]) / top - 0.5).collect())
            .collect();
        let (pk, len) = (per_bit * k, per_bit * bits);
        let candidates: &[f64] = if options.blur_aware { &BLUR_CANDIDATES } else { &BLUR_CANDIDATES[..1] };
        let blurs = candidates
            .iter()
            .map(|&sigma| {
                let kernel = gaussian_kernel(sigma * per_bit as f64);
                let (mut blurred, mut padded) = (Vec::new(), Vec::new());
                let mut energy = vec![0.0f32; pk];
                for t in &templates {
                    convolve_cyclic(&t[..pk], &kernel, &mut padded, &mut blurred);
                    add_window_energies(&blurred, len.min(pk), options.ncc, &mut energy);
                }
                let inv_norms = energy.iter().map(|&e| if e > 0.0 { e.sqrt().recip() } else { 0.0 }).collect();
                (kernel, inv_norms)
            })
            .collect();
        Decoder {
            per_bit,
            k,
            bits,
            options,
            templates: Arc::new(templates),
            blurs: Arc::new(blurs),
            scores: vec![0.0; pk],
            blurred: Vec::new(),
            norms: Default::default(),
            best: Vec::new(),
            padded: Vec::new(),
            centred: Vec::new(),
            usable: Vec::new(),
            blur_bits: 0.0,
            blurs_near: None,
            blur_index: 0,
            energy: 0.0,
            used: 0,
            symbols: book.sequences().iter().map(|s| s.symbols().to_vec()).collect(),
            level_sums: Arc::new(book.sequences().iter().map(|s| occlusion::prefix_sums(s.symbols())).collect()),
            top,
            smeared: Arc::default(),
        }
    }

    /// Whether this decoder and `other` share their templates and norms
    /// (one is a clone of the other): a rig's wheels of one codebook are
    /// built once and cloned.
    pub fn shares_tables_with(&self, other: &Decoder) -> bool {
        Arc::ptr_eq(&self.templates, &other.templates)
            && Arc::ptr_eq(&self.blurs, &other.blurs)
            && Arc::ptr_eq(&self.smeared, &other.smeared)
    }

    /// Samples per bit (`p`).
    pub fn samples_per_bit(&self) -> usize {
        self.per_bit
    }

    /// Samples per strip (`p` times the window's bits).
    pub fn samples_per_strip(&self) -> usize {
        self.per_bit * self.bits
    }

    /// The options.
    pub fn options(&self) -> &DecodeOptions {
        &self.options
    }

    /// The blur (sigma, bits) the last blur-aware decode matched; 0 otherwise.
    pub fn blur_bits(&self) -> f64 {
        self.blur_bits
    }

    /// The index in [`BLUR_CANDIDATES`] of the blur the last blur-aware
    /// decode matched (0 otherwise).
    pub fn blur_index(&self) -> usize {
        self.blur_index
    }

    /// The blur-aware decodes from now on try only the blurs next to
    /// candidate `index` ([`BLUR_CANDIDATES`]: it and one either side),
    /// or every one with `None`. A wheel's blur, its focus and distance,
    /// changes slowly: a followed wheel's decodes look near its last.
    pub fn set_blurs_near(&mut self, index: Option<usize>) {
        self.blurs_near = index.map(|i| i.min(self.blurs.len().saturating_sub(1)));
    }

    /// The blur candidates to try: `lo..=hi`.
    fn blur_range(&self) -> (usize, usize) {
        let last = self.blurs.len().saturating_sub(1);
        match self.blurs_near {
            Some(i) => (i.saturating_sub(1), (i + 1).min(last)),
            None => (0, last),
        }
    }

    /// Normalises `values` (grey levels, strip-major, `valid` marks usable
    /// ones) into `[0, 1]` and shifts by `-1/2` (with NCC, each strip's
    /// mean is taken off instead); masked samples become 0. `None` when
    /// there is no contrast.
    fn centre(&mut self, values: &[f32], valid: &[bool]) -> Option<()> {
        self.usable.clear();
        self.usable.extend(values.iter().zip(valid).filter(|(_, &ok)| ok).map(|(&v, _)| v));
        if self.usable.len() < 2 {
            return None;
        }
        let (lo, hi) = match self.options.normalise {
            Normalise::MinMax => self.usable.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v))),
            Normalise::Percentile => {
                // The two order statistics, without sorting everything.
                let at = |q: f64| ((self.usable.len() - 1) as f64 * q).round() as usize;
                let (i, j) = (at(LOW_PERCENTILE), at(HIGH_PERCENTILE));
                let (_, &mut lo, upper) = self.usable.select_nth_unstable_by(i, f32::total_cmp);
                let hi = if j > i { *upper.select_nth_unstable_by(j - i - 1, f32::total_cmp).1 } else { lo };
                (lo, hi)
            }
        };
        if hi - lo < MIN_CONTRAST {
            return None;
        }
        self.centred.clear();
        // Clamping guards plain correlation against outliers; NCC is linear
        // in the samples, and clamping there would clip the noise that
        // averages out.
        let clamp = !self.options.ncc;
        self.centred.extend(values.iter().zip(valid).map(|(&v, &ok)| {
            if ok {
                let u = (v - lo) / (hi - lo);
                (if clamp { u.clamp(0.0, 1.0) } else { u }) - 0.5
            } else {
                0.0
            }
        }));
        self.used = valid.iter().filter(|&&v| v).count();
        if self.options.ncc {
            let len = self.samples_per_strip();
            for (x, ok) in self.centred.chunks_mut(len).zip(valid.chunks(len)) {
                let used = ok.iter().filter(|&&v| v).count();
                if used == 0 {
                    continue;
                }
                let mean = x.iter().sum::<f32>() / used as f32;
                x.iter_mut().zip(ok).filter(|(_, &v)| v).for_each(|(v, _)| *v -= mean);
            }
        }
        self.energy = self.centred.iter().map(|v| v * v).sum();
        Some(())
    }

    /// The last decode's scores as a log-likelihood over the shifts (NCC
    /// only: its scores are projections on unit templates). With samples
    /// `x = a t + noise`, the best score estimates the gain `a`, the rest of
    /// the energy the noise variance `s2`, and `log p(x | b) = a score_b / s2`
    /// up to a constant, tempered by [`LIKELIHOOD_TEMPER`]. `None` without NCC.
    pub fn log_likelihood(&self, out: &mut Vec<f32>) -> Option<()> {
        if !self.options.ncc || self.used < 2 {
            return None;
        }
        let peak = self.scores.iter().copied().fold(f32::NEG_INFINITY, f32::max).max(0.0);
        let s2 = ((self.energy - peak * peak) / self.used as f32).max(1e-6);
        let scale = LIKELIHOOD_TEMPER * peak / s2;
        out.clear();
        out.extend(self.scores.iter().map(|s| scale * (s - peak)));
        Some(())
    }

    /// Decodes a window: `values` strip-major (`p bits` a strip), `valid` the mask.
    /// `None` when the samples carry no contrast, or when `values` and
    /// `valid` do not hold the decoder's window (`p bits` samples a strip).
    pub fn decode(&mut self, values: &[f32], valid: &[bool]) -> Option<Decoded> {
        let len = self.samples_per_strip();
        if values.len() != len * self.templates.len() || valid.len() != values.len() {
            return None;
        }
        self.centre(values, valid)?;
        let pk = self.per_bit * self.k;
        self.scores.iter_mut().for_each(|s| *s = 0.0);
        for (l, tpl) in self.templates.iter().enumerate() {
            correlate_add(&self.centred[l * len..(l + 1) * len], tpl, &mut self.scores);
        }
        // Each blur's scores are the plain scores convolved along the shifts;
        // over the blurred template's norm (NCC, or the blur-aware choice
        // between blurs) they compare across shifts and blurs alike.
        (self.blur_bits, self.blur_index) = (0.0, 0);
        if self.blurs.len() > 1 {
            let (lo, hi) = self.blur_range();
            let mut best = (f32::NEG_INFINITY, lo);
            let pad = self.blurs[lo..=hi].iter().map(|(kernel, _)| kernel.len() / 2).max().unwrap_or(0);
            pad_cyclic(&self.scores, pad, &mut self.padded);
            for (c, (kernel, inv_norms)) in self.blurs.iter().enumerate().take(hi + 1).skip(lo) {
                convolve_padded(&self.padded, pad, kernel, &mut self.blurred);
                self.blurred.iter_mut().zip(inv_norms).for_each(|(s, n)| *s *= n);
                let peak = self.blurred.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                if peak > best.0 {
                    best = (peak, c);
                    std::mem::swap(&mut self.best, &mut self.blurred);
                }
            }
            self.blur_bits = BLUR_CANDIDATES[best.1];
            self.blur_index = best.1;
            std::mem::swap(&mut self.scores, &mut self.best);
        } else if self.options.ncc {
            self.scores.iter_mut().zip(&self.blurs[0].1).for_each(|(s, n)| *s *= n);
        }
        let mut d = peak(&self.scores, self.per_bit, pk, self.options.refine);
        // The scores are sums over strips of (samples . template) / |template|:
        // over |samples| and the strips' root they are a correlation.
        d.fit = if self.options.ncc && self.energy > 0.0 {
            d.fit / (f64::from(self.energy) * self.templates.len() as f64).sqrt()
        } else {
            f64::NAN
        };
        Some(d)
    }

    /// Wheel angle (radians, `[0, 2 pi)`) of a decoded shift for a window
    /// starting at body angle `alpha_start`: `theta = 2 pi b / (p K) - alpha_start`.
    pub fn angle(&self, decoded: &Decoded, alpha_start: f64) -> f64 {
        (TAU * decoded.shift / (self.per_bit * self.k) as f64 - alpha_start).rem_euclid(TAU)
    }

    /// The scores of the last decode, one per shift.
    pub fn scores(&self) -> &[f32] {
        &self.scores
    }
}

/// `scores[b] += sum_j x[j] tpl[b + j]` for every shift `b`, as a sum over
/// `j` of whole rows of shifts: each row is `x[j]` times a contiguous run of
/// the template, which vectorises with no dependency between lanes (a dot
/// product per shift is bound by its one accumulator's latency). Four
/// samples a pass, so the scores are loaded and stored once per four
/// products; masked (zero) samples are skipped.
/// On x86-64 with AVX the same code is compiled for 8 lanes instead of 4
/// and chosen at run time; without FMA each lane does the same arithmetic
/// in the same order, so the scores are identical bit for bit.
fn correlate_add(x: &[f32], tpl: &[f32], scores: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: this CPU has AVX (checked just above).
        return unsafe { correlate_add_avx(x, tpl, scores) };
    }
    correlate_add_lanes(x, tpl, scores);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn correlate_add_avx(x: &[f32], tpl: &[f32], scores: &mut [f32]) {
    correlate_add_lanes(x, tpl, scores);
}

#[inline(always)]
fn correlate_add_lanes(x: &[f32], tpl: &[f32], scores: &mut [f32]) {
    let pk = scores.len();
    let mut j = 0;
    while j + 4 <= x.len() {
        let a = [x[j], x[j + 1], x[j + 2], x[j + 3]];
        if a != [0.0; 4] {
            let (t0, t1, t2, t3) = (&tpl[j..j + pk], &tpl[j + 1..j + 1 + pk], &tpl[j + 2..j + 2 + pk], &tpl[j + 3..j + 3 + pk]);
            for ((((s, &u0), &u1), &u2), &u3) in scores.iter_mut().zip(t0).zip(t1).zip(t2).zip(t3) {
                *s += a[0] * u0 + a[1] * u1 + a[2] * u2 + a[3] * u3;
            }
        }
        j += 4;
    }
    for (jj, &a) in x.iter().enumerate().skip(j) {
        if a != 0.0 {
            for (s, &u) in scores.iter_mut().zip(&tpl[jj..jj + pk]) {
                *s += a * u;
            }
        }
    }
}

/// The best shift (refined by a parabola through its neighbours when
/// `refine`) and the margin to the best shift more than one bit (`p`
/// samples) away, cyclically.
fn peak(scores: &[f32], per_bit: usize, pk: usize, refine: bool) -> Decoded {
    let (best, &c1) = scores.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
    let c2 = max_beyond(&scores[..pk], best, per_bit);
    let (l, r) = (scores[(best + pk - 1) % pk], scores[(best + 1) % pk]);
    let denom = l - 2.0 * c1 + r;
    let delta = if refine && denom < 0.0 { (0.5 * (l - r) / denom).clamp(-0.5, 0.5) } else { 0.0 };
    let confidence = if c1 > 0.0 && c2.is_finite() { f64::from((c1 - c2.max(0.0)) / c1).clamp(0.0, 1.0) } else { 0.0 };
    Decoded { shift: (best as f64 + f64::from(delta)).rem_euclid(pk as f64), confidence, fit: f64::from(c1) }
}

/// The largest of the cyclic `values` more than `reach` places from index
/// `best` (minus infinity when none is): the run that starts `reach + 1`
/// past it and ends `reach + 1` before it, read as one or two slices.
pub(crate) fn max_beyond(values: &[f32], best: usize, reach: usize) -> f32 {
    let n = values.len();
    let (lo, hi) = (best + reach + 1, (best + n).saturating_sub(reach));
    let far: [&[f32]; 2] = match (lo < hi, hi <= n, lo >= n) {
        (false, _, _) => [&[], &[]],
        (true, true, _) => [&values[lo..hi], &[]],
        (true, false, true) => [&values[lo - n..hi - n], &[]],
        (true, false, false) => [&values[lo..], &values[..hi - n]],
    };
    far.iter().flat_map(|s| s.iter()).copied().fold(f32::NEG_INFINITY, f32::max)
}

/// The paper's summed cross-correlation written plainly (f64, index modulo
/// `p K`): the reference that [`Decoder::decode`]'s scores must equal.
pub fn correlate_reference(book: &Codebook, per_bit: usize, centred: &[f64]) -> Vec<f64> {
    let (k, n) = (book.length(), book.window());
    let len = per_bit * n;
    let top = f64::from(book.alphabet_size() - 1);
    (0..per_bit * k)
        .map(|b| {
            book.sequences()
                .iter()
                .enumerate()
                .map(|(l, s)| {
                    (0..len).map(|j| centred[l * len + j] * (f64::from(s.symbols()[((b + j) / per_bit) % k]) / top - 0.5)).sum::<f64>()
                })
                .sum()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn book() -> Codebook {
        Codebook::load(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/codebooks/2x10-2.json")).unwrap()
    }

    /// Ideal samples of a window starting at code coordinate `s0`.
    fn ideal(book: &Codebook, p: usize, s0: f64) -> Vec<f32> {
        let n = book.window();
        let k = book.length() as f64;
        book.sequences()
            .iter()
            .flat_map(|s| {
                (0..p * n).map(move |j| {
                    let c = (s0 + (j as f64 + 0.5) / p as f64).rem_euclid(k);
                    if s.symbols()[c as usize] == 1 {
                        220.0
                    } else {
                        30.0
                    }
                })
            })
            .collect()
    }

    proptest! {
        #[test]
        fn running_window_energies_are_the_direct_sums(x in prop::collection::vec(-0.5f32..0.5, 1..300), len in 1usize..300, centred: bool) {
            let len = len.min(x.len());
            let mut energy = vec![0.0f32; x.len()];
            add_window_energies(&x, len, centred, &mut energy);
            for (b, &e) in energy.iter().enumerate() {
                let w: Vec<f64> = (b..b + len).map(|i| f64::from(x[i % x.len()])).collect();
                let mean = if centred { w.iter().sum::<f64>() / len as f64 } else { 0.0 };
                let direct = w.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>();
                prop_assert!((f64::from(e) - direct).abs() <= 1e-5 * (1.0 + direct), "window {b}: {e} against {direct}");
            }
        }
    }

    #[test]
    fn ideal_windows_decode_to_their_shift() {
        let b = book();
        let mut d = Decoder::new(&b, 5);
        for s0 in [0.0, 3.2, 57.0, 169.6] {
            let x = ideal(&b, 5, s0);
            let valid = vec![true; x.len()];
            let r = d.decode(&x, &valid).unwrap();
            let want = s0 * 5.0;
            let err = (r.shift - want + 425.0).rem_euclid(850.0) - 425.0;
            assert!(err.abs() <= 0.6, "s0 {s0}: shift {} want {want}", r.shift);
            assert!(r.confidence > 0.3, "{}", r.confidence);
        }
        let flat = vec![100.0; 100];
        assert!(d.decode(&flat, &[true; 100]).is_none());
    }

    /// Ideal samples blurred along the strip by a Gaussian of `sigma` bits, with a gain and offset.
    fn blurred(book: &Codebook, p: usize, bits: usize, s0: f64, sigma: f64) -> Vec<f32> {
        let k = book.length() as f64;
        book.sequences()
            .iter()
            .flat_map(|s| {
                (0..p * bits).map(move |j| {
                    let c = s0 + (j as f64 + 0.5) / p as f64;
                    // Integrate the square wave against the Gaussian numerically.
                    let taps = 41;
                    let (mut acc, mut wsum) = (0.0, 0.0);
                    for t in 0..taps {
                        let u = (t as f64 / (taps - 1) as f64 - 0.5) * 6.0 * sigma.max(1e-3);
                        let w = (-(u * u) / (2.0 * sigma.max(1e-3).powi(2))).exp();
                        let bit = s.symbols()[(c + u).rem_euclid(k) as usize];
                        acc += w * f64::from(bit);
                        wsum += w;
                    }
                    (60.0 + 40.0 * acc / wsum) as f32
                })
            })
            .collect()
    }

    #[test]
    fn every_option_decodes_clean_windows_and_blur_aware_finds_the_blur() {
        let b = book();
        for options in [
            DecodeOptions::PAPER,
            DecodeOptions::default(),
            DecodeOptions { ncc: true, ..DecodeOptions::default() },
            DecodeOptions { ncc: true, blur_aware: true, ..DecodeOptions::default() },
        ] {
            for bits in [10, 40] {
                let mut d = Decoder::with_options(&b, 3, bits, options);
                for s0 in [0.0, 41.3, 168.0] {
                    let x = blurred(&b, 3, bits, s0, 0.5);
                    let r = d.decode(&x, &vec![true; x.len()]).unwrap();
                    let err = (r.shift - s0 * 3.0 + 255.0).rem_euclid(510.0) - 255.0;
                    let tolerance = if options.refine { 0.5 } else { 1.0 };
                    assert!(err.abs() <= tolerance, "{options:?} bits {bits} s0 {s0}: shift {}", r.shift);
                    if options.blur_aware {
                        assert!((d.blur_bits() - 0.5).abs() <= 0.16, "blur {} for 0.5", d.blur_bits());
                    }
                }
            }
        }
    }

    #[test]
    fn a_decode_near_the_last_blur_tries_only_its_neighbours_and_agrees_when_the_blur_is_among_them() {
        let b = book();
        let options = DecodeOptions { ncc: true, blur_aware: true, ..DecodeOptions::default() };
        let mut d = Decoder::with_options(&b, 3, 40, options);
        let x = blurred(&b, 3, 40, 41.3, 0.5);
        let valid = vec![true; x.len()];
        let full = d.decode(&x, &valid).unwrap();
        let (index, scores) = (d.blur_index(), d.scores().to_vec());
        assert_eq!(BLUR_CANDIDATES[index], 0.5);
        // Around the blur found, and around each neighbour: the same decode, bit for bit.
        for near in [index - 1, index, index + 1] {
            d.set_blurs_near(Some(near));
            assert_eq!(d.decode(&x, &valid), Some(full), "near {near}");
            assert_eq!(d.blur_index(), index);
            assert!(d.scores().iter().zip(&scores).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
        // Around a blur two away: the best of its neighbours, still the right shift.
        for (near, tried) in [(0, 0..=1), (5, 4..=5)] {
            d.set_blurs_near(Some(near));
            let r = d.decode(&x, &valid).unwrap();
            assert!(tried.contains(&d.blur_index()), "near {near}: blur {}", d.blur_index());
            assert!((r.shift - 41.3 * 3.0).abs() <= 0.5, "near {near}: shift {}", r.shift);
        }
        d.set_blurs_near(None);
        assert_eq!(d.decode(&x, &valid), Some(full));
    }

    #[test]
    fn ncc_ignores_an_offset_that_biases_plain_correlation() {
        // Samples whose black level is lifted: plain correlation then favours
        // templates with more ones; NCC does not care.
        let b = book();
        let mut d = Decoder::with_options(&b, 3, 10, DecodeOptions { ncc: true, ..DecodeOptions::default() });
        let mut x = blurred(&b, 3, 10, 77.0, 0.0);
        x.iter_mut().for_each(|v| *v = *v * 0.3 + 150.0);
        let r = d.decode(&x, &vec![true; x.len()]).unwrap();
        assert!((r.shift - 231.0).abs() <= 0.5, "{}", r.shift);
    }

    #[test]
    fn the_dispatched_kernels_equal_the_portable_ones_bit_for_bit() {
        // On a CPU with AVX the dispatch takes the 8-lane build: the scores
        // and blurs must not change by a bit (readings stay reproducible
        // across machines).
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let (pk, len) = (510, 123);
        let tpl: Vec<f32> = (0..pk + len).map(|_| next()).collect();
        let mut x: Vec<f32> = (0..len).map(|_| next()).collect();
        x[7] = 0.0;
        let (mut fast, mut plain) = (vec![0.0f32; pk], vec![0.0f32; pk]);
        correlate_add(&x, &tpl, &mut fast);
        correlate_add_lanes(&x, &tpl, &mut plain);
        assert!(fast.iter().zip(&plain).all(|(a, b)| a.to_bits() == b.to_bits()));
        let kernel = gaussian_kernel(2.7);
        let mut padded = Vec::new();
        pad_cyclic(&fast, kernel.len() / 2, &mut padded);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        convolve_padded(&padded, kernel.len() / 2, &kernel, &mut a);
        convolve_padded_lanes(&padded, kernel.len() / 2, &kernel, &mut b);
        assert_eq!(a.len(), pk);
        assert!(a.iter().zip(&b).all(|(u, v)| u.to_bits() == v.to_bits()));
    }

    proptest! {
        /// The margin is taken over exactly the shifts more than one bit
        /// from the peak, cyclically, wherever the peak is.
        #[test]
        fn the_margin_skips_one_bit_either_side_of_the_peak(scores in prop::collection::vec(0.01f32..1.0, 30), per_bit in 1usize..5) {
            let pk = scores.len();
            let got = peak(&scores, per_bit, pk, false);
            let best = (0..pk).max_by(|&a, &b| scores[a].total_cmp(&scores[b])).unwrap();
            let c2 = (0..pk).filter(|&b| { let d = (b + pk - best) % pk; d.min(pk - d) > per_bit }).map(|b| scores[b]).fold(f32::NEG_INFINITY, f32::max);
            let want = f64::from((scores[best] - c2.max(0.0)) / scores[best]).clamp(0.0, 1.0);
            prop_assert!((got.confidence - want).abs() < 1e-12, "{} vs {}", got.confidence, want);
        }

        /// The fast correlation equals the plain one on any centred input.
        #[test]
        fn fast_scores_equal_the_reference(values in prop::collection::vec(0.0f32..255.0, 100), mask in prop::collection::vec(prop::bool::weighted(0.9), 100)) {
            let b = book();
            let mut d = Decoder::new(&b, 5);
            if d.decode(&values, &mask).is_some() {
                let centred: Vec<f64> = d.centred.iter().map(|&v| f64::from(v)).collect();
                let reference = correlate_reference(&b, 5, &centred);
                for (fast, slow) in d.scores().iter().zip(&reference) {
                    prop_assert!((f64::from(*fast) - slow).abs() < 1e-3, "{} vs {}", fast, slow);
                }
            }
        }
    }
}
