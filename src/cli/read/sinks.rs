//! The sinks a `read` run writes to, made from its plan, each output
//! locked first.

use super::open::SourceInfo;
use super::plan::ReadPlan;
use anyhow::{Context, Result};
use codewheel::output::annotate::AnnotatedOutput;
use codewheel::output::csv::CsvWriter;
use codewheel::output::foxglove::FoxgloveServer;
use codewheel::output::lock::OutputLock;
use codewheel::output::mcap::McapRecorder;
use codewheel::output::memory::Collected;
use codewheel::output::ros2::Ros2Sink;
use codewheel::output::udp::UdpSender;
use codewheel::output::video::is_video;
use codewheel::output::{JsonLinesWriter, Sink, SinkFrame};

/// The sinks and the locks held on their files for the run.
pub struct Sinks<'c> {
    /// In the order they are given each frame.
    pub sinks: Vec<Box<dyn Sink + 'c>>,
    /// Released when the run ends.
    pub locks: Vec<OutputLock>,
}

/// Each output of `plan` locked (a second run on the same file is refused,
/// held until the run ends) before anything truncates it, then opened; the
/// frames' readings are also kept in `collected` when there is a truth to
/// score against. An annotated folder is locked as a folder; a bad
/// --annotate name is left to its own error.
pub fn build<'c>(plan: &ReadPlan<'_>, info: &SourceInfo, collected: &'c mut Collected) -> Result<Sinks<'c>> {
    let a = plan.args;
    let annotate_dir = |p: &std::path::Path| Some(p) == a.annotate.as_deref() && !is_video(p);
    let locks = a
        .outputs()
        .into_iter()
        .filter(|p| !(annotate_dir(p) && p.extension().is_some()))
        .map(|p| OutputLock::acquire(p, annotate_dir(p)))
        .collect::<codewheel::Result<Vec<_>>>()?;
    let mut sinks: Vec<Box<dyn Sink + 'c>> = Vec::new();
    if let Some(t) = &a.annotate {
        sinks.push(Box::new(AnnotatedOutput::create(t, info.fps, plan.camera.width, plan.camera.height).context("--annotate")?));
    }
    match &a.out {
        Some(p) => sinks.push(Box::new(JsonLinesWriter::create(p)?)),
        // The demo without --out prints only its summary.
        None if plan.demo => {}
        None => sinks.push(Box::new(JsonLinesWriter::stdout())),
    }
    if let Some(p) = &a.csv {
        sinks.push(Box::new(if plan.live { CsvWriter::create_live(p)? } else { CsvWriter::create(p)? }));
    }
    if let Some(p) = &a.mcap {
        sinks.push(Box::new(McapRecorder::create(p, a.annotate.is_some())?.with_timebase(info.timebase)));
    }
    if let Some(addr) = &a.udp {
        sinks.push(Box::new(UdpSender::new(addr).context("--udp")?));
    }
    if plan.truth.is_some() {
        sinks.push(Box::new(collected));
    }
    if let Some(addr) = &a.foxglove {
        let robots: Vec<&str> = plan.rig.robots.iter().map(|r| r.name.as_str()).collect();
        let server = FoxgloveServer::start(addr, &robots).context("--foxglove")?.with_timebase(info.timebase);
        eprintln!("Foxglove: serving {} (in Foxglove: Open connection)", server.url());
        if a.foxglove_wait {
            eprintln!("waiting for a Foxglove client to subscribe");
            server.wait_for_client();
        }
        sinks.push(Box::new(server));
    }
    if let Some(options) = &plan.ros2 {
        let robots: Vec<String> = plan.rig.robots.iter().map(|r| r.name.clone()).collect();
        let mut node = Ros2Sink::start(options.clone(), &robots).context("--ros2")?;
        node.set_timebase(info.timebase);
        eprintln!("{} (ros2 topic list: /codewheel/joint_states, /codewheel/tags/..., /tf, /codewheel/readings)", node.description());
        sinks.push(Box::new(node));
    }
    if let Some(ms) = a.slow_down_ms {
        sinks.insert(0, Box::new(SlowDown(std::time::Duration::from_millis(ms))));
    }
    Ok(Sinks { sinks, locks })
}

/// Sleeps on every frame (`--slow-down-ms`): a reader slower than its camera, for tests.
struct SlowDown(std::time::Duration);

impl Sink for SlowDown {
    fn write(&mut self, _frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> codewheel::Result<()> {
        std::thread::sleep(self.0);
        Ok(())
    }
}
