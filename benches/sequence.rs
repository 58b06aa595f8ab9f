//! Sequence search and phasing speed, each against its baseline in the same run:
//! - `exact` (this crate) against the paper's Algorithm 1 (`bfs`) and against a
//!   plain incremental depth-first search without symmetry or bounds
//!   (`plain_dfs`, below), on the longest (8,2), (10,3) and smaller entries;
//! - phasing two K = 170 sequences against a brute-force double loop.

use codewheel::codebook::phase;
use codewheel::sequence::bfs::{bfs, DEFAULT_MAX_PATHS};
use codewheel::sequence::exact::{exact, ExactConfig, Goal};
use codewheel::sequence::heuristic::random_sequence;
use codewheel::sequence::{DeBruijn, Sequence};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;
use std::time::Duration;

/// Baseline: the longest cycle by depth-first search from each start (the
/// cycle's smallest vertex), with per-vertex blocked counts updated
/// incrementally, and no symmetry, bounds or parallelism.
fn plain_dfs(g: &DeBruijn, d: u32) -> usize {
    let balls: Vec<Vec<u32>> = (0..g.slots() as u32)
        .map(|v| {
            let mut b = Vec::new();
            if g.is_vertex(v) {
                g.for_each_in_ball(v, d - 1, &mut |w| b.push(w));
            }
            b
        })
        .collect();
    let mut blocked = vec![0u16; g.slots()];
    let mut best = 0;
    fn go(g: &DeBruijn, balls: &[Vec<u32>], blocked: &mut [u16], start: u32, tail: u32, len: usize, best: &mut usize) {
        let q = g.alphabet_size();
        for b in 0..q {
            let w = g.child(tail, b);
            if w == start && len >= g.window() {
                *best = (*best).max(len);
            } else if w > start && blocked[w as usize] == 0 {
                balls[w as usize].iter().for_each(|&x| blocked[x as usize] += 1);
                go(g, balls, blocked, start, w, len + 1, best);
                balls[w as usize].iter().for_each(|&x| blocked[x as usize] -= 1);
            }
        }
    }
    for start in g.vertices() {
        balls[start as usize].iter().for_each(|&x| blocked[x as usize] += 1);
        go(g, &balls, &mut blocked, start, start, 1, &mut best);
        balls[start as usize].iter().for_each(|&x| blocked[x as usize] -= 1);
    }
    best
}

fn longest(g: &DeBruijn, d: u32) -> usize {
    let config = ExactConfig { goal: Goal::Longest { known: 0 }, symmetry: true, deadline: None };
    exact(g, d, config).map(|o| o.sequence.map_or(0, |s| s.len())).unwrap_or(0)
}

fn search(c: &mut Criterion) {
    for (n, d, expect) in [(8usize, 2u32, 63usize), (10, 3, 62), (9, 3, 31), (7, 3, 14), (10, 4, 22)] {
        let g = DeBruijn::new(2, n).unwrap();
        assert_eq!(longest(&g, d), expect);
        assert_eq!(plain_dfs(&g, d), expect);
        let mut group = c.benchmark_group(format!("longest ({n},{d})"));
        group.sample_size(10).measurement_time(Duration::from_secs(4));
        group.bench_function("exact", |b| b.iter(|| black_box(longest(&g, d))));
        group.bench_function("plain_dfs", |b| b.iter(|| black_box(plain_dfs(&g, d))));
        group.bench_function("bfs", |b| b.iter(|| black_box(bfs(&g, d, None, None, DEFAULT_MAX_PATHS).map(|o| o.paths).unwrap_or(0))));
        group.finish();
    }
}

/// Baseline: every shift, every pair, windows compared symbol by symbol.
fn brute_force_phase(a: &Sequence, b: &Sequence, n: usize) -> (usize, u32) {
    let k = a.len();
    let dist = |s: &Sequence, i: usize, j: usize| (0..n).filter(|&t| s.at((i + t) as i64) != s.at((j + t) as i64)).count() as u32;
    let mut best = (0, 0, u64::MAX);
    for t in 0..k {
        let (mut min, mut sq) = (u32::MAX, 0u64);
        for i in 0..k {
            for j in i + 1..k {
                let v = dist(a, i, j) + dist(b, i + t, j + t);
                min = min.min(v);
                sq += u64::from(v * v);
            }
        }
        if min > best.1 || (min == best.1 && sq < best.2) {
            best = (t, min, sq);
        }
    }
    (best.0, best.1)
}

fn phasing(c: &mut Criterion) {
    let a = random_sequence(2, 10, 170, 1).unwrap();
    let b = random_sequence(2, 10, 170, 2).unwrap();
    let seqs = vec![a.clone(), b.clone()];
    assert_eq!(phase(&seqs, 10, None).unwrap().min_distance, brute_force_phase(&a, &b, 10).1);
    let mut group = c.benchmark_group("phase 2 x K=170");
    group.sample_size(10);
    group.bench_function(BenchmarkId::new("exhaustive", "ours"), |bch| bch.iter(|| black_box(phase(&seqs, 10, None).unwrap())));
    group.bench_function(BenchmarkId::new("exhaustive", "brute_force"), |bch| bch.iter(|| black_box(brute_force_phase(&a, &b, 10))));
    group.finish();
    let three: Vec<Sequence> = [1u64, 2, 3].iter().map(|&s| random_sequence(2, 8, 170, s).unwrap()).collect();
    let mut group = c.benchmark_group("phase 3 x K=170");
    group.sample_size(10);
    group.bench_function("exhaustive", |bch| bch.iter(|| black_box(phase(&three, 8, None).unwrap())));
    group.finish();
}

criterion_group!(benches, search, phasing);
criterion_main!(benches);
