//! The paper's Algorithm 1 ("ALLCYCLESWITHMINDISTANCE", Section 3), kept as
//! printed so it can serve as the baseline: a breadth-first search that
//! grows every path whose vertices are pairwise at distance `>= d`, from each
//! start vertex in turn, with the set `U` of earlier starts closing paths off.
//!
//! One correction, as docs/design.md notes: the printed test `HAMMINGDIST(x, P) >= d`
//! can never pass for the closing edge back to the start (the start is at
//! distance 0 from the path), so no cycle would ever be reported. The edge
//! back to the start is allowed; every other vertex of the path is already at
//! distance `>= d` from the start, so this is the only change.
//!
//! Paths are stored as a tree (vertex, parent), which is the same set of
//! paths `P_k` in less memory; `HAMMINGDIST` walks the path as the paper's
//! function does.

use super::graph::DeBruijn;
use super::Sequence;
use crate::error::Result;
use std::time::Instant;

/// How the breadth-first search ended.
#[derive(Clone, Debug)]
pub struct BfsOutcome {
    /// The longest cycle of at least `n` vertices (or of exactly the wanted length).
    pub sequence: Option<Sequence>,
    /// Whether every path was explored (no time or path limit hit).
    pub complete: bool,
    /// Paths created (`k` at the end of the algorithm).
    pub paths: u64,
    /// Cycles found (paths with `C_k = true`), of any length.
    pub cycles: u64,
}

/// Default cap on stored paths: 8 bytes each, so about 400 MB.
pub const DEFAULT_MAX_PATHS: usize = 50_000_000;

#[derive(Clone, Copy)]
struct Node {
    vertex: u32,
    parent: u32,
}

const ROOT: u32 = u32::MAX;

/// Runs Algorithm 1 for distance `d` on `g`, returning the longest cycle of
/// at least `n` vertices, or of exactly `length` when given.
///
/// # Errors
/// Never at present; kept fallible like the other searches.
pub fn bfs(g: &DeBruijn, d: u32, length: Option<usize>, deadline: Option<Instant>, max_paths: usize) -> Result<BfsOutcome> {
    let n = g.window();
    let q = g.alphabet_size();
    let mut in_u = vec![false; g.slots()];
    let mut best: Option<Vec<u32>> = None;
    let mut paths = 0u64;
    let mut cycles = 0u64;
    let mut nodes: Vec<Node> = Vec::new();
    let mut depth: Vec<u32> = Vec::new();
    let mut path = Vec::new();
    let mut complete = true;
    'starts: for v in g.vertices() {
        nodes.clear();
        depth.clear();
        nodes.push(Node { vertex: v, parent: ROOT });
        depth.push(1);
        paths += 1;
        // Every node with T = true is in `nodes[head..]` in creation order, so
        // "the smallest j with T_j true" is the front of a queue. Nodes created
        // with T = false are never pushed.
        let mut queue = std::collections::VecDeque::from([0u32]);
        while let Some(i) = queue.pop_front() {
            if nodes.len() >= max_paths || (paths.is_multiple_of(4096) && deadline.is_some_and(|t| Instant::now() >= t)) {
                complete = false;
                break 'starts;
            }
            let y = nodes[i as usize].vertex;
            for b in 0..q {
                let x = g.child(y, b);
                let closing = x == v;
                if !closing && hamming_dist(g, x, &nodes, i) < d {
                    continue;
                }
                paths += 1;
                let k = nodes.len() as u32;
                nodes.push(Node { vertex: x, parent: i });
                depth.push(depth[i as usize] + 1);
                let stops = closing || in_u[x as usize] || on_path(x, &nodes, i);
                if !stops {
                    queue.push_back(k);
                } else if closing {
                    cycles += 1;
                    // P_k ends with the start again: the cycle has depth - 1 vertices.
                    let len = depth[i as usize] as usize;
                    let wanted = match length {
                        Some(want) => len == want,
                        None => len >= n && best.as_ref().is_none_or(|b| len > b.len()),
                    };
                    if wanted {
                        collect_path(&nodes, i, &mut path);
                        best = Some(path.clone());
                    }
                }
            }
        }
        in_u[v as usize] = true;
    }
    let sequence = best.and_then(|c| g.cycle_to_sequence(&c).ok());
    Ok(BfsOutcome { sequence, complete, paths, cycles })
}

/// Minimum distance between `x` and the vertices of the path ending at node `i`.
fn hamming_dist(g: &DeBruijn, x: u32, nodes: &[Node], mut i: u32) -> u32 {
    let mut best = u32::MAX;
    while i != ROOT {
        let node = nodes[i as usize];
        best = best.min(g.distance(x, node.vertex));
        i = node.parent;
    }
    best
}

fn on_path(x: u32, nodes: &[Node], mut i: u32) -> bool {
    while i != ROOT {
        if nodes[i as usize].vertex == x {
            return true;
        }
        i = nodes[i as usize].parent;
    }
    false
}

fn collect_path(nodes: &[Node], mut i: u32, out: &mut Vec<u32>) {
    out.clear();
    while i != ROOT {
        out.push(nodes[i as usize].vertex);
        i = nodes[i as usize].parent;
    }
    out.reverse();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn algorithm_1_finds_table_entries() {
        for (n, d, k) in [(3usize, 2u32, 3usize), (4, 2, 4), (5, 2, 10), (6, 3, 7)] {
            let g = DeBruijn::new(2, n).unwrap();
            let out = bfs(&g, d, None, None, DEFAULT_MAX_PATHS).unwrap();
            assert!(out.complete);
            let s = out.sequence.unwrap();
            assert_eq!(s.len(), k, "({n},{d})");
            assert!(s.delta(n).unwrap() >= d);
        }
    }
}
