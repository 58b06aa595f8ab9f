//! Error-tolerant cyclic sequences: the codes printed around a wheel's tread.
//!
//! A cyclic sequence `S` of period `K` over an alphabet of `q` symbols is an
//! `(n, d)`-sequence when every two of its `K` cyclic windows of length `n`
//! differ in at least `d` places (the paper, Section 2: `delta(S, n) >= d`).
//! This module holds the [`Sequence`] type, the window distances of Sections 2
//! and 4, and the searches that find such sequences (Section 3 and beyond):
//!
//! - [`graph`]: the de Bruijn graph whose simple cycles are the sequences;
//! - [`bfs`]: the paper's Algorithm 1, the baseline;
//! - [`exact`]: a depth-first branch and bound that proves maxima;
//! - [`lfsr`]: sequences of linear recurrences (m-sequences and their kin);
//! - [`heuristic`]: randomised depth-first search for entries too large to prove;
//! - [`search`](mod@search): the front door that runs one method or the best of them;
//! - [`table`]: the paper's Table 1, recomputed.

pub mod bfs;
pub mod exact;
pub mod graph;
pub mod heuristic;
pub mod lfsr;
pub mod search;
pub mod table;

pub use graph::DeBruijn;
pub use search::{search, Method, SearchConfig, SearchResult};

use crate::error::{Error, Result};
use std::fmt;

/// Largest alphabet the crate handles: symbols are written as the digits `0`-`9`.
pub const MAX_ALPHABET: u8 = 10;

/// A cyclic sequence of symbols `0..q`; index `i` is the symbol of bit `i`
/// (code coordinate `s` in `[i, i+1)`, docs/design.md). Symbol 1 is white, 0 black.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Sequence {
    alphabet_size: u8,
    symbols: Vec<u8>,
}

impl Sequence {
    /// A sequence over `alphabet_size` symbols.
    ///
    /// # Errors
    /// When the alphabet is outside `2..=10`, the sequence is empty or a
    /// symbol is not below the alphabet size.
    pub fn new(alphabet_size: u8, symbols: Vec<u8>) -> Result<Self> {
        if !(2..=MAX_ALPHABET).contains(&alphabet_size) {
            return Err(Error::InvalidParameter(format!("alphabet size {alphabet_size} is outside 2..={MAX_ALPHABET}")));
        }
        if symbols.is_empty() {
            return Err(Error::InvalidSequence("the sequence is empty".into()));
        }
        if let Some((i, &s)) = symbols.iter().enumerate().find(|(_, &s)| s >= alphabet_size) {
            return Err(Error::InvalidSequence(format!("symbol {s} at position {i} is outside the alphabet 0..{alphabet_size}")));
        }
        Ok(Sequence { alphabet_size, symbols })
    }

    /// Parses a string of digits (`"0110..."`), ignoring nothing: every
    /// character must be a digit below `alphabet_size`.
    ///
    /// # Errors
    /// On an empty string or a character that is not a symbol of the alphabet.
    pub fn parse(alphabet_size: u8, text: &str) -> Result<Self> {
        let symbols = text
            .chars()
            .enumerate()
            .map(|(i, c)| {
                c.to_digit(10)
                    .map(|v| v as u8)
                    .ok_or_else(|| Error::InvalidSequence(format!("character {c:?} at position {i} is not a digit")))
            })
            .collect::<Result<Vec<u8>>>()?;
        Sequence::new(alphabet_size, symbols)
    }

    /// Period `K` of the sequence.
    pub fn len(&self) -> usize {
        self.symbols.len()
    }

    /// Always false: a sequence has at least one symbol.
    pub fn is_empty(&self) -> bool {
        self.symbols.is_empty()
    }

    /// Alphabet size `q`.
    pub fn alphabet_size(&self) -> u8 {
        self.alphabet_size
    }

    /// The symbols, bit 0 first.
    pub fn symbols(&self) -> &[u8] {
        &self.symbols
    }

    /// Symbol at cyclic index `i` (any integer, taken mod `K`).
    pub fn at(&self, i: i64) -> u8 {
        let k = self.symbols.len() as i64;
        self.symbols[i.rem_euclid(k) as usize]
    }

    /// The sequence shifted by `phase`: `out[i] = self[(i + phase) mod K]`
    /// (the stored form of a phased codebook sequence, docs/design.md).
    pub fn rotated(&self, phase: usize) -> Sequence {
        let k = self.len();
        let symbols = (0..k).map(|i| self.symbols[(i + phase) % k]).collect();
        Sequence { alphabet_size: self.alphabet_size, symbols }
    }

    /// The window of length `n` starting at cyclic position `i`.
    pub fn window(&self, i: usize, n: usize) -> Vec<u8> {
        (0..n).map(|j| self.symbols[(i + j) % self.len()]).collect()
    }

    /// The `K` cyclic windows of length `n`, packed for fast distances.
    pub fn windows(&self, n: usize) -> Windows {
        Windows::new(self, n)
    }

    /// `delta(S, n)`: the minimum Hamming distance between the windows of
    /// length `n` at two distinct positions (the paper, Section 2). `None`
    /// for a sequence of period 1, which has no two distinct positions.
    pub fn delta(&self, n: usize) -> Option<u32> {
        self.windows(n).min_distance()
    }

    /// The `K x K` window distance matrix `D(S, n)` of Section 4.
    pub fn distance_matrix(&self, n: usize) -> DistanceMatrix {
        self.windows(n).distance_matrix()
    }
}

impl fmt::Display for Sequence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for &s in &self.symbols {
            write!(f, "{}", char::from(b'0' + s))?;
        }
        Ok(())
    }
}

/// The cyclic windows of a sequence. Windows that fit in 64 bits (`n` times
/// the bits per symbol) are packed so a distance is a few word operations;
/// longer ones are compared symbol by symbol.
#[derive(Clone, Debug)]
pub struct Windows {
    packed: Option<Packed>,
    symbols: Vec<u8>,
    n: usize,
}

#[derive(Clone, Debug)]
struct Packed {
    words: Vec<u64>,
    bits: u32,
    low: u64,
}

/// Bits needed to hold one symbol of an alphabet of `q` symbols.
pub(crate) fn bits_per_symbol(q: u8) -> u32 {
    (u32::from(q) - 1).max(1).ilog2() + 1
}

/// Mask with the lowest bit of each of `n` fields of `bits` bits set.
pub(crate) fn low_bits_mask(n: usize, bits: u32) -> u64 {
    (0..n).fold(0u64, |m, i| m | 1u64 << (i as u32 * bits))
}

/// Number of fields of `bits` bits that are non-zero in `x`, given the
/// mask `low` of the fields' lowest bits: the Hamming distance of two packed
/// words when `x` is their exclusive or.
#[inline]
pub(crate) fn nonzero_fields(x: u64, bits: u32, low: u64) -> u32 {
    let mut y = x;
    for i in 1..bits {
        y |= x >> i;
    }
    (y & low).count_ones()
}

impl Windows {
    fn new(seq: &Sequence, n: usize) -> Self {
        let bits = bits_per_symbol(seq.alphabet_size);
        let k = seq.len();
        let packed = (n > 0 && n as u32 * bits <= 64).then(|| {
            let words = (0..k).map(|i| (0..n).fold(0u64, |w, j| (w << bits) | u64::from(seq.symbols[(i + j) % k]))).collect();
            Packed { words, bits, low: low_bits_mask(n, bits) }
        });
        Windows { packed, symbols: seq.symbols.clone(), n }
    }

    /// Number of windows (`K`).
    pub fn len(&self) -> usize {
        self.symbols.len()
    }

    /// Always false: a sequence has at least one window.
    pub fn is_empty(&self) -> bool {
        self.symbols.is_empty()
    }

    /// Hamming distance between the windows at positions `i` and `j`.
    #[inline]
    pub fn distance(&self, i: usize, j: usize) -> u32 {
        match &self.packed {
            Some(p) => nonzero_fields(p.words[i] ^ p.words[j], p.bits, p.low),
            None => {
                let k = self.symbols.len();
                (0..self.n).filter(|&t| self.symbols[(i + t) % k] != self.symbols[(j + t) % k]).count() as u32
            }
        }
    }

    /// Minimum distance over distinct positions, `None` when `K < 2`
    /// (see [`min_summed_distance`]: O(K) for distinct windows at distance 1).
    pub fn min_distance(&self) -> Option<u32> {
        min_summed_distance(std::slice::from_ref(self))
    }

    /// The full symmetric distance matrix.
    pub fn distance_matrix(&self) -> DistanceMatrix {
        let k = self.len();
        let mut data = vec![0u16; k * k];
        for i in 0..k {
            for j in i + 1..k {
                let d = self.distance(i, j) as u16;
                data[i * k + j] = d;
                data[j * k + i] = d;
            }
        }
        DistanceMatrix { k, data }
    }
}

/// Minimum, over distinct positions `i < j`, of the window distance summed
/// over `windows` (the windows of sequences of one period `K`: a codebook's
/// summed distance, Section 4; one sequence's alone is its `delta`). `None`
/// when `K < 2`.
///
/// Exact without comparing every pair where it can help it: two positions
/// whose summed distance is at most `r` agree on at least one of any
/// `r + 1` disjoint blocks of their concatenated windows (pigeonhole), so
/// for `r = 0, 1, ...` only the positions that agree on a block (grouped by
/// a hash of it) are compared, until the least distance found is within
/// the bound. Round 0 hashes whole windows: distinct windows, `d >= 1`, in
/// O(K log K); a de Bruijn-like sequence's distance 1 is found in round 1.
/// When a round's candidate pairs would exceed what is left of the
/// all-pairs count, the all-pairs scan finishes the job, so the work is at
/// most about twice that scan's.
pub fn min_summed_distance(windows: &[Windows]) -> Option<u32> {
    let k = windows.iter().map(Windows::len).min()?;
    if k < 2 {
        return None;
    }
    match combined_words(windows, k) {
        Some((words, bits, low)) => min_distance_by(
            windows,
            k,
            |i| words[i],
            |a, b| {
                let x = a ^ b;
                let mut y = x;
                for s in 1..bits {
                    y |= x >> s;
                }
                (y & low).count_ones()
            },
        ),
        None => min_distance_by(windows, k, |i| i, |i, j| windows.iter().map(|w| w.distance(i, j)).sum::<u32>()),
    }
}

/// Each position's windows packed into one word when they all are packed
/// alike and fit in 128 bits, with the bits per symbol and the mask of the
/// symbols' lowest bits: one summed distance is then a few word operations.
fn combined_words(windows: &[Windows], k: usize) -> Option<(Vec<u128>, u32, u128)> {
    let bits = windows.first()?.packed.as_ref()?.bits;
    let width: usize = windows.iter().map(|w| w.n).sum();
    if width * bits as usize > 128 || windows.iter().any(|w| w.packed.as_ref().is_none_or(|p| p.bits != bits)) {
        return None;
    }
    let words = (0..k)
        .map(|i| {
            windows.iter().fold(0u128, |acc, w| {
                let word = w.packed.as_ref().map_or(0, |p| p.words[i]);
                (acc << (w.n as u32 * bits)) | u128::from(word)
            })
        })
        .collect();
    let low = (0..width).fold(0u128, |m, i| m | 1u128 << (i as u32 * bits));
    Some((words, bits, low))
}

/// [`min_summed_distance`] of `k` positions, `item(i)` standing for
/// position `i` and `distance` their summed distance (the items of a
/// group are gathered side by side before their pairs are compared: the
/// positions of a group lie all over the sequence).
fn min_distance_by<T: Copy>(windows: &[Windows], k: usize, item: impl Fn(usize) -> T, distance: impl Fn(T, T) -> u32) -> Option<u32> {
    let width: usize = windows.iter().map(|w| w.n).sum();
    let all_pairs = k as u64 * (k as u64 - 1) / 2;
    // Pair comparisons (hashing a position counts as one) left before the
    // all-pairs scan would have been cheaper.
    let mut budget = all_pairs;
    let mut best = u32::MAX;
    let mut keys: Vec<(u64, usize)> = Vec::with_capacity(k);
    let mut items: Vec<T> = Vec::new();
    for r in 0..width {
        // Here every distance is known to be at least `r`.
        let bound = r as u32;
        let blocks = r + 1;
        for b in 0..blocks {
            let (lo, hi) = (b * width / blocks, (b + 1) * width / blocks);
            keys.clear();
            keys.extend((0..k).map(|i| (block_hash(windows, i, lo, hi), i)));
            keys.sort_unstable();
            let candidates: u64 = keys.chunk_by(|x, y| x.0 == y.0).map(|g| g.len() as u64 * (g.len() as u64 - 1) / 2).sum();
            let cost = candidates + k as u64;
            if cost > budget {
                let all: Vec<T> = (0..k).map(item).collect();
                return Some(all_pairs_min(&all, distance, bound, best));
            }
            budget -= cost;
            for group in keys.chunk_by(|x, y| x.0 == y.0).filter(|g| g.len() > 1) {
                items.clear();
                items.extend(group.iter().map(|&(_, i)| item(i)));
                for (x, &a) in items.iter().enumerate() {
                    for &b in &items[x + 1..] {
                        best = best.min(distance(a, b));
                        if best <= bound {
                            return Some(best);
                        }
                    }
                }
            }
        }
        // Every pair within `r` has been compared: the least distance is
        // above `r`, so a found `r + 1` is the answer.
        if best <= bound + 1 {
            return Some(best);
        }
    }
    // No two positions within `width - 1`: all are `width` apart (or the
    // windows are empty, `width` = 0).
    Some(width as u32)
}

/// FNV-1a hash of the symbols `lo..hi` of position `i`'s concatenated windows.
fn block_hash(windows: &[Windows], i: usize, lo: usize, hi: usize) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut start = 0;
    for w in windows {
        let k = w.symbols.len();
        for t in lo.max(start)..hi.min(start + w.n) {
            h = (h ^ u64::from(w.symbols[(i + t - start) % k])).wrapping_mul(0x0100_0000_01b3);
        }
        start += w.n;
    }
    h
}

/// The least `distance` over all pairs of `items`, starting from `best`
/// and stopping at `bound`, below which no distance lies.
fn all_pairs_min<T: Copy>(items: &[T], distance: impl Fn(T, T) -> u32, bound: u32, mut best: u32) -> u32 {
    for (x, &a) in items.iter().enumerate() {
        for &b in &items[x + 1..] {
            best = best.min(distance(a, b));
            if best <= bound {
                return best;
            }
        }
    }
    best
}

/// A symmetric `K x K` matrix of window distances, `D(S, n)` of Section 4,
/// or a sum of such matrices.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DistanceMatrix {
    k: usize,
    data: Vec<u16>,
}

impl DistanceMatrix {
    /// Side `K`.
    pub fn size(&self) -> usize {
        self.k
    }

    /// Entry `(i, j)`.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> u16 {
        self.data[i * self.k + j]
    }

    /// Row `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[u16] {
        &self.data[i * self.k..(i + 1) * self.k]
    }

    /// Minimum over `i != j`; `None` when `K < 2`.
    pub fn min_off_diagonal(&self) -> Option<u16> {
        (0..self.k).flat_map(|i| (i + 1..self.k).map(move |j| (i, j))).map(|(i, j)| self.get(i, j)).min()
    }
}

/// The m-sequence of period 2^16 - 1 (taps 16, 14, 13, 11): every non-zero
/// 16-bit window once, so its `delta(16)` is 1.
#[cfg(test)]
pub(crate) fn m_sequence_16() -> Sequence {
    let mut state = 1u16;
    let bits = (0..65535)
        .map(|_| {
            let out = (state & 1) as u8;
            let feedback = (state ^ (state >> 2) ^ (state >> 3) ^ (state >> 5)) & 1;
            state = (state >> 1) | (feedback << 15);
            out
        })
        .collect();
    Sequence { alphabet_size: 2, symbols: bits }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_rejects_foreign_symbols() {
        assert!(Sequence::parse(2, "0102").is_err());
        assert!(Sequence::parse(2, "01a").is_err());
        assert!(Sequence::parse(2, "").is_err());
        assert!(Sequence::parse(1, "000").is_err());
        assert_eq!(Sequence::parse(3, "0122").map(|s| s.to_string()).ok(), Some("0122".into()));
    }

    #[test]
    fn delta_of_de_bruijn_and_paper_examples() {
        // The de Bruijn sequence of order 3 has all 8 windows distinct, two of them adjacent
        // (distance 1), so it is a (3,1)-sequence and not a (3,2) one.
        let s = Sequence::parse(2, "00010111").unwrap();
        assert_eq!(s.delta(3), Some(1));
        // 011 cycles through 011, 110, 101: pairwise distance 2, Table 1's (3,2) = 3.
        assert_eq!(Sequence::parse(2, "011").unwrap().delta(3), Some(2));
        // Repeated window.
        assert_eq!(Sequence::parse(2, "0101").unwrap().delta(3), Some(0));
    }

    #[test]
    fn packed_and_unpacked_distances_agree() {
        let s = Sequence::parse(3, "0120211001221020").unwrap();
        let packed = s.windows(4);
        let long = Windows { packed: None, ..packed.clone() };
        for i in 0..s.len() {
            for j in 0..s.len() {
                assert_eq!(packed.distance(i, j), long.distance(i, j), "{i} {j}");
            }
        }
    }

    /// The all-pairs minimum of the summed distance, for comparison.
    fn brute_force(windows: &[Windows]) -> Option<u32> {
        let k = windows[0].len();
        (0..k).flat_map(|i| (i + 1..k).map(move |j| (i, j))).map(|(i, j)| windows.iter().map(|w| w.distance(i, j)).sum()).min()
    }

    #[test]
    fn min_summed_distance_agrees_with_all_pairs() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        for case in 0..3000 {
            let (q, k, n, m) = (rng.gen_range(2..=4u8), rng.gen_range(1..=40usize), rng.gen_range(1..=10usize), rng.gen_range(1..=3usize));
            let seqs: Vec<Sequence> = (0..m).map(|_| Sequence::new(q, (0..k).map(|_| rng.gen_range(0..q)).collect()).unwrap()).collect();
            let windows: Vec<Windows> = seqs.iter().map(|s| s.windows(n)).collect();
            assert_eq!(min_summed_distance(&windows), brute_force(&windows), "case {case}: q {q} n {n} {seqs:?}");
        }
        // Sequences chosen to be far apart: round after round without a candidate.
        let far = Sequence::parse(2, "0000011111").unwrap();
        assert_eq!(far.delta(5), brute_force(&[far.windows(5)]));
        assert_eq!(Sequence::parse(2, "0").unwrap().delta(3), None);
    }

    #[test]
    fn delta_of_a_long_sequence_takes_no_all_pairs_scan() {
        // All pairs would be 2.1e9 distances (about 17 s): the hash of
        // windows and one round of blocks take milliseconds.
        let s = m_sequence_16();
        let started = std::time::Instant::now();
        assert_eq!(s.delta(16), Some(1));
        assert_eq!(s.delta(15), Some(0));
        let mut doubled = s.symbols().to_vec();
        doubled.extend_from_slice(s.symbols());
        assert_eq!(Sequence::new(2, doubled).unwrap().delta(16), Some(0));
        assert!(started.elapsed().as_secs_f64() < 2.0, "{:?}", started.elapsed());
    }

    #[test]
    fn rotation_follows_the_stored_convention() {
        let s = Sequence::parse(2, "0011010").unwrap();
        let r = s.rotated(2);
        assert_eq!(r.to_string(), "1101000");
        for i in 0..s.len() {
            assert_eq!(r.at(i as i64), s.at(i as i64 + 2));
        }
    }
}
