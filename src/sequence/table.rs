//! The paper's Table 1 (maximum length of `(n, d)`-sequences), recomputed:
//! every cell is the best length found within a time limit, marked when it
//! is proven optimal, and backed by a sequence re-verified before printing.

use super::search::{search, Method, SearchConfig};
use crate::error::Error;
use serde::Serialize;
use std::time::Duration;

/// One cell of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    /// Window length.
    pub n: usize,
    /// Minimum distance.
    pub d: u32,
    /// Best length found; `None` when no sequence exists or none was found.
    pub length: Option<usize>,
    /// Whether `length` is the maximum (or, with `length` None, that none exists).
    pub proven: bool,
    /// Method that found the sequence.
    pub method: Option<Method>,
    /// The sequence itself.
    pub sequence: Option<String>,
    /// Seconds spent on the cell.
    pub seconds: f64,
}

/// Computes the cells for windows `ns` and distances `ds` over `q` symbols,
/// each with `time_limit`; `progress` is called after every cell.
pub fn table(q: u8, ns: &[usize], ds: &[u32], time_limit: Duration, seed: u64, mut progress: impl FnMut(&Cell)) -> Vec<Cell> {
    let mut cells = Vec::new();
    for &n in ns {
        for &d in ds {
            if d as usize > n {
                continue;
            }
            let config =
                SearchConfig { alphabet_size: q, window: n, min_distance: d, length: None, method: Method::Auto, time_limit, seed };
            let cell = match search(&config) {
                Ok(r) => Cell {
                    n,
                    d,
                    length: Some(r.sequence.len()),
                    proven: r.proven_optimal,
                    method: Some(r.method),
                    sequence: Some(r.sequence.to_string()),
                    seconds: r.elapsed.as_secs_f64(),
                },
                Err(e) => Cell {
                    n,
                    d,
                    length: None,
                    proven: matches!(&e, Error::NotFound(m) if m.contains("exhaustive")),
                    method: None,
                    sequence: None,
                    seconds: 0.0,
                },
            };
            // An (n-1, d)-sequence read through windows of n is an (n, d)-sequence.
            let cell = match cells.iter().find(|c: &&Cell| c.n + 1 == n && c.d == d) {
                Some(up) if up.length > cell.length => Cell { n, d, proven: false, seconds: cell.seconds, ..up.clone() },
                _ => cell,
            };
            progress(&cell);
            cells.push(cell);
        }
    }
    cells
}

/// The table in Markdown: a row per `n`, a column per `d`; `63*` is proven
/// optimal, `>=127` is a lower bound, `-` means no sequence exists.
pub fn markdown(cells: &[Cell], ns: &[usize], ds: &[u32]) -> String {
    let mut out = String::from("| n |");
    for d in ds {
        out.push_str(&format!(" d = {d} |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(ds.len()));
    out.push('\n');
    for &n in ns {
        out.push_str(&format!("| {n} |"));
        for &d in ds {
            let text = match cells.iter().find(|c| c.n == n && c.d == d) {
                None => String::new(),
                Some(Cell { length: Some(k), proven: true, .. }) => format!("{k}*"),
                Some(Cell { length: Some(k), .. }) => format!(">={k}"),
                Some(Cell { length: None, proven: true, .. }) => "-".into(),
                Some(_) => "?".into(),
            };
            out.push_str(&format!(" {text} |"));
        }
        out.push('\n');
    }
    out.push_str("\n`*` proven optimal; `>=K` best found within the time limit; `-` none exists.\n");
    out
}
