//! Decoding a window smeared by motion during the exposure (issue 20).
//!
//! While the shutter is open, a sample at a fixed pixel sees the code
//! coordinates `s_j + v_j t` for `t` in `[-T/2, T/2]`: the wheel turns and
//! the robot moves. Its value is the code averaged over a box `L_j = |v_j| T`
//! bits long centred on `s_j`, and `L_j` changes along the window (where the
//! tread is seen obliquely, a move of the robot slides the sample over more
//! code). The matched template of shift `b` is then each strip's sequence
//! box-averaged over `L_j` at sample `j`.
//!
//! The smear lengths are quantised ([`SMEAR_STEP_BITS`] up to
//! [`FINE_SMEAR_BITS`], whole bits past it); each length's
//! templates are made once and cached in the decoder. A window is split
//! into runs of samples with one length, and each run is correlated with
//! its template exactly as the plain decoder does. The optical blur of the
//! blur-aware decoder still commutes with the correlation (a Gaussian along
//! the shifts); the normalised cross-correlation's per-shift template norms
//! come from prefix sums of each cached template, so that they cost a few
//! subtractions per run rather than a second correlation.

use super::{convolve_cyclic, correlate_add, gaussian_kernel, pad_cyclic, peak, Decoded, Decoder, BLUR_CANDIDATES};

/// Resolution of the smear lengths (bits): templates are made for multiples
/// of it. Half a bit changes a smeared template by a few percent of its
/// contrast, well below the image noise, and halves the runs of 0.25.
pub const SMEAR_STEP_BITS: f64 = 0.5;
/// Past this smear (bits) the lengths are quantised to whole bits: a bit
/// in 8 or more changes the template as little as half a bit in 4.
pub const FINE_SMEAR_BITS: f64 = 8.0;
/// Longest smear a template is made for (bits); longer smears are clamped
/// to it (and reported as such by the reader).
pub const MAX_SMEAR_BITS: f64 = 24.0;

/// One smear length's templates.
#[derive(Clone, Debug)]
pub(super) struct SmearTemplates {
    /// Per strip: the box-averaged sequence minus 1/2, `p K + p bits` long
    /// (like the plain templates, so that every shift's run is contiguous).
    templates: Vec<Vec<f32>>,
    /// Per blur candidate, per strip: prefix sums over twice the cycle of
    /// the blurred template and of its square.
    prefix: Vec<Vec<(Vec<f64>, Vec<f64>)>>,
}

/// The smeared templates of one decoder and its clones, a slot a smear
/// length ([`bucket`]), each made once by whichever wheel first needs it
/// (the wheels run on several threads: a second one waits for the first).
#[derive(Debug)]
pub(super) struct SmearCache {
    slots: Vec<std::sync::OnceLock<SmearTemplates>>,
}

impl Default for SmearCache {
    fn default() -> Self {
        SmearCache { slots: (0..=bucket(MAX_SMEAR_BITS as f32)).map(|_| std::sync::OnceLock::new()).collect() }
    }
}

/// Mean of a sequence's symbols (over `top`, minus 1/2) over the code
/// coordinates `[c - l/2, c + l/2]`, cyclically.
fn box_mean(symbols: &[u8], top: f32, c: f64, l: f64) -> f32 {
    let k = symbols.len() as f64;
    let value = |i: f64| f64::from(symbols[(i.rem_euclid(k) as usize).min(symbols.len() - 1)]);
    if l <= 1e-9 {
        return (value(c.floor()) as f32) / top - 0.5;
    }
    let (a, b) = (c - l / 2.0, c + l / 2.0);
    let (mut acc, mut x) = (0.0, a);
    while x < b {
        let next = (x.floor() + 1.0).min(b);
        acc += (next - x) * value(x.floor());
        x = next;
    }
    (acc / l) as f32 / top - 0.5
}

impl SmearTemplates {
    fn new(decoder: &Decoder, book_symbols: &[Vec<u8>], top: f32, length_bits: f64) -> Self {
        let (p, k) = (decoder.per_bit, decoder.k);
        let (pk, len) = (p * k, p * decoder.bits);
        let templates: Vec<Vec<f32>> = book_symbols
            .iter()
            .map(|s| {
                let cycle: Vec<f32> = (0..pk).map(|t| box_mean(s, top, (t as f64 + 0.5) / p as f64, length_bits)).collect();
                (0..pk + len).map(|t| cycle[t % pk]).collect()
            })
            .collect();
        let candidates: &[f64] = if decoder.options.blur_aware { &BLUR_CANDIDATES } else { &BLUR_CANDIDATES[..1] };
        let (mut padded, mut blurred) = (Vec::new(), Vec::new());
        let prefix = candidates
            .iter()
            .map(|&sigma| {
                let kernel = gaussian_kernel(sigma * p as f64);
                templates
                    .iter()
                    .map(|t| {
                        convolve_cyclic(&t[..pk], &kernel, &mut padded, &mut blurred);
                        let (mut s1, mut s2) = (vec![0.0f64; 2 * pk + 1], vec![0.0f64; 2 * pk + 1]);
                        for i in 0..2 * pk {
                            let v = f64::from(blurred[i % pk]);
                            s1[i + 1] = s1[i] + v;
                            s2[i + 1] = s2[i] + v * v;
                        }
                        (s1, s2)
                    })
                    .collect()
            })
            .collect();
        SmearTemplates { templates, prefix }
    }
}

/// `acc[b] += hi[b] - lo[b]`: a run's window sums over every shift from
/// its prefix sums (one contiguous pass, vectorised).
fn add_difference(acc: &mut [f64], hi: &[f64], lo: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: this CPU has AVX (checked just above).
        return unsafe { add_difference_avx(acc, hi, lo) };
    }
    add_difference_lanes(acc, hi, lo);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn add_difference_avx(acc: &mut [f64], hi: &[f64], lo: &[f64]) {
    add_difference_lanes(acc, hi, lo);
}

#[inline(always)]
fn add_difference_lanes(acc: &mut [f64], hi: &[f64], lo: &[f64]) {
    for ((a, h), l) in acc.iter_mut().zip(hi).zip(lo) {
        *a += h - l;
    }
}

/// `acc[b] = hi[b] - lo[b]`: [`add_difference`] onto zeros, without them.
fn set_difference(acc: &mut [f64], hi: &[f64], lo: &[f64]) {
    for ((a, h), l) in acc.iter_mut().zip(hi).zip(lo) {
        *a = h - l;
    }
}

/// The cache slot of a smear of `bits` bits.
fn bucket(bits: f32) -> usize {
    let l = f64::from(bits.abs()).min(MAX_SMEAR_BITS);
    let fine = (FINE_SMEAR_BITS / SMEAR_STEP_BITS) as usize;
    if l < FINE_SMEAR_BITS {
        (l / SMEAR_STEP_BITS).round() as usize
    } else {
        fine + (l - FINE_SMEAR_BITS).round() as usize
    }
}

/// The smear length (bits) of cache slot `slot`.
fn slot_length(slot: usize) -> f64 {
    let fine = (FINE_SMEAR_BITS / SMEAR_STEP_BITS) as usize;
    if slot <= fine {
        slot as f64 * SMEAR_STEP_BITS
    } else {
        FINE_SMEAR_BITS + (slot - fine) as f64
    }
}

impl Decoder {
    /// Decodes a window whose sample `j` of every strip is smeared over
    /// `smear_bits[j]` bits of code (its sign does not matter). Without NCC,
    /// or when no sample is smeared by half a step, this is
    /// [`Decoder::decode`]. `None` as there, or when `smear_bits` does not
    /// hold one value a sample of a strip.
    pub fn decode_smeared(&mut self, values: &[f32], valid: &[bool], smear_bits: &[f32]) -> Option<Decoded> {
        let len = self.samples_per_strip();
        if smear_bits.len() != len {
            return None;
        }
        if !self.options.ncc || smear_bits.iter().all(|&s| bucket(s) == 0) {
            return self.decode(values, valid);
        }
        if values.len() != len * self.templates.len() || valid.len() != values.len() {
            return None;
        }
        self.centre(values, valid)?;
        // Runs of samples sharing one smear length, and their templates.
        let mut runs: Vec<(usize, usize, usize)> = Vec::new();
        for (j, &s) in smear_bits.iter().enumerate() {
            let b = bucket(s);
            match runs.last_mut() {
                Some((slot, _, end)) if *slot == b => *end = j + 1,
                _ => runs.push((b, j, j + 1)),
            }
        }
        let cache = std::sync::Arc::clone(&self.smeared);
        let made: Vec<&SmearTemplates> = runs
            .iter()
            .map(|&(slot, _, _)| cache.slots[slot].get_or_init(|| SmearTemplates::new(self, &self.symbols, self.top, slot_length(slot))))
            .collect();
        let pk = self.per_bit * self.k;
        self.scores.iter_mut().for_each(|s| *s = 0.0);
        for (&(_, j0, j1), t) in runs.iter().zip(&made) {
            for (l, tpl) in t.templates.iter().enumerate() {
                correlate_add(&self.centred[l * len + j0..l * len + j1], &tpl[j0..], &mut self.scores);
            }
        }
        // Per blur candidate: the scores blurred along the shifts over the
        // blurred templates' centred norms; the best candidate's peak wins.
        let (lo, hi) = self.blur_range();
        let pad = self.blurs[lo..=hi].iter().map(|(kernel, _)| kernel.len() / 2).max().unwrap_or(0);
        pad_cyclic(&self.scores, pad, &mut self.padded);
        let [mut norms, mut s1, mut s2] = std::mem::take(&mut self.norms);
        for v in [&mut norms, &mut s1, &mut s2] {
            v.resize(pk, 0.0);
        }
        let mut best = (f32::NEG_INFINITY, lo);
        let strips = self.templates.len();
        for c in lo..=hi {
            super::convolve_padded(&self.padded, pad, &self.blurs[c].0, &mut self.blurred);
            norms.fill(0.0);
            for l in 0..strips {
                // Each run's sums over every shift at once (contiguous,
                // vectorised); the first run's sets them.
                for (r, (&(_, j0, j1), t)) in runs.iter().zip(&made).enumerate() {
                    let (p1, p2) = &t.prefix[c][l];
                    if r == 0 {
                        set_difference(&mut s1, &p1[j1..j1 + pk], &p1[j0..j0 + pk]);
                        set_difference(&mut s2, &p2[j1..j1 + pk], &p2[j0..j0 + pk]);
                    } else {
                        add_difference(&mut s1, &p1[j1..j1 + pk], &p1[j0..j0 + pk]);
                        add_difference(&mut s2, &p2[j1..j1 + pk], &p2[j0..j0 + pk]);
                    }
                }
                for ((n, &a), &b) in norms.iter_mut().zip(&s1).zip(&s2) {
                    *n += b - a * a / len as f64;
                }
            }
            for (s, &n) in self.blurred.iter_mut().zip(&norms) {
                *s = if n > 0.0 { *s / n.sqrt() as f32 } else { 0.0 };
            }
            let peak_value = self.blurred.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            if peak_value > best.0 {
                best = (peak_value, c);
                std::mem::swap(&mut self.best, &mut self.blurred);
            }
        }
        self.norms = [norms, s1, s2];
        self.blur_bits = BLUR_CANDIDATES[best.1];
        self.blur_index = best.1;
        std::mem::swap(&mut self.scores, &mut self.best);
        let mut d = peak(&self.scores, self.per_bit, pk, self.options.refine);
        d.fit = if self.energy > 0.0 { d.fit / (f64::from(self.energy) * strips as f64).sqrt() } else { f64::NAN };
        Some(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codebook::Codebook;
    use crate::decode::DecodeOptions;

    fn book() -> Codebook {
        Codebook::load(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/codebooks/2x10-2.json")).unwrap()
    }

    /// Samples of a window starting at code coordinate `s0`, sample `j`
    /// averaged over `smear(j)` bits (numerically, 64 points), with noise.
    fn smeared(book: &Codebook, p: usize, bits: usize, s0: f64, smear: &dyn Fn(usize) -> f64, noise: f32, seed: u64) -> Vec<f32> {
        let k = book.length() as f64;
        let mut state = seed | 1;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let mut out = Vec::new();
        for s in book.sequences() {
            for j in 0..p * bits {
                let c = s0 + (j as f64 + 0.5) / p as f64;
                let l = smear(j);
                let taps = 64;
                let mean = (0..taps)
                    .map(|i| {
                        let u = c + ((i as f64 + 0.5) / taps as f64 - 0.5) * l;
                        f64::from(s.symbols()[u.rem_euclid(k) as usize])
                    })
                    .sum::<f64>()
                    / taps as f64;
                out.push((40.0 + 160.0 * mean) as f32 + noise * next());
            }
        }
        out
    }

    fn error(shift: f64, want: f64, pk: f64) -> f64 {
        (shift - want + pk / 2.0).rem_euclid(pk) - pk / 2.0
    }

    #[test]
    fn smear_lengths_map_to_slots_and_back() {
        for (bits, want) in [(0.1f32, 0.0), (0.3, 0.5), (3.8, 4.0), (7.9, 8.0), (8.4, 8.0), (12.6, 13.0), (99.0, MAX_SMEAR_BITS)] {
            assert_eq!(slot_length(bucket(bits)), want, "{bits}");
        }
    }

    #[test]
    fn box_means_integrate_the_bits() {
        let symbols = [0u8, 1, 1, 0];
        assert_eq!(box_mean(&symbols, 1.0, 1.5, 0.0), 0.5);
        // [1, 3): bits 1 and 2, both ones.
        assert!((box_mean(&symbols, 1.0, 2.0, 2.0) - 0.5).abs() < 1e-6);
        // [2.5, 4.5): half of bit 2, bit 3, half of bit 0 (cyclic): 0.25 of ones.
        assert!((box_mean(&symbols, 1.0, 3.5, 2.0) - (0.25 - 0.5)).abs() < 1e-6);
    }

    #[test]
    fn smeared_templates_of_length_zero_are_the_plain_ones() {
        let b = book();
        let d = Decoder::with_options(&b, 3, 40, DecodeOptions { ncc: true, blur_aware: true, ..DecodeOptions::default() });
        let symbols = d.symbols.clone();
        let t = SmearTemplates::new(&d, &symbols, d.top, 0.0);
        for (a, b) in t.templates.iter().zip(d.templates.iter()) {
            assert_eq!(a, b);
        }
    }

    #[test]
    fn a_varying_smear_decodes_where_the_plain_decoder_slides() {
        // Smears of 6 to 10 bits along a 40-bit window: the plain decoder's
        // peak spreads over the smear and noise picks a shift bits away; the
        // matched templates put it back within a third of a bit.
        let b = book();
        let (p, bits) = (3, 40);
        let options = DecodeOptions { ncc: true, blur_aware: true, ..DecodeOptions::default() };
        let smear = |j: usize| 6.0 + 4.0 * ((j as f64 / (p * bits) as f64) - 0.5).abs() * 2.0;
        let lengths: Vec<f32> = (0..p * bits).map(|j| smear(j) as f32).collect();
        let pk = (p * b.length()) as f64;
        let (mut plain_worst, mut smeared_worst, mut plain_fit, mut smeared_fit) = (0.0f64, 0.0f64, 0.0, 0.0);
        let mut d = Decoder::with_options(&b, p, bits, options);
        for (i, s0) in [3.0, 41.7, 88.2, 120.5, 151.25, 166.0].into_iter().enumerate() {
            let x = smeared(&b, p, bits, s0, &smear, 12.0, i as u64 + 7);
            let valid = vec![true; x.len()];
            let plain = d.decode(&x, &valid).unwrap();
            let matched = d.decode_smeared(&x, &valid, &lengths).unwrap();
            plain_worst = plain_worst.max(error(plain.shift, s0 * p as f64, pk).abs() / p as f64);
            smeared_worst = smeared_worst.max(error(matched.shift, s0 * p as f64, pk).abs() / p as f64);
            plain_fit += plain.fit;
            smeared_fit += matched.fit;
        }
        assert!(smeared_worst < 0.34, "smeared decoder {smeared_worst} bits off");
        assert!(smeared_fit > plain_fit, "the matched templates fit worse: {smeared_fit} vs {plain_fit}");
        assert!(plain_worst > smeared_worst, "plain {plain_worst} bits, smeared {smeared_worst}");
    }

    #[test]
    fn a_smeared_decode_near_its_blur_is_the_full_decode() {
        // Around the blur the full search picks, and around either
        // neighbour of it: the same decode and scores, bit for bit.
        let b = book();
        let options = DecodeOptions { ncc: true, blur_aware: true, ..DecodeOptions::default() };
        let mut d = Decoder::with_options(&b, 3, 40, options);
        let smear = |j: usize| 4.0 + 3.0 * (j as f64 / 120.0);
        let lengths: Vec<f32> = (0..120).map(|j| smear(j) as f32).collect();
        let x = smeared(&b, 3, 40, 88.2, &smear, 6.0, 3);
        let valid = vec![true; x.len()];
        let full = d.decode_smeared(&x, &valid, &lengths).unwrap();
        let (index, scores) = (d.blur_index(), d.scores().to_vec());
        for near in [index.saturating_sub(1), index, index + 1] {
            d.set_blurs_near(Some(near));
            assert_eq!(d.decode_smeared(&x, &valid, &lengths), Some(full), "near {near}");
            assert_eq!(d.blur_index(), index);
            assert!(d.scores().iter().zip(&scores).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn clones_share_the_smeared_templates_and_decode_alike() {
        // A rig's wheels are clones of one decoder: a length one of them
        // made is there for the others, and decodes as a fresh decoder's.
        let b = book();
        let options = DecodeOptions { ncc: true, blur_aware: true, ..DecodeOptions::default() };
        let first = Decoder::with_options(&b, 3, 40, options);
        let mut second = first.clone();
        let lengths = vec![6.0f32; 120];
        let x = smeared(&b, 3, 40, 57.0, &|_| 6.0, 8.0, 11);
        let valid = vec![true; x.len()];
        let slot = bucket(6.0);
        assert!(first.smeared.slots[slot].get().is_none());
        let by_clone = second.decode_smeared(&x, &valid, &lengths).unwrap();
        assert!(first.smeared.slots[slot].get().is_some(), "the clone's templates are not the first decoder's");
        assert!(first.shares_tables_with(&second));
        let mut fresh = Decoder::with_options(&b, 3, 40, options);
        assert!(!fresh.shares_tables_with(&first));
        assert_eq!(fresh.decode_smeared(&x, &valid, &lengths), Some(by_clone));
    }

    #[test]
    fn no_smear_is_the_plain_decode_and_a_wrong_length_is_refused() {
        let b = book();
        let options = DecodeOptions { ncc: true, blur_aware: true, ..DecodeOptions::default() };
        let mut d = Decoder::with_options(&b, 3, 40, options);
        let x = smeared(&b, 3, 40, 17.0, &|_| 0.0, 5.0, 3);
        let valid = vec![true; x.len()];
        let plain = d.decode(&x, &valid).unwrap();
        assert_eq!(d.decode_smeared(&x, &valid, &[0.05; 120]), Some(plain));
        assert_eq!(d.decode_smeared(&x, &valid, &[3.0; 7]), None);
    }
}
