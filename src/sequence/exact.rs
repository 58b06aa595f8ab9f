//! Depth-first branch and bound over the de Bruijn graph: finds the longest
//! `(n, d)`-sequence and proves it, or a cycle of an exact length.
//!
//! Where Algorithm 1 keeps every path and recomputes each path's distances,
//! this search keeps one path and, per vertex, the number of path vertices
//! within distance `< d` ("blocked"): adding or removing a vertex updates its
//! distance ball once, and a candidate is tested in O(1). On top of that:
//!
//! - canonical start: a cycle is found from its smallest vertex only;
//! - symmetry: complement (`a -> q-1-a`) and reversal map `(n,d)`-sequences to
//!   `(n,d)`-sequences, so only cycles whose smallest vertex is no larger than
//!   the smallest vertex of each of their three images are searched;
//! - bounds: the path can grow by at most the number of free vertices, and by
//!   at most one vertex per class of vertices sharing the first (or last)
//!   `n - d + 1` symbols (any two of a class are closer than `d`: the
//!   Singleton bound, kept per branch); every few levels, only free vertices
//!   reachable from the path's end that can still reach the start count.
//!
//! The [`Engine`] is shared with the randomised search in [`super::heuristic`].

use super::graph::{Balls, DeBruijn};
use super::Sequence;
use crate::error::{Error, Result};
use rand::seq::SliceRandom;
use rand::RngCore;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// How often (in path levels) the reachability bound is recomputed; it costs
/// a pass over the free vertices, the cheap counting bounds run at every node.
const REACH_EVERY: usize = 4;

/// How often (in nodes) the deadline is checked: an `Instant::now` per node
/// would cost more than the node.
const CLOCK_EVERY: u64 = 1 << 12;

/// What one run of the engine looks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Goal {
    /// The longest cycle (at least `n` long), beating `known` vertices.
    Longest { known: usize },
    /// Any cycle of exactly this length.
    Length(usize),
}

/// Outcome of an exact search.
#[derive(Clone, Debug)]
pub struct ExactOutcome {
    /// The best sequence found, if any.
    pub sequence: Option<Sequence>,
    /// Whether the search ran to completion: for [`Goal::Longest`], no longer
    /// cycle than `sequence` (or than `known`) exists; for [`Goal::Length`],
    /// no cycle of that length exists when `sequence` is `None`.
    pub complete: bool,
    /// Search nodes visited.
    pub nodes: u64,
}

/// Upper bound on the length of an `(n, d)`-sequence over `q` symbols: the
/// Singleton bound `q^(n-d+1)` (windows sharing their first `n-d+1` symbols
/// are closer than `d`). `0` when `d > n`.
pub fn upper_bound(q: u8, n: usize, d: u32) -> usize {
    if d as usize > n || d == 0 {
        return if d == 0 { (q as usize).pow(n as u32) } else { 0 };
    }
    (q as usize).pow((n + 1 - d as usize) as u32)
}

/// The depth-first search state: one path, the blocked counts and the
/// counting bounds, allocated once and reused across starts and restarts.
pub struct Engine<'g> {
    g: &'g DeBruijn,
    balls: Arc<Balls>,
    blocked: Vec<u16>,
    free: usize,
    prefix_shift: u32,
    prefix_free: Vec<u32>,
    prefix_classes: usize,
    suffix_mask: u32,
    suffix_free: Vec<u32>,
    suffix_classes: usize,
    stamp: Vec<u32>,
    level: Vec<u16>,
    prefix_stamp: Vec<u32>,
    suffix_stamp: Vec<u32>,
    generation: u32,
    queue: Vec<u32>,
    path: Vec<u32>,
    best: Vec<u32>,
    goal: Goal,
    min_len: usize,
    nodes: u64,
    node_limit: u64,
    deadline: Option<Instant>,
    stopped: bool,
    order: Vec<u8>,
    rng: Option<Box<dyn RngCore + 'g>>,
    shared: Option<&'g AtomicU64>,
    start_rank: u64,
    recorded: bool,
}

/// What the reachability pass found.
struct Reach {
    /// Most vertices the path can still add.
    room: usize,
    /// Fewest edges from the path's end back to its start.
    return_edges: usize,
}

/// The best (length, start) over parallel workers as one ordered integer:
/// longer wins, then the smaller start; rank `EXTERNAL` stands for a length
/// known before the search (from another method), which must be beaten.
fn shared_key(len: usize, rank: u64) -> u64 {
    ((len as u64) << 34) | rank
}
const EXTERNAL: u64 = 1 << 32;
fn start_rank(start: u32) -> u64 {
    u64::from(u32::MAX - start)
}

impl<'g> Engine<'g> {
    /// An engine for `(n, d)`-sequences on `g`.
    ///
    /// # Errors
    /// When `d` is 0 or larger than `n`, or the distance balls are too large.
    pub fn new(g: &'g DeBruijn, d: u32) -> Result<Self> {
        let n = g.window();
        if d == 0 || d as usize > n {
            return Err(Error::InvalidParameter(format!("distance d = {d} must be in 1..={n}")));
        }
        Ok(Engine::with_balls(g, d, Arc::new(Balls::new(g, d - 1)?)))
    }

    /// An engine that shares the distance balls (radius `d - 1`) of another.
    fn with_balls(g: &'g DeBruijn, d: u32, balls: Arc<Balls>) -> Self {
        let n = g.window();
        let slots = g.slots();
        let class_bits = g.bits() * (n as u32 + 1 - d);
        Engine {
            g,

            balls,
            blocked: vec![0; slots],
            free: 0,
            prefix_shift: g.bits() * (d - 1),
            prefix_free: vec![0; 1 << class_bits],
            prefix_classes: 0,
            suffix_mask: (1u32 << class_bits) - 1,
            suffix_free: vec![0; 1 << class_bits],
            suffix_classes: 0,
            stamp: vec![0; slots],
            level: vec![0; slots],
            prefix_stamp: vec![0; 1 << class_bits],
            suffix_stamp: vec![0; 1 << class_bits],
            generation: 0,
            queue: Vec::with_capacity(slots),
            path: Vec::new(),
            best: Vec::new(),
            goal: Goal::Longest { known: 0 },
            min_len: n,
            nodes: 0,
            node_limit: u64::MAX,
            deadline: None,
            stopped: false,
            order: (0..g.alphabet_size()).collect(),
            rng: None,
            shared: None,
            start_rank: 0,
            recorded: false,
        }
    }

    /// Stops the search at this instant (checked every few thousand nodes).
    pub fn set_deadline(&mut self, deadline: Option<Instant>) {
        self.deadline = deadline;
    }

    /// Tries children in a random order drawn from `rng` instead of `0..q`.
    pub fn set_rng(&mut self, rng: Option<Box<dyn RngCore + 'g>>) {
        self.rng = rng;
    }

    /// Nodes visited so far, over all runs.
    pub fn nodes(&self) -> u64 {
        self.nodes
    }

    /// Whether the last run stopped on its deadline or node limit.
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// The best cycle found so far (vertices in order), empty if none.
    pub fn best(&self) -> &[u32] {
        &self.best
    }

    /// Sets which vertices the path may use besides `start`, and resets the
    /// blocked counts and bounds.
    fn reset(&mut self, start: u32, allowed: impl Fn(u32) -> bool) {
        self.prefix_free.fill(0);
        self.suffix_free.fill(0);
        self.free = 0;
        for v in 0..self.g.slots() as u32 {
            let ok = v != start && self.g.is_vertex(v) && allowed(v);
            // A vertex the path may not use carries one permanent block, so
            // "free" is a single test and counts change exactly on 0 <-> 1.
            self.blocked[v as usize] = u16::from(!ok);
            if ok {
                self.free += 1;
                self.prefix_free[(v >> self.prefix_shift) as usize] += 1;
                self.suffix_free[(v & self.suffix_mask) as usize] += 1;
            }
        }
        self.prefix_classes = self.prefix_free.iter().filter(|&&c| c > 0).count();
        self.suffix_classes = self.suffix_free.iter().filter(|&&c| c > 0).count();
        self.path.clear();
    }

    fn block(&mut self, v: u32) {
        for &w in self.balls.of(v) {
            let b = &mut self.blocked[w as usize];
            *b += 1;
            if *b == 1 {
                self.free -= 1;
                let p = &mut self.prefix_free[(w >> self.prefix_shift) as usize];
                *p -= 1;
                if *p == 0 {
                    self.prefix_classes -= 1;
                }
                let s = &mut self.suffix_free[(w & self.suffix_mask) as usize];
                *s -= 1;
                if *s == 0 {
                    self.suffix_classes -= 1;
                }
            }
        }
    }

    fn unblock(&mut self, v: u32) {
        for &w in self.balls.of(v) {
            let b = &mut self.blocked[w as usize];
            *b -= 1;
            if *b == 0 {
                self.free += 1;
                let p = &mut self.prefix_free[(w >> self.prefix_shift) as usize];
                if *p == 0 {
                    self.prefix_classes += 1;
                }
                *p += 1;
                let s = &mut self.suffix_free[(w & self.suffix_mask) as usize];
                if *s == 0 {
                    self.suffix_classes += 1;
                }
                *s += 1;
            }
        }
    }

    #[inline]
    fn is_free(&self, v: u32) -> bool {
        self.blocked[v as usize] == 0
    }

    /// Free vertices that lie on some path from the end of the path back to
    /// its start through free vertices: the only ones a cycle can still use
    /// (counted, and counted by classes), with the fewest edges that such a
    /// return takes. `None` when the start cannot be reached at all.
    fn reachable_bound(&mut self) -> Option<Reach> {
        let g = self.g;
        let q = g.alphabet_size();
        let start = self.path[0];
        let tail = self.path[self.path.len() - 1];
        let high = g.bits() * (g.window() as u32 - 1);
        // Forward from the tail: stamp generation.
        self.generation = self.generation.wrapping_add(2);
        if self.generation < 2 {
            self.stamp.fill(0);
            self.prefix_stamp.fill(0);
            self.suffix_stamp.fill(0);
            self.generation = 2;
        }
        let fwd = self.generation;
        let both = fwd + 1;
        let mut closes = false;
        self.queue.clear();
        self.queue.push(tail);
        let mut head = 0;
        while head < self.queue.len() {
            let v = self.queue[head];
            head += 1;
            for b in 0..q {
                let w = g.child(v, b);
                if w == start {
                    closes = true;
                } else if self.is_free(w) && self.stamp[w as usize] != fwd {
                    self.stamp[w as usize] = fwd;
                    self.queue.push(w);
                }
            }
        }
        if !closes {
            return None;
        }
        // Backward from the start through forward-reached vertices.
        self.queue.clear();
        self.queue.push(start);
        let mut head = 0;
        let (mut count, mut prefixes, mut suffixes) = (0, 0, 0);
        self.level[start as usize] = 0;
        while head < self.queue.len() {
            let v = self.queue[head];
            head += 1;
            let next = self.level[v as usize] + 1;
            for a in 0..u32::from(q) {
                let w = (v >> g.bits()) | (a << high);
                if self.stamp[w as usize] == fwd {
                    self.stamp[w as usize] = both;
                    self.level[w as usize] = next;
                    count += 1;
                    let p = &mut self.prefix_stamp[(w >> self.prefix_shift) as usize];
                    if *p != fwd {
                        *p = fwd;
                        prefixes += 1;
                    }
                    let s = &mut self.suffix_stamp[(w & self.suffix_mask) as usize];
                    if *s != fwd {
                        *s = fwd;
                        suffixes += 1;
                    }
                    self.queue.push(w);
                }
            }
        }
        // Edges from the tail back to the start: one more than its best child.
        let return_edges = (0..q)
            .map(|b| g.child(tail, b))
            .filter(|&w| w == start || self.stamp[w as usize] == both)
            .map(|w| usize::from(if w == start { 0 } else { self.level[w as usize] }) + 1)
            .min()
            .unwrap_or(usize::MAX);
        Some(Reach { room: count.min(prefixes).min(suffixes), return_edges })
    }

    fn record(&mut self) {
        self.best.clear();
        self.best.extend_from_slice(&self.path);
        self.recorded = true;
        if let Goal::Longest { known } = &mut self.goal {
            *known = self.path.len();
            if let Some(shared) = self.shared {
                shared.fetch_max(shared_key(*known, self.start_rank), Ordering::Relaxed);
            }
        }
    }

    /// Raises the bar to what other workers found: a cycle as long as theirs
    /// still counts when this start is smaller (so the result does not
    /// depend on which worker was faster).
    fn sync_shared(&mut self) {
        let (Some(shared), Goal::Longest { known }) = (self.shared, &mut self.goal) else { return };
        let key = shared.load(Ordering::Relaxed);
        let (len, rank) = ((key >> 34) as usize, key & ((1 << 34) - 1));
        let bar = if self.start_rank > rank { len.saturating_sub(1) } else { len };
        *known = (*known).max(bar);
    }

    fn limit_reached(&mut self) -> bool {
        if self.nodes >= self.node_limit {
            self.stopped = true;
        } else if self.nodes.is_multiple_of(CLOCK_EVERY) {
            if self.deadline.is_some_and(|deadline| Instant::now() >= deadline) {
                self.stopped = true;
            }
            self.sync_shared();
        }
        self.stopped
    }

    /// The length the search must beat (longest) or reach (exact length).
    /// A cycle has at least `n` vertices, whatever the goal.
    fn needed(&self) -> usize {
        match self.goal {
            Goal::Longest { known } => known + 1,
            Goal::Length(k) => k,
        }
        .max(self.min_len)
    }

    fn done(&self) -> bool {
        self.stopped || matches!(self.goal, Goal::Length(k) if self.best.len() == k)
    }

    fn extend(&mut self) {
        self.nodes += 1;
        if self.limit_reached() {
            return;
        }
        let len = self.path.len();
        let tail = self.path[len - 1];
        let start = self.path[0];
        let q = self.g.alphabet_size();
        let closable = len >= self.min_len
            && match self.goal {
                Goal::Longest { known } => len > known,
                Goal::Length(k) => len == k,
            };
        if closable && (0..q).any(|b| self.g.child(tail, b) == start) {
            self.record();
            if self.done() {
                return;
            }
        }
        if let Goal::Length(k) = self.goal {
            if len >= k {
                return;
            }
        }
        let room = self.free.min(self.prefix_classes).min(self.suffix_classes);
        let needed = self.needed();
        if len + room < needed {
            return;
        }
        // Exact lengths must also plan the way back, so near the end the
        // reachability check runs at every level.
        let closing_in = match self.goal {
            Goal::Length(k) => k - len,
            Goal::Longest { .. } => usize::MAX,
        };
        if len.is_multiple_of(REACH_EVERY) || closing_in <= 2 * self.g.window() {
            // The pass below can cost thousands of nodes on a large graph:
            // the clock is cheap beside it.
            if self.deadline.is_some_and(|deadline| Instant::now() >= deadline) {
                self.stopped = true;
                return;
            }
            match self.reachable_bound() {
                Some(r) if len + r.room >= needed && r.return_edges <= closing_in.saturating_add(1) => {}
                _ => return,
            }
        }
        // A copy on the stack: the recursion below reuses `self.order`.
        let mut order = [0u8; crate::sequence::MAX_ALPHABET as usize];
        let order = &mut order[..q as usize];
        order.copy_from_slice(&self.order);
        if let Some(rng) = self.rng.as_mut() {
            // Random order, then least constraining first (the child that
            // blocks the fewest free vertices; ties stay random): on (10,2)
            // this takes restarts from cycles of about 168 to 175 in 5 s, and
            // finds exact lengths such as 170 in about a second.
            order.shuffle(rng);
            let cost = |b: u8| self.balls.of(self.g.child(tail, b)).iter().filter(|&&w| self.is_free(w)).count();
            order.sort_by_key(|&b| cost(b));
        }
        for &b in order.iter() {
            let w = self.g.child(tail, b);
            if !self.is_free(w) {
                continue;
            }
            self.path.push(w);
            self.block(w);
            self.extend();
            self.unblock(w);
            self.path.pop();
            if self.done() || len + self.free.min(self.prefix_classes).min(self.suffix_classes) < self.needed() {
                break;
            }
        }
    }

    /// Runs the search from `start` over the vertices `allowed` admits.
    /// Returns whether it ran to completion (not stopped by a limit).
    pub fn run_from(&mut self, start: u32, goal: Goal, node_budget: u64, allowed: impl Fn(u32) -> bool) -> bool {
        self.goal = match (goal, self.goal, self.shared) {
            // Alone, keep the best length of earlier runs as the bar to beat;
            // with other workers, the shared bar says what this start must beat.
            (Goal::Longest { known }, Goal::Longest { known: had }, None) => Goal::Longest { known: known.max(had) },
            (g, _, _) => g,
        };
        // Past the deadline, no new start: its reset alone is a pass over
        // the graph, and the clock is read only every CLOCK_EVERY nodes.
        if self.deadline.is_some_and(|deadline| Instant::now() >= deadline) {
            self.stopped = true;
            return false;
        }
        self.stopped = false;
        self.recorded = false;
        self.start_rank = start_rank(start);
        self.sync_shared();
        self.node_limit = self.nodes.saturating_add(node_budget);
        self.reset(start, allowed);
        self.path.push(start);
        self.block(start);
        self.extend();
        self.unblock(start);
        self.path.clear();
        !self.stopped
    }

    /// Sequence of the best cycle found.
    pub fn best_sequence(&self) -> Option<Sequence> {
        (!self.best.is_empty()).then(|| self.g.cycle_to_sequence(&self.best).ok()).flatten()
    }
}

/// Exact search configuration.
#[derive(Clone, Copy, Debug)]
pub struct ExactConfig {
    /// Search for this goal.
    pub goal: Goal,
    /// Use the complement and reversal symmetries.
    pub symmetry: bool,
    /// Stop at this instant, reporting the search as incomplete.
    pub deadline: Option<Instant>,
}

/// Runs the exact search on `g` for distance `d`.
///
/// # Errors
/// On invalid `d` or a graph too large for the search's arrays.
pub fn exact(g: &DeBruijn, d: u32, config: ExactConfig) -> Result<ExactOutcome> {
    let q = g.alphabet_size();
    let n = g.window();
    // d = 1, longest: a de Bruijn sequence meets the bound q^n.
    if d == 1 && matches!(config.goal, Goal::Longest { .. }) {
        let seq = de_bruijn(q, n)?;
        return Ok(ExactOutcome { sequence: Some(seq), complete: true, nodes: 0 });
    }
    let bound = upper_bound(q, n, d);
    let csum = g.complement_sum();
    let reverse: Vec<u32> = (0..g.slots() as u32).map(|v| g.reverse(v)).collect();
    let sym_ok = |start: u32, v: u32| {
        let r = reverse[v as usize];
        v <= csum - start && r >= start && r <= csum - start
    };
    let starts: Vec<u32> = g.vertices().filter(|&s| !config.symmetry || sym_ok(s, s)).collect();
    let symmetry = config.symmetry;
    // Searches one start; false when stopped by the deadline.
    let run = |engine: &mut Engine, start: u32| -> bool {
        // Every vertex of the cycle is at least `start`: too few are left.
        engine.goal = config.goal;
        engine.start_rank = start_rank(start);
        engine.sync_shared();
        if (g.slots() - start as usize) < engine.needed() {
            engine.recorded = false;
            return true;
        }
        let allowed = |v: u32| v > start && (!symmetry || sym_ok(start, v));
        // The room bound at the first node prunes the rest (run_from resets
        // the arrays and sets the bar itself).
        engine.run_from(start, config.goal, u64::MAX, allowed)
    };
    match config.goal {
        Goal::Length(_) => {
            // In order, so the first start with a cycle gives the answer.
            let mut engine = Engine::new(g, d)?;
            engine.set_deadline(config.deadline);
            let mut complete = true;
            for &start in &starts {
                if !run(&mut engine, start) {
                    complete = false;
                    break;
                }
                if engine.done() {
                    break;
                }
            }
            Ok(ExactOutcome { sequence: engine.best_sequence(), complete, nodes: engine.nodes() })
        }
        Goal::Longest { known } => {
            // Starts in parallel; the shared bar keeps the answer the one a
            // sequential search would give (longest, then smallest start).
            let shared = AtomicU64::new(shared_key(known, EXTERNAL));
            if known >= bound {
                return Ok(ExactOutcome { sequence: None, complete: true, nodes: 0 });
            }
            let template = Engine::new(g, d)?;
            let results: Vec<(u64, Vec<u32>, u64, bool)> = starts
                .par_iter()
                .map_init(
                    || {
                        let mut e = Engine::with_balls(g, d, Arc::clone(&template.balls));
                        e.set_deadline(config.deadline);
                        e.shared = Some(&shared);
                        e
                    },
                    |engine, &start| {
                        if (shared.load(Ordering::Relaxed) >> 34) as usize >= bound {
                            return (0, Vec::new(), 0, true);
                        }
                        let before = engine.nodes();
                        let finished = run(engine, start);
                        let nodes = engine.nodes() - before;
                        if engine.recorded {
                            (shared_key(engine.best.len(), start_rank(start)), engine.best.clone(), nodes, finished)
                        } else {
                            (0, Vec::new(), nodes, finished)
                        }
                    },
                )
                .collect();
            let complete = results.iter().all(|r| r.3);
            let nodes = results.iter().map(|r| r.2).sum();
            let best = results.into_iter().filter(|r| !r.1.is_empty()).max_by_key(|r| r.0);
            let sequence = best.and_then(|r| g.cycle_to_sequence(&r.1).ok());
            Ok(ExactOutcome { sequence, complete, nodes })
        }
    }
}

/// The lexicographically least de Bruijn sequence of order `n` over `q`
/// symbols (the FKM algorithm: Lyndon words of lengths dividing `n`).
///
/// # Errors
/// When `q^n` exceeds 2^24.
pub fn de_bruijn(q: u8, n: usize) -> Result<Sequence> {
    let total = (q as u64).checked_pow(n as u32).unwrap_or(u64::MAX);
    if total > 1 << 24 {
        return Err(Error::InvalidParameter(format!("de Bruijn sequence of {q}^{n} symbols is too long")));
    }
    let mut a = vec![0u8; n + 1];
    let mut out = Vec::with_capacity(total as usize);
    fkm(1, 1, n, q, &mut a, &mut out);
    Sequence::new(q, out)
}

fn fkm(t: usize, p: usize, n: usize, q: u8, a: &mut [u8], out: &mut Vec<u8>) {
    if t > n {
        if n.is_multiple_of(p) {
            out.extend_from_slice(&a[1..=p]);
        }
        return;
    }
    a[t] = a[t - p];
    fkm(t + 1, p, n, q, a, out);
    for j in a[t - p] + 1..q {
        a[t] = j;
        fkm(t + 1, t, n, q, a, out);
    }
}

/// Random child orders for the engine from a seeded generator.
pub(crate) fn boxed_rng<'a>(rng: impl RngCore + 'a) -> Option<Box<dyn RngCore + 'a>> {
    Some(Box::new(rng))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn longest(q: u8, n: usize, d: u32, symmetry: bool) -> ExactOutcome {
        let g = DeBruijn::new(q, n).unwrap();
        exact(&g, d, ExactConfig { goal: Goal::Longest { known: 0 }, symmetry, deadline: None }).unwrap()
    }

    #[test]
    fn de_bruijn_sequences_have_every_window_once() {
        for (q, n) in [(2u8, 5usize), (3, 3), (4, 2)] {
            let s = de_bruijn(q, n).unwrap();
            assert_eq!(s.len(), (q as usize).pow(n as u32));
            assert_eq!(s.delta(n), Some(1));
        }
    }

    #[test]
    fn small_table_entries_are_proven() {
        for (n, d, k) in [(3, 2, 3), (4, 2, 4), (5, 2, 10), (6, 2, 15), (6, 3, 7), (7, 3, 14), (7, 4, 7)] {
            let out = longest(2, n, d, true);
            let seq = out.sequence.expect("found");
            assert!(out.complete);
            assert_eq!(seq.len(), k, "({n},{d})");
            assert!(seq.delta(n).unwrap() >= d);
        }
    }

    #[test]
    fn symmetry_does_not_change_the_maximum() {
        for (q, n, d) in [(2u8, 6usize, 2u32), (2, 7, 3), (3, 4, 2), (3, 4, 3)] {
            let a = longest(q, n, d, true);
            let b = longest(q, n, d, false);
            assert_eq!(a.sequence.map(|s| s.len()), b.sequence.map(|s| s.len()), "q={q} ({n},{d})");
        }
    }

    #[test]
    fn exact_length_finds_or_refutes() {
        let g = DeBruijn::new(2, 6).unwrap();
        let cfg = |k| ExactConfig { goal: Goal::Length(k), symmetry: true, deadline: None };
        let found = exact(&g, 2, cfg(12)).unwrap();
        let s = found.sequence.unwrap();
        assert_eq!(s.len(), 12);
        assert!(s.delta(6).unwrap() >= 2);
        let none = exact(&g, 2, cfg(16)).unwrap();
        assert!(none.sequence.is_none() && none.complete);
    }
}
