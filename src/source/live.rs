//! Live sources: a V4L2 device (FFmpeg's libavdevice), a network stream
//! that FFmpeg opens (`rtsp://`, `http(s)://`, `udp://`, `tcp://`, ...), both
//! decoded through [`crate::av`], or a GStreamer pipeline (`gst:` and a
//! pipeline ending in `appsink`, read through [`super::gst`]). Every one is
//! read the same way (docs/design.md, "Live sources"):
//!
//! - a reader thread takes every frame the source gives and keeps only the
//!   newest; the frames it replaced before the pipeline took them are
//!   counted (`dropped_before` on the next frame handed on);
//! - each frame is timed by the source's own clock where it has one (V4L2
//!   buffer timestamps, a stream's timestamps) and always by the wall clock
//!   when it was taken from the source (`capture_s`, the start of the
//!   latency the reading loop measures);
//! - a stream that ends or stalls (no frame within `--stall-timeout`; the
//!   timeout FFmpeg's reads are given) is reported and reopened with a
//!   back-off until `--reconnect`'s budget is spent; the first frame after
//!   it says how long the gap was (`gap_before_s`);
//! - the consumer's wait checks for SIGINT/SIGTERM, and dropping the source
//!   never waits on a read that hangs.
//!
//! This module sits between the source's decoder and [`crate::read::run`]:
//! [`super::Source::open`] hands it live inputs.

use super::clock::{self, Timebase};
use super::gst::{self, GstCapture, GstRead};
use super::{DeviceRequest, Frame};
use crate::av::{self, Decoded, Decoder, OpenOptions, VideoInfo};
use crate::error::{Error, Result};
use image::GrayImage;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// URL schemes taken as network streams for FFmpeg.
pub const STREAM_SCHEMES: &[&str] = &["rtsp", "rtsps", "rtmp", "http", "https", "udp", "tcp", "rtp", "srt"];

/// The prefix that marks a GStreamer pipeline.
pub const PIPELINE_PREFIX: &str = "gst:";

/// The first wait between two attempts to reopen a lost stream; each failed
/// attempt doubles it up to [`MAX_BACKOFF`].
pub const FIRST_BACKOFF: Duration = Duration::from_millis(100);

/// The longest wait between two attempts: a camera that comes back is found
/// within a second, and an attempt that is refused costs nothing.
pub const MAX_BACKOFF: Duration = Duration::from_secs(1);

/// How long the reconnect budget is by default: a camera or a server
/// restarting is back in a few seconds; one that is gone ends the run.
pub const DEFAULT_RECONNECT: Duration = Duration::from_secs(10);

/// How long a stream may send nothing before it counts as stalled (the
/// timeout of FFmpeg's opening and of each of its reads).
pub const DEFAULT_STALL_TIMEOUT: Duration = Duration::from_secs(5);

/// How long dropping a live source waits for its reader to stop before
/// leaving it (a read blocked on a stalled stream returns at the stall timeout).
const STOP_WAIT: Duration = Duration::from_secs(2);

/// How often the consumer's wait looks at the interrupt flag.
const POLL: Duration = Duration::from_millis(50);

/// How far a stream's timestamps may run from the wall clock before they
/// are no longer taken (a stream whose clock jumps, or is not one).
const STREAM_CLOCK_DRIFT_S: f64 = 2.0;

/// A live input.
#[derive(Clone, Debug, PartialEq)]
pub enum LiveInput {
    /// A V4L2 device (`/dev/videoN`).
    Device(PathBuf),
    /// A URL for FFmpeg.
    Stream(String),
    /// A GStreamer pipeline (without the `gst:` prefix), ending in `appsink`.
    Pipeline(String),
}

impl LiveInput {
    /// The input as the user gave it.
    pub fn name(&self) -> String {
        match self {
            LiveInput::Device(p) => p.to_string_lossy().into_owned(),
            LiveInput::Stream(url) => url.clone(),
            LiveInput::Pipeline(p) => format!("{PIPELINE_PREFIX}{p}"),
        }
    }
}

/// Whether `spec` is a URL of one of [`STREAM_SCHEMES`] (`scheme://...`).
pub fn is_stream_url(spec: &str) -> bool {
    spec.split_once("://").is_some_and(|(scheme, rest)| !rest.is_empty() && STREAM_SCHEMES.contains(&scheme.to_ascii_lowercase().as_str()))
}

/// How long to keep trying to open a live source that cannot be opened or
/// was lost, before the run ends (`--reconnect`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reconnect {
    /// One attempt: a source that ends or stalls ends the run.
    Off,
    /// Attempts for up to this long after each loss.
    For(Duration),
    /// Attempts until the run is stopped.
    Forever,
}

impl Default for Reconnect {
    fn default() -> Self {
        Reconnect::For(DEFAULT_RECONNECT)
    }
}

impl std::str::FromStr for Reconnect {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim() {
            "off" | "0" => Ok(Reconnect::Off),
            "forever" => Ok(Reconnect::Forever),
            t => match t.trim_end_matches('s').parse::<f64>() {
                Ok(secs) if secs.is_finite() && secs > 0.0 && secs <= 1e6 => Ok(Reconnect::For(Duration::from_secs_f64(secs))),
                _ => Err(Error::InvalidParameter(format!("--reconnect {s:?}: expected off, forever or seconds (e.g. 30)"))),
            },
        }
    }
}

/// How a live source is opened and kept.
#[derive(Clone, Copy, Debug)]
pub struct LiveOptions {
    /// A device's requested size and rate.
    pub device: DeviceRequest,
    /// The reopening budget.
    pub reconnect: Reconnect,
    /// How long the source may send nothing before it counts as stalled.
    pub stall_timeout: Duration,
}

impl Default for LiveOptions {
    fn default() -> Self {
        LiveOptions { device: DeviceRequest::default(), reconnect: Reconnect::default(), stall_timeout: DEFAULT_STALL_TIMEOUT }
    }
}

/// What a live frame carries beside its image and source time.
#[derive(Clone, Copy, Debug)]
pub struct LiveStamp {
    /// The wall clock when the frame was taken from the source, seconds
    /// since the source was first opened (the run's [`Timebase`]).
    pub capture_s: f64,
    /// The same moment on the monotonic clock (latency is measured from it).
    pub captured: Instant,
    /// Frames the source gave since the frame handed on before this one
    /// that were replaced by newer ones while the pipeline was busy.
    pub dropped_before: u64,
    /// On the first frame after the source was lost and reopened: the
    /// seconds since the last frame before the loss.
    pub gap_before_s: Option<f64>,
}

/// A stretch in which the source gave nothing.
#[derive(Clone, Debug, PartialEq)]
pub struct Gap {
    /// The time (`time_s`) of the last frame before it.
    pub after_s: f64,
    /// The number of that frame.
    pub after_frame: Option<u64>,
    /// Why the source was lost.
    pub why: String,
    /// When frames came again (`time_s` of the first), if they did.
    pub resumed_s: Option<f64>,
    /// Attempts to reopen it.
    pub attempts: u32,
}

/// What the reader thread has counted so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiveReport {
    /// Frames taken from the source.
    pub taken: u64,
    /// Of those, dropped (replaced by a newer one before the pipeline took them).
    pub dropped: u64,
    /// Of those, replaced before the consumer asked for its first frame
    /// (the run still starting): not counted as dropped.
    pub before_start: u64,
    /// Dropped frames in each second of the run (second 0 is the first after opening).
    pub dropped_per_second: Vec<u64>,
    /// The losses of the source, in order.
    pub gaps: Vec<Gap>,
    /// Why the source ended, when it did.
    pub ended: Option<String>,
}

impl LiveReport {
    /// Dropped frames a second, on average over `seconds`.
    pub fn dropped_rate(&self, seconds: f64) -> f64 {
        self.dropped as f64 / seconds.max(1e-9)
    }

    /// The most frames dropped within one second.
    pub fn max_dropped_in_a_second(&self) -> u64 {
        self.dropped_per_second.iter().copied().max().unwrap_or(0)
    }
}

/// The state the reader thread and the consumer share.
#[derive(Default)]
struct State {
    /// The newest frame not yet taken.
    newest: Option<Frame>,
    /// Frames dropped since the last one taken.
    dropped_since: u64,
    /// Messages for the user, in order.
    events: VecDeque<String>,
    report: LiveReport,
    /// The reader has stopped: no frame will come.
    ended: bool,
    /// The consumer is gone: the reader stops.
    stop: bool,
    /// When the last frame came (for the stall warning).
    last_frame_at: Option<Instant>,
    /// The consumer has asked for a frame.
    started: bool,
}

struct Shared {
    state: Mutex<State>,
    changed: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A reader that panicked leaves the state as it was: still usable.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn say(&self, message: String) {
        self.lock().events.push_back(message);
        self.changed.notify_all();
    }

    fn stopping(&self) -> bool {
        self.lock().stop
    }
}

/// A live source read on a thread of its own, newest frame first
/// (module docs). An iterator of frames; it ends when the source is lost
/// for good or SIGINT/SIGTERM is seen ([`crate::interrupt`]).
pub struct LiveSource {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
    name: String,
    fps: f64,
    timebase: Timebase,
    stall_timeout: Duration,
    stall_said: bool,
    reporter: Box<dyn FnMut(&str) + Send>,
}

/// A handle on a live source's counts that outlives the source (the
/// reading loop consumes the source).
#[derive(Clone)]
pub struct LiveCounts(Arc<Shared>);

impl LiveCounts {
    /// The counts so far.
    pub fn report(&self) -> LiveReport {
        self.0.lock().report.clone()
    }
}

/// An open source: FFmpeg's decoder, or a GStreamer pipeline's appsink.
enum Capture {
    Av(Decoder),
    Gst(GstCapture),
}

/// One read of a capture.
enum Read {
    /// A frame (or why it did not decode) and its source timestamp (ms).
    Frame(std::result::Result<GrayImage, String>, Option<f64>),
    /// The source ended or was lost: why.
    Ended(String),
}

/// An open capture and how to time its frames.
struct Opened {
    cap: Capture,
    /// The stream's timestamps may be used (FFmpeg's streams).
    stream_clock: bool,
    /// The buffer timestamps of a V4L2 device.
    buffer_clock: bool,
    /// The frame rate the source states.
    fps: Option<f64>,
}

impl Opened {
    fn read(&mut self, stall_timeout: Duration) -> Read {
        let ended = || format!("the source ended or sent nothing for {:.1} s", stall_timeout.as_secs_f64());
        match &mut self.cap {
            Capture::Av(decoder) => match decoder.next_frame() {
                Some(Decoded::Frame { image, time_s, .. }) => Read::Frame(Ok(image), time_s.map(|t| t * 1000.0)),
                Some(Decoded::Bad { reason, .. }) => Read::Frame(Err(reason), None),
                Some(Decoded::Lost(why)) => Read::Ended(why),
                None => Read::Ended(ended()),
            },
            Capture::Gst(cap) => match cap.read(stall_timeout) {
                Ok(GstRead::Frame { image, pts_s }) => Read::Frame(Ok(image), pts_s.map(|t| t * 1000.0)),
                Ok(GstRead::Eos) => Read::Ended("the pipeline ended (end of stream)".into()),
                Ok(GstRead::Timeout) => Read::Ended(ended()),
                Err(e) => Read::Ended(e.to_string()),
            },
        }
    }
}

/// FFmpeg's input options for a V4L2 device asked for `request`: a size
/// only when both sides are given, the device's own buffer timestamps.
pub fn device_options(request: &DeviceRequest) -> Vec<(String, String)> {
    let mut out = vec![("timestamps".to_string(), "default".to_string())];
    if let (Some(w), Some(h)) = (request.width, request.height) {
        out.push(("video_size".into(), format!("{w}x{h}")));
    }
    if let Some(fps) = request.fps {
        out.push(("framerate".into(), format!("{fps}")));
    }
    out
}

/// FFmpeg's input options for a network stream that may stay silent for
/// `stall_timeout`: the protocols' own I/O timeout (µs), beside the
/// decoder's watch on opening and each read.
fn stream_options(stall_timeout: Duration) -> Vec<(String, String)> {
    vec![("rw_timeout".into(), stall_timeout.as_micros().max(1).to_string())]
}

fn open_capture(input: &LiveInput, options: &LiveOptions) -> Result<(Opened, Vec<String>)> {
    let name = input.name();
    let cannot = |reason: &str| Error::Source { input: name.clone(), reason: reason.into() };
    match input {
        LiveInput::Device(path) => {
            if !path.exists() {
                return Err(cannot("no such device"));
            }
            let open = OpenOptions {
                format: Some("video4linux2"),
                options: device_options(&options.device),
                low_delay: true,
                ..OpenOptions::default()
            };
            let decoder = Decoder::open(&name, &open).map_err(|why| cannot(&format!("the V4L2 device cannot be opened: {why}")))?;
            let warnings = apply_request(decoder.info(), &options.device).into_iter().map(|w| format!("{name}: {w}")).collect();
            let fps = decoder.info().fps;
            Ok((Opened { cap: Capture::Av(decoder), stream_clock: false, buffer_clock: true, fps }, warnings))
        }
        LiveInput::Stream(url) => {
            let open = OpenOptions {
                options: stream_options(options.stall_timeout),
                low_delay: true,
                timeout: Some(options.stall_timeout),
                ..OpenOptions::default()
            };
            let decoder = Decoder::open(url, &open)
                .map_err(|why| cannot(&format!("FFmpeg cannot open this stream (nothing there, refused, or timed out): {why}")))?;
            let fps = decoder.info().fps;
            Ok((Opened { cap: Capture::Av(decoder), stream_clock: true, buffer_clock: false, fps }, Vec::new()))
        }
        LiveInput::Pipeline(pipeline) => {
            // The pipeline's buffer timestamps are its stream clock.
            let cap = GstCapture::open(pipeline)?;
            Ok((Opened { cap: Capture::Gst(cap), stream_clock: true, buffer_clock: false, fps: None }, Vec::new()))
        }
    }
}

/// Each value of `request` that the opened device (`given`: its stream's
/// actual size and rate) did not take: what was asked and what it gives.
pub fn apply_request(given: &VideoInfo, request: &DeviceRequest) -> Vec<String> {
    let given = DeviceRequest {
        width: Some(given.width).filter(|w| *w > 0),
        height: Some(given.height).filter(|h| *h > 0),
        fps: given.fps.filter(|f| f.is_finite() && *f > 0.0),
    };
    request_differences(request, &given)
}

/// How far a device's frame rate may be from the one asked for (a fraction):
/// drivers report 29.97 for 30.
const FPS_TOLERANCE: f64 = 0.01;

/// Each requested value a device did not take, as a sentence ("asked for
/// width 1280, the device gives 640").
pub fn request_differences(asked: &DeviceRequest, given: &DeviceRequest) -> Vec<String> {
    let mut out = Vec::new();
    let mut size = |what: &str, a: Option<u32>, g: Option<u32>| match (a, g) {
        (Some(a), Some(g)) if a != g => out.push(format!("asked for {what} {a}, the device gives {g}")),
        (Some(a), None) => out.push(format!("asked for {what} {a}, the device does not say its {what}")),
        _ => {}
    };
    size("width", asked.width, given.width);
    size("height", asked.height, given.height);
    match (asked.fps, given.fps) {
        (Some(a), Some(g)) if (a - g).abs() > FPS_TOLERANCE * a => {
            out.push(format!("asked for {a} frames/s, the device gives {g}"));
        }
        (Some(a), None) => out.push(format!("asked for {a} frames/s, the device does not say its rate")),
        _ => {}
    }
    out
}

/// The frame clock of one connection: maps the source's timestamps to the
/// run's times.
struct Timing {
    /// The wall clock at the run's time 0 (ns).
    opened_ns: u64,
    /// A stream's first (timestamp ms, wall ns) on this connection.
    anchor: Option<(f64, u64)>,
    last_stream_ms: Option<f64>,
}

impl Timing {
    /// The wall-clock time (ns) of a frame taken at `wall_ns` whose source
    /// timestamp is `stamp_ms`.
    fn frame_ns(&mut self, opened: &Opened, stamp_ms: Option<f64>, mono_ns: u64, wall_ns: u64) -> u64 {
        if opened.buffer_clock {
            return clock::live_frame_time(stamp_ms.unwrap_or(0.0), mono_ns, wall_ns).0;
        }
        let Some(ms) = stamp_ms.filter(|t| opened.stream_clock && t.is_finite() && *t >= 0.0) else { return wall_ns };
        if self.last_stream_ms.is_some_and(|l| ms <= l) {
            self.anchor = None;
        }
        self.last_stream_ms = Some(ms);
        let (a_ms, a_ns) = *self.anchor.get_or_insert((ms, wall_ns));
        let ns = a_ns as f64 + (ms - a_ms) * 1e6;
        // A stream clock that runs away from the wall clock is not taken.
        if (ns - wall_ns as f64).abs() > STREAM_CLOCK_DRIFT_S * 1e9 {
            self.anchor = Some((ms, wall_ns));
            return wall_ns;
        }
        ns.max(0.0) as u64
    }
}

/// What the reader thread knows across connections.
struct Reader {
    input: LiveInput,
    options: LiveOptions,
    shared: Arc<Shared>,
    opened_ns: u64,
    started: Instant,
    /// Frames taken (the next frame's number).
    taken: u64,
    last_time_s: f64,
    /// The time of the last frame before a loss, while reopening.
    lost: Option<f64>,
}

impl Reader {
    /// Reads frames until the source is lost; returns why.
    fn read_connection(&mut self, mut opened: Opened) -> String {
        let mut timing = Timing { opened_ns: self.opened_ns, anchor: None, last_stream_ms: None };
        loop {
            if self.shared.stopping() {
                return "stopped".into();
            }
            let read = opened.read(self.options.stall_timeout);
            let (captured, mono_ns, wall_ns) = (Instant::now(), clock::monotonic_now_ns(), clock::wall_now_ns());
            let (image, stamp_ms) = match read {
                Read::Frame(image, stamp_ms) => (image, stamp_ms.filter(|_| opened.stream_clock || opened.buffer_clock)),
                Read::Ended(why) => return why,
            };
            let frame_ns = timing.frame_ns(&opened, stamp_ms, mono_ns, wall_ns);
            let seconds = |ns: u64| (ns as f64 - timing.opened_ns as f64) / 1e9;
            let capture_s = seconds(wall_ns);
            // Times only go forward, a microsecond at least.
            let time_s = seconds(frame_ns).max(self.last_time_s + 1e-6);
            self.last_time_s = time_s;
            let gap_before_s = self.lost.take().map(|t| time_s - t);
            let index = self.taken;
            self.taken += 1;
            let name = self.input.name();
            let image = image.map_err(|e| Error::Source { input: name, reason: format!("frame {index}: {e}") });
            let live = LiveStamp { capture_s, captured, dropped_before: 0, gap_before_s };
            let frame = Frame { index, time_s, image, warning: None, live: Some(live), damaged: false };
            let second = self.started.elapsed().as_secs() as usize;
            let mut s = self.shared.lock();
            s.report.taken += 1;
            if s.newest.is_some() && !s.started {
                s.report.before_start += 1;
            } else if s.newest.is_some() {
                s.dropped_since += 1;
                s.report.dropped += 1;
                if s.report.dropped_per_second.len() <= second {
                    s.report.dropped_per_second.resize(second + 1, 0);
                }
                s.report.dropped_per_second[second] += 1;
            }
            if let Some(g) = gap_before_s.and(s.report.gaps.last_mut()) {
                g.resumed_s = Some(time_s);
            }
            s.newest = Some(frame);
            s.last_frame_at = Some(captured);
            drop(s);
            self.shared.changed.notify_all();
        }
    }

    /// The reconnect budget.
    fn budget(&self) -> Duration {
        match self.options.reconnect {
            Reconnect::Off => Duration::ZERO,
            Reconnect::For(d) => d,
            Reconnect::Forever => Duration::MAX,
        }
    }

    /// Sleeps `d` in short steps so that a stop is seen; `false` when stopped.
    fn pause(&self, d: Duration) -> bool {
        let until = Instant::now() + d;
        while Instant::now() < until {
            if self.shared.stopping() {
                return false;
            }
            std::thread::sleep(POLL.min(until.saturating_duration_since(Instant::now())));
        }
        true
    }

    /// Opens the source, trying again with a back-off within the reconnect
    /// budget counted from `since` (the start of the outage; now when
    /// `None`); `None` when the budget is spent or the consumer is gone.
    fn open_with_backoff(&mut self, first: bool, since: Option<Instant>) -> std::result::Result<Opened, String> {
        let since = since.unwrap_or_else(Instant::now);
        let mut wait = FIRST_BACKOFF;
        let mut attempts = 0u32;
        let mut said = false;
        loop {
            attempts += 1;
            let why = match open_capture(&self.input, &self.options) {
                Ok((opened, warnings)) => {
                    for w in warnings {
                        self.shared.say(w);
                    }
                    if let Some(g) = self.shared.lock().report.gaps.last_mut().filter(|_| !first) {
                        g.attempts = attempts;
                    }
                    if !first || attempts > 1 {
                        self.shared.say(format!(
                            "{}: open again after {} attempt(s) in {:.1} s",
                            self.input.name(),
                            attempts,
                            since.elapsed().as_secs_f64()
                        ));
                    }
                    return Ok(opened);
                }
                // The reason alone: the caller names the input.
                Err(Error::Source { reason, .. }) => reason,
                Err(e) => e.to_string(),
            };
            if since.elapsed() + wait > self.budget() || self.shared.stopping() {
                av::flush_log();
                return Err(why);
            }
            if !said {
                let name = self.input.name();
                self.shared.say(format!("{name}: {why}; trying again for {} (--reconnect)", describe_budget(self.options.reconnect)));
                said = true;
            }
            if !self.pause(wait) {
                av::flush_log();
                return Err("stopped".into());
            }
            wait = (wait * 2).min(MAX_BACKOFF);
        }
    }

    /// Reads from `first` (already open), then reopens after each loss
    /// until the budget is spent or the consumer is gone.
    fn run(mut self, first: Opened) {
        let mut next = Some(first);
        // An outage: since when no frame has come, and the wait before the
        // next try of a source that opens but ends before its first frame.
        let mut outage: Option<(Instant, Duration)> = None;
        let why = loop {
            let opened = match next.take() {
                Some(o) => o,
                None => match self.open_with_backoff(false, outage.map(|o| o.0)) {
                    Ok(o) => o,
                    Err(why) => break why,
                },
            };
            let before = self.taken;
            let why = self.read_connection(opened);
            if self.shared.stopping() {
                break why;
            }
            let gave_frames = self.taken > before;
            if gave_frames || outage.is_none() {
                let (last_s, last_frame) = (self.last_time_s, self.taken.checked_sub(1));
                let at = last_frame.map_or("before its first frame".to_string(), |f| format!("after frame {f} at {last_s:.2} s"));
                self.shared.say(format!("{}: lost {at}: {why}", self.input.name()));
                if self.options.reconnect == Reconnect::Off {
                    break format!("{why} (--reconnect off)");
                }
                self.shared.lock().report.gaps.push(Gap {
                    after_s: last_s,
                    after_frame: last_frame,
                    why: why.clone(),
                    resumed_s: None,
                    attempts: 0,
                });
                self.lost = Some(last_s);
                outage = Some((Instant::now(), FIRST_BACKOFF));
                if gave_frames {
                    continue;
                }
            }
            // It opened and ended again before a frame (a pipeline that
            // ends at once, caps it cannot negotiate): the outage goes on,
            // within the budget and backing off, and is not said again.
            let Some((since, wait)) = outage else { continue };
            if since.elapsed() + wait > self.budget() {
                break format!("{why}; it opens but gives no frame, for {:.1} s (--reconnect)", since.elapsed().as_secs_f64());
            }
            if !self.pause(wait) {
                break "stopped".into();
            }
            outage = Some((since, (wait * 2).min(MAX_BACKOFF)));
        };
        let mut s = self.shared.lock();
        s.ended = true;
        s.report.ended = Some(why);
        drop(s);
        self.shared.changed.notify_all();
    }
}

fn describe_budget(r: Reconnect) -> String {
    match r {
        Reconnect::Off => "no longer".into(),
        Reconnect::For(d) => format!("{:.0} s", d.as_secs_f64()),
        Reconnect::Forever => "ever".into(),
    }
}

impl LiveSource {
    /// Opens `input` and starts its reader thread. The first opening tries
    /// again within the reconnect budget (a camera still starting).
    ///
    /// # Errors
    /// When the source cannot be opened within the budget; the error names
    /// the input and says why.
    pub fn open(input: LiveInput, fps: f64, options: LiveOptions) -> Result<LiveSource> {
        let shared = Arc::new(Shared { state: Mutex::new(State::default()), changed: Condvar::new() });
        let opened_ns = clock::wall_now_ns();
        let name = input.name();
        let mut reader =
            Reader { input, options, shared: shared.clone(), opened_ns, started: Instant::now(), taken: 0, last_time_s: -1e-6, lost: None };
        let opened = reader.open_with_backoff(true, None).map_err(|why| {
            // No consumer yet to say what happened on the way: stderr.
            for said in shared.lock().events.drain(..) {
                eprintln!("warning: {said}");
            }
            Error::Source { input: name.clone(), reason: why }
        })?;
        let fps = opened.fps.unwrap_or(fps);
        let thread = std::thread::Builder::new()
            .name("live-reader".into())
            .spawn(move || reader.run(opened))
            .map_err(|e| Error::Source { input: name.clone(), reason: format!("cannot start the reader thread: {e}") })?;
        Ok(LiveSource {
            shared,
            thread: Some(thread),
            name,
            fps,
            timebase: Timebase::new(opened_ns, clock::StartOrigin::Live),
            stall_timeout: options.stall_timeout,
            stall_said: false,
            reporter: Box::new(|m| eprintln!("warning: {m}")),
        })
    }

    /// Where the user's messages go (stream lost, reopened, stalled);
    /// stderr by default. Called on the consumer's thread.
    pub fn with_reporter(mut self, reporter: Box<dyn FnMut(&str) + Send>) -> Self {
        self.reporter = reporter;
        self
    }

    /// The source's frame rate as it states it (else the one given).
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The wall clock at time 0: when the source was first opened.
    pub fn timebase(&self) -> Timebase {
        self.timebase
    }

    /// A handle on the counts, for after the run.
    pub fn counts(&self) -> LiveCounts {
        LiveCounts(self.shared.clone())
    }
}

impl Iterator for LiveSource {
    type Item = Frame;
    fn next(&mut self) -> Option<Frame> {
        loop {
            let mut s = self.shared.lock();
            s.started = true;
            let events: Vec<String> = s.events.drain(..).collect();
            let stalled = !self.stall_said && !s.ended && s.last_frame_at.is_some_and(|t| t.elapsed() > self.stall_timeout);
            let taken = s.newest.take().map(|mut f| {
                if let Some(l) = f.live.as_mut() {
                    l.dropped_before = std::mem::take(&mut s.dropped_since);
                }
                f
            });
            let ended = s.ended;
            let s = if taken.is_none() && !ended && events.is_empty() && !stalled {
                self.shared.changed.wait_timeout(s, POLL).map(|(g, _)| g).unwrap_or_else(|p| p.into_inner().0)
            } else {
                s
            };
            drop(s);
            for e in &events {
                (self.reporter)(e);
            }
            if stalled {
                self.stall_said = true;
                (self.reporter)(&format!("{}: no frame for {:.1} s", self.name, self.stall_timeout.as_secs_f64()));
            }
            if let Some(f) = taken {
                self.stall_said = false;
                return Some(f);
            }
            if ended {
                // The last messages (why it ended) were said above.
                let rest: Vec<String> = self.shared.lock().events.drain(..).collect();
                for e in &rest {
                    (self.reporter)(e);
                }
                return None;
            }
            if crate::interrupt::requested().is_some() {
                return None;
            }
        }
    }
}

impl Drop for LiveSource {
    fn drop(&mut self) {
        self.shared.lock().stop = true;
        self.shared.changed.notify_all();
        let Some(thread) = self.thread.take() else { return };
        // A read blocked on a stalled source returns at its timeout; a
        // GStreamer pipeline may hang longer: it is left, not waited for.
        let until = Instant::now() + STOP_WAIT;
        let mut s = self.shared.lock();
        while !s.ended && Instant::now() < until {
            s = self.shared.changed.wait_timeout(s, POLL).map(|(g, _)| g).unwrap_or_else(|p| p.into_inner().0);
        }
        let ended = s.ended;
        drop(s);
        if ended {
            let _ = thread.join();
        }
    }
}

/// The inputs this build can open, by what opens them: streams and files
/// (FFmpeg's libavformat when its libraries load, GStreamer for pipelines
/// when its libraries load), and cameras (FFmpeg's libavdevice for V4L2
/// when it loads).
pub fn backends() -> (Vec<String>, Vec<String>) {
    let mut streams = Vec::new();
    if av::available().is_ok() {
        streams.push("FFMPEG".to_string());
    }
    if gst::available().is_ok() {
        streams.push("GSTREAMER".to_string());
    }
    let cameras = if av::devices_available().is_ok() { vec!["V4L2".to_string()] } else { Vec::new() };
    (streams, cameras)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::Input;

    #[test]
    fn urls_and_pipelines_are_live_inputs_and_other_schemes_are_refused() {
        assert!(is_stream_url("rtsp://10.0.0.2:554/s1") && is_stream_url("HTTP://cam/video.mjpg") && is_stream_url("udp://@:5000"));
        assert!(!is_stream_url("file:///x.mp4") && !is_stream_url("http://") && !is_stream_url("run.mp4"));
        assert_eq!(Input::resolve("tcp://127.0.0.1:9000").unwrap(), Input::Stream("tcp://127.0.0.1:9000".into()));
        assert_eq!(Input::resolve("gst: videotestsrc ! appsink ").unwrap(), Input::Pipeline("videotestsrc ! appsink".into()));
        let e = Input::resolve("gst:videotestsrc ! fakesink").unwrap_err().to_string();
        assert!(e.starts_with("gst:videotestsrc ! fakesink: ") && e.contains("appsink"), "{e}");
        let e = Input::resolve("ftp://host/x").unwrap_err().to_string();
        assert!(e.contains("ftp://host/x") && e.contains("rtsp://"), "{e}");
        assert_eq!(Input::resolve("udp://@:5000").unwrap().live(), Some(LiveInput::Stream("udp://@:5000".into())));
        assert_eq!(LiveInput::Pipeline("a ! appsink".into()).name(), "gst:a ! appsink");
    }

    #[test]
    fn reconnect_budgets_parse() {
        assert_eq!("off".parse::<Reconnect>().unwrap(), Reconnect::Off);
        assert_eq!("0".parse::<Reconnect>().unwrap(), Reconnect::Off);
        assert_eq!("forever".parse::<Reconnect>().unwrap(), Reconnect::Forever);
        assert_eq!("2.5".parse::<Reconnect>().unwrap(), Reconnect::For(Duration::from_millis(2500)));
        assert_eq!("30s".parse::<Reconnect>().unwrap(), Reconnect::For(Duration::from_secs(30)));
        for bad in ["-1", "soon", "nan", "inf", ""] {
            assert!(bad.parse::<Reconnect>().is_err(), "{bad}");
        }
    }

    #[test]
    fn differences_say_each_value_not_taken() {
        let asked = DeviceRequest { width: Some(1280), height: Some(720), fps: Some(30.0) };
        assert!(request_differences(&asked, &asked).is_empty());
        let given = DeviceRequest { width: Some(640), height: Some(480), fps: Some(29.97) };
        assert_eq!(
            request_differences(&asked, &given),
            ["asked for width 1280, the device gives 640", "asked for height 720, the device gives 480"]
        );
        let none = DeviceRequest::default();
        assert_eq!(
            request_differences(&DeviceRequest { fps: Some(60.0), ..none }, &none),
            ["asked for 60 frames/s, the device does not say its rate"]
        );
        assert!(request_differences(&none, &given).is_empty());
    }
}
