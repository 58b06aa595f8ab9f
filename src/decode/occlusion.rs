//! Reading past an occluder (issue 36): a cable, a gripper or a hand over
//! part of the tread gives samples that belong to no shift of the code, and
//! the correlation, a sum over every sample, is pulled by them. These are
//! outliers to the code, and the code itself says which they are.
//!
//! Given a hypothesis (a shift), each sample has an expected level: the
//! code's mean over the sample's smear (its symbol when unsmeared). The
//! level is known where it changes little within blur and a fraction of a
//! bit of shift error either way. Each strip's black and contrast come from
//! a resistant line through those samples (the medians of the darkest and
//! of the brightest third: for unsmeared samples, of the black and of the
//! white ones), which anything covering less than half of either leaves
//! alone. A sample off its expected level by more than [`CONTRADICTION`] of
//! the contrast contradicts the hypothesis. An occluder makes such
//! contradictions in a run (it hides a stretch of the tread), noise makes
//! them one at a time; runs of at least a bit's worth are masked, a bit
//! either side with them, and the window is decoded again from the rest.
//!
//! A wrong hypothesis contradicts about half of its known samples, all
//! along the window; the right one only under the occluder. The reader
//! (`pipeline::wheel`) checks the decoded peak and, in a video, the temporal
//! filter's expectation, and masks the runs of the one that contradicts
//! less.

use super::Decoder;

/// Room kept from a bit edge beyond blur and smear for a sample's level to
/// count as known (bits): a sample's own reach in the image (about a pixel,
/// half a bit) and a fraction of a sample of shift error.
const EDGE_MARGIN_BITS: f64 = 0.4;
/// Gaussian blur widths (sigmas) counted either side of a sample.
const BLUR_SIGMAS: f64 = 2.0;
/// Contradictions joined into one run when at most this many bits apart.
const RUN_GAP_BITS: usize = 3;
/// Least samples of known level a strip needs for its levels.
const MIN_KNOWN: usize = 10;
/// Least difference between the dark and the bright known levels (0 black
/// .. 1 white) for a strip's black and contrast to be fitted: a smear that
/// leaves every sample grey says too little.
const MIN_LEVEL_SPREAD: f32 = 0.15;
/// Largest change of a sample's expected level (0 black .. 1 white) within
/// the margin either side for the level to count as known: a smeared
/// sample's level varies smoothly, an unsmeared one's not at all.
const LEVEL_TOLERANCE: f64 = 0.15;
/// A sample contradicts the hypothesis past this fraction of the strip's
/// contrast from its expected level: a black occluder over a white bit is a
/// whole contrast off, over a smeared grey one half of it.
pub const CONTRADICTION: f32 = 0.4;

/// What a hypothesis leaves of the window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Occlusion {
    /// The hypothesis: a shift, samples.
    pub shift: f64,
    /// Samples of known level that contradict it.
    pub contradictions: usize,
    /// Samples of known level.
    pub known: usize,
    /// Samples masked as covered (runs of contradictions, a bit either side).
    pub masked: usize,
    /// Contradictions outside the covered runs.
    pub stray: usize,
    /// Samples of known level outside the covered runs.
    pub known_uncovered: usize,
}

impl Occlusion {
    /// The fraction of known samples that contradict the hypothesis.
    pub fn contradicted(&self) -> f64 {
        self.contradictions as f64 / self.known.max(1) as f64
    }

    /// The same outside the covered runs.
    pub fn stray_fraction(&self) -> f64 {
        self.stray as f64 / self.known_uncovered.max(1) as f64
    }
}

impl Decoder {
    /// Checks the samples (`values`, `valid` as for [`Decoder::decode`])
    /// against the code at `shift`, with sample `j` of each strip smeared
    /// over `smear_bits[j]` bits (none when `None`), and marks in `covered`
    /// (one a sample) the runs of contradictions, grown by a bit either
    /// side. `None` when `values` is not a window of this decoder.
    pub fn occlusion(
        &self,
        values: &[f32],
        valid: &[bool],
        shift: f64,
        smear_bits: Option<&[f32]>,
        covered: &mut Vec<bool>,
    ) -> Option<Occlusion> {
        let (p, len) = (self.per_bit, self.samples_per_strip());
        if values.len() != len * self.symbols.len() || valid.len() != values.len() || smear_bits.is_some_and(|s| s.len() != len) {
            return None;
        }
        covered.clear();
        covered.resize(values.len(), false);
        let mut out = Occlusion { shift, contradictions: 0, known: 0, masked: 0, stray: 0, known_uncovered: 0 };
        let blur = BLUR_SIGMAS * self.blur_bits;
        let mut levels: Vec<Option<f32>> = Vec::with_capacity(len);
        let (mut wrong, mut known): (Vec<usize>, Vec<usize>) = (Vec::new(), Vec::new());
        let (mut scratch, mut points) = (Vec::new(), Vec::<(f32, f32)>::new());
        for (l, (symbols, prefix)) in self.symbols.iter().zip(self.level_sums.iter()).enumerate() {
            let (x, ok) = (&values[l * len..(l + 1) * len], &valid[l * len..(l + 1) * len]);
            levels.clear();
            // Only a usable sample's level is read.
            levels.extend((0..len).map(|j| {
                if !ok[j] {
                    return None;
                }
                let smear = smear_bits.map_or(0.0, |s| f64::from(s[j].abs()));
                let centre = (shift + j as f64 + 0.5) / p as f64;
                let margin = blur + EDGE_MARGIN_BITS;
                let at = |c: f64| level(symbols, prefix, c, smear);
                let e = at(centre);
                // (A sample's two margins are NaN together or not at all, so
                // `&&` gives the answer `max` of the two would.)
                let steady = (at(centre - margin) - e).abs() <= LEVEL_TOLERANCE && (at(centre + margin) - e).abs() <= LEVEL_TOLERANCE;
                steady.then(|| (e / f64::from(self.top)) as f32)
            }));
            // The strip's black and its contrast: a resistant line through
            // the samples of known level.
            points.clear();
            points.extend(x.iter().zip(ok).zip(&levels).filter_map(|((&v, &o), lv)| lv.filter(|_| o).map(|e| (e, v))));
            let Some((black, contrast)) = resistant_line(&points, &mut scratch) else { continue };
            if contrast < super::MIN_CONTRAST {
                // Its white is not brighter than its black: the hypothesis
                // explains none of the strip.
                let n = points.len();
                out.known += n;
                out.contradictions += n;
                out.stray += n;
                out.known_uncovered += n;
                continue;
            }
            let (white, black) = (black + contrast, black);
            wrong.clear();
            known.clear();
            for (j, ((&s, &v), lv)) in x.iter().zip(ok).zip(&levels).enumerate() {
                let Some(level) = lv.filter(|_| v) else { continue };
                out.known += 1;
                known.push(j);
                let expected = black + (white - black) * level;
                if (s - expected).abs() > CONTRADICTION * (white - black) {
                    wrong.push(j);
                }
            }
            out.contradictions += wrong.len();
            out.known_uncovered += known.len();
            // Runs of contradictions, a run counted from a bit's worth.
            let mut start = 0;
            while start < wrong.len() {
                let mut end = start;
                while end + 1 < wrong.len() && wrong[end + 1] - wrong[end] <= RUN_GAP_BITS * p {
                    end += 1;
                }
                if end + 1 - start >= p {
                    let (a, b) = (wrong[start].saturating_sub(p), (wrong[end] + p).min(len - 1));
                    for c in &mut covered[l * len + a..=l * len + b] {
                        *c = true;
                    }
                }
                start = end + 1;
            }
            let strip = &covered[l * len..(l + 1) * len];
            out.known_uncovered -= known.iter().filter(|&&j| strip[j]).count();
            out.stray += wrong.iter().filter(|&&j| !strip[j]).count();
        }
        out.masked = covered.iter().zip(valid).filter(|(&c, &v)| c && v).count();
        Some(out)
    }
}

/// `prefix[i]`: the sum of the first `i` symbols, over two cycles.
pub(super) fn prefix_sums(symbols: &[u8]) -> Vec<f64> {
    let mut prefix = Vec::with_capacity(2 * symbols.len() + 1);
    prefix.push(0.0);
    for i in 0..2 * symbols.len() {
        prefix.push(prefix[i] + f64::from(symbols[i % symbols.len()]));
    }
    prefix
}

/// The code's mean symbol over `[c - smear / 2, c + smear / 2]` (code
/// coordinates, cyclically), the symbol at `c` without a smear.
#[inline(always)]
fn level(symbols: &[u8], prefix: &[f64], c: f64, smear: f64) -> f64 {
    let k = symbols.len() as f64;
    let c = cyclic(c, k);
    if smear < 1e-6 {
        return f64::from(symbols[(c as usize).min(symbols.len() - 1)]);
    }
    let smear = smear.min(k);
    // The running sum up to x in [0, 2k): whole symbols, then a part of one
    // (x is not negative, so truncation is its floor).
    let n = symbols.len();
    let upto = |x: f64| {
        let i = (x as usize).min(2 * n - 1);
        // i % n, for i under 2 n, without the division.
        prefix[i] + (x - i as f64) * f64::from(symbols[if i >= n { i - n } else { i }])
    };
    let a = cyclic(c - smear / 2.0, k);
    (upto(a + smear) - upto(a)) / smear
}

/// `x.rem_euclid(k)` without its division where `x` is within a turn of
/// `[0, k)`, as it is here: the same value, bit for bit (`x - k` is exact
/// for `x` in `[k, 2k)`, and `rem_euclid` adds `k` to a negative remainder
/// as this does).
fn cyclic(x: f64, k: f64) -> f64 {
    if (0.0..k).contains(&x) {
        x
    } else if x >= k && x < 2.0 * k {
        x - k
    } else if x < 0.0 && x > -k {
        x + k
    } else {
        x.rem_euclid(k)
    }
}

/// A line `v = black + contrast e` through `(e, v)` points, resistant to
/// a covered stretch: through the medians, `e` and `v` alike, of the
/// darkest third of the levels and of the brightest third (all the points
/// at the thirds' levels). For unsmeared samples, whose levels are 0 and 1,
/// that is the medians of the black and of the white samples. `None` with
/// fewer than [`MIN_KNOWN`] points or thirds whose levels barely differ.
fn resistant_line(points: &[(f32, f32)], scratch: &mut Vec<f32>) -> Option<(f32, f32)> {
    if points.len() < MIN_KNOWN {
        return None;
    }
    scratch.clear();
    scratch.extend(points.iter().map(|p| p.0));
    scratch.sort_unstable_by(f32::total_cmp);
    let (low, high) = (scratch[(scratch.len() - 1) / 3], scratch[scratch.len() - 1 - (scratch.len() - 1) / 3]);
    let mut median_of = |keep: &dyn Fn(f32) -> bool, pick: &dyn Fn((f32, f32)) -> f32| {
        scratch.clear();
        scratch.extend(points.iter().filter(|p| keep(p.0)).map(|&p| pick(p)));
        let mid = scratch.len() / 2;
        *scratch.select_nth_unstable_by(mid, f32::total_cmp).1
    };
    let (dark, bright) = (|e: f32| e <= low, |e: f32| e >= high);
    let (e0, v0) = (median_of(&dark, &|p| p.0), median_of(&dark, &|p| p.1));
    let (e1, v1) = (median_of(&bright, &|p| p.0), median_of(&bright, &|p| p.1));
    if e1 - e0 < MIN_LEVEL_SPREAD {
        return None;
    }
    let contrast = (v1 - v0) / (e1 - e0);
    Some((v0 - contrast * e0, contrast))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codebook::Codebook;
    use crate::decode::DecodeOptions;

    fn book() -> Codebook {
        Codebook::load(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/codebooks/2x10-2.json")).unwrap()
    }

    /// A window of `bits` bits at `p` samples a bit starting at code
    /// coordinate `s0`, black 40 and white 200, with samples `hide` of
    /// every strip at grey `occluder`.
    fn window(book: &Codebook, p: usize, bits: usize, s0: usize, hide: std::ops::Range<usize>, occluder: f32) -> Vec<f32> {
        book.sequences()
            .iter()
            .flat_map(|s| {
                let hide = hide.clone();
                (0..p * bits).map(move |j| {
                    if hide.contains(&j) {
                        occluder
                    } else if s.symbols()[(s0 + j / p) % book.length()] == 1 {
                        200.0
                    } else {
                        40.0
                    }
                })
            })
            .collect()
    }

    #[test]
    fn the_cyclic_coordinate_is_rem_euclids_bit_for_bit() {
        let k = 341.0;
        let mut state = 99u64;
        for i in 0..200_000 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            // Within a turn either side, exact turns and their neighbours, and far.
            let x = match i % 4 {
                0 => (u * 3.0 - 1.0) * k,
                1 => ((i / 4) % 7) as f64 * k - 2.0 * k,
                2 => ((i / 4) % 7) as f64 * k - 2.0 * k + (u - 0.5) * 1e-9,
                _ => (u - 0.5) * 1e6,
            };
            assert_eq!(cyclic(x, k).to_bits(), x.rem_euclid(k).to_bits(), "{x}");
        }
        assert!(cyclic(f64::NAN, k).is_nan());
    }

    #[test]
    fn the_right_shift_contradicts_only_under_the_occluder() {
        let b = book();
        let (p, bits) = (3, 40);
        let options = DecodeOptions { ncc: true, ..DecodeOptions::default() };
        let mut d = Decoder::with_options(&b, p, bits, options);
        // A dark cable over bits 20..27 of the window.
        let x = window(&b, p, bits, 61, 60..81, 30.0);
        let valid = vec![true; x.len()];
        d.decode(&x, &valid).unwrap();
        let mut covered = Vec::new();
        let right = d.occlusion(&x, &valid, 61.0 * p as f64, None, &mut covered).unwrap();
        assert!(right.contradictions > 0, "{right:?}");
        // Everything masked lies under the cable or a bit beside it, and
        // most of what it hides is masked.
        let len = p * bits;
        for (i, _) in covered.iter().enumerate().filter(|(_, &c)| c) {
            assert!((60 - p..81 + p).contains(&(i % len)), "sample {} masked: {right:?}", i % len);
        }
        let hidden = covered.iter().enumerate().filter(|&(i, &c)| c && (60..81).contains(&(i % len))).count();
        assert!(hidden >= 2 * 21 * 3 / 4, "{hidden} of 42 hidden samples masked");
        // Read from the rest, the window matches its code better.
        let fit = d.decode(&x, &valid).unwrap().fit;
        let kept: Vec<bool> = covered.iter().map(|&c| !c).collect();
        let masked = d.decode(&x, &kept).unwrap();
        assert!((masked.shift - 61.0 * p as f64).abs() < 0.5 && masked.fit > fit + 0.05, "{masked:?} against fit {fit}");
        // A wrong shift contradicts many times more.
        let mut other = Vec::new();
        let wrong = d.occlusion(&x, &valid, 100.0 * p as f64, None, &mut other).unwrap();
        assert!(wrong.contradictions > 3 * right.contradictions, "{wrong:?} against {right:?}");
    }

    #[test]
    fn a_smeared_window_is_judged_by_its_smeared_levels() {
        // Every sample averages 4 bits of code (a turning wheel); a dark
        // occluder over samples 45..75 is found, and nothing else.
        let b = book();
        let (p, bits, s0, smear) = (3usize, 40usize, 20usize, 4.0f64);
        let d = Decoder::with_options(&b, p, bits, DecodeOptions { ncc: true, ..DecodeOptions::default() });
        let x: Vec<f32> = b
            .sequences()
            .iter()
            .flat_map(|s| {
                let prefix = prefix_sums(s.symbols());
                (0..p * bits).map(move |j| {
                    if (45..75).contains(&j) {
                        30.0
                    } else {
                        let c = s0 as f64 + (j as f64 + 0.5) / p as f64;
                        (40.0 + 160.0 * level(s.symbols(), &prefix, c, smear)) as f32
                    }
                })
            })
            .collect();
        let valid = vec![true; x.len()];
        let smears = vec![smear as f32; p * bits];
        let mut covered = Vec::new();
        let o = d.occlusion(&x, &valid, (s0 * p) as f64, Some(&smears), &mut covered).unwrap();
        assert!(o.known > x.len() / 3 && o.stray == 0 && o.masked > 0, "{o:?}");
        for (i, _) in covered.iter().enumerate().filter(|(_, &c)| c) {
            assert!((45 - p..75 + p).contains(&(i % (p * bits))), "sample {} masked: {o:?}", i % (p * bits));
        }
        // Read as unsmeared, the same samples match no level model.
        let plain = d.occlusion(&x, &valid, (s0 * p) as f64, None, &mut covered).unwrap();
        assert!(plain.contradicted() > o.contradicted(), "{plain:?} against {o:?}");
    }

    #[test]
    fn a_clean_window_has_no_contradiction_and_noise_makes_no_run() {
        let b = book();
        let (p, bits) = (3, 40);
        let mut d = Decoder::with_options(&b, p, bits, DecodeOptions { ncc: true, ..DecodeOptions::default() });
        let mut x = window(&b, p, bits, 5, 0..0, 0.0);
        let valid = vec![true; x.len()];
        d.decode(&x, &valid).unwrap();
        let mut covered = Vec::new();
        let clean = d.occlusion(&x, &valid, 15.0, None, &mut covered).unwrap();
        assert_eq!((clean.contradictions, clean.masked), (0, 0), "{clean:?}");
        assert!(clean.known > x.len() / 2, "{clean:?}");
        // Single wild samples far apart are noise, not an occluder.
        for i in (10..x.len()).step_by(40) {
            x[i] = 240.0 - x[i];
        }
        let noisy = d.occlusion(&x, &valid, 15.0, None, &mut covered).unwrap();
        assert!(noisy.contradictions > 0);
        assert_eq!(noisy.masked, 0, "{noisy:?}");
    }
}
