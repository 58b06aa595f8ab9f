//! The front door of the sequence search: one configuration, one of the
//! methods (or `auto`, the best of them within a time limit), and a result
//! that is re-verified before it is returned.

use super::bfs::{bfs, DEFAULT_MAX_PATHS};
use super::exact::{exact, upper_bound, ExactConfig, Goal};
use super::graph::DeBruijn;
use super::heuristic::heuristic;
use super::lfsr::lfsr;
use super::Sequence;
use crate::error::{Error, Result};
use std::fmt;
use std::str::FromStr;
use std::time::{Duration, Instant};

/// Default time limit of a search.
pub const DEFAULT_TIME_LIMIT: Duration = Duration::from_secs(10);

/// Share of an `auto` search's time given to the exact search before the
/// randomised one takes over (the exact search is the only one that proves).
const AUTO_EXACT_SHARE: f64 = 0.6;

/// Search methods (`--method`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's Algorithm 1.
    Bfs,
    /// Depth-first branch and bound; proves maxima.
    Exact,
    /// Linear recurrences (q prime).
    Lfsr,
    /// Randomised restarts.
    Heuristic,
    /// The best of the others within the time limit.
    Auto,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Bfs => "bfs",
            Method::Exact => "exact",
            Method::Lfsr => "lfsr",
            Method::Heuristic => "heuristic",
            Method::Auto => "auto",
        })
    }
}

impl FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "bfs" => Method::Bfs,
            "exact" => Method::Exact,
            "lfsr" => Method::Lfsr,
            "heuristic" => Method::Heuristic,
            "auto" => Method::Auto,
            _ => {
                let choices = "bfs, exact, lfsr, heuristic, auto".into();
                return Err(Error::Unknown { what: "method", given: s.into(), choices });
            }
        })
    }
}

/// What to search for.
#[derive(Clone, Debug)]
pub struct SearchConfig {
    /// Alphabet size `q`.
    pub alphabet_size: u8,
    /// Window length `n`.
    pub window: usize,
    /// Minimum distance `d`.
    pub min_distance: u32,
    /// A cycle of exactly this length, or (None) the longest.
    pub length: Option<usize>,
    /// Method.
    pub method: Method,
    /// Wall-clock limit.
    pub time_limit: Duration,
    /// Seed of the randomised parts.
    pub seed: u64,
}

impl SearchConfig {
    /// The longest binary `(n, d)`-sequence with `auto` and the default limit.
    pub fn longest(window: usize, min_distance: u32) -> Self {
        SearchConfig { alphabet_size: 2, window, min_distance, length: None, method: Method::Auto, time_limit: DEFAULT_TIME_LIMIT, seed: 0 }
    }
}

/// A verified search result.
#[derive(Clone, Debug)]
pub struct SearchResult {
    /// The sequence: `delta(sequence, n) >= d`, checked.
    pub sequence: Sequence,
    /// `delta(sequence, n)`, which may exceed the `d` asked for.
    pub delta: u32,
    /// The method that produced the sequence.
    pub method: Method,
    /// Whether no longer `(n, d)`-sequence exists (longest searches only).
    pub proven_optimal: bool,
    /// The Singleton bound `q^(n-d+1)`.
    pub upper_bound: usize,
    /// Wall-clock time spent.
    pub elapsed: Duration,
    /// What each method did, for the log.
    pub notes: Vec<String>,
}

struct Best {
    seq: Option<(Sequence, Method)>,
    proven: bool,
    notes: Vec<String>,
}

impl Best {
    fn offer(&mut self, seq: Option<Sequence>, method: Method) {
        if let Some(s) = seq {
            if self.seq.as_ref().is_none_or(|(b, _)| s.len() > b.len()) {
                self.seq = Some((s, method));
            }
        }
    }
    fn len(&self) -> usize {
        self.seq.as_ref().map_or(0, |(s, _)| s.len())
    }
}

/// Runs the search `config` describes.
///
/// # Errors
/// On invalid parameters, when nothing is found (with the reason: proven
/// impossible, or the time limit), or when a method's result fails
/// re-verification (a bug, reported rather than returned).
pub fn search(config: &SearchConfig) -> Result<SearchResult> {
    let started = Instant::now();
    let deadline = started + config.time_limit;
    let (q, n, d) = (config.alphabet_size, config.window, config.min_distance);
    let g = DeBruijn::new(q, n)?;
    if d == 0 || d as usize > n {
        return Err(Error::InvalidParameter(format!("distance d = {d} must be in 1..={n}")));
    }
    let bound = upper_bound(q, n, d);
    if let Some(k) = config.length {
        if k < n || k > bound {
            return Err(Error::InvalidParameter(format!("length {k} must be between n = {n} and the Singleton bound q^(n-d+1) = {bound}")));
        }
    }
    let goal = config.length.map_or(Goal::Longest { known: 0 }, Goal::Length);
    let mut best = Best { seq: None, proven: false, notes: Vec::new() };
    let lfsr_ok = (2..=7).contains(&q) && [2, 3, 5, 7].contains(&q);
    match config.method {
        Method::Bfs => {
            let out = bfs(&g, d, config.length, Some(deadline), DEFAULT_MAX_PATHS)?;
            best.notes.push(format!("bfs: {} paths, {} cycles, complete: {}", out.paths, out.cycles, out.complete));
            best.proven = out.complete && config.length.is_none();
            if out.complete && out.sequence.is_none() {
                return Err(impossible(n, d, config.length));
            }
            best.offer(out.sequence, Method::Bfs);
        }
        Method::Exact => run_exact(&g, d, goal, deadline, &mut best)?,
        Method::Lfsr => {
            let out = lfsr(q, n, d, config.length, Some(deadline))?;
            best.offer(out.map(|l| l.sequence), Method::Lfsr);
        }
        Method::Heuristic => {
            let out = heuristic(&g, d, goal, config.seed, Some(deadline), u64::MAX)?;
            best.notes.push(format!("heuristic: {} restarts, {} nodes", out.restarts, out.nodes));
            best.offer(out.sequence, Method::Heuristic);
        }
        Method::Auto => {
            let share = started + config.time_limit.mul_f64(AUTO_EXACT_SHARE);
            match config.length {
                None => {
                    if lfsr_ok {
                        let out = lfsr(q, n, d, None, Some(share))?;
                        best.offer(out.map(|l| l.sequence), Method::Lfsr);
                    }
                    let known = best.len();
                    run_exact(&g, d, Goal::Longest { known }, share, &mut best)?;
                    if !best.proven && best.len() < bound {
                        let out = heuristic(&g, d, Goal::Longest { known: best.len() }, config.seed, Some(deadline), u64::MAX)?;
                        best.notes.push(format!("heuristic: {} restarts, {} nodes", out.restarts, out.nodes));
                        best.offer(out.sequence, Method::Heuristic);
                    }
                }
                Some(_) => {
                    // Seeded first, so different seeds give different sequences;
                    // the exact search then settles whether one exists at all.
                    let out = heuristic(&g, d, goal, config.seed, Some(share), u64::MAX)?;
                    best.notes.push(format!("heuristic: {} restarts, {} nodes", out.restarts, out.nodes));
                    best.offer(out.sequence, Method::Heuristic);
                    if best.seq.is_none() {
                        run_exact(&g, d, goal, deadline, &mut best)?;
                    }
                }
            }
        }
    }
    let elapsed = started.elapsed();
    let Some((sequence, method)) = best.seq else {
        return Err(Error::NotFound(format!(
            "no ({n},{d})-sequence{} over {q} symbols found with {} within {:.1} s",
            config.length.map(|k| format!(" of length {k}")).unwrap_or_default(),
            config.method,
            config.time_limit.as_secs_f64()
        )));
    };
    let delta = sequence.delta(n).unwrap_or(0);
    let length_ok = config.length.is_none_or(|k| k == sequence.len());
    if delta < d || !length_ok || sequence.len() < n {
        return Err(Error::InvalidSequence(format!(
            "internal error: {method} returned a sequence of length {} with delta {delta}, asked ({n},{d})",
            sequence.len()
        )));
    }
    let proven_optimal = config.length.is_none() && (best.proven || sequence.len() == bound);
    Ok(SearchResult { sequence, delta, method, proven_optimal, upper_bound: bound, elapsed, notes: best.notes })
}

fn impossible(n: usize, d: u32, length: Option<usize>) -> Error {
    Error::NotFound(format!(
        "no ({n},{d})-sequence{} exists (the search was exhaustive)",
        length.map(|k| format!(" of length {k}")).unwrap_or_default()
    ))
}

fn run_exact(g: &DeBruijn, d: u32, goal: Goal, deadline: Instant, best: &mut Best) -> Result<()> {
    let out = exact(g, d, ExactConfig { goal, symmetry: true, deadline: Some(deadline) })?;
    best.notes.push(format!("exact: {} nodes, complete: {}", out.nodes, out.complete));
    if out.complete {
        match goal {
            Goal::Longest { .. } => best.proven = true,
            Goal::Length(k) if out.sequence.is_none() => return Err(impossible(g.window(), d, Some(k))),
            Goal::Length(_) => {}
        }
        if matches!(goal, Goal::Longest { known: 0 }) && out.sequence.is_none() {
            return Err(impossible(g.window(), d, None));
        }
    }
    best.offer(out.sequence, Method::Exact);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_proves_small_entries() {
        let r = search(&SearchConfig::longest(8, 2)).unwrap();
        assert_eq!(r.sequence.len(), 63);
        assert!(r.proven_optimal);
    }

    #[test]
    fn impossible_requests_are_errors() {
        assert!(search(&SearchConfig::longest(3, 3)).is_err());
        let mut c = SearchConfig::longest(6, 2);
        c.length = Some(40);
        assert!(search(&c).is_err());
        c.length = Some(16);
        c.method = Method::Exact;
        let e = search(&c).unwrap_err().to_string();
        assert!(e.contains("exhaustive"), "{e}");
    }
}
