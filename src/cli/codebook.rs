//! `codewheel codebook`: parallel sequences phased into a codebook (the
//! paper's Section 4), and its validation.

use super::numbers::{number, TIME_LIMIT_S};
use super::sequence::seconds;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use codewheel::codebook::{generate, Codebook, Spec};
use codewheel::sequence::Sequence;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Subcommand, Debug)]
pub enum CodebookCommand {
    /// Phase m sequences into a codebook (Eq. 1, ties by smallest standard deviation).
    ///
    /// Example: codewheel codebook build --generate "2x(10,2)" --length 170 --seed 1 --out 2x10-2.json
    Build(BuildArgs),
    /// Re-verify every claim of codebook files; non-zero exit on the first bad one.
    ///
    /// Example: codewheel codebook check fixtures/codebooks/*.json
    Check {
        /// Codebook files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

#[derive(Args, Debug)]
pub struct BuildArgs {
    /// A sequence: a digit string, or a file (a codebook, or one sequence a line). Repeatable.
    #[arg(long = "sequence", conflicts_with = "generate")]
    sequences: Vec<String>,
    /// Generate the sequences: "MxQ(n,d)" without q, e.g. "2x(10,2)" or "(8,1)".
    #[arg(long)]
    generate: Option<String>,
    /// Length K of generated sequences.
    #[arg(long)]
    length: Option<usize>,
    /// Window n (required with --sequence; --generate takes it from the spec).
    #[arg(long)]
    window: Option<usize>,
    /// Alphabet size q.
    #[arg(long, default_value_t = 2)]
    alphabet: u8,
    /// Seed of generated sequences.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Time limit per generated sequence and for phasing, in seconds.
    #[arg(long, default_value_t = 30.0, value_parser = number(TIME_LIMIT_S))]
    time_limit: f64,
    /// Draw each symbol of a 4-, 8-, ...-ary sequence as bits side by side
    /// (q = 4: two binary strips); the codebook written is binary.
    #[arg(long)]
    as_bits: bool,
    /// Output codebook file.
    #[arg(long)]
    out: PathBuf,
}

/// Runs a codebook subcommand.
pub fn run(command: CodebookCommand) -> Result<()> {
    match command {
        CodebookCommand::Build(a) => codebook_build(a),
        CodebookCommand::Check { files } => {
            for f in &files {
                let b = Codebook::load(f)?;
                outln!(
                    "{}: ok: {} x K={} over {} symbols, window {}, min distance {} (per sequence {:?})",
                    f.display(),
                    b.strips(),
                    b.length(),
                    b.alphabet_size(),
                    b.window(),
                    b.min_distance(),
                    b.per_sequence_min_distance()
                );
            }
            Ok(())
        }
    }
}

/// Whether a `--sequence` value is the sequence itself (else a file).
fn is_digit_string(v: &str) -> bool {
    !v.is_empty() && v.chars().all(|c| c.is_ascii_digit())
}

fn load_sequences(values: &[String], q: u8) -> Result<Vec<Sequence>> {
    let mut out = Vec::new();
    for v in values {
        if is_digit_string(v) {
            out.push(Sequence::parse(q, v).with_context(|| format!("--sequence {v}"))?);
            continue;
        }
        let path = Path::new(v);
        let text = codewheel::files::read_text(path, codewheel::files::MAX_INPUT_BYTES, "sequence")?;
        if text.trim_start().starts_with('{') {
            let book = Codebook::from_json(&text, path)?;
            out.extend(book.sequences().iter().cloned());
        } else {
            for (i, line) in text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).enumerate() {
                out.push(Sequence::parse(q, line).with_context(|| format!("{v}: sequence {i}"))?);
            }
        }
    }
    Ok(out)
}

fn codebook_build(a: BuildArgs) -> Result<()> {
    // A --sequence that is not a digit string is a file read.
    let inputs: Vec<&Path> = a.sequences.iter().filter(|v| !is_digit_string(v)).map(Path::new).collect();
    super::refuse_overwrite(&inputs, &[&a.out])?;
    let limit = seconds(a.time_limit)?;
    let (sequences, window, source) = match (&a.generate, a.sequences.is_empty()) {
        (Some(spec_text), _) => {
            let spec: Spec = spec_text.parse()?;
            let Some(length) = a.length else { bail!("--generate needs --length K") };
            if a.window.is_some_and(|w| w != spec.n) {
                bail!("--window {} disagrees with the spec's n = {}", a.window.unwrap_or(0), spec.n);
            }
            eprintln!("generating {} ({},{})-sequences of length {length} ...", spec.count, spec.n, spec.d);
            let seqs = generate(spec, a.alphabet, length, a.seed, limit)?;
            let source = format!(
                "codewheel codebook build --generate \"{spec_text}\" --length {length} --alphabet {} --seed {}",
                a.alphabet, a.seed
            );
            (seqs, spec.n, source)
        }
        (None, false) => {
            let Some(window) = a.window else { bail!("--sequence needs --window N") };
            let seqs = load_sequences(&a.sequences, a.alphabet)?;
            if let Some(k) = a.length {
                if let Some(bad) = seqs.iter().find(|s| s.len() != k) {
                    bail!("a sequence has length {}, --length says {k}", bad.len());
                }
            }
            (seqs, window, "codewheel codebook build --sequence ...".to_string())
        }
        (None, true) => bail!("give --generate SPEC or at least one --sequence"),
    };
    let started = Instant::now();
    let (book, phasing) = Codebook::phased(sequences, window, Some(started + limit))?;
    let (book, source) = if a.as_bits { (book.as_bit_strips()?, format!("{source} --as-bits")) } else { (book, source) };
    let book = book.with_source(source);
    eprintln!(
        "phased {} sequences in {:.3} s{}: phases {:?}, min distance {}, std dev {:.3}",
        book.strips(),
        started.elapsed().as_secs_f64(),
        match (phasing.exhaustive, phasing.phases.len() > 3) {
            (true, _) => " (exhaustive)",
            (false, true) => " (coordinate ascent, not exhaustive)",
            (false, false) => " (stopped at the time limit, not exhaustive)",
        },
        phasing.phases,
        phasing.min_distance,
        phasing.std_dev
    );
    book.save(&a.out)?;
    outln!("wrote {}", a.out.display());
    Ok(())
}
