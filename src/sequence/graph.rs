//! The de Bruijn graph `G = (V, E)` of Section 3: one vertex per window of
//! length `n` over `q` symbols, an edge `v -> w` when `w` is `v` shifted left
//! with one symbol appended. Simple cycles of length `K` are cyclic sequences
//! of period `K` whose windows are distinct.
//!
//! A vertex is a packed integer: symbol `j` of the window (0-based, first
//! symbol first) sits in the field of `bits` bits at shift `bits (n-1-j)`, so
//! integer order is the lexicographic order of windows and the Hamming
//! distance of two vertices is a count of the non-zero fields of their xor.
//! For `q` not a power of two some integers are not vertices ([`DeBruijn::is_vertex`]).

use super::{bits_per_symbol, low_bits_mask, nonzero_fields, Sequence};
use crate::error::{Error, Result};

/// Most index slots (packed integers) a graph may span: 2^24, so that the
/// per-vertex arrays of the searches stay within a few tens of megabytes.
pub const MAX_SLOTS_LOG2: u32 = 24;

/// A de Bruijn graph for windows of length `n` over `q` symbols.
#[derive(Clone, Debug)]
pub struct DeBruijn {
    q: u8,
    n: usize,
    bits: u32,
    field: u32,
    low: u64,
}

impl DeBruijn {
    /// The graph for alphabet size `q` and window `n`.
    ///
    /// # Errors
    /// When `q` is outside `2..=10`, `n` is 0, or the packed vertices need
    /// more than [`MAX_SLOTS_LOG2`] bits.
    pub fn new(q: u8, n: usize) -> Result<Self> {
        if !(2..=super::MAX_ALPHABET).contains(&q) {
            return Err(Error::InvalidParameter(format!("alphabet size {q} is outside 2..=10")));
        }
        if n == 0 {
            return Err(Error::InvalidParameter("window length n must be at least 1".into()));
        }
        let bits = bits_per_symbol(q);
        if n as u64 * u64::from(bits) > u64::from(MAX_SLOTS_LOG2) {
            return Err(Error::InvalidParameter(format!(
                "window {n} over {q} symbols needs {} bits a vertex; at most {MAX_SLOTS_LOG2} are supported",
                n as u32 * bits
            )));
        }
        Ok(DeBruijn { q, n, bits, field: (1 << bits) - 1, low: low_bits_mask(n, bits) })
    }

    /// Alphabet size `q`.
    pub fn alphabet_size(&self) -> u8 {
        self.q
    }

    /// Window length `n`.
    pub fn window(&self) -> usize {
        self.n
    }

    /// Number of vertices, `q^n`.
    pub fn vertex_count(&self) -> usize {
        (self.q as usize).pow(self.n as u32)
    }

    /// Size of an array indexed by packed vertex, `2^(bits n)`.
    pub fn slots(&self) -> usize {
        1usize << (self.bits * self.n as u32)
    }

    /// Bits a symbol takes in a packed vertex.
    pub fn bits(&self) -> u32 {
        self.bits
    }

    /// Whether the packed integer `v` is a vertex (every field below `q`).
    pub fn is_vertex(&self, v: u32) -> bool {
        (0..self.n).all(|j| (v >> (self.bits * j as u32)) & self.field < u32::from(self.q))
    }

    /// All vertices in increasing order.
    pub fn vertices(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.slots() as u32).filter(move |&v| self.is_vertex(v))
    }

    /// Symbol `j` (0-based, first symbol first) of vertex `v`.
    #[inline]
    pub fn symbol(&self, v: u32, j: usize) -> u8 {
        ((v >> (self.bits * (self.n - 1 - j) as u32)) & self.field) as u8
    }

    /// The last symbol of `v`: the one a cycle contributes at `v` (Section 3).
    #[inline]
    pub fn last_symbol(&self, v: u32) -> u8 {
        (v & self.field) as u8
    }

    /// The child of `v` that appends symbol `b`.
    #[inline]
    pub fn child(&self, v: u32, b: u8) -> u32 {
        let mask = (self.slots() - 1) as u32;
        ((v << self.bits) & mask) | u32::from(b)
    }

    /// Hamming distance between two vertices.
    #[inline]
    pub fn distance(&self, u: u32, v: u32) -> u32 {
        nonzero_fields(u64::from(u ^ v), self.bits, self.low)
    }

    /// The window with every symbol `a` replaced by `q-1-a`; as packed
    /// integers this is `complement_sum() - v`.
    #[inline]
    pub fn complement(&self, v: u32) -> u32 {
        self.complement_sum() - v
    }

    /// The packed integer of the all-`(q-1)` window.
    pub fn complement_sum(&self) -> u32 {
        (self.low as u32) * (u32::from(self.q) - 1)
    }

    /// The window read backwards.
    pub fn reverse(&self, v: u32) -> u32 {
        (0..self.n).fold(0u32, |r, j| (r << self.bits) | u32::from(self.symbol(v, self.n - 1 - j)))
    }

    /// Packs a window of `n` symbols.
    pub fn pack(&self, window: &[u8]) -> u32 {
        window.iter().fold(0u32, |v, &s| (v << self.bits) | u32::from(s))
    }

    /// The cyclic sequence of a cycle given by its vertices in order: symbol
    /// `i` is the first symbol of vertex `i`, so window `i` of the result is
    /// vertex `i` (Section 3 takes last symbols: the same sequence, rotated).
    ///
    /// # Errors
    /// When the vertices do not form a closed walk of the graph.
    pub fn cycle_to_sequence(&self, cycle: &[u32]) -> Result<Sequence> {
        let k = cycle.len();
        for (i, &v) in cycle.iter().enumerate() {
            let w = cycle[(i + 1) % k];
            if self.child(v, self.last_symbol(w)) != w {
                return Err(Error::InvalidSequence(format!("vertices {v} -> {w} are not an edge")));
            }
        }
        Sequence::new(self.q, cycle.iter().map(|&v| self.symbol(v, 0)).collect())
    }

    /// The vertices (windows) of a sequence, window `i` starting at symbol `i`.
    pub fn sequence_vertices(&self, seq: &Sequence) -> Vec<u32> {
        (0..seq.len()).map(|i| self.pack(&seq.window(i, self.n))).collect()
    }

    /// Every vertex within Hamming distance `radius` of `v`, `v` included,
    /// passed to `f`. Changes up to `radius` symbols in every way.
    pub fn for_each_in_ball(&self, v: u32, radius: u32, f: &mut impl FnMut(u32)) {
        self.ball_rec(v, 0, radius, f);
    }

    fn ball_rec(&self, v: u32, from: usize, radius: u32, f: &mut impl FnMut(u32)) {
        f(v);
        if radius == 0 {
            return;
        }
        for j in from..self.n {
            let shift = self.bits * (self.n - 1 - j) as u32;
            let old = (v >> shift) & self.field;
            for s in 0..u32::from(self.q) {
                if s != old {
                    let w = (v & !(self.field << shift)) | (s << shift);
                    self.ball_rec(w, j + 1, radius - 1, f);
                }
            }
        }
    }
}

/// Flattened neighbour lists: for every vertex, the other vertices within a
/// fixed radius. Built once per search so the inner loops only read memory.
#[derive(Clone, Debug)]
pub struct Balls {
    offsets: Vec<u32>,
    members: Vec<u32>,
}

impl Balls {
    /// Balls of `radius` around every slot of `graph` (empty for non-vertices).
    ///
    /// # Errors
    /// When the lists would exceed 64 million entries.
    pub fn new(graph: &DeBruijn, radius: u32) -> Result<Self> {
        let per_vertex: u64 =
            (0..=radius.min(graph.n as u32)).map(|r| binomial(graph.n as u64, u64::from(r)) * (u64::from(graph.q) - 1).pow(r)).sum();
        let total = per_vertex * graph.vertex_count() as u64;
        if total > 64_000_000 {
            return Err(Error::InvalidParameter(format!(
                "distance balls of radius {radius} over {} vertices need {total} entries; too large",
                graph.vertex_count()
            )));
        }
        let mut offsets = Vec::with_capacity(graph.slots() + 1);
        let mut members = Vec::with_capacity(total as usize);
        offsets.push(0);
        for v in 0..graph.slots() as u32 {
            if graph.is_vertex(v) {
                graph.for_each_in_ball(v, radius, &mut |w| members.push(w));
            }
            offsets.push(members.len() as u32);
        }
        Ok(Balls { offsets, members })
    }

    /// The vertices within the radius of `v`, `v` included.
    #[inline]
    pub fn of(&self, v: u32) -> &[u32] {
        &self.members[self.offsets[v as usize] as usize..self.offsets[v as usize + 1] as usize]
    }
}

fn binomial(n: u64, k: u64) -> u64 {
    (0..k).fold(1u64, |acc, i| acc * (n - i) / (i + 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_shift_and_append() {
        let g = DeBruijn::new(2, 4).unwrap();
        assert_eq!(g.child(0b1011, 0), 0b0110);
        assert_eq!(g.child(0b1011, 1), 0b0111);
        let g3 = DeBruijn::new(3, 3).unwrap();
        let v = g3.pack(&[2, 1, 0]);
        assert_eq!(g3.child(v, 2), g3.pack(&[1, 0, 2]));
        assert_eq!(g3.vertices().count(), 27);
    }

    #[test]
    fn complement_and_reverse() {
        let g = DeBruijn::new(3, 4).unwrap();
        let v = g.pack(&[0, 1, 2, 2]);
        assert_eq!(g.complement(v), g.pack(&[2, 1, 0, 0]));
        assert_eq!(g.reverse(v), g.pack(&[2, 2, 1, 0]));
        assert_eq!(g.distance(v, g.pack(&[0, 2, 2, 1])), 2);
    }

    #[test]
    fn balls_hold_exactly_the_close_vertices() {
        for (q, n, r) in [(2u8, 6usize, 2u32), (3, 4, 2), (4, 3, 1)] {
            let g = DeBruijn::new(q, n).unwrap();
            let balls = Balls::new(&g, r).unwrap();
            for v in g.vertices() {
                let mut expect: Vec<u32> = g.vertices().filter(|&w| g.distance(v, w) <= r).collect();
                let mut got = balls.of(v).to_vec();
                expect.sort_unstable();
                got.sort_unstable();
                assert_eq!(got, expect, "q={q} n={n} v={v}");
            }
        }
    }

    #[test]
    fn cycle_round_trip() {
        let g = DeBruijn::new(2, 3).unwrap();
        let s = Sequence::parse(2, "00010111").unwrap();
        let c = g.sequence_vertices(&s);
        assert_eq!(g.cycle_to_sequence(&c).unwrap(), s);
        assert!(g.cycle_to_sequence(&[0b001, 0b100]).is_err());
    }
}
