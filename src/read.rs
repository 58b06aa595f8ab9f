//! The reading loop: frames from a source through the [`Pipeline`] into
//! every [`Sink`], with the counts a summary gives. The `codewheel read`
//! command is this loop with sinks chosen by its flags; a Rust program calls
//! it the same way (`examples/read_video.rs`).
//!
//! A frame that cannot be read (undecodable, the wrong size) is reported
//! through [`Progress::warn`], written to every sink as a readings line with
//! an `error` and no robots, and skipped: every reading already made is
//! kept. A failing sink stops the loop, after every sink has been finished.
//! So does SIGINT or SIGTERM once [`crate::interrupt::install`] has been
//! called: the loop stops after the current frame, finishes every sink and
//! returns its summary with [`Summary::interrupted`] set.
//!
//! A live frame ([`crate::source::live`]) carries its capture time, the
//! frames dropped before it and any gap into its readings line, and the
//! time from its capture to its line written to every sink goes into
//! [`Summary::latency`].

use crate::error::Result;
use crate::output::{Sink, SinkFrame};
use crate::pipeline::lookback::{self, Held};
use crate::pipeline::Pipeline;
use crate::readings::{FrameRead, FrameReadings, WheelStatus};
use crate::source::Frame;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// What the loop reports as it goes.
pub trait Progress {
    /// A frame was read (or skipped) and written to every sink.
    fn frame(&mut self, _readings: &FrameReadings) {}
    /// Something the user should know that does not stop the run.
    fn warn(&mut self, message: &str) {
        eprintln!("warning: {message}");
    }
}

/// Progress that says nothing but the warnings, on stderr.
pub struct Quiet;

impl Progress for Quiet {}

/// Loop settings.
#[derive(Clone, Debug, Default)]
pub struct ReadOptions {
    /// Stop after this many frames.
    pub max_frames: Option<u64>,
    /// The camera's name and place in the world, for several cameras.
    pub placement: Option<Placement>,
    /// Frames of a file held back before they are written, so that a
    /// robot found again is followed back through the frames it was
    /// missing in ([`crate::pipeline::lookback`]; temporal readers only,
    /// never a live source's frames). 0, the default, holds none.
    pub lookback: usize,
}

/// One camera of several (`read --camera-name`, `--camera-pose`): each line
/// says which camera took it and when (`camera`, `stamp_s`), and with the
/// camera's pose each robot's pose in the world (`position`, `rotation`).
#[derive(Clone, Debug)]
pub struct Placement {
    /// The camera's name and pose.
    pub camera: crate::world::CameraPlace,
    /// The frames' wall-clock time base (their `stamp_s`).
    pub timebase: crate::source::clock::Timebase,
}

impl Placement {
    /// Marks `readings` as this camera's, with its robots in the world.
    pub fn apply(&self, readings: &mut FrameReadings) {
        readings.camera = Some(self.camera.name.clone());
        readings.stamp_s = Some(self.timebase.epoch_ns(readings.time_s) as f64 / 1e9);
        if let Some(wfc) = &self.camera.world_from_camera {
            for r in &mut readings.robots {
                let world: crate::geometry::WorldFromTag = *wfc * crate::geometry::CameraFromTag::from_rvec_tvec(r.rvec, r.tvec);
                let (rotation, position) = world.rvec_tvec();
                r.position = Some(position);
                r.rotation = Some(rotation);
            }
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    /// Frames taken from the source.
    pub frames: u64,
    /// Of those, skipped with an error.
    pub skipped: u64,
    /// Wheel readings `ok`.
    pub ok: u64,
    /// Wheel readings `low_confidence`.
    pub low_confidence: u64,
    /// Wheel readings `not_visible`.
    pub not_visible: u64,
    /// Wall time of the loop.
    pub elapsed: Duration,
    /// What the sinks said when they finished (where their output is).
    pub notes: Vec<String>,
    /// Frames the source's timestamps say exist but that were not decoded:
    /// the gaps in the frame numbers ([`crate::source::clock`]).
    pub missing: u64,
    /// Where the first gaps are: the time (seconds) of the frame before
    /// each (at most [`GAPS_LISTED`]).
    pub gaps_s: Vec<f64>,
    /// The number of the last frame taken.
    pub last_frame: Option<u64>,
    /// The signal that stopped the loop early (SIGINT = 2, SIGTERM = 15).
    pub interrupted: Option<i32>,
    /// Live frames: seconds from capture to the readings line written to every sink.
    pub latency: Latency,
    /// Live frames: frames the source gave that were dropped while the pipeline was busy.
    pub dropped: u64,
    /// Frames the video's decoder flagged as damaged (their wheels read `low_confidence` at best).
    pub damaged: u64,
    /// Robots added to frames by following them back ([`ReadOptions::lookback`]), robot-frames.
    pub looked_back: u64,
}

/// Width of a [`Latency`] bin (seconds): a tenth of a millisecond.
const LATENCY_BIN_S: f64 = 1e-4;

/// Latencies over this (seconds) share the last bin; the maximum is kept exactly.
const LATENCY_RANGE_S: f64 = 10.0;

/// Latencies counted in bins of a tenth of a millisecond, so that a run of days
/// holds them in a fixed 400 kB; quantiles to that.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Latency {
    bins: Vec<u32>,
    count: u64,
    max_s: f64,
}

impl Latency {
    /// Counts one latency (seconds).
    pub fn add(&mut self, seconds: f64) {
        let s = if seconds.is_finite() { seconds.max(0.0) } else { LATENCY_RANGE_S };
        if self.bins.is_empty() {
            self.bins = vec![0; (LATENCY_RANGE_S / LATENCY_BIN_S) as usize + 1];
        }
        let last = self.bins.len() - 1;
        let bin = ((s / LATENCY_BIN_S) as usize).min(last);
        self.bins[bin] = self.bins[bin].saturating_add(1);
        self.count += 1;
        self.max_s = self.max_s.max(s);
    }

    /// Latencies counted.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest, seconds.
    pub fn max_s(&self) -> f64 {
        self.max_s
    }

    /// The `q` quantile (0 to 1), seconds: the middle of its bin (at most
    /// the maximum); `None` before any latency is counted.
    pub fn quantile_s(&self, q: f64) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return Some(((i as f64 + 0.5) * LATENCY_BIN_S).min(self.max_s));
            }
        }
        Some(self.max_s)
    }

    /// "median 12.3 ms, p95 20.1 ms, max 31.0 ms", when any were counted.
    pub fn describe(&self) -> Option<String> {
        let (m, p) = (self.quantile_s(0.5)?, self.quantile_s(0.95)?);
        Some(format!("median {:.1} ms, p95 {:.1} ms, max {:.1} ms", m * 1e3, p * 1e3, self.max_s * 1e3))
    }
}

/// Gaps whose place [`Summary::gaps_s`] keeps.
pub const GAPS_LISTED: usize = 8;

impl Summary {
    /// Frames per second of the loop.
    pub fn frames_per_second(&self) -> f64 {
        self.frames as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// The damaged frames in a sentence, when there are any.
    pub fn damaged_note(&self) -> Option<String> {
        (self.damaged > 0).then(|| {
            format!(
                "{} frame{} the decoder flagged as damaged (concealed errors, or predicted from such a frame): their wheels are low_confidence at best",
                self.damaged,
                if self.damaged == 1 { "" } else { "s" }
            )
        })
    }

    /// The missing frames in a sentence ("12 frames missing in the source
    /// (gaps after 0.77 s)"), when there are any.
    pub fn missing_note(&self) -> Option<String> {
        if self.missing == 0 {
            return None;
        }
        let mut at: Vec<String> = self.gaps_s.iter().map(|t| format!("{t:.2} s")).collect();
        if self.gaps_s.len() == GAPS_LISTED {
            at.push("...".into());
        }
        let s = if self.missing == 1 { "" } else { "s" };
        Some(format!("{} frame{s} missing in the source: its timestamps skip them (gaps after {})", self.missing, at.join(", ")))
    }

    /// A warning when a stream that states `stated` frames ended before
    /// them (both the frames read and the last frame's number fall short;
    /// `None` when it did not, or when the run stopped at `--max-frames`).
    /// A run stopped by a signal says so, not that the file was cut short.
    pub fn short_stream_note(&self, stated: Option<u64>, max_frames: Option<u64>) -> Option<String> {
        let stated = stated?;
        let reached = self.last_frame.map_or(0, |f| f + 1);
        let stopped_early = max_frames.is_some_and(|m| self.frames >= m);
        let short = !stopped_early && self.frames < stated && reached < stated;
        if let (true, Some(sig)) = (short, self.interrupted) {
            return Some(format!(
                "interrupted by {} at frame {reached} of the {stated} its container states ({} frames read)",
                crate::interrupt::signal_name(sig),
                self.frames
            ));
        }
        short.then(|| {
            format!(
                "the stream ended at frame {reached} of the {stated} its container states ({} frames read): the rest could not be read (a damaged or truncated file?)",
                self.frames
            )
        })
    }
}

/// Reads `frames` with `pipeline` into `sinks`, in order.
///
/// ```
/// use codewheel::{camera::Camera, output::Sink, pipeline::{Pipeline, PipelineConfig}, rig::Rig};
/// use codewheel::read::{run, Quiet, ReadOptions};
/// use codewheel::source::{DeviceRequest, Input, Source};
///
/// let mut pipeline = Pipeline::new(Camera::load("calib/sim-640x480.yaml")?, Rig::load("fixtures/demo/rig.json")?, PipelineConfig::default())?;
/// let source = Source::open(&Input::resolve("fixtures/demo/demo.mp4")?, 30.0, DeviceRequest::default())?;
/// let out = std::env::temp_dir().join("codewheel-doc-readings.jsonl");
/// let mut sinks: Vec<Box<dyn Sink>> = vec![Box::new(codewheel::output::JsonLinesWriter::create(&out)?)];
/// let summary = run(source, &mut pipeline, &mut sinks, ReadOptions { max_frames: Some(5), ..ReadOptions::default() }, &mut Quiet)?;
/// assert_eq!((summary.frames, summary.ok), (5, 10));
/// assert_eq!(std::fs::read_to_string(&out)?.lines().count(), 5);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// When a sink fails (the others are finished first), the annotated frame
/// cannot be drawn, or a frame cannot be read for want of memory or threads
/// ([`crate::Error::Resources`]; its line is written first). Any other
/// frame that cannot be read is not an error: its line says why.
pub fn run(
    frames: impl Iterator<Item = Frame>,
    pipeline: &mut Pipeline,
    sinks: &mut [Box<dyn Sink + '_>],
    options: ReadOptions,
    progress: &mut dyn Progress,
) -> Result<Summary> {
    let annotate = sinks.iter().any(|s| s.wants_annotation());
    let windows = sinks.iter().any(|s| s.wants_windows());
    let started = Instant::now();
    let mut summary = Summary::default();
    let mut last_time = 0.0;
    let mut frames = frames.peekable();
    // Frames read and not yet written (the lookback's; none without it).
    let mut held: VecDeque<(Held, Extra)> = VecDeque::new();
    let hold = lookback::frames_to_hold(options.lookback, pipeline.camera().width, pipeline.camera().height);
    let looks_back = hold > lookback::FOUND_FRAMES && (pipeline.config().reader.temporal || pipeline.config().reader.motion);
    let mut out = Writer { sinks, annotate, placement: options.placement.as_ref() };
    let result = (|| -> Result<()> {
        while let Some(frame) = frames.next() {
            if options.max_frames.is_some_and(|m| summary.frames >= m) {
                break;
            }
            if let Some(sig) = crate::interrupt::requested() {
                summary.interrupted = Some(sig);
                break;
            }
            summary.frames += 1;
            if let Some(w) = &frame.warning {
                progress.warn(w);
            }
            if let Some(last) = summary.last_frame.filter(|&l| frame.index > l + 1) {
                summary.missing += frame.index - last - 1;
                if summary.gaps_s.len() < GAPS_LISTED {
                    summary.gaps_s.push(last_time);
                }
            }
            summary.last_frame = Some(frame.index);
            last_time = frame.time_s;
            let live = frame.live;
            // A file's next frame is searched for tags beside this one's
            // poses and wheels; a live source's is not waited for.
            let last = options.max_frames.is_some_and(|m| summary.frames >= m);
            // Peeking at a live source would wait for its next frame and
            // hold it back: the newest frame is read, so never.
            let next =
                if live.is_none() && !last { frames.peek().and_then(|n| n.image.as_ref().ok().map(|img| (n.index, img))) } else { None };
            let read = frame.image.and_then(|img| pipeline.process_ahead(frame.index, frame.time_s, &img, next).map(|r| (r, img)));
            // A frame that could not be read for want of memory or threads
            // ends the run (its line written, every output finished): the
            // frames after it would fail the same way, and a run of skipped
            // frames is no success.
            let mut out_of_resources = None;
            let (mut read, image) = match read {
                Ok((r, img)) => (r, Some(img)),
                Err(e) => {
                    summary.skipped += 1;
                    progress.warn(&format!("frame {} skipped: {e}", frame.index));
                    let error = Some(e.to_string());
                    let readings = FrameReadings { frame: frame.index, time_s: frame.time_s, error, ..FrameReadings::default() };
                    out_of_resources = matches!(e, crate::Error::Resources(_)).then_some(e);
                    (FrameRead { readings, windows: Vec::new() }, None)
                }
            };
            // Live frames are never held: they are written as they are read.
            let holds = looks_back && live.is_none();
            let stop = out_of_resources.is_some();
            // A frame held back keeps its windows only for a sink that reads them.
            if !windows {
                read.windows = Vec::new();
            }
            let extra = Extra { live, damaged: frame.damaged, out_of_resources };
            held.push_back((Held { frame: frame.index, time_s: frame.time_s, image, read }, extra));
            if holds {
                // A robot that cannot be followed back keeps the frames as read.
                match lookback::look_back(pipeline, &mut held) {
                    Ok(added) => summary.looked_back += added,
                    Err(e) => progress.warn(&format!("frame {}: a robot found again could not be followed back: {e}", frame.index)),
                }
            }
            // The newest frame makes `hold` while it is looked back from.
            let keep = if holds && !stop { hold - 1 } else { 0 };
            while held.len() > keep {
                if let Some((h, extra)) = held.pop_front() {
                    out.write(h, extra, pipeline, &mut summary, progress)?;
                }
            }
        }
        // A live source ends its frames when a signal comes while it waits.
        if summary.interrupted.is_none() {
            summary.interrupted = crate::interrupt::requested();
        }
        Ok(())
    })();
    // The frames still held are written whatever stopped the loop, but a
    // failing sink: the loop's error is then the run's, and they are lost.
    let mut first_error = result.err();
    while let Some((h, extra)) = held.pop_front() {
        if first_error.is_some() {
            break;
        }
        first_error = out.write(h, extra, pipeline, &mut summary, progress).err();
    }
    summary.elapsed = started.elapsed();
    for sink in out.sinks.iter_mut() {
        match sink.finish() {
            Ok(Some(note)) => summary.notes.push(note),
            Ok(None) => {}
            Err(e) => first_error = first_error.or(Some(e)),
        }
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// What the loop keeps of a frame beside what it read, to its writing.
struct Extra {
    live: Option<crate::source::live::LiveStamp>,
    damaged: bool,
    out_of_resources: Option<crate::Error>,
}

/// Where the frames go, and how.
struct Writer<'s, 'b> {
    sinks: &'s mut [Box<dyn Sink + 'b>],
    annotate: bool,
    placement: Option<&'s Placement>,
}

impl Writer<'_, '_> {
    /// Writes one frame to every sink and counts its wheels; a frame that
    /// could not be read for want of memory or threads is written, then
    /// returned as the run's error.
    fn write(&mut self, held: Held, extra: Extra, pipeline: &Pipeline, summary: &mut Summary, progress: &mut dyn Progress) -> Result<()> {
        let Held { image, read: FrameRead { mut readings, windows }, .. } = held;
        let Extra { live, damaged, out_of_resources } = extra;
        if let Some(p) = self.placement {
            p.apply(&mut readings);
        }
        if damaged {
            // What the decoder concealed may look like a tread: nothing of it is `ok`.
            readings.damaged = Some(true);
            for w in readings.robots.iter_mut().flat_map(|r| &mut r.wheels) {
                if w.status == WheelStatus::Ok {
                    w.status = WheelStatus::LowConfidence;
                }
            }
            if summary.damaged == 0 {
                progress.warn(&format!(
                    "frame {}: the decoder concealed damage in it (or in a frame it is predicted from); its wheels and those of the frames after it up to the next whole key frame are low_confidence",
                    readings.frame
                ));
            }
            summary.damaged += 1;
        }
        if let Some(l) = &live {
            readings.capture_s = Some(l.capture_s);
            readings.dropped_before = Some(l.dropped_before);
            readings.gap_before_s = l.gap_before_s;
            summary.dropped += l.dropped_before;
        }
        for w in readings.robots.iter().flat_map(|r| &r.wheels) {
            match w.status {
                WheelStatus::Ok => summary.ok += 1,
                WheelStatus::LowConfidence => summary.low_confidence += 1,
                WheelStatus::NotVisible => summary.not_visible += 1,
            }
        }
        let annotated = match (&image, self.annotate) {
            (Some(img), true) => Some(crate::output::annotate::draw(img, &readings, pipeline.camera(), pipeline.rig(), &windows)?),
            _ => None,
        };
        let sink_frame = SinkFrame {
            readings: &readings,
            image: image.as_ref(),
            camera: pipeline.camera(),
            rig: pipeline.rig(),
            windows: &windows,
            annotated: annotated.as_ref(),
        };
        let mut warn = |m: &str| progress.warn(m);
        for sink in self.sinks.iter_mut() {
            sink.write(&sink_frame, &mut warn)?;
        }
        if let Some(l) = &live {
            summary.latency.add(l.captured.elapsed().as_secs_f64());
        }
        progress.frame(&readings);
        match out_of_resources {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_quantiles_come_from_tenth_of_a_millisecond_bins() {
        let mut l = Latency::default();
        assert_eq!((l.quantile_s(0.5), l.describe()), (None, None));
        for ms in 1..=100 {
            l.add(f64::from(ms) / 1000.0);
        }
        l.add(42.0);
        l.add(f64::NAN);
        assert_eq!(l.count(), 102);
        // The 51st and 97th of 102, to a bin.
        assert!((l.quantile_s(0.5).unwrap() - 0.051).abs() <= LATENCY_BIN_S, "{:?}", l.quantile_s(0.5));
        assert!((l.quantile_s(0.95).unwrap() - 0.097).abs() <= LATENCY_BIN_S);
        assert_eq!(l.max_s(), 42.0);
        // Past the range: the last bin, and never above the maximum.
        assert!(l.quantile_s(1.0).unwrap() <= 42.0 && l.quantile_s(1.0).unwrap() >= 10.0);
        let d = l.describe().unwrap();
        assert!(d.starts_with("median 5") && d.contains(", p95 9") && d.ends_with(", max 42000.0 ms"), "{d}");
    }

    #[test]
    fn a_stream_stopped_by_a_signal_is_not_called_damaged() {
        let mut s = Summary { frames: 97, last_frame: Some(96), ..Summary::default() };
        let note = s.short_stream_note(Some(600), None).unwrap();
        assert!(note.contains("damaged or truncated"), "{note}");
        s.interrupted = Some(signal_hook::consts::SIGTERM);
        let note = s.short_stream_note(Some(600), None).unwrap();
        assert!(note.starts_with("interrupted by SIGTERM at frame 97 of the 600") && !note.contains("damaged"), "{note}");
        assert_eq!(s.short_stream_note(Some(600), Some(97)), None);
    }
}
