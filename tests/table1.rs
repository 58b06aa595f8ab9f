//! The paper's Table 1 (maximum length of binary (n,d)-sequences): every
//! exact entry reproduced and proven, the open entries improved, and the
//! rows for n = 11 and 12 filled with verified sequences.

use codewheel::sequence::table::table;
use codewheel::sequence::{search, Method, SearchConfig};
use std::time::Duration;

/// (n, d, maximum length) as printed in Table 1.
const EXACT: &[(usize, u32, usize)] = &[
    (3, 1, 8),
    (3, 2, 3),
    (4, 1, 16),
    (4, 2, 4),
    (5, 1, 32),
    (5, 2, 10),
    (6, 1, 64),
    (6, 2, 15),
    (6, 3, 7),
    (7, 1, 128),
    (7, 2, 31),
    (7, 3, 14),
    (7, 4, 7),
    (8, 1, 256),
    (8, 2, 63),
    (8, 3, 16),
    (8, 4, 8),
    (9, 1, 512),
    (9, 3, 31),
    (9, 4, 11),
    (10, 1, 1024),
    (10, 3, 62),
    (10, 4, 22),
];

#[test]
fn exact_entries_are_reproduced_and_proven() {
    for &(n, d, k) in EXACT {
        let mut config = SearchConfig::longest(n, d);
        config.method = Method::Exact;
        config.time_limit = Duration::from_secs(60);
        let r = search(&config).unwrap();
        assert_eq!(r.sequence.len(), k, "({n},{d})");
        assert!(r.proven_optimal, "({n},{d}) not proven");
        assert!(r.sequence.delta(n).unwrap() >= d);
    }
}

#[test]
fn open_entries_beat_the_paper() {
    // The paper gives (9,2) >= 100 and (10,2) >= 188.
    for (n, want) in [(9, 127), (10, 255)] {
        let mut config = SearchConfig::longest(n, 2);
        config.time_limit = Duration::from_secs(2);
        let r = search(&config).unwrap();
        assert!(r.sequence.len() >= want, "({n},2): {}", r.sequence.len());
        assert!(r.sequence.delta(n).unwrap() >= 2);
    }
}

#[test]
fn rows_11_and_12_are_filled_with_verified_sequences() {
    let ns = [11, 12];
    let ds = [1, 2, 3, 4, 5];
    let cells = table(2, &ns, &ds, Duration::from_millis(800), 0, |_| {});
    assert_eq!(cells.len(), 10);
    for c in &cells {
        let k = c.length.unwrap_or_else(|| panic!("({},{}) empty", c.n, c.d));
        let s = codewheel::sequence::Sequence::parse(2, c.sequence.as_deref().unwrap()).unwrap();
        assert_eq!(s.len(), k);
        assert!(s.delta(c.n).unwrap() >= c.d, "({},{})", c.n, c.d);
        // No row may fall below the row above it: an (n,d)-sequence read through n+1 is an (n+1,d) one.
        if let Some(up) = cells.iter().find(|u| u.n == c.n - 1 && u.d == c.d) {
            assert!(k >= up.length.unwrap_or(0));
        }
    }
    // d = 1 is de Bruijn's bound.
    assert_eq!(cells[0].length, Some(2048));
}

/// (n,2) reaches at least the m-sequence length 2^(n-2) - 1 through the
/// LFSR construction. Searched apart from the table: within the table's
/// 0.8 s a cell, a loaded machine may not finish the construction.
#[test]
fn rows_11_and_12_reach_the_m_sequence_length_at_d_2() {
    for (n, want) in [(11, 511), (12, 1023)] {
        let mut config = SearchConfig::longest(n, 2);
        config.method = Method::Lfsr;
        config.time_limit = Duration::from_secs(60);
        let r = search(&config).unwrap();
        assert!(r.sequence.len() >= want, "({n},2): {}", r.sequence.len());
        assert!(r.sequence.delta(n).unwrap() >= 2);
    }
}
