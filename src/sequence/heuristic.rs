//! Randomised search for sequences too large to prove: depth-first search
//! with a random start and random child order, restarted on the Luby
//! schedule of node budgets, keeping the best cycle over all restarts. It
//! uses the exact search's [`Engine`] (blocking and bounds), without the
//! canonical start so every restart explores a different part of the graph.
//! Also the generator of random `(n,1)`-sequences of a given length, the way
//! the paper's Section 6 made them.

use super::exact::{boxed_rng, Engine, Goal};
use super::graph::DeBruijn;
use super::Sequence;
use crate::error::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Node budget of one Luby unit: large enough for a restart to reach deep
/// paths on n = 12 graphs, small enough that a bad start is left quickly.
const NODES_PER_UNIT: u64 = 20_000;

/// What the randomised search looked at.
#[derive(Clone, Debug)]
pub struct HeuristicOutcome {
    /// The best sequence found, if any.
    pub sequence: Option<Sequence>,
    /// Restarts made.
    pub restarts: u64,
    /// Search nodes visited.
    pub nodes: u64,
}

/// The `i`-th term (1-based) of the Luby sequence 1 1 2 1 1 2 4 1 1 2 ...
fn luby(i: u64) -> u64 {
    let mut k = 1u32;
    while (1u64 << k) - 1 < i {
        k += 1;
    }
    if (1u64 << k) - 1 == i {
        1 << (k - 1)
    } else {
        luby(i - (1u64 << (k - 1)) + 1)
    }
}

/// Randomised search for `goal` on `g` with distance `d`, seeded by `seed`,
/// until `deadline` (or, for [`Goal::Length`], until a cycle is found;
/// `max_restarts` bounds the work when there is no deadline).
///
/// # Errors
/// On invalid `d` or a graph too large for the search's arrays.
pub fn heuristic(g: &DeBruijn, d: u32, goal: Goal, seed: u64, deadline: Option<Instant>, max_restarts: u64) -> Result<HeuristicOutcome> {
    let mut engine = Engine::new(g, d)?;
    engine.set_deadline(deadline);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    engine.set_rng(boxed_rng(ChaCha8Rng::seed_from_u64(rng.gen())));
    let vertices: Vec<u32> = g.vertices().collect();
    let mut restarts = 0;
    while restarts < max_restarts {
        restarts += 1;
        let start = vertices[rng.gen_range(0..vertices.len())];
        engine.run_from(start, goal, NODES_PER_UNIT * luby(restarts), |_| true);
        let found = matches!(goal, Goal::Length(k) if engine.best().len() == k);
        let timed_out = deadline.is_some_and(|t| Instant::now() >= t);
        if found || timed_out {
            break;
        }
    }
    Ok(HeuristicOutcome { sequence: engine.best_sequence(), restarts, nodes: engine.nodes() })
}

/// A random `(n, 1)`-sequence of exactly `length` symbols over `q`: a seeded
/// random walk in the de Bruijn graph that never repeats a window and closes
/// into a cycle (with backtracking and restarts when a walk gets stuck).
///
/// # Errors
/// When `length` is below `n` or above `q^n`, or no cycle is found within
/// the restart budget.
pub fn random_sequence(q: u8, n: usize, length: usize, seed: u64) -> Result<Sequence> {
    random_sequence_until(q, n, length, seed, None)
}

/// [`random_sequence`] that gives up at `deadline`.
///
/// # Errors
/// As [`random_sequence`], and when the deadline passes before a cycle of
/// `length` is found (the error says so).
pub fn random_sequence_until(q: u8, n: usize, length: usize, seed: u64, deadline: Option<Instant>) -> Result<Sequence> {
    let g = DeBruijn::new(q, n)?;
    if length < n || length > g.vertex_count() {
        return Err(Error::InvalidParameter(format!("length {length} must be between n = {n} and q^n = {}", g.vertex_count())));
    }
    let out = heuristic(&g, 1, Goal::Length(length), seed, deadline, 10_000)?;
    match out.sequence.filter(|s| s.len() == length) {
        Some(s) => Ok(s),
        None if deadline.is_some_and(|t| Instant::now() >= t) => {
            Err(Error::NotFound(format!("no ({n},1)-sequence of length {length} found within the time limit ({} restarts)", out.restarts)))
        }
        None => Err(Error::NotFound(format!("no ({n},1)-sequence of length {length} found in {} restarts", out.restarts))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luby_sequence_starts_right() {
        let got: Vec<u64> = (1..=15).map(luby).collect();
        assert_eq!(got, [1, 1, 2, 1, 1, 2, 4, 1, 1, 2, 1, 1, 2, 4, 8]);
    }

    #[test]
    fn random_sequences_are_seeded_and_valid() {
        let a = random_sequence(2, 8, 170, 7).unwrap();
        let b = random_sequence(2, 8, 170, 7).unwrap();
        let c = random_sequence(2, 8, 170, 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.len(), 170);
        assert!(a.delta(8).unwrap() >= 1);
    }

    #[test]
    fn heuristic_reaches_a_good_length() {
        let g = DeBruijn::new(2, 8).unwrap();
        let deadline = Some(Instant::now() + std::time::Duration::from_millis(300));
        let out = heuristic(&g, 3, Goal::Longest { known: 0 }, 1, deadline, u64::MAX).unwrap();
        let s = out.sequence.unwrap();
        assert!(s.delta(8).unwrap() >= 3);
        assert!(s.len() >= 12, "{}", s.len());
    }
}
