//! Decoding by correlation (the paper, Section 5): the window's samples,
//! normalised and shifted by `h = -1/2`, are correlated with all `p K`
//! shifts of each strip's sequence (every bit repeated `p` times, also
//! shifted by `-1/2`), summed over the strips; the best shift `b` gives the
//! angle. Beyond the paper: a parabolic sub-sample refinement of the peak, a
//! confidence from the margin to the best peak more than one bit away, and
//! masked samples (they add nothing to any shift).
//!
//! The templates are stored twice over (`p K + p n` values a strip) so that
//! each shift is one contiguous dot product; [`correlate_reference`] is the
//! plain version the tests hold it to.

use crate::codebook::Codebook;
use std::f64::consts::TAU;

/// Confidence below which a decoded wheel is reported `low_confidence`.
pub const LOW_CONFIDENCE: f64 = 0.2;
/// Percentiles of the samples taken as black and white when normalising:
/// robust to a few outliers, and to dim or low-contrast frames.
const LOW_PERCENTILE: f64 = 0.05;
const HIGH_PERCENTILE: f64 = 0.95;
/// Least spread (grey levels) between those percentiles: below it there is no code to read.
pub const MIN_CONTRAST: f32 = 6.0;

/// The decoder of one codebook at `p` samples a bit: templates built once.
#[derive(Clone, Debug)]
pub struct Decoder {
    per_bit: usize,
    k: usize,
    window: usize,
    /// Per strip: the upsampled sequence minus 1/2, `p K + p n` long.
    templates: Vec<Vec<f32>>,
    scores: Vec<f32>,
    centred: Vec<f32>,
    sorted: Vec<f32>,
}

/// A decoded window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded {
    /// Best shift, refined: fractional samples in `[0, p K)`.
    pub shift: f64,
    /// Confidence in `[0, 1]`: `(c1 - c2) / c1` with `c2` the best score more
    /// than one bit from the peak.
    pub confidence: f64,
}

impl Decoder {
    /// A decoder for `book` at `per_bit` samples a bit.
    pub fn new(book: &Codebook, per_bit: usize) -> Self {
        let per_bit = per_bit.max(1);
        let (k, n) = (book.length(), book.window());
        let top = f32::from(book.alphabet_size() - 1);
        let templates = book
            .sequences()
            .iter()
            .map(|s| (0..per_bit * (k + n)).map(|t| f32::from(s.symbols()[(t / per_bit) % k]) / top - 0.5).collect())
            .collect();
        Decoder { per_bit, k, window: n, templates, scores: vec![0.0; per_bit * k], centred: Vec::new(), sorted: Vec::new() }
    }

    /// Samples per strip (`p n`).
    pub fn samples_per_strip(&self) -> usize {
        self.per_bit * self.window
    }

    /// Normalises `values` (grey levels, strip-major, `valid` marks usable
    /// ones) into `[0, 1]` by the 5th and 95th percentiles and shifts by
    /// `-1/2`; masked samples become 0. `None` when there is no contrast.
    fn centre(&mut self, values: &[f32], valid: &[bool]) -> Option<()> {
        self.sorted.clear();
        self.sorted.extend(values.iter().zip(valid).filter(|(_, &ok)| ok).map(|(&v, _)| v));
        if self.sorted.len() < 2 {
            return None;
        }
        self.sorted.sort_by(f32::total_cmp);
        let at = |q: f64| self.sorted[((self.sorted.len() - 1) as f64 * q).round() as usize];
        let (lo, hi) = (at(LOW_PERCENTILE), at(HIGH_PERCENTILE));
        if hi - lo < MIN_CONTRAST {
            return None;
        }
        self.centred.clear();
        self.centred.extend(values.iter().zip(valid).map(|(&v, &ok)| if ok { ((v - lo) / (hi - lo)).clamp(0.0, 1.0) - 0.5 } else { 0.0 }));
        Some(())
    }

    /// Decodes a window: `values` strip-major (`p n` a strip), `valid` the mask.
    /// `None` when the samples carry no contrast.
    pub fn decode(&mut self, values: &[f32], valid: &[bool]) -> Option<Decoded> {
        let len = self.samples_per_strip();
        debug_assert_eq!(values.len(), len * self.templates.len());
        self.centre(values, valid)?;
        let pk = self.per_bit * self.k;
        self.scores.iter_mut().for_each(|s| *s = 0.0);
        for (l, tpl) in self.templates.iter().enumerate() {
            let x = &self.centred[l * len..(l + 1) * len];
            for (b, score) in self.scores.iter_mut().enumerate() {
                *score += dot(x, &tpl[b..b + len]);
            }
        }
        Some(peak(&self.scores, self.per_bit, pk))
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

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    // Four accumulators so the compiler can vectorise the sum.
    let mut acc = [0.0f32; 4];
    let chunks = a.len() / 4;
    for i in 0..chunks {
        for k in 0..4 {
            acc[k] += a[4 * i + k] * b[4 * i + k];
        }
    }
    let mut s = acc[0] + acc[1] + acc[2] + acc[3];
    for i in chunks * 4..a.len() {
        s += a[i] * b[i];
    }
    s
}

/// The best shift (parabola through its neighbours) and the margin to the
/// best shift more than one bit (`p` samples) away, cyclically.
fn peak(scores: &[f32], per_bit: usize, pk: usize) -> Decoded {
    let (best, &c1) = scores.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
    let far = |b: usize| {
        let d = (b + pk - best) % pk;
        d.min(pk - d) > per_bit
    };
    let c2 = scores.iter().enumerate().filter(|&(b, _)| far(b)).map(|(_, &s)| s).fold(f32::NEG_INFINITY, f32::max);
    let (l, r) = (scores[(best + pk - 1) % pk], scores[(best + 1) % pk]);
    let denom = l - 2.0 * c1 + r;
    let delta = if denom < 0.0 { (0.5 * (l - r) / denom).clamp(-0.5, 0.5) } else { 0.0 };
    let confidence = if c1 > 0.0 && c2.is_finite() { f64::from((c1 - c2.max(0.0)) / c1).clamp(0.0, 1.0) } else { 0.0 };
    Decoded { shift: (best as f64 + f64::from(delta)).rem_euclid(pk as f64), confidence }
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
                .map(|(l, s)| (0..len).map(|j| centred[l * len + j] * (f64::from(s.symbols()[((b + j) / per_bit) % k]) / top - 0.5)).sum::<f64>())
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
            .flat_map(|s| (0..p * n).map(move |j| {
                let c = (s0 + (j as f64 + 0.5) / p as f64).rem_euclid(k);
                if s.symbols()[c as usize] == 1 { 220.0 } else { 30.0 }
            }))
            .collect()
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

    proptest! {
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
