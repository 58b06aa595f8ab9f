//! `codewheel fuse`: the readings of several cameras' `read --ros2`,
//! received over Zenoh, fused into one stream for the arena
//! ([`codewheel::fuse`]), written as JSON Lines and published over ROS 2.

use super::numbers::{number, MOMENT_S, SILENCE_S, TIMEOUT_S};
use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::fuse::{FuseOptions, Fuser};
use codewheel::output::foxglove::FoxgloveServer;
use codewheel::output::mcap::McapRecorder;
use codewheel::output::ros2::{Ros2Options, Ros2Sink, READINGS, STATE_QOS};
use codewheel::output::JsonLinesWriter;
use codewheel::readings::FrameReadings;
use codewheel::ros2::msg::CdrReader;
use codewheel::ros2::names;
use codewheel::ros2::node::Node;
use codewheel::ros2::STRING;
use codewheel::source::clock::{StartOrigin, Timebase};
use codewheel::world::World;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Readings lines waiting in the subscription, at most.
const RECEIVE_QUEUE: usize = 1024;

#[derive(Args, Debug)]
pub struct FuseArgs {
    /// The cameras to fuse, by the names their `read --camera-name` gives (NAME,NAME,...).
    #[arg(long, value_delimiter = ',', required = true)]
    cameras: Vec<String>,
    /// The arena's floor tags (codewheel-world/1): the world the cameras were located in.
    #[arg(long)]
    world: PathBuf,
    /// The fused readings, JSON Lines (the readings schema, poses in the
    /// world, `views` naming the cameras).
    #[arg(long)]
    out: PathBuf,
    /// Also record the fused stream as MCAP (the topics of `read --mcap`, poses in `world`).
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// Serve the fused stream live to Foxglove on HOST:PORT (as `read
    /// --foxglove`; poses in `world`): the whole arena in one view.
    #[arg(long, value_name = "HOST:PORT")]
    foxglove: Option<String>,
    /// Also publish the fused stream as a ROS 2 node (topics of `read
    /// --ros2` in --publish-namespace, poses in `world`).
    #[arg(long)]
    ros2: bool,
    /// The namespace of the cameras' topics (their `read --ros2-namespace`).
    #[command(flatten)]
    zenoh: super::ros2::ZenohArgs,
    /// The namespace the fused topics are published in (with --ros2); not the cameras'.
    #[arg(long, value_name = "NS", default_value = "/arena")]
    publish_namespace: String,
    /// Stop once every camera has been heard and all have gone silent
    /// (recorded clips read to their end).
    #[arg(long)]
    until_silent: bool,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long, value_name = "SECONDS", value_parser = number(TIMEOUT_S))]
    duration: Option<f64>,
    /// A camera that sends nothing for this long is said to be silent and
    /// the others are fused without it, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0, value_parser = number(SILENCE_S))]
    silence: f64,
    /// Lines whose stamps lie this close are one moment, seconds (half the
    /// cameras' frame interval).
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0 / 60.0, value_parser = number(MOMENT_S))]
    tolerance: f64,
}

/// Where the fused stream goes.
struct Outputs {
    jsonl: JsonLinesWriter,
    mcap: Option<McapRecorder>,
    foxglove: Option<FoxgloveServer>,
    ros2: Option<Ros2Sink>,
}

pub fn run(a: FuseArgs) -> Result<()> {
    let mut cameras: Vec<String> = Vec::new();
    for c in &a.cameras {
        if c.is_empty() || cameras.contains(c) {
            bail!("--cameras {}: each camera once, by name", a.cameras.join(","));
        }
        cameras.push(c.clone());
    }
    let deadline = a.duration.map(|d| Instant::now() + Duration::from_secs_f64(d));
    let outputs: Vec<&std::path::Path> = std::iter::once(a.out.as_path()).chain(a.mcap.as_deref()).collect();
    super::refuse_overwrite(&[a.world.as_path()], &outputs)?;
    let world = World::load(&a.world)?;
    let namespace = names::validate_namespace(&a.zenoh.namespace).context("--ros2-namespace")?;
    let publish_namespace = names::validate_namespace(&a.publish_namespace).context("--publish-namespace")?;
    if a.ros2 && publish_namespace == namespace {
        bail!("--publish-namespace {publish_namespace} is the cameras' own: the fused topics would mix with theirs");
    }
    let domain = codewheel::ros2::domain_from_env()?;
    // A client of its router; a peer the readers reach directly when it listens.
    let zenoh = a.zenoh.zenoh(!a.zenoh.listens())?;
    let node = Node::open(&zenoh, domain, &namespace, "codewheel_fuse_in").with_context(|| {
        format!("no Zenoh router at {} (start one: `ros2 run rmw_zenoh_cpp rmw_zenohd`, or zenohd)", zenoh.connect_text())
    })?;
    let subscription = node.subscribe(READINGS, STRING, STATE_QOS, RECEIVE_QUEUE)?;
    let _locks = outputs.iter().map(|p| codewheel::output::lock::OutputLock::acquire(p, false)).collect::<codewheel::Result<Vec<_>>>()?;
    let out = JsonLinesWriter::create(&a.out)?;
    let world_frame = codewheel::output::topics::WORLD_FRAME;
    let mut mcap = a.mcap.as_ref().map(|p| McapRecorder::create(p, false).map(|m| m.with_frame_id(world_frame))).transpose()?;
    let mut foxglove = match &a.foxglove {
        Some(addr) => {
            let server = FoxgloveServer::start(addr, &[]).context("--foxglove")?.with_frame_id(world_frame);
            eprintln!("Foxglove: serving {} (in Foxglove: Open connection)", server.url());
            Some(server)
        }
        None => None,
    };
    let mut publisher = if a.ros2 {
        let options = Ros2Options {
            zenoh: zenoh.clone(),
            domain,
            namespace: publish_namespace.clone(),
            node: "codewheel_fuse".into(),
            frame_id: codewheel::output::topics::WORLD_FRAME.into(),
            images: false,
            wait_for_subscriber: None,
            placement: None,
        };
        Some(Ros2Sink::start(options, &[]).context("--ros2")?)
    } else {
        None
    };
    eprintln!(
        "fuse: cameras {} on {} over Zenoh ({}), {} floor tags in {}{}",
        cameras.join(", "),
        subscription.topic(),
        if a.zenoh.listens() { format!("a peer listening on {}", zenoh.listen.join(", ")) } else { zenoh.connect_text() },
        world.tags.len(),
        a.world.display(),
        publisher.as_ref().map(|p| format!("; publishing as {}", p.description())).unwrap_or_default()
    );
    codewheel::interrupt::install().context("cannot install the SIGINT and SIGTERM handlers")?;
    let mut fuser = Fuser::new(FuseOptions { cameras: cameras.clone(), tolerance_s: a.tolerance });
    let mut heard: BTreeMap<String, Instant> = BTreeMap::new();
    let mut silent: BTreeSet<String> = BTreeSet::new();
    let (mut received, mut written, mut bad_said) = (0u64, 0u64, false);
    let mut timebase_set = false;
    let mut warn = |m: &str| eprintln!("warning: {m}");
    let mut emit = |frames: Vec<FrameReadings>, outs: &mut Outputs| -> Result<()> {
        for f in frames {
            if !timebase_set {
                // Stamped as the cameras stamped them: time 0 is the first moment's stamp.
                let timebase = Timebase::new((f.stamp_s.unwrap_or(0.0).max(0.0) * 1e9) as u64, StartOrigin::Given);
                if let Some(p) = outs.ros2.as_mut() {
                    p.set_timebase(timebase);
                }
                outs.mcap = outs.mcap.take().map(|m| m.with_timebase(timebase));
                outs.foxglove = outs.foxglove.take().map(|s| s.with_timebase(timebase));
                timebase_set = true;
            }
            outs.jsonl.write(&f)?;
            if let Some(m) = outs.mcap.as_mut() {
                m.write_frame(&f, None)?;
            }
            if let Some(s) = outs.foxglove.as_mut() {
                s.publish(&f, None)?;
            }
            if let Some(p) = outs.ros2.as_mut() {
                p.publish(&f, None, &mut warn)?;
            }
            written += 1;
        }
        Ok(())
    };
    let mut outs = Outputs { jsonl: out, mcap: mcap.take(), foxglove: foxglove.take(), ros2: publisher.take() };
    loop {
        if codewheel::interrupt::requested().is_some() || deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        if let Some(m) = subscription.recv_timeout(Duration::from_millis(50))? {
            let line = CdrReader::new(&m.payload).and_then(|mut r| r.string());
            match line.map(|l| serde_json::from_str::<FrameReadings>(&l)) {
                Ok(Ok(f)) => {
                    if let Some(c) = f.camera.clone() {
                        heard.insert(c, Instant::now());
                    }
                    fuser.push(f);
                    received += 1;
                }
                _ if !bad_said => {
                    eprintln!("warning: {}: a message that is no readings line is left out", subscription.topic());
                    bad_said = true;
                }
                _ => {}
            }
        }
        // Silence: nothing heard for --silence; a camera never heard counts
        // from the first line of any camera (cameras start one by one).
        let first_heard = heard.values().min().copied();
        for c in &cameras {
            let Some(since) = heard.get(c).copied().or(first_heard) else { continue };
            let quiet = since.elapsed() >= Duration::from_secs_f64(a.silence);
            if quiet && silent.insert(c.clone()) {
                let what = if heard.contains_key(c) { "has gone silent" } else { "has sent nothing yet" };
                eprintln!("warning: camera {c} {what} ({} s): fusing the others", a.silence);
            } else if !quiet && silent.remove(c) {
                eprintln!("camera {c} is back");
            }
        }
        for n in fuser.take_notes() {
            eprintln!("warning: {n}");
        }
        let ready = fuser.ready(&silent, false);
        emit(ready, &mut outs)?;
        if a.until_silent && heard.len() == cameras.len() && silent.len() == cameras.len() {
            break;
        }
    }
    let rest = fuser.ready(&silent, true);
    emit(rest, &mut outs)?;
    for n in fuser.take_notes() {
        eprintln!("warning: {n}");
    }
    {
        use codewheel::output::Sink;
        let sinks: [Option<&mut dyn Sink>; 3] = [
            outs.mcap.as_mut().map(|m| m as &mut dyn Sink),
            outs.foxglove.as_mut().map(|s| s as &mut dyn Sink),
            outs.ros2.as_mut().map(|p| p as &mut dyn Sink),
        ];
        for sink in sinks.into_iter().flatten() {
            if let Some(text) = sink.finish()? {
                eprintln!("{text}");
            }
        }
    }
    node.close();
    let late = if fuser.late() > 0 { format!(" ({} too late to fuse)", fuser.late()) } else { String::new() };
    eprintln!("fuse: {received} lines received{late}, {written} fused frames written to {}", a.out.display());
    match codewheel::interrupt::requested() {
        Some(sig) => Err(super::Interrupted(sig).into()),
        None => Ok(()),
    }
}
