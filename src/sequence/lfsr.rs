//! Sequences of linear recurrences over GF(q), q prime: m-sequences and the
//! other cycles of linear feedback shift registers.
//!
//! For a recurrence `s[t+k] = c_0 s[t] + ... + c_{k-1} s[t+k-1]` (mod q,
//! `c_0 != 0`), the windows of length `n > k` of all its solutions form a
//! linear code of dimension `k`. The difference of two windows of one cycle
//! is a window of another solution, so every cycle's `delta` is at least the
//! code's minimum weight. A primitive recurrence of degree `k` has a single
//! non-zero cycle of period `q^k - 1` (the m-sequence): when its windows of
//! length `n` have weight `>= d`, it is an `(n, d)`-sequence. For `q = 2` the
//! de Bruijn-like extension (one more 0 in the longest run of zeros) is tried
//! as well.

use super::Sequence;
use crate::error::{Error, Result};
use std::time::Instant;

/// Most states a register may have (`q^k`): the enumeration is `O(q^(2k) n)`.
const MAX_STATES: usize = 1 << 12;

/// A sequence found by [`lfsr`], with the recurrence it came from.
#[derive(Clone, Debug)]
pub struct LfsrSequence {
    /// The sequence.
    pub sequence: Sequence,
    /// Feedback coefficients `c_0 .. c_{k-1}`.
    pub coefficients: Vec<u8>,
    /// Whether the sequence is the m-sequence extended by one symbol.
    pub extended: bool,
}

fn is_prime(q: u8) -> bool {
    q >= 2 && (2..q).all(|p| !q.is_multiple_of(p))
}

/// Longest cycle of the register (`None` for the zero state only).
fn longest_cycle(q: u32, coef: &[u32], visited: &mut [bool]) -> Vec<u8> {
    let k = coef.len();
    let states = visited.len();
    visited.fill(false);
    let mut best: Vec<u8> = Vec::new();
    // State as an integer: digit i (weight q^i) is s[t+i].
    let step = |state: usize| -> usize {
        let mut acc = 0u32;
        let mut x = state;
        for c in coef {
            acc += c * (x as u32 % q);
            x /= q as usize;
        }
        state / q as usize + (acc % q) as usize * (q as usize).pow(k as u32 - 1)
    };
    for s0 in 1..states {
        if visited[s0] {
            continue;
        }
        let mut cycle = Vec::new();
        let mut s = s0;
        while !visited[s] {
            visited[s] = true;
            cycle.push((s % q as usize) as u8);
            s = step(s);
        }
        if s == s0 && cycle.len() > best.len() {
            best = cycle;
        }
    }
    best
}

/// Minimum weight of the non-zero windows of length `n` over all solutions.
fn code_min_weight(q: u32, coef: &[u32], n: usize) -> usize {
    let k = coef.len();
    let states = (q as usize).pow(k as u32);
    let mut window = vec![0u32; n];
    let mut best = n;
    for s0 in 1..states {
        let mut x = s0;
        for w in window.iter_mut().take(k) {
            *w = x as u32 % q;
            x /= q as usize;
        }
        for t in k..n {
            window[t] = (0..k).map(|i| coef[i] * window[t - k + i]).sum::<u32>() % q;
        }
        best = best.min(window.iter().filter(|&&v| v != 0).count());
        if best == 0 {
            break;
        }
    }
    best
}

/// The longest `(n, d)`-sequence over `q` symbols (q prime) from a linear
/// recurrence of degree `< n`, or one of exactly `length` when given.
/// `None` when no recurrence of the searched degrees qualifies.
///
/// # Errors
/// When `q` is not prime.
pub fn lfsr(q: u8, n: usize, d: u32, length: Option<usize>, deadline: Option<Instant>) -> Result<Option<LfsrSequence>> {
    if !is_prime(q) {
        return Err(Error::InvalidParameter(format!("lfsr sequences need a prime alphabet size, not {q}")));
    }
    let qu = u32::from(q);
    let mut best: Option<LfsrSequence> = None;
    for k in (1..n).rev() {
        let states = match (q as usize).checked_pow(k as u32) {
            Some(s) if s <= MAX_STATES => s,
            _ => continue,
        };
        if length.is_none() && best.as_ref().is_some_and(|b| b.sequence.len() >= states) {
            break;
        }
        let mut visited = vec![false; states];
        let polys = (q as usize - 1) * states / q as usize;
        for index in 0..polys {
            if deadline.is_some_and(|t| Instant::now() >= t) {
                return Ok(best);
            }
            // c_0 in 1..q, the rest any digit.
            let mut coef = Vec::with_capacity(k);
            coef.push(1 + (index % (q as usize - 1)) as u32);
            let mut x = index / (q as usize - 1);
            for _ in 1..k {
                coef.push((x % q as usize) as u32);
                x /= q as usize;
            }
            if code_min_weight(qu, &coef, n) < d as usize {
                continue;
            }
            let cycle = longest_cycle(qu, &coef, &mut visited);
            let coefficients: Vec<u8> = coef.iter().map(|&c| c as u8).collect();
            let mut candidates = vec![(cycle.clone(), false)];
            if q == 2 {
                candidates.push((extend_zero_run(&cycle), true));
            }
            for (symbols, extended) in candidates {
                let len = symbols.len();
                let fits = match length {
                    Some(want) => len == want,
                    None => len >= n && best.as_ref().is_none_or(|b| len > b.sequence.len()),
                };
                if !fits {
                    continue;
                }
                let seq = Sequence::new(q, symbols)?;
                if seq.delta(n).is_some_and(|delta| delta >= d) {
                    best = Some(LfsrSequence { sequence: seq, coefficients: coefficients.clone(), extended });
                    if length.is_some() {
                        return Ok(best);
                    }
                }
            }
        }
    }
    Ok(best)
}

/// The cycle with one more 0 in its longest run of zeros.
fn extend_zero_run(cycle: &[u8]) -> Vec<u8> {
    let k = cycle.len();
    let (mut best_end, mut best_run) = (0, 0);
    // Start after a 1 so that runs do not wrap.
    let Some(first_one) = cycle.iter().position(|&b| b == 1) else {
        return cycle.to_vec();
    };
    let mut run = 0;
    for t in 1..=k {
        let i = (first_one + t) % k;
        if cycle[i] == 0 {
            run += 1;
            if run > best_run {
                best_run = run;
                best_end = i;
            }
        } else {
            run = 0;
        }
    }
    let mut out = cycle.to_vec();
    out.insert(best_end, 0);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn m_sequences_reach_the_lfsr_lengths() {
        // Degree-k m-sequences read through windows of n = k + 2 give (n,2) of 2^k - 1 (or 2^k).
        for (n, want) in [(7usize, 31usize), (8, 63), (9, 127), (10, 255)] {
            let found = lfsr(2, n, 2, None, None).unwrap().unwrap();
            assert!(found.sequence.len() >= want, "({n},2): {}", found.sequence.len());
            assert!(found.sequence.delta(n).unwrap() >= 2);
        }
    }

    #[test]
    fn ternary_recurrences_work() {
        let found = lfsr(3, 4, 2, None, None).unwrap().unwrap();
        assert!(found.sequence.delta(4).unwrap() >= 2);
        assert!(found.sequence.len() >= 8);
        assert!(lfsr(4, 4, 2, None, None).is_err());
    }
}
