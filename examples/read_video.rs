//! A video read into JSON Lines and an MCAP recording with the library's
//! reading loop: what `codewheel read VIDEO --out DIR/readings.jsonl --mcap
//! DIR/run.mcap` does, in a few lines of Rust.
//!
//! ```sh
//! cargo run --release --example read_video -- fixtures/demo/demo.mp4 fixtures/demo/rig.json calib/sim-640x480.yaml /tmp/demo-out
//! ```

use codewheel::camera::Camera;
use codewheel::output::mcap::McapRecorder;
use codewheel::output::{JsonLinesWriter, Sink};
use codewheel::pipeline::{Pipeline, PipelineConfig};
use codewheel::read::{run, Quiet, ReadOptions};
use codewheel::rig::Rig;
use codewheel::source::{DeviceRequest, Input, Source};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [video, rig, calib, out] = args.as_slice() else {
        eprintln!("usage: read_video VIDEO RIG CALIB OUT_DIR");
        std::process::exit(2);
    };
    let mut pipeline = Pipeline::new(Camera::load(calib)?, Rig::load(rig)?, PipelineConfig::default())?;
    let source = Source::open(&Input::resolve(video)?, 30.0, DeviceRequest::default())?;
    let out = Path::new(out);
    std::fs::create_dir_all(out)?;
    let mut sinks: Vec<Box<dyn Sink>> =
        vec![Box::new(JsonLinesWriter::create(out.join("readings.jsonl"))?), Box::new(McapRecorder::create(&out.join("run.mcap"), false)?)];
    let summary = run(source, &mut pipeline, &mut sinks, ReadOptions::default(), &mut Quiet)?;
    println!(
        "{} frames, {} wheel readings ok, {:.0} frames/s; wrote {}",
        summary.frames,
        summary.ok,
        summary.frames_per_second(),
        out.display()
    );
    Ok(())
}
