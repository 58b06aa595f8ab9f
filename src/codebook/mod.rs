//! Codebooks: the `m` parallel sequences printed side by side on a wheel's
//! tread, phased (the paper, Section 4), with their distance claims, and the
//! codebook file of docs/design.md (`codewheel-codebook/1`).
//!
//! Loading validates everything and refuses a bad file with a message that
//! names the file and the rule it breaks; the decoder downstream can then
//! rely on equal lengths, symbols inside the alphabet and unique windows.

pub mod phasing;

use crate::error::{Error, Result};
use crate::sequence::heuristic::random_sequence_until;
use crate::sequence::{search, Method, SearchConfig, Sequence};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub use phasing::{phase, Phasing};

/// The `format` tag of codebook files.
pub const FORMAT: &str = "codewheel-codebook/1";

/// The codebook file as stored (docs/design.md), plus an optional `source`
/// naming how it was made (an extension, documented in the README).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CodebookFile {
    format: String,
    alphabet_size: u8,
    window: usize,
    length: usize,
    sequences: Vec<String>,
    phases: Vec<usize>,
    min_distance: u32,
    per_sequence_min_distance: Vec<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    source: Option<String>,
}

/// A validated codebook: `m >= 1` sequences of equal length `K` over `q`
/// symbols, already phased, read through windows of `n` symbols.
#[derive(Clone, Debug, PartialEq)]
pub struct Codebook {
    alphabet_size: u8,
    window: usize,
    sequences: Vec<Sequence>,
    phases: Vec<usize>,
    min_distance: u32,
    per_sequence_min_distance: Vec<u32>,
    source: Option<String>,
}

/// Minimum over distinct positions of the window distance summed over all
/// sequences (all of length `K`); `None` when `K < 2`. Without the
/// all-pairs scan where it can (see [`crate::sequence::min_summed_distance`]).
pub fn summed_min_distance(sequences: &[Sequence], n: usize) -> Option<u32> {
    let windows: Vec<_> = sequences.iter().map(|s| s.windows(n)).collect();
    crate::sequence::min_summed_distance(&windows)
}

impl Codebook {
    /// A codebook from sequences already phased as given (`phases` records
    /// the shifts that were applied to the originals).
    ///
    /// # Errors
    /// When the sequences are empty, of unequal lengths or alphabets, the
    /// window does not fit, or two positions have the same windows.
    pub fn new(stored: Vec<Sequence>, window: usize, phases: Vec<usize>) -> Result<Self> {
        let reason = |r: String| Error::codebook("(built in memory)", r);
        let first = stored.first().ok_or_else(|| reason("a codebook needs at least one sequence".into()))?;
        let (q, k) = (first.alphabet_size(), first.len());
        for (l, s) in stored.iter().enumerate() {
            if s.len() != k {
                return Err(reason(format!("sequence {l} has length {}, sequence 0 has {k}", s.len())));
            }
            if s.alphabet_size() != q {
                return Err(reason(format!("sequence {l} is over {} symbols, sequence 0 over {q}", s.alphabet_size())));
            }
        }
        if window == 0 || window > k {
            return Err(reason(format!("window {window} must be in 1..={k} (the length)")));
        }
        if phases.len() != stored.len() {
            return Err(reason(format!("{} phases for {} sequences", phases.len(), stored.len())));
        }
        let min_distance = summed_min_distance(&stored, window).unwrap_or(0);
        if min_distance == 0 {
            return Err(reason("two positions have identical windows in every sequence".into()));
        }
        let per_sequence_min_distance = stored.iter().map(|s| s.delta(window).unwrap_or(0)).collect();
        Ok(Codebook { alphabet_size: q, window, sequences: stored, phases, min_distance, per_sequence_min_distance, source: None })
    }

    /// Phases `originals` (Section 4) and builds the codebook of the phased
    /// sequences. Returns the phasing too (its standard deviation and
    /// whether it was exhaustive).
    ///
    /// # Errors
    /// As [`Codebook::new`], and when two or more sequences are too long to
    /// phase ([`phasing::MAX_PHASED_LENGTH`]).
    pub fn phased(originals: Vec<Sequence>, window: usize, deadline: Option<Instant>) -> Result<(Self, Phasing)> {
        if let Some(bad) = originals.iter().find(|s| s.len() != originals[0].len()) {
            return Err(Error::codebook("(built in memory)", format!("sequences have lengths {} and {}", originals[0].len(), bad.len())));
        }
        let p = phase(&originals, window, deadline)?;
        let stored = originals.iter().zip(&p.phases).map(|(s, &t)| s.rotated(t)).collect();
        Ok((Codebook::new(stored, window, p.phases.clone())?, p))
    }

    /// The binary codebook that draws each `2^b`-ary symbol as `b` bits
    /// side by side (the paper's Section 7: q = 4 as two parallel bits):
    /// strip `l` of sequence `i` carries bit `b - 1 - l` of its symbols, so
    /// a q = 4 sequence becomes two binary strips, its high bit first. The
    /// minimum distance is recounted in bits.
    ///
    /// # Errors
    /// When the alphabet is not a power of two above 2.
    pub fn as_bit_strips(&self) -> Result<Codebook> {
        let q = u32::from(self.alphabet_size);
        if q <= 2 || !q.is_power_of_two() {
            return Err(Error::codebook(
                "(built in memory)",
                format!("only alphabets of 4, 8, ... symbols split into bits (this one has {q})"),
            ));
        }
        let b = q.trailing_zeros() as usize;
        let mut strips = Vec::new();
        let mut phases = Vec::new();
        for (s, &phase) in self.sequences.iter().zip(&self.phases) {
            for l in 0..b {
                strips.push(Sequence::new(2, s.symbols().iter().map(|&v| (v >> (b - 1 - l)) & 1).collect())?);
                phases.push(phase);
            }
        }
        Codebook::new(strips, self.window, phases)
    }

    /// Records how the codebook was made (kept in the file's `source`).
    pub fn with_source(mut self, source: impl Into<String>) -> Self {
        self.source = Some(source.into());
        self
    }

    /// Reads and validates a codebook file.
    ///
    /// # Errors
    /// When the file cannot be read, is not JSON of the codebook layout, or
    /// breaks a rule (see [`Codebook::from_json`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = crate::files::read_text(path, crate::files::MAX_INPUT_BYTES, "codebook")?;
        Codebook::from_json(&text, path)
    }

    /// Parses and validates codebook JSON; `path` names it in errors.
    ///
    /// # Errors
    /// On malformed JSON, a wrong `format`, unequal lengths, foreign symbols,
    /// repeated windows or a distance claim that the sequences do not bear out.
    pub fn from_json(text: &str, path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::codebook(path, reason);
        let file: CodebookFile = serde_json::from_str(text).map_err(|error| Error::Json { path: PathBuf::from(path), error })?;
        if file.format != FORMAT {
            return Err(bad(format!("format is {:?}, expected {FORMAT:?}", file.format)));
        }
        if !(2..=crate::sequence::MAX_ALPHABET).contains(&file.alphabet_size) {
            return Err(bad(format!("alphabet_size {} is outside 2..=10", file.alphabet_size)));
        }
        if file.sequences.is_empty() {
            return Err(bad("no sequences".into()));
        }
        let mut stored = Vec::with_capacity(file.sequences.len());
        for (l, text) in file.sequences.iter().enumerate() {
            if text.chars().count() != file.length {
                return Err(bad(format!("sequence {l} has {} symbols but length says {}", text.chars().count(), file.length)));
            }
            let s = Sequence::parse(file.alphabet_size, text).map_err(|e| bad(format!("sequence {l}: {e}")))?;
            stored.push(s);
        }
        if file.phases.len() != stored.len() {
            return Err(bad(format!("{} phases for {} sequences", file.phases.len(), stored.len())));
        }
        if let Some(p) = file.phases.iter().find(|&&p| p >= file.length) {
            return Err(bad(format!("phase {p} is not below the length {}", file.length)));
        }
        if file.per_sequence_min_distance.len() != stored.len() {
            return Err(bad(format!(
                "{} per_sequence_min_distance values for {} sequences",
                file.per_sequence_min_distance.len(),
                stored.len()
            )));
        }
        let book = Codebook::new(stored, file.window, file.phases).map_err(|e| match e {
            Error::InvalidCodebook { reason, .. } => bad(reason),
            other => other,
        })?;
        if file.min_distance != book.min_distance {
            return Err(bad(format!("min_distance claims {} but the sequences give {}", file.min_distance, book.min_distance)));
        }
        for (l, (&claim, &real)) in file.per_sequence_min_distance.iter().zip(&book.per_sequence_min_distance).enumerate() {
            if claim != real {
                return Err(bad(format!("per_sequence_min_distance[{l}] claims {claim} but sequence {l} gives {real}")));
            }
        }
        Ok(Codebook { source: file.source, ..book })
    }

    /// The codebook as pretty-printed JSON (docs/design.md layout).
    pub fn to_json(&self) -> String {
        let file = CodebookFile {
            format: FORMAT.into(),
            alphabet_size: self.alphabet_size,
            window: self.window,
            length: self.length(),
            sequences: self.sequences.iter().map(|s| s.to_string()).collect(),
            phases: self.phases.clone(),
            min_distance: self.min_distance,
            per_sequence_min_distance: self.per_sequence_min_distance.clone(),
            source: self.source.clone(),
        };
        // Serialising plain strings and numbers cannot fail.
        serde_json::to_string_pretty(&file).unwrap_or_default() + "\n"
    }

    /// Writes the codebook to `path`.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json()).map_err(|e| Error::io(path, e))
    }

    /// Alphabet size `q`.
    pub fn alphabet_size(&self) -> u8 {
        self.alphabet_size
    }
    /// Window `n` (bits read per strip).
    pub fn window(&self) -> usize {
        self.window
    }
    /// Sequence length `K` (bits around the wheel).
    pub fn length(&self) -> usize {
        self.sequences[0].len()
    }
    /// Number of parallel sequences `m` (strips across the tread).
    pub fn strips(&self) -> usize {
        self.sequences.len()
    }
    /// The stored (phased) sequences, strip 0 first.
    pub fn sequences(&self) -> &[Sequence] {
        &self.sequences
    }
    /// The phases applied to the original sequences.
    pub fn phases(&self) -> &[usize] {
        &self.phases
    }
    /// Minimum summed window distance over distinct positions.
    pub fn min_distance(&self) -> u32 {
        self.min_distance
    }
    /// `delta` of each sequence.
    pub fn per_sequence_min_distance(&self) -> &[u32] {
        &self.per_sequence_min_distance
    }
    /// How the codebook was made, if recorded.
    pub fn source(&self) -> Option<&str> {
        self.source.as_deref()
    }
}

/// `m` sequences of `(n, d)` over `q` symbols: the `--generate` spec
/// `"MxQ(n,d)"` without `q` (`"2x(10,2)"`, `"(8,1)"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Spec {
    /// Number of sequences.
    pub count: usize,
    /// Window.
    pub n: usize,
    /// Distance of each sequence.
    pub d: u32,
}

impl std::str::FromStr for Spec {
    type Err = Error;
    fn from_str(text: &str) -> Result<Self> {
        let bad = || Error::InvalidParameter(format!("{text:?} is not a spec like \"2x(10,2)\" or \"(8,1)\""));
        let t = text.trim();
        let (count, rest) = match t.split_once('x') {
            Some((c, r)) => (c.trim().parse::<usize>().map_err(|_| bad())?, r.trim()),
            None => (1, t),
        };
        let inner = rest.strip_prefix('(').and_then(|r| r.strip_suffix(')')).ok_or_else(bad)?;
        let (n, d) = inner.split_once(',').ok_or_else(bad)?;
        let n = n.trim().parse().map_err(|_| bad())?;
        let d = d.trim().parse().map_err(|_| bad())?;
        if count == 0 || n == 0 || d == 0 {
            return Err(bad());
        }
        Ok(Spec { count, n, d })
    }
}

/// Seed of the `l`-th sequence generated from `seed` (SplitMix64 step, so
/// neighbouring seeds give unrelated sequences).
pub fn derive_seed(seed: u64, l: usize) -> u64 {
    let mut z = seed.wrapping_add((l as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Generates the sequences of `spec` with `length` symbols each: `(n,1)`
/// ones by seeded random walks (the paper, Section 6), others by the search
/// at that exact length. Sequences that are rotations of one another are
/// drawn again.
///
/// # Errors
/// When a sequence of that length cannot be found within `time_limit` each.
pub fn generate(spec: Spec, q: u8, length: usize, seed: u64, time_limit: Duration) -> Result<Vec<Sequence>> {
    let mut out: Vec<Sequence> = Vec::with_capacity(spec.count);
    let mut draw = 0;
    while out.len() < spec.count {
        let s = derive_seed(seed, draw);
        draw += 1;
        let seq = if spec.d == 1 {
            // Each sequence within the time limit, as the searches of d > 1.
            random_sequence_until(q, spec.n, length, s, Instant::now().checked_add(time_limit))?
        } else {
            let config = SearchConfig {
                alphabet_size: q,
                window: spec.n,
                min_distance: spec.d,
                length: Some(length),
                method: Method::Auto,
                time_limit,
                seed: s,
            };
            search(&config)?.sequence
        };
        let repeat = out.iter().any(|o| (0..length).any(|t| o.rotated(t) == seq));
        if !repeat {
            out.push(seq);
        } else if draw > 20 * spec.count {
            return Err(Error::NotFound(format!("could not draw {} distinct sequences", spec.count)));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Codebook {
        let a = crate::sequence::heuristic::random_sequence(2, 6, 40, 1).unwrap();
        let b = crate::sequence::heuristic::random_sequence(2, 6, 40, 2).unwrap();
        Codebook::phased(vec![a, b], 6, None).unwrap().0
    }

    #[test]
    fn quaternary_symbols_split_into_two_strips() {
        let q4 = Codebook::new(vec![Sequence::new(4, vec![0, 1, 2, 3, 3, 0, 2, 1]).unwrap()], 3, vec![0]).unwrap();
        let bits = q4.as_bit_strips().unwrap();
        assert_eq!((bits.alphabet_size(), bits.strips(), bits.window()), (2, 2, 3));
        assert_eq!(bits.sequences()[0].symbols(), &[0, 0, 1, 1, 1, 0, 1, 0]);
        assert_eq!(bits.sequences()[1].symbols(), &[0, 1, 0, 1, 1, 0, 0, 1]);
        // Bits differ at least where symbols do.
        assert!(bits.min_distance() >= q4.min_distance());
        assert!(bits.as_bit_strips().is_err());
    }

    #[test]
    fn json_round_trip() {
        let book = sample().with_source("test");
        let back = Codebook::from_json(&book.to_json(), Path::new("x.json")).unwrap();
        assert_eq!(back, book);
        assert!(book.min_distance() >= book.per_sequence_min_distance().iter().sum::<u32>().min(2));
    }

    fn edited(f: impl FnOnce(&mut serde_json::Value)) -> String {
        let mut v: serde_json::Value = serde_json::from_str(&sample().to_json()).unwrap();
        f(&mut v);
        let err = Codebook::from_json(&v.to_string(), Path::new("bad.json")).unwrap_err();
        err.to_string()
    }

    #[test]
    fn bad_files_are_refused_with_the_reason() {
        let e = edited(|v| v["min_distance"] = serde_json::json!(99));
        assert!(e.contains("bad.json") && e.contains("min_distance claims 99"), "{e}");
        let e = edited(|v| v["per_sequence_min_distance"][1] = serde_json::json!(7));
        assert!(e.contains("per_sequence_min_distance[1] claims 7"), "{e}");
        let e = edited(|v| {
            let s = v["sequences"][0].as_str().unwrap().to_string();
            v["sequences"][0] = serde_json::json!(format!("2{}", &s[1..]));
        });
        assert!(e.contains("sequence 0") && e.contains("outside the alphabet"), "{e}");
        let e = edited(|v| {
            let s = v["sequences"][1].as_str().unwrap().to_string();
            v["sequences"][1] = serde_json::json!(s[1..].to_string());
        });
        assert!(e.contains("sequence 1 has 39 symbols"), "{e}");
        let e = edited(|v| v["format"] = serde_json::json!("other/2"));
        assert!(e.contains("format"), "{e}");
        let e = edited(|v| v["sequences"] = serde_json::json!(["0".repeat(40), "0".repeat(40)]));
        assert!(e.contains("identical windows"), "{e}");
        let e = edited(|v| v["colour"] = serde_json::json!(1));
        assert!(e.contains("unknown field"), "{e}");
    }

    #[test]
    fn specs_parse() {
        assert_eq!("2x(10,2)".parse::<Spec>().unwrap(), Spec { count: 2, n: 10, d: 2 });
        assert_eq!("(8,1)".parse::<Spec>().unwrap(), Spec { count: 1, n: 8, d: 1 });
        assert!("2x10,2".parse::<Spec>().is_err());
        assert!("0x(8,1)".parse::<Spec>().is_err());
    }
}
