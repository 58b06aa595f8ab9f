//! `codewheel sequence`: (n,d)-sequences (the paper's Sections 2 and 3).

use super::numbers::{number, TIME_LIMIT_S};
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use codewheel::codebook::Codebook;
use codewheel::sequence::heuristic::random_sequence_until;
use codewheel::sequence::table::{markdown, table};
use codewheel::sequence::{search, Method, SearchConfig, Sequence};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Subcommand, Debug)]
pub enum SequenceCommand {
    /// Find an (n,d)-sequence: the longest, or one of exactly --length symbols.
    ///
    /// Example: codewheel sequence search --n 10 --d 2 --length 170 --seed 1 --out s.json
    Search(SearchArgs),
    /// The paper's Table 1: best length per (n, d), `*` where proven optimal.
    ///
    /// Example: codewheel sequence table --n 3..10 --d 1..4 --time-limit 2
    Table(TableArgs),
    /// A random (n,1)-sequence of a given length (seeded random walk, the paper's Section 6).
    ///
    /// Example: codewheel sequence random --n 8 --length 170 --seed 3
    Random(RandomArgs),
}

#[derive(Args, Debug)]
pub struct SearchArgs {
    /// Window length n (symbols read at once).
    #[arg(long)]
    n: usize,
    /// Minimum Hamming distance d between the windows of distinct positions.
    #[arg(long)]
    d: u32,
    /// Alphabet size q (2 = black/white).
    #[arg(long, default_value_t = 2)]
    alphabet: u8,
    /// Exact length K of the cycle; without it, the longest is searched.
    #[arg(long)]
    length: Option<usize>,
    /// bfs (the paper's Algorithm 1), exact (proves maxima), lfsr (linear
    /// recurrences, q prime), heuristic (randomised restarts), auto (best of them).
    #[arg(long, default_value = "auto")]
    method: String,
    /// Time limit in seconds.
    #[arg(long, default_value_t = 10.0, value_parser = number(TIME_LIMIT_S))]
    time_limit: f64,
    /// Seed of the randomised methods.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the sequence as a one-sequence codebook (JSON).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the result as JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct TableArgs {
    /// Window lengths: "3..12" (inclusive), "9" or "8,10".
    #[arg(long, default_value = "3..10")]
    n: String,
    /// Distances: "1..5" (inclusive), "2" or "1,3".
    #[arg(long, default_value = "1..4")]
    d: String,
    /// Alphabet size q.
    #[arg(long, default_value_t = 2)]
    alphabet: u8,
    /// Time limit per cell, in seconds.
    #[arg(long, default_value_t = 2.0, value_parser = number(TIME_LIMIT_S))]
    time_limit: f64,
    /// Seed of the randomised search.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print the cells (with their sequences) as JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct RandomArgs {
    /// Window length n.
    #[arg(long)]
    n: usize,
    /// Length K.
    #[arg(long)]
    length: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Alphabet size q.
    #[arg(long, default_value_t = 2)]
    alphabet: u8,
    /// Time limit in seconds.
    #[arg(long, default_value_t = 10.0, value_parser = number(TIME_LIMIT_S))]
    time_limit: f64,
    /// Write the sequence as a one-sequence codebook (JSON).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs a sequence subcommand.
pub fn run(command: SequenceCommand) -> Result<()> {
    match command {
        SequenceCommand::Search(a) => sequence_search(a),
        SequenceCommand::Table(a) => sequence_table(a),
        SequenceCommand::Random(a) => {
            let deadline = std::time::Instant::now().checked_add(seconds(a.time_limit)?);
            let seq = random_sequence_until(a.alphabet, a.n, a.length, a.seed, deadline)?;
            let delta = seq.delta(a.n).unwrap_or(0);
            eprintln!("({},{delta})-sequence of length {}, seed {}", a.n, seq.len(), a.seed);
            outln!("{seq}");
            if let Some(out) = a.out {
                let source = format!("codewheel sequence random --n {} --length {} --seed {}", a.n, a.length, a.seed);
                Codebook::new(vec![seq], a.n, vec![0])?.with_source(source).save(&out)?;
            }
            Ok(())
        }
    }
}

/// A `--time-limit` as a duration (its range checked by the flag's parser).
pub(super) fn seconds(t: f64) -> Result<Duration> {
    Duration::try_from_secs_f64(t).map_err(|_| anyhow::anyhow!("--time-limit {t} s is not a duration"))
}

/// Refuses a table with a cell that cannot exist or a row or column with
/// no cell: windows of 0, distances of 0, and distances above every window
/// (an (n, d)-sequence needs 1 <= d <= n).
fn check_table(ns: &[usize], ds: &[u32]) -> Result<()> {
    if ns.contains(&0) {
        bail!("--n 0: a window holds at least 1 symbol");
    }
    if ds.contains(&0) {
        bail!("--d 0: two windows differ in at least 1 symbol (give --d from 1)");
    }
    let (max_n, min_d) = (ns.iter().copied().max().unwrap_or(0), ds.iter().copied().min().unwrap_or(0));
    if let Some(d) = ds.iter().find(|&&d| d as usize > max_n) {
        bail!("--d {d} is above every window of --n (at most {max_n}): windows of n symbols differ in at most n, so the column would be empty");
    }
    if let Some(n) = ns.iter().find(|&&n| n < min_d as usize) {
        bail!("--n {n} is below every distance of --d (at least {min_d}): the row would be empty");
    }
    Ok(())
}

/// Parses "3..12" (inclusive), "9" or "8,10".
pub(super) fn parse_range<T: std::str::FromStr + Copy + Into<u64> + TryFrom<u64>>(text: &str, what: &str) -> Result<Vec<T>> {
    let bad = || anyhow::anyhow!("{what} {text:?} is not a range like \"3..12\", a number, or a list \"8,10\"");
    let num = |s: &str| s.trim().parse::<T>().map_err(|_| bad());
    let values: Vec<T> = if let Some((a, b)) = text.split_once("..") {
        let (a, b) = (num(a)?.into(), num(b.trim_start_matches('='))?.into());
        if a > b || b - a > 1000 {
            return Err(bad());
        }
        (a..=b).map(|v| T::try_from(v).map_err(|_| bad())).collect::<Result<_>>()?
    } else {
        text.split(',').map(num).collect::<Result<_>>()?
    };
    Ok(values)
}

fn sequence_search(a: SearchArgs) -> Result<()> {
    let config = SearchConfig {
        alphabet_size: a.alphabet,
        window: a.n,
        min_distance: a.d,
        length: a.length,
        method: a.method.parse::<Method>()?,
        time_limit: seconds(a.time_limit)?,
        seed: a.seed,
    };
    let r = search(&config)?;
    for note in &r.notes {
        eprintln!("{note}");
    }
    if a.json {
        let v = serde_json::json!({
            "alphabet_size": a.alphabet, "window": a.n, "min_distance": a.d,
            "length": r.sequence.len(), "delta": r.delta, "method": r.method,
            "proven_optimal": r.proven_optimal, "upper_bound": r.upper_bound,
            "seconds": r.elapsed.as_secs_f64(), "sequence": r.sequence.to_string(),
        });
        outln!("{v}");
    } else {
        outln!(
            "({},{})-sequence of length {} (delta {}) by {} in {:.3} s{}",
            a.n,
            a.d,
            r.sequence.len(),
            r.delta,
            r.method,
            r.elapsed.as_secs_f64(),
            if r.proven_optimal {
                " - proven optimal".to_string()
            } else if a.length.is_none() {
                format!(" - not proven (Singleton bound {})", r.upper_bound)
            } else {
                String::new()
            }
        );
        outln!("{}", r.sequence);
    }
    if let Some(out) = a.out {
        let source = format!(
            "codewheel sequence search --n {} --d {} --alphabet {}{} --method {} --seed {}",
            a.n,
            a.d,
            a.alphabet,
            a.length.map(|k| format!(" --length {k}")).unwrap_or_default(),
            a.method,
            a.seed
        );
        Codebook::new(vec![r.sequence], a.n, vec![0])?.with_source(source).save(&out)?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

fn sequence_table(a: TableArgs) -> Result<()> {
    let ns: Vec<usize> = parse_range::<u32>(&a.n, "--n")?.into_iter().map(|v| v as usize).collect();
    let ds: Vec<u32> = parse_range::<u32>(&a.d, "--d")?;
    check_table(&ns, &ds)?;
    let limit = seconds(a.time_limit)?;
    let total = ns.iter().map(|&n| ds.iter().filter(|&&d| d as usize <= n).count()).sum::<usize>();
    let mut done = 0;
    let cells = table(a.alphabet, &ns, &ds, limit, a.seed, |c| {
        done += 1;
        eprintln!(
            "[{done}/{total}] ({},{}): {} in {:.2} s",
            c.n,
            c.d,
            match (c.length, c.proven) {
                (Some(k), true) => format!("{k}, proven optimal"),
                (Some(k), false) => format!(">= {k}"),
                (None, true) => "none exists".into(),
                (None, false) => "none found".into(),
            },
            c.seconds
        );
    });
    // Every sequence is re-verified before printing.
    for c in &cells {
        if let (Some(k), Some(s)) = (c.length, &c.sequence) {
            let seq = Sequence::parse(a.alphabet, s)?;
            if seq.len() != k || seq.delta(c.n).unwrap_or(0) < c.d {
                bail!("internal error: the ({},{}) cell's sequence does not verify", c.n, c.d);
            }
        }
    }
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&cells)?);
    } else {
        outln!("{}", markdown(&cells, &ns, &ds).trim_end());
    }
    Ok(())
}

/// Sequences from `--sequence` values: digit strings or files.
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse() {
        assert_eq!(parse_range::<u32>("3..5", "n").unwrap(), vec![3, 4, 5]);
        assert_eq!(parse_range::<u32>("3..=5", "n").unwrap(), vec![3, 4, 5]);
        assert_eq!(parse_range::<u32>("8,10", "n").unwrap(), vec![8, 10]);
        assert!(parse_range::<u32>("5..3", "n").is_err());
        assert!(parse_range::<u32>("x", "n").is_err());
    }
}
