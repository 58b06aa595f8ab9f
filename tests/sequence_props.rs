//! Property tests of the sequence search and the phasing: every result
//! satisfies its claims, the fast methods agree with the paper's Algorithm 1
//! where both finish, and phasing equals a brute-force reference.

use codewheel::codebook::phase;
use codewheel::sequence::bfs::{bfs, DEFAULT_MAX_PATHS};
use codewheel::sequence::exact::{exact, upper_bound, ExactConfig, Goal};
use codewheel::sequence::heuristic::random_sequence;
use codewheel::sequence::{search, DeBruijn, Method, SearchConfig, Sequence};
use codewheel::Error;
use proptest::prelude::*;
use std::time::Duration;

fn small_instance() -> impl Strategy<Value = (u8, usize, u32)> {
    prop_oneof![
        (3usize..=7, 1u32..=4).prop_map(|(n, d)| (2u8, n, d)),
        (2usize..=4, 1u32..=3).prop_map(|(n, d)| (3u8, n, d)),
        (2usize..=3, 1u32..=2).prop_map(|(n, d)| (4u8, n, d)),
    ]
}

fn method() -> impl Strategy<Value = Method> {
    prop::sample::select(vec![Method::Bfs, Method::Exact, Method::Lfsr, Method::Heuristic, Method::Auto])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// Whatever a method returns is an (n, d)-sequence of the claimed length.
    #[test]
    fn every_method_satisfies_its_claims((q, n, d) in small_instance(), method in method(), seed in any::<u64>(), fixed in any::<bool>()) {
        prop_assume!(d as usize <= n);
        // Algorithm 1 enumerates every path: keep it to graphs it finishes.
        prop_assume!(method != Method::Bfs || d >= 2 || n <= 4);
        let bound = upper_bound(q, n, d);
        let length = (fixed && bound >= n).then(|| n + (seed as usize % (bound - n + 1)));
        let config = SearchConfig {
            alphabet_size: q, window: n, min_distance: d, length, method,
            time_limit: Duration::from_millis(300), seed,
        };
        match search(&config) {
            Ok(r) => {
                prop_assert!(r.sequence.delta(n).unwrap() >= d);
                prop_assert_eq!(r.delta, r.sequence.delta(n).unwrap());
                prop_assert!(r.sequence.len() >= n && r.sequence.len() <= bound);
                if let Some(k) = length {
                    prop_assert_eq!(r.sequence.len(), k);
                }
                prop_assert_eq!(r.sequence.alphabet_size(), q);
            }
            Err(Error::NotFound(_)) | Err(Error::InvalidParameter(_)) => {}
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }

    /// For an exact length, the exact search finds a cycle exactly when Algorithm 1 does.
    #[test]
    fn exact_length_agrees_with_bfs(n in 4usize..=6, d in 2u32..=3, k_off in 0usize..12) {
        let g = DeBruijn::new(2, n).unwrap();
        let k = n + k_off;
        let b = bfs(&g, d, Some(k), None, DEFAULT_MAX_PATHS).unwrap();
        prop_assert!(b.complete);
        let e = exact(&g, d, ExactConfig { goal: Goal::Length(k), symmetry: true, deadline: None }).unwrap();
        prop_assert!(e.complete);
        prop_assert_eq!(b.sequence.is_some(), e.sequence.is_some(), "({},{}) K={}", n, d, k);
        if let Some(s) = e.sequence {
            prop_assert_eq!(s.len(), k);
            prop_assert!(s.delta(n).unwrap() >= d);
        }
    }

    /// Phasing two or three sequences scores the same as trying every shift.
    #[test]
    fn phasing_equals_brute_force(k in 8usize..=20, m in 2usize..=3, seed in any::<u64>()) {
        let n = 5;
        let seqs: Vec<Sequence> = (0..m).map(|l| random_sequence(2, n, k, seed.wrapping_add(l as u64)).unwrap()).collect();
        let got = phase(&seqs, n, None).unwrap();
        prop_assert!(got.exhaustive);
        prop_assert_eq!(got.phases[0], 0);
        let mut best = (0u32, u64::MAX);
        for c in 0..k.pow(m as u32 - 1) {
            let phases: Vec<usize> = std::iter::once(0).chain((1..m).map(|l| c / k.pow(l as u32 - 1) % k)).collect();
            let s = score(&seqs, n, &phases);
            if s.0 > best.0 || (s.0 == best.0 && s.1 < best.1) {
                best = s;
            }
        }
        prop_assert_eq!(score(&seqs, n, &got.phases), best);
        prop_assert_eq!(got.min_distance, best.0);
    }
}

/// (minimum, sum of squares) of the summed window distances under `phases`.
fn score(seqs: &[Sequence], n: usize, phases: &[usize]) -> (u32, u64) {
    let k = seqs[0].len();
    let (mut min, mut sq) = (u32::MAX, 0u64);
    for i in 0..k {
        for j in i + 1..k {
            let s: u32 = seqs
                .iter()
                .zip(phases)
                .map(|(seq, &p)| (0..n).filter(|&t| seq.at((i + p + t) as i64) != seq.at((j + p + t) as i64)).count() as u32)
                .sum();
            min = min.min(s);
            sq += u64::from(s * s);
        }
    }
    (min, sq)
}

/// The longest sequence: exact and Algorithm 1 agree on every instance both finish.
#[test]
fn exact_agrees_with_bfs_on_the_longest() {
    let instances = [
        (2u8, 3usize, 2u32),
        (2, 4, 2),
        (2, 5, 2),
        (2, 6, 2),
        (2, 6, 3),
        (2, 7, 2),
        (2, 7, 3),
        (2, 7, 4),
        (2, 8, 3),
        (2, 8, 4),
        (2, 9, 3),
        (2, 9, 4),
        (3, 3, 2),
        (3, 4, 2),
        (3, 4, 3),
        (4, 3, 2),
    ];
    for (q, n, d) in instances {
        let g = DeBruijn::new(q, n).unwrap();
        let b = bfs(&g, d, None, None, DEFAULT_MAX_PATHS).unwrap();
        assert!(b.complete);
        let e = exact(&g, d, ExactConfig { goal: Goal::Longest { known: 0 }, symmetry: true, deadline: None }).unwrap();
        assert!(e.complete);
        assert_eq!(b.sequence.map(|s| s.len()), e.sequence.map(|s| s.len()), "q={q} ({n},{d})");
    }
}
