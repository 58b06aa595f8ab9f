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

    /// Minimum distance over distinct positions, `None` when `K < 2`.
    pub fn min_distance(&self) -> Option<u32> {
        let k = self.len();
        let mut best: Option<u32> = None;
        for i in 0..k {
            for j in i + 1..k {
                let d = self.distance(i, j);
                if best.is_none_or(|b| d < b) {
                    best = Some(d);
                    if d == 0 {
                        return best;
                    }
                }
            }
        }
        best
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
