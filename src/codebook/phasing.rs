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
//! pairs with branch and bound; more by coordinate ascent (not exact).

use crate::sequence::{DistanceMatrix, Sequence};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Instant;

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

/// Best shift of `d` against `base` (exhaustive over the `K` shifts).
fn best_shift(base: &[u16], d: &DistanceMatrix) -> (usize, Score) {
    let floor = AtomicU32::new(0);
    (0..d.size())
        .into_par_iter()
        .filter_map(|t| {
            let s = score_with(base, d, t, floor.load(Ordering::Relaxed))?;
            floor.fetch_max(s.min, Ordering::Relaxed);
            Some((t, s))
        })
        .reduce_with(pick)
        .unwrap_or((0, Score { min: 0, sum_sq: 0 }))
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

fn finish(mats: &[DistanceMatrix], phases: Vec<usize>, exhaustive: bool) -> Phasing {
    let k = mats[0].size();
    let total = summed(mats, &phases);
    let pairs = (k * (k - 1) / 2).max(1) as f64;
    let (mut min, mut sum, mut sum_sq) = (u32::MAX, 0f64, 0f64);
    for i in 0..k {
        for j in i + 1..k {
            let v = u32::from(total[i * k + j]);
            min = min.min(v);
            sum += f64::from(v);
            sum_sq += f64::from(v) * f64::from(v);
        }
    }
    let mean = sum / pairs;
    let std_dev = (sum_sq / pairs - mean * mean).max(0.0).sqrt();
    Phasing { phases, min_distance: if k < 2 { 0 } else { min }, std_dev, exhaustive }
}

/// Phases `sequences` (equal lengths, window `n`); for four or more
/// sequences, or three past `deadline`, the result is not exhaustive.
pub fn phase(sequences: &[Sequence], n: usize, deadline: Option<Instant>) -> Phasing {
    let mats: Vec<DistanceMatrix> = sequences.iter().map(|s| s.distance_matrix(n)).collect();
    phase_matrices(&mats, deadline)
}

fn phase_matrices(mats: &[DistanceMatrix], deadline: Option<Instant>) -> Phasing {
    let m = mats.len();
    if m == 0 {
        return Phasing { phases: vec![], min_distance: 0, std_dev: 0.0, exhaustive: true };
    }
    let k = mats[0].size();
    if m == 1 || k < 2 {
        return finish(mats, vec![0; m], true);
    }
    if m == 2 {
        let base = rotated(&mats[0], 0);
        let (t, _) = best_shift(&base, &mats[1]);
        return finish(mats, vec![0, t], true);
    }
    // Coordinate ascent: a good start for three, the answer for more.
    let mut phases = vec![0usize; m];
    for l in 1..m {
        let base = summed(&mats[..l], &phases[..l]);
        phases[l] = best_shift(&base, &mats[l]).0;
    }
    loop {
        let mut changed = false;
        for l in 1..m {
            let others: Vec<usize> = (0..m).filter(|&x| x != l).collect();
            let base = others.iter().fold(vec![0u16; k * k], |acc, &x| matrix_sum(&acc, &rotated(&mats[x], phases[x])));
            let current = score_with(&base, &mats[l], phases[l], 0);
            let (t, s) = best_shift(&base, &mats[l]);
            if current.is_none_or(|c| s.better_than(&c)) {
                phases[l] = t;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    if m > 3 {
        return finish(mats, phases, false);
    }
    // Three sequences: every (t2, t3), bounded by the ascent's minimum.
    let base = summed(&mats[..2], &phases[..2]);
    let start = (phases[1], score_with(&base, &mats[2], phases[2], 0).unwrap_or(Score { min: 0, sum_sq: 0 }));
    let floor = AtomicU32::new(start.1.min);
    let timed_out = std::sync::atomic::AtomicBool::new(false);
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
    finish(mats, vec![0, t2, t3], exhaustive)
}
