//! The pipeline made and the source opened, side by side for a file.

use super::plan::ReadPlan;
use anyhow::Result;
use codewheel::pipeline::Pipeline;
use codewheel::source::clock::{StartOrigin, Timebase};
use codewheel::source::live::LiveCounts;
use codewheel::source::{Frame, Prefetch, Source};

/// Frames of a file decoded ahead of the pipeline.
const PREFETCH_FRAMES: usize = 4;

/// What the source says of itself once open.
pub struct SourceInfo {
    /// A live source's counts of frames taken and dropped, and its losses.
    pub live_counts: Option<LiveCounts>,
    /// The frames' wall-clock time base (`--start-time` when given).
    pub timebase: Timebase,
    /// The frames the source says it holds, when it says.
    pub stated_frames: Option<u64>,
    /// Its frame rate.
    pub fps: f64,
}

/// A pipeline ready for the source's frames.
pub struct Opened {
    /// The pipeline.
    pub pipeline: Pipeline,
    /// The frames, decoded on a thread of their own while the pipeline
    /// reads the one before (a live source's thread keeps only the newest).
    pub frames: Box<dyn Iterator<Item = Frame>>,
    /// What the source says of itself.
    pub info: SourceInfo,
}

/// Makes the pipeline and opens the source of `plan`. A live source's
/// frames flow from its opening on, so the pipeline is made first; a file
/// is opened (FFmpeg loaded, the stream probed) and its first frames
/// decoded while the pipeline is made (the rig's codebooks, AprilTag's
/// tables).
pub fn open(plan: &ReadPlan<'_>) -> Result<Opened> {
    let (camera, rig, config) = (plan.camera.clone(), plan.rig.clone(), plan.config.clone());
    let fps = plan.args.fps;
    let (mut pipeline, live_counts, timebase, stated_frames, fps, frames): (_, _, _, _, _, Box<dyn Iterator<Item = Frame>>) = if plan.live {
        let pipe = Pipeline::new(camera, rig, config)?;
        let source = Source::open_with(&plan.input, fps, plan.source)?;
        (pipe, source.live_counts(), source.timebase(), source.len_hint(), source.fps(), Box::new(source))
    } else {
        let (pipe, ahead) = std::thread::scope(|s| {
            let opening = s.spawn(|| Source::open_with(&plan.input, fps, plan.source).map(|source| source.prefetch(PREFETCH_FRAMES)));
            let pipe = Pipeline::new(camera, rig, config);
            let ahead = opening.join().map_err(|_| anyhow::anyhow!("{}: the thread opening it panicked", plan.input_spec))?;
            match pipe {
                Ok(pipe) => anyhow::Ok((pipe, ahead?)),
                // The settings' error now, not after the frames being decoded.
                Err(e) => {
                    ahead.map(Prefetch::abandon).ok();
                    Err(e.into())
                }
            }
        })?;
        (pipe, None, ahead.timebase(), ahead.len_hint(), ahead.fps(), Box::new(ahead))
    };
    let timebase = plan.start_time.map_or(timebase, |ns| Timebase::new(ns, StartOrigin::Given));
    if plan.place.is_some() {
        // One camera of several: robots come in from the neighbouring views.
        pipeline.set_unseen_scan_every(codewheel::fiducial::tracker::ARENA_UNSEEN_SCAN_EVERY);
    }
    Ok(Opened { pipeline, frames, info: SourceInfo { live_counts, timebase, stated_frames, fps } })
}
