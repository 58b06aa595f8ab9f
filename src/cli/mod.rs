//! The command line: clap structures, one variant per subcommand, each
//! turned into a validated library configuration before any work starts.
//! Only the binary uses this module (and `anyhow`).

mod calibrate;
mod evaluate;
mod read;
mod simulate;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use codewheel::artwork::{Artwork, ArtworkConfig, DEFAULT_DPI, DEFAULT_MARGIN_M};
use codewheel::codebook::{generate, Codebook, Spec};
use codewheel::sequence::heuristic::random_sequence;
use codewheel::sequence::table::{markdown, table};
use codewheel::sequence::{search, Method, SearchConfig, Sequence};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Reads absolute wheel angles from camera frames with error-tolerant cyclic
/// sequences printed around the treads; also finds the sequences, prints the
/// artwork, simulates frames and measures its own accuracy.
#[derive(Parser, Debug)]
#[command(name = "codewheel", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// (n,d)-sequences: search, Table 1, random (n,1)-sequences.
    #[command(subcommand)]
    Sequence(SequenceCommand),
    /// Parallel sequences: phasing into a codebook, validation.
    #[command(subcommand)]
    Codebook(CodebookCommand),
    /// Printable true-scale tread strips from a codebook, AprilTags, or calibration boards (SVG, PDF, PNG).
    ///
    /// Examples: codewheel print --codebook fixtures/codebooks/2x10-2.json --radius 0.055 --width 0.012 --out tread.pdf
    ///           codewheel print --tag 0 --size 0.05 --out tag0.pdf
    ///           codewheel print --board chessboard:9x6:0.025 --out board.pdf
    Print(PrintArgs),
    /// Rig files: convert a rig written for the old, turned tag frame.
    #[command(subcommand)]
    Rig(RigCommand),
    /// Synthetic camera frames of robots with coded wheels, with noise and exact truth.
    ///
    /// Example: codewheel simulate --rig fixtures/demo/rig.json --calib calib/sim-640x480.yaml --frames 20 --seed 1 --noise 0.3 --out /tmp/sim
    Simulate(SimulateArgs),
    /// AprilTag 36h11 detection: ids, corners, pose.
    ///
    /// Example: codewheel detect photo.jpg --calib calib/sim-640x480.yaml --tag-size 0.05 --json
    Detect(read::DetectArgs),
    /// The reading pipeline: frames -> tag pose -> tread samples -> wheel angles (JSON Lines).
    ///
    /// With no INPUT it reads the committed demo and compares with its truth.
    /// Example: codewheel read run.mp4 --rig rig.json --calib calib/cam.yaml --out readings.jsonl
    Read(read::ReadArgs),
    /// Fraction of readings within a tolerance of the truth, median and p95 error.
    ///
    /// Example: codewheel compare truth.jsonl readings.jsonl --rig rig.json
    Compare(read::CompareArgs),
    /// Accuracy against noise, the paper's Fig. 7: encoders x readers x noise levels.
    ///
    /// Example: codewheel evaluate --trials 300 --noise 0:1.5:0.1 --out evaluation
    Evaluate(evaluate::EvaluateArgs),
    /// Camera calibration from views of a chessboard or ChArUco board (ROS camera_info YAML).
    ///
    /// Example: codewheel calibrate --board chessboard:9x6:0.025 'views/*.png' --out calib/cam.yaml
    Calibrate(calibrate::CalibrateArgs),
    /// A self-contained HTML report of readings: per wheel the unwrapped angle
    /// and the confidence over time, status counts, and against a truth the error histogram.
    ///
    /// Example: codewheel report readings.jsonl --truth truth.jsonl --rig rig.json --out report.html
    Report(read::ReportArgs),
}

pub use simulate::SimulateArgs;

#[derive(Subcommand, Debug)]
enum RigCommand {
    /// Rewrites a rig made before codewheel 0.2 for the tag frame of AprilTag's own images.
    ///
    /// Before 0.2 the tag frame was turned by 180 degrees about z against the
    /// printed tag (x to the printed left, y to the printed bottom). The
    /// same wheels in today's frame have x -> -x and y -> -y in `center`,
    /// `axle` and `up`, and a `body` box mirrored the same way. Every other
    /// field is kept as it was.
    ///
    /// Example: codewheel rig convert-frame old-rig.json --out rig.json
    ConvertFrame {
        /// The rig written for the old frame (JSON, or YAML by extension).
        input: PathBuf,
        /// Where to write the converted rig (JSON, or YAML by extension); not the input.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand, Debug)]
enum SequenceCommand {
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
struct SearchArgs {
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
    #[arg(long, default_value_t = 10.0)]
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
struct TableArgs {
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
    #[arg(long, default_value_t = 2.0)]
    time_limit: f64,
    /// Seed of the randomised search.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print the cells (with their sequences) as JSON instead of Markdown.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct RandomArgs {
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
    /// Write the sequence as a one-sequence codebook (JSON).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
enum CodebookCommand {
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
struct BuildArgs {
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
    #[arg(long, default_value_t = 30.0)]
    time_limit: f64,
    /// Draw each symbol of a 4-, 8-, ...-ary sequence as bits side by side
    /// (q = 4: two binary strips); the codebook written is binary.
    #[arg(long)]
    as_bits: bool,
    /// Output codebook file.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct PrintArgs {
    /// Codebook file (a tread strip; needs --radius and --width).
    #[arg(long, required_unless_present_any = ["board", "tag"], conflicts_with_all = ["board", "tag"])]
    codebook: Option<PathBuf>,
    /// An AprilTag instead: the tag36h11 id (0-586), drawn from AprilTag's own
    /// image with its white ring; needs --size. The margin gives the id, the
    /// size and the tag frame (origin at the centre, x right, y up) that rig
    /// files are written in.
    #[arg(long, conflicts_with = "board", requires = "size")]
    tag: Option<i32>,
    /// The tag's size in metres: the edge of its outer black square (a rig's `tag_size`).
    #[arg(long, requires = "tag")]
    size: Option<f64>,
    /// A calibration board instead: chessboard:COLSxROWS:SQUARE_M (inner
    /// corners) or charuco:COLSxROWS:SQUARE_M:MARKER_M, at true scale with a
    /// white border of one square.
    #[arg(long)]
    board: Option<String>,
    /// Wheel radius in metres.
    #[arg(long, required_unless_present_any = ["board", "tag"])]
    radius: Option<f64>,
    /// Tread width in metres.
    #[arg(long, required_unless_present_any = ["board", "tag"])]
    width: Option<f64>,
    /// Margin around the strip in metres (marks and caption live there).
    #[arg(long, default_value_t = DEFAULT_MARGIN_M)]
    margin: f64,
    /// Leave out the seam and crop marks.
    #[arg(long)]
    no_marks: bool,
    /// Resolution of PNG output.
    #[arg(long, default_value_t = DEFAULT_DPI)]
    dpi: f64,
    /// Output files; the extension picks the format (.svg, .pdf, .png). Repeatable.
    #[arg(long, required = true)]
    out: Vec<PathBuf>,
}

/// Refuses an output path that names one of the inputs (after resolving
/// links and `..`; an output that does not exist yet is resolved by its folder).
pub(crate) fn refuse_overwrite(inputs: &[&Path], outputs: &[&Path]) -> Result<()> {
    let resolve = |p: &Path| -> Option<PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let parent = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        Some(parent.canonicalize().ok()?.join(p.file_name()?))
    };
    for out in outputs {
        let Some(o) = resolve(out) else { continue };
        if let Some(i) = inputs.iter().find(|i| resolve(i).as_ref() == Some(&o)) {
            bail!("{}: the output would overwrite the input {}", out.display(), i.display());
        }
    }
    Ok(())
}

fn seconds(t: f64) -> Result<Duration> {
    if !(t > 0.0 && t.is_finite()) {
        bail!("time limit {t} s must be a positive number of seconds");
    }
    Ok(Duration::from_secs_f64(t))
}

/// Parses "3..12" (inclusive), "9" or "8,10".
fn parse_range<T: std::str::FromStr + Copy + Into<u64> + TryFrom<u64>>(text: &str, what: &str) -> Result<Vec<T>> {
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

impl Cli {
    /// Runs the parsed command.
    pub fn run(self) -> Result<()> {
        match self.command {
            Command::Sequence(SequenceCommand::Search(a)) => sequence_search(a),
            Command::Sequence(SequenceCommand::Table(a)) => sequence_table(a),
            Command::Sequence(SequenceCommand::Random(a)) => {
                let seq = random_sequence(a.alphabet, a.n, a.length, a.seed)?;
                let delta = seq.delta(a.n).unwrap_or(0);
                eprintln!("({},{delta})-sequence of length {}, seed {}", a.n, seq.len(), a.seed);
                println!("{seq}");
                if let Some(out) = a.out {
                    let source = format!("codewheel sequence random --n {} --length {} --seed {}", a.n, a.length, a.seed);
                    Codebook::new(vec![seq], a.n, vec![0])?.with_source(source).save(&out)?;
                }
                Ok(())
            }
            Command::Codebook(CodebookCommand::Build(a)) => codebook_build(a),
            Command::Codebook(CodebookCommand::Check { files }) => {
                for f in &files {
                    let b = Codebook::load(f)?;
                    println!(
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
            Command::Print(a) => print(a),
            Command::Rig(RigCommand::ConvertFrame { input, out }) => {
                refuse_overwrite(&[&input], &[&out])?;
                codewheel::rig::convert_old_tag_frame(&input, &out)?;
                println!("wrote {} (the wheels of {} in the tag frame of AprilTag's own images)", out.display(), input.display());
                Ok(())
            }
            Command::Simulate(a) => simulate::run(a),
            Command::Detect(a) => read::detect(a),
            Command::Read(a) => read::run(a),
            Command::Compare(a) => read::compare_cmd(a),
            Command::Evaluate(a) => evaluate::run(&a),
            Command::Calibrate(a) => calibrate::run(a),
            Command::Report(a) => read::report_cmd(a),
        }
    }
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
        println!("{v}");
    } else {
        println!(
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
        println!("{}", r.sequence);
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
        println!("{}", serde_json::to_string_pretty(&cells)?);
    } else {
        print!("{}", markdown(&cells, &ns, &ds));
    }
    Ok(())
}

/// Sequences from `--sequence` values: digit strings or files.
fn load_sequences(values: &[String], q: u8) -> Result<Vec<Sequence>> {
    let mut out = Vec::new();
    for v in values {
        if !v.is_empty() && v.chars().all(|c| c.is_ascii_digit()) {
            out.push(Sequence::parse(q, v).with_context(|| format!("--sequence {v}"))?);
            continue;
        }
        let path = Path::new(v);
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read sequence file {v}"))?;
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
        if phasing.exhaustive { " (exhaustive)" } else { " (coordinate ascent, not exhaustive)" },
        phasing.phases,
        phasing.min_distance,
        phasing.std_dev
    );
    book.save(&a.out)?;
    println!("wrote {}", a.out.display());
    Ok(())
}

fn print(a: PrintArgs) -> Result<()> {
    if let (Some(id), Some(size)) = (a.tag, a.size) {
        let art = codewheel::artwork::TagArtwork::new(id, size)?;
        let (w, h) = art.page_size_m();
        for out in &a.out {
            art.save(out, a.dpi)?;
            println!("wrote {} (tag {id}, {:.1} mm; page {:.0} x {:.0} mm; print at 100%, no fitting)", out.display(), size * 1e3, w * 1e3, h * 1e3);
        }
        return Ok(());
    }
    if let Some(spec) = &a.board {
        let board: codewheel::calibration::Board = spec.parse()?;
        for out in &a.out {
            board.save_page(out, a.dpi)?;
            let (w, h) = board.page_m();
            println!("wrote {} ({:.0} x {:.0} mm; print at 100%, no fitting)", out.display(), w * 1e3, h * 1e3);
        }
        return Ok(());
    }
    let (Some(codebook), Some(radius), Some(width)) = (&a.codebook, a.radius, a.width) else { bail!("a tread strip needs --codebook, --radius and --width") };
    let book = Codebook::load(codebook)?;
    let config = ArtworkConfig { radius_m: radius, width_m: width, margin_m: a.margin, marks: !a.no_marks };
    let art = Artwork::new(&book, &config)?;
    for out in &a.out {
        art.save(out, a.dpi)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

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
