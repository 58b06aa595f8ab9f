//! Phasing of parallel sequences (the paper, Section 4, Eq. 1): choose the
//! cyclic shifts that maximise the minimum, over distinct positions, of the
//! window distances summed over all sequences; among equal minima, the one
//! whose summed distances have the smallest standard deviation.
//!
//! The mean of the summed distances does not depend on the shifts, so the
//! smallest standard deviation is the smallest sum of squares: ties are
//! compared in integers, then by the smallest shifts, and the result is
//! deterministic. The first sequence's shift is fixed at 0. Two sequences
//! are phased exhaustively (`K` shifts); three exhaustively over `K^2` shift
//! pairs with branch and bound; more by coordinate ascent (not exact). The
//! search holds `K x K` distance matrices and scores `K` shifts of `K^2 / 2`
//! pairs each, so it is refused past [`MAX_PHASED_LENGTH`]; the result's
//! score (and a single sequence, which has nothing to phase) needs no matrix.

use crate::error::{Error, Result};
use crate::sequence::{min_summed_distance, DistanceMatrix, Sequence};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Instant;

/// Longest sequences that two or more are phased at. The search holds about
/// `m + 4` matrices of `K^2` u16 distances (32 MiB each at 4096) and takes
/// time as `K^3`: two sequences of 4096 take about 36 s on two cores, so
/// 8192 would take minutes and 65536 (8 GiB a matrix) days.
pub const MAX_PHASED_LENGTH: usize = 4096;

/// The chosen phases and their score.
#[derive(Clone, Debug, PartialEq)]
pub struct Phasing {
    /// Shift of each sequence (`stored[i] = original[(i + phase) mod K]`); the first is 0.
    pub phases: Vec<usize>,
    /// Minimum summed distance over distinct positions.
    pub min_distance: u32,
    /// Standard deviation of the summed distances over all position pairs.
    pub std_dev: f64,
    /// Whether every combination of shifts was considered (or bounded away).
    pub exhaustive: bool,
}

/// Score of one shift combination: larger `min`, then smaller `sum_sq`, wins.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Score {
    min: u32,
    sum_sq: u64,
}

impl Score {
    fn better_than(&self, other: &Score) -> bool {
        self.min > other.min || (self.min == other.min && self.sum_sq < other.sum_sq)
    }
}

/// Rotates `d` by `t`: entry `(i, j)` becomes `d[(i+t) mod K][(j+t) mod K]`.
fn rotated(d: &DistanceMatrix, t: usize) -> Vec<u16> {
    let k = d.size();
    let mut out = vec![0u16; k * k];
    for i in 0..k {
        let row = d.row((i + t) % k);
        let dst = &mut out[i * k..(i + 1) * k];
        dst[..k - t].copy_from_slice(&row[t..]);
        dst[k - t..].copy_from_slice(&row[..t]);
    }
    out
}

/// Scores `base + rotated(d, t)` over the pairs `i < j`, giving up (None) as
/// soon as a pair falls below `floor`.
fn score_with(base: &[u16], d: &DistanceMatrix, t: usize, floor: u32) -> Option<Score> {
    let k = d.size();
    let mut min = u32::MAX;
    let mut sum_sq = 0u64;
    for i in 0..k {
        let b = &base[i * k + i + 1..(i + 1) * k];
        let row = d.row((i + t) % k);
        // Columns j = i+1 .. K of the rotation are row[(j+t) mod K]: two runs.
        let c0 = (i + 1 + t) % k;
        let first = (k - c0).min(b.len());
        let (b1, b2) = b.split_at(first);
        let mut row_min = u32::MAX;
        let mut row_sq = 0u64;
        for (x, y) in b1.iter().zip(&row[c0..c0 + first]).chain(b2.iter().zip(&row[..b2.len()])) {
            let s = u32::from(*x) + u32::from(*y);
            row_min = row_min.min(s);
            row_sq += u64::from(s * s);
        }
        if row_min < floor {
            return None;
        }
        min = min.min(row_min);
        sum_sq += row_sq;
    }
    Some(Score { min, sum_sq })
}

fn matrix_sum(a: &[u16], b: &[u16]) -> Vec<u16> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// Best shift of `d` against `base`, exhaustive over the `K` shifts unless
/// `deadline` passes first (then the best of the shifts scored, and false;
/// `None` when none was).
fn best_shift(base: &[u16], d: &DistanceMatrix, deadline: Option<Instant>) -> (Option<(usize, Score)>, bool) {
    let floor = AtomicU32::new(0);
    let timed_out = AtomicBool::new(false);
    let best = (0..d.size())
        .into_par_iter()
        .filter_map(|t| {
            if deadline.is_some_and(|end| Instant::now() >= end) {
                timed_out.store(true, Ordering::Relaxed);
                return None;
            }
            let s = score_with(base, d, t, floor.load(Ordering::Relaxed))?;
            floor.fetch_max(s.min, Ordering::Relaxed);
            Some((t, s))
        })
        .reduce_with(pick);
    (best, !timed_out.load(Ordering::Relaxed))
}

/// The better of two candidates, the smaller shift on a full tie.
fn pick<T: Ord + Copy>(a: (T, Score), b: (T, Score)) -> (T, Score) {
    if b.1.better_than(&a.1) || (b.1 == a.1 && b.0 < a.0) {
        b
    } else {
        a
    }
}

fn summed(mats: &[DistanceMatrix], phases: &[usize]) -> Vec<u16> {
    let k = mats[0].size();
    let mut acc = vec![0u16; k * k];
    for (m, &p) in mats.iter().zip(phases) {
        acc = matrix_sum(&acc, &rotated(m, p));
    }
    acc
}

/// The phasing of `sequences` shifted by `phases`: its minimum summed
/// distance and standard deviation, computed without a `K x K` matrix.
fn finish(sequences: &[Sequence], n: usize, phases: Vec<usize>, exhaustive: bool) -> Phasing {
    let stored: Vec<Sequence> = sequences.iter().zip(&phases).map(|(s, &p)| s.rotated(p)).collect();
    let windows: Vec<_> = stored.iter().map(|s| s.windows(n)).collect();
    let min = min_summed_distance(&windows).unwrap_or(0);
    let k = stored.first().map_or(0, Sequence::len);
    let (sum, sum_sq) = distance_moments(&stored, n);
    let pairs = (k * k.saturating_sub(1) / 2).max(1) as f64;
    let mean = sum as f64 / pairs;
    let std_dev = (sum_sq as f64 / pairs - mean * mean).max(0.0).sqrt();
    Phasing { phases, min_distance: min, std_dev, exhaustive }
}

/// Sum and sum of squares, over the position pairs `i < j`, of the window
/// distance summed over `stored` (all of one length `K`, windows of `n`),
/// in `O(m^2 n K)` rather than over the `K^2 / 2` pairs.
///
/// A pair's distance counts the symbol places (the `m n` of its
/// concatenated windows) where its two windows differ, so its square counts
/// the ordered pairs of such places, and over all position pairs
/// `sum d^2 = sum over places t, u of (P - A_t - A_u + A_tu)`, with `P` the
/// pairs, `A_t` those that agree at `t` and `A_tu` those that agree at both.
/// Windows are cyclic shifts, so `A_tu` depends only on the two sequences
/// and the lag between `t` and `u`.
fn distance_moments(stored: &[Sequence], n: usize) -> (u64, u64) {
    let Some(k) = stored.first().map(Sequence::len) else { return (0, 0) };
    let q = stored.iter().map(|s| usize::from(s.alphabet_size())).max().unwrap_or(2);
    let choose2 = |c: u64| c * c.saturating_sub(1) / 2;
    let pairs = choose2(k as u64) as i128;
    let places = (stored.len() * n) as i128;
    // Pairs agreeing at one place of sequence l: the same for all its places.
    let agree: Vec<u64> = stored
        .iter()
        .map(|s| {
            let mut count = vec![0u64; q];
            for &v in s.symbols() {
                count[usize::from(v)] += 1;
            }
            count.into_iter().map(choose2).sum()
        })
        .collect();
    let agree_places: i128 = agree.iter().map(|&a| i128::from(a) * n as i128).sum();
    let sum = places * pairs - agree_places;
    // Pairs agreeing at place a of sequence l and place b of sequence l',
    // summed over all a, b: lag b - a occurs n - |b - a| times.
    let mut agree_both: i128 = 0;
    let mut table = vec![0u64; q * q];
    for x in stored {
        for y in stored {
            let (xs, ys) = (x.symbols(), y.symbols());
            for lag in -(n as i64 - 1)..=(n as i64 - 1) {
                table.fill(0);
                for (i, &a) in xs.iter().enumerate() {
                    let j = (i as i64 + lag).rem_euclid(ys.len() as i64) as usize;
                    table[usize::from(a) * q + usize::from(ys[j])] += 1;
                }
                let both: u64 = table.iter().map(|&c| choose2(c)).sum();
                agree_both += i128::from(both) * (n as i128 - i128::from(lag.abs()));
            }
        }
    }
    let sum_sq = places * places * pairs - 2 * places * agree_places + agree_both;
    (u64::try_from(sum).unwrap_or(0), u64::try_from(sum_sq).unwrap_or(0))
}

/// Phases `sequences` (equal lengths, window `n`); for four or more
/// sequences, or past `deadline`, the result is not exhaustive.
///
/// # Errors
/// When the sequences differ in length, or two or more are longer than
/// [`MAX_PHASED_LENGTH`].
pub fn phase(sequences: &[Sequence], n: usize, deadline: Option<Instant>) -> Result<Phasing> {
    let (m, k) = (sequences.len(), sequences.first().map_or(0, Sequence::len));
    if let Some(other) = sequences.iter().find(|s| s.len() != k) {
        return Err(Error::InvalidParameter(format!("sequences of lengths {k} and {} cannot be phased together", other.len())));
    }
    if m < 2 || k < 2 {
        return Ok(finish(sequences, n, vec![0; m], true));
    }
    if k > MAX_PHASED_LENGTH {
        return Err(Error::InvalidParameter(format!(
            "{m} sequences of length {k} are too long to phase: at most {MAX_PHASED_LENGTH} (the search compares all K x K window \
             pairs at each of K shifts, and a K x K distance matrix of {k} takes {} MiB)",
            (k as u128 * k as u128 * 2) >> 20
        )));
    }
    let mats: Vec<DistanceMatrix> = sequences.iter().map(|s| s.distance_matrix(n)).collect();
    let (phases, exhaustive) = phase_matrices(&mats, deadline);
    Ok(finish(sequences, n, phases, exhaustive))
}

/// The phases of two or more matrices' sequences, and whether they are exhaustive.
fn phase_matrices(mats: &[DistanceMatrix], deadline: Option<Instant>) -> (Vec<usize>, bool) {
    let m = mats.len();
    let k = mats[0].size();
    if m == 2 {
        let base = rotated(&mats[0], 0);
        let (best, complete) = best_shift(&base, &mats[1], deadline);
        return (vec![0, best.map_or(0, |(t, _)| t)], complete);
    }
    // Coordinate ascent: a good start for three, the answer for more.
    let mut phases = vec![0usize; m];
    let mut complete = true;
    for l in 1..m {
        let base = summed(&mats[..l], &phases[..l]);
        let (best, done) = best_shift(&base, &mats[l], deadline);
        phases[l] = best.map_or(0, |(t, _)| t);
        complete &= done;
    }
    while complete {
        let mut changed = false;
        for l in 1..m {
            let others: Vec<usize> = (0..m).filter(|&x| x != l).collect();
            let base = others.iter().fold(vec![0u16; k * k], |acc, &x| matrix_sum(&acc, &rotated(&mats[x], phases[x])));
            let current = score_with(&base, &mats[l], phases[l], 0);
            let (best, done) = best_shift(&base, &mats[l], deadline);
            complete &= done;
            if let Some((t, s)) = best {
                if current.is_none_or(|c| s.better_than(&c)) {
                    phases[l] = t;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    if m > 3 || !complete {
        return (phases, false);
    }
    // Three sequences: every (t2, t3), bounded by the ascent's minimum.
    let base = summed(&mats[..2], &phases[..2]);
    let start = (phases[1], score_with(&base, &mats[2], phases[2], 0).unwrap_or(Score { min: 0, sum_sq: 0 }));
    let floor = AtomicU32::new(start.1.min);
    let timed_out = AtomicBool::new(false);
    let d0 = rotated(&mats[0], 0);
    let best = (0..k)
        .into_par_iter()
        .filter_map(|t2| {
            if deadline.is_some_and(|t| Instant::now() >= t) {
                timed_out.store(true, Ordering::Relaxed);
                return None;
            }
            let base = matrix_sum(&d0, &rotated(&mats[1], t2));
            let mut local: Option<((usize, usize), Score)> = None;
            for t3 in 0..k {
                if let Some(s) = score_with(&base, &mats[2], t3, floor.load(Ordering::Relaxed)) {
                    floor.fetch_max(s.min, Ordering::Relaxed);
                    local = Some(match local {
                        None => ((t2, t3), s),
                        Some(a) => pick(a, ((t2, t3), s)),
                    });
                }
            }
            local
        })
        .reduce_with(pick);
    let exhaustive = !timed_out.load(Ordering::Relaxed);
    let ascent = ((start.0, phases[2]), start.1);
    let ((t2, t3), _) = best.map_or(ascent, |b| pick(ascent, b));
    (vec![0, t2, t3], exhaustive)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn distance_moments_agree_with_all_pairs() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        for case in 0..500 {
            let (q, k, n, m) = (rng.gen_range(2..=3u8), rng.gen_range(1..=30usize), rng.gen_range(1..=8usize), rng.gen_range(1..=3usize));
            let seqs: Vec<Sequence> = (0..m).map(|_| Sequence::new(q, (0..k).map(|_| rng.gen_range(0..q)).collect()).unwrap()).collect();
            let windows: Vec<_> = seqs.iter().map(|s| s.windows(n)).collect();
            let (mut sum, mut sum_sq) = (0u64, 0u64);
            for i in 0..k {
                for j in i + 1..k {
                    let d: u64 = windows.iter().map(|w| u64::from(w.distance(i, j))).sum();
                    sum += d;
                    sum_sq += d * d;
                }
            }
            assert_eq!(distance_moments(&seqs, n), (sum, sum_sq), "case {case}: n {n} {seqs:?}");
        }
    }

    #[test]
    fn too_long_sequences_are_refused_before_any_matrix() {
        // Two of 65536 would take 8 GiB a matrix: refused at once, with the limit.
        let long = Sequence::new(2, (0..65536).map(|i| (i % 3 == 0) as u8).collect()).unwrap();
        let started = Instant::now();
        let e = phase(&[long.clone(), long], 16, None).unwrap_err().to_string();
        assert!(e.contains("65536") && e.contains(&MAX_PHASED_LENGTH.to_string()), "{e}");
        assert!(started.elapsed().as_secs_f64() < 1.0);
        // One sequence has nothing to phase, at any length: no matrix either.
        let p = phase(&[crate::sequence::m_sequence_16()], 16, None).unwrap();
        assert_eq!((p.phases.clone(), p.min_distance, p.exhaustive), (vec![0], 1, true));
        assert!(p.std_dev > 0.0 && started.elapsed().as_secs_f64() < 3.0, "{p:?} in {:?}", started.elapsed());
    }

    #[test]
    fn a_passed_deadline_stops_the_shift_search() {
        let seq = |seed: u64| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            Sequence::new(2, (0..300).map(|_| rng.gen_range(0..2)).collect()).unwrap()
        };
        let seqs = [seq(1), seq(2)];
        assert!(phase(&seqs, 12, None).unwrap().exhaustive);
        let late = phase(&seqs, 12, Some(Instant::now())).unwrap();
        assert!(!late.exhaustive && late.phases.len() == 2, "{late:?}");
        let three = [seq(1), seq(2), seq(3)];
        assert!(!phase(&three, 12, Some(Instant::now())).unwrap().exhaustive);
    }
}
