//! The command line: clap structures, one variant per subcommand, each
//! turned into a validated library configuration before any work starts.
//! Only the binary uses this module (and `anyhow`).

/// `println!` that returns an error from the enclosing function when
/// standard output is closed or full (`print ... | head`, `> /dev/full`)
/// instead of panicking.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::write_line(format_args!($($arg)*))?
    };
}

mod calibrate;
mod codebook;
mod compare;
mod detect;
mod evaluate;
mod fuse;
mod numbers;
mod paths;
mod print;
mod read;
mod report;
mod rig;
mod ros2;
mod sequence;
mod simulate;
mod world;

use anyhow::Result;

/// Writes one line to standard output and flushes it.
///
/// # Errors
/// When standard output is closed or cannot take the line.
pub fn write_line(args: std::fmt::Arguments<'_>) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
        .map_err(|e| anyhow::anyhow!("cannot write to standard output: {e}"))
}
use clap::{Parser, Subcommand};
pub(crate) use paths::{input_files, refuse_overwrite};

#[derive(Parser, Debug)]
#[command(name = "codewheel", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

impl Cli {
    /// Parses the command line (exiting with clap's message on a bad one).
    /// A help request (`--help`, `help`) also says which inputs `read` can
    /// open here; finding out loads FFmpeg's and GStreamer's libraries,
    /// which every other start leaves unloaded.
    pub fn parse_args() -> Cli {
        use clap::{CommandFactory, FromArgMatches};
        let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
        let mut command = Cli::command();
        if args.iter().skip(1).any(|a| a == "--help" || a == "help") {
            command = command.mut_subcommand("read", |s| s.mut_arg("input", |a| a.long_help(read::input_help(true))));
        }
        Cli::from_arg_matches(&command.get_matches_from(args)).unwrap_or_else(|e| e.exit())
    }
}

#[derive(Subcommand, Debug)]
enum Command {
    /// (n,d)-sequences: search, Table 1, random (n,1)-sequences.
    #[command(subcommand)]
    Sequence(sequence::SequenceCommand),
    /// Parallel sequences: phasing into a codebook, validation.
    #[command(subcommand)]
    Codebook(codebook::CodebookCommand),
    /// Printable true-scale tread strips from a codebook, AprilTags, or calibration boards (SVG, PDF, PNG).
    ///
    /// Examples: codewheel print --codebook fixtures/codebooks/2x10-2.json --radius 0.055 --width 0.012 --out tread.pdf
    ///           codewheel print --tag 0 --size 0.05 --out tag0.pdf
    ///           codewheel print --board chessboard:9x6:0.025 --out board.pdf
    Print(print::PrintArgs),
    /// Rig files: fit a rig to a recording, perturb one, convert one written for the old tag frame.
    #[command(subcommand)]
    Rig(rig::RigCommand),
    /// Synthetic camera frames of robots with coded wheels, with noise and exact truth.
    ///
    /// Example: codewheel simulate --rig fixtures/demo/rig.json --calib calib/sim-640x480.yaml --frames 20 --seed 1 --noise 0.3 --out /tmp/sim
    Simulate(SimulateArgs),
    /// AprilTag 36h11 detection: ids, corners, pose.
    ///
    /// Example: codewheel detect photo.jpg --calib calib/sim-640x480.yaml --tag-size 0.05 --json
    Detect(detect::DetectArgs),
    /// The reading pipeline: frames -> tag pose -> tread samples -> wheel angles (JSON Lines).
    ///
    /// With no INPUT it reads the committed demo and compares with its truth.
    /// Example: codewheel read run.mp4 --rig rig.json --calib calib/cam.yaml --out readings.jsonl
    Read(Box<read::ReadArgs>),
    /// Fraction of readings within a tolerance of the truth, median and p95 error.
    ///
    /// Example: codewheel compare truth.jsonl readings.jsonl --rig rig.json
    Compare(compare::CompareArgs),
    /// Accuracy against noise, the paper's Fig. 7: encoders x readers x noise levels.
    ///
    /// Example: codewheel evaluate --trials 300 --noise 0:1.5:0.1 --out evaluation
    Evaluate(evaluate::EvaluateArgs),
    /// Camera calibration from views of a chessboard or ChArUco board (ROS camera_info YAML).
    ///
    /// Example: codewheel calibrate --board chessboard:9x6:0.025 'views/*.png' --out calib/cam.yaml
    Calibrate(calibrate::CalibrateArgs),
    /// Several cameras, one world: a camera located from the arena's floor tags.
    ///
    /// Example: codewheel world locate cam0.mp4 --world world.yaml --calib cam0.yaml --out cam0-pose.yaml
    #[command(subcommand)]
    World(world::WorldCommand),
    /// Several cameras, one stream: the readings of each camera's `read
    /// --ros2 --camera-pose`, received over Zenoh, fused per robot and wheel
    /// into one arena stream (JSON Lines, and with --ros2 a ROS 2 node).
    ///
    /// Example: codewheel fuse --cameras cam0,cam1 --world world.yaml --out fused.jsonl --ros2
    Fuse(fuse::FuseArgs),
    /// Print codewheel's ROS 2 topics as JSON Lines, read over rmw_zenoh
    /// (the readings of `read --ros2`, on this machine or another), without ROS.
    ///
    /// Example: codewheel echo /codewheel/joint_states --zenoh-connect tcp/192.0.2.7:7447
    Echo(ros2::EchoArgs),
    /// A self-contained HTML report of readings: per wheel the unwrapped angle
    /// and the confidence over time, status counts, and against a truth the error histogram.
    ///
    /// Example: codewheel report readings.jsonl --truth truth.jsonl --rig rig.json --out report.html
    Report(report::ReportArgs),
}

pub use simulate::SimulateArgs;

/// A run stopped by SIGINT or SIGTERM after finishing its outputs: the
/// binary exits with 128 + the signal's number (130, 143), as a shell does.
#[derive(Debug)]
pub struct Interrupted(pub i32);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "interrupted by {}: stopped after the current frame, every output finished", codewheel::interrupt::signal_name(self.0))
    }
}

impl std::error::Error for Interrupted {}

impl Cli {
    /// Runs the parsed command.
    pub fn run(self) -> Result<()> {
        match self.command {
            Command::Sequence(c) => sequence::run(c),
            Command::Codebook(c) => codebook::run(c),
            Command::Print(a) => print::run(a),
            Command::Rig(c) => rig::run(c),
            Command::Simulate(a) => simulate::run(a),
            Command::Detect(a) => detect::run(a),
            Command::Read(a) => read::run(*a),
            Command::Compare(a) => compare::run(a),
            Command::Evaluate(a) => evaluate::run(&a),
            Command::Calibrate(a) => calibrate::run(a),
            Command::Report(a) => report::run(a),
            Command::Echo(a) => ros2::echo(a),
            Command::World(c) => world::run(c),
            Command::Fuse(a) => fuse::run(a),
        }
    }
}
