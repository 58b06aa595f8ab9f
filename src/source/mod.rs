//! Frame sources: an image file ([`still`]), a directory or glob of images (sorted
//! naturally: `frame_2` before `frame_10`), a video file (FFmpeg, [`av`]),
//! an image sequence named by a printf pattern (`frame_%04d.png`, as ffmpeg
//! and OpenCV write them), or a live source ([`live`]: a V4L2 device
//! `/dev/videoN`, a network stream URL, a `gst:` pipeline). Frames come out
//! as 8-bit grey images with their number and time ([`clock`]: a video's
//! from its container's timestamps, a device's from its buffer timestamps,
//! an image's from its place in the list and `--fps`); a frame that cannot
//! be decoded comes out as an error for that frame, and the source goes on.

pub mod clock;
pub mod created;
pub mod gst;
pub mod live;
pub mod still;

use crate::av;
use crate::error::{Error, Result};
use clock::{FrameClock, StartOrigin, Timebase};
use image::GrayImage;
use live::{LiveCounts, LiveInput, LiveOptions, LiveSource, LiveStamp};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

pub use still::jpeg_truncation;

/// The image files read, by extension (each decoded by its content: [`still`]).
const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "bmp", "tif", "tiff", "pgm", "ppm", "webp"];
/// The image formats [`still`] decodes, as its messages name them.
const IMAGE_FORMATS: &str = "PNG, JPEG, BMP, TIFF, PGM/PPM and WebP";
const VIDEO_EXTENSIONS: &[&str] = &["mp4", "avi", "mkv", "mov", "webm", "m4v", "mpg", "mpeg"];

/// What to read.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// Image files, in order.
    Images(Vec<PathBuf>),
    /// A video file.
    Video(PathBuf),
    /// A V4L2 device.
    Device(PathBuf),
    /// A network stream for FFmpeg (`rtsp://`, `http://`, ...).
    Stream(String),
    /// A GStreamer pipeline (given as `gst:PIPELINE`; held without the prefix).
    Pipeline(String),
}

/// Requests for a live device (each optional).
#[derive(Clone, Copy, Debug, Default)]
pub struct DeviceRequest {
    /// Frame width.
    pub width: Option<u32>,
    /// Frame height.
    pub height: Option<u32>,
    /// Frames per second.
    pub fps: Option<f64>,
}

fn has_ext(p: &Path, list: &[&str]) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| list.contains(&e.to_ascii_lowercase().as_str()))
}

/// Compares names with digit runs as numbers.
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn parts(s: &str) -> Vec<(bool, &str)> {
        let mut out = Vec::new();
        let mut start = 0;
        let bytes = s.as_bytes();
        for i in 1..=bytes.len() {
            if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[start].is_ascii_digit() {
                out.push((bytes[start].is_ascii_digit(), &s[start..i]));
                start = i;
            }
        }
        out
    }
    let (pa, pb) = (parts(a), parts(b));
    for (x, y) in pa.iter().zip(&pb) {
        let ord = match (x.0, y.0) {
            (true, true) => {
                let (tx, ty) = (x.1.trim_start_matches('0'), y.1.trim_start_matches('0'));
                tx.len().cmp(&ty.len()).then(tx.cmp(ty)).then(x.1.len().cmp(&y.1.len()))
            }
            _ => x.1.cmp(y.1),
        };
        if ord != std::cmp::Ordering::Equal {
            return ord;
        }
    }
    pa.len().cmp(&pb.len())
}

/// The first numbers ffmpeg's image2 reader tries for a printf pattern's
/// first file (its `start_number_range`): 0 to 4.
const PRINTF_FIRST_NUMBERS: u64 = 5;

/// The widest number a printf pattern may ask for (`%020d`: a `u64`
/// has 20 digits).
const MAX_PRINTF_WIDTH: usize = 20;

/// A printf pattern's `%d` / `%0Nd` (the one number in a name such as
/// `frame_%04d.png`; `%%` is a literal `%`): the text before it, the width,
/// the text after. `None` when `spec` holds no such conversion.
fn printf_parts(spec: &str) -> Option<(String, usize, String)> {
    let b = spec.as_bytes();
    let mut before = String::new();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            if b.get(i + 1) == Some(&b'%') {
                before.push('%');
                i += 2;
                continue;
            }
            let mut j = i + 1;
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            if b.get(j) == Some(&b'd') {
                // `%d` has no width; a width past any file name's is kept
                // as it is, for the caller to refuse.
                let width = if j == i + 1 { 0 } else { spec[i + 1..j].parse::<usize>().unwrap_or(usize::MAX) };
                return Some((before, width, spec[j + 1..].replace("%%", "%")));
            }
        }
        let c = spec[i..].chars().next()?;
        before.push(c);
        i += c.len_utf8();
    }
    None
}

/// The files of the printf pattern `spec` as ffmpeg reads them: from the
/// first number of 0 to 4 that exists, on while the next one exists.
/// `None` when `spec` is no such pattern.
fn printf_sequence(spec: &str) -> Option<Result<Vec<PathBuf>>> {
    let (before, width, after) = printf_parts(spec)?;
    if width > MAX_PRINTF_WIDTH {
        return Some(Err(Error::Source {
            input: spec.into(),
            reason: format!(
                "the pattern's number is {} digits wide: at most {MAX_PRINTF_WIDTH} are read (frame_%06d.png is 6)",
                if width == usize::MAX { "too many".to_string() } else { width.to_string() }
            ),
        }));
    }
    let name = |n: u64| PathBuf::from(format!("{before}{n:0width$}{after}"));
    let Some(first) = (0..PRINTF_FIRST_NUMBERS).find(|&n| name(n).is_file()) else {
        return Some(Err(Error::Source {
            input: spec.into(),
            reason: format!(
                "no file of this pattern: neither {} nor the numbers after it up to {} exist (an image sequence starts at 0 to 4, as ffmpeg reads it)",
                name(0).display(),
                name(PRINTF_FIRST_NUMBERS - 1).display()
            ),
        }));
    };
    let files: Vec<PathBuf> = (first..).map(name).take_while(|p| p.is_file()).collect();
    Some(Ok(files))
}

fn sorted(mut files: Vec<PathBuf>) -> Vec<PathBuf> {
    files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
    files
}

impl Input {
    /// Works out what `spec` names.
    ///
    /// # Errors
    /// When nothing is there, a directory or glob holds no images, or a file
    /// is neither an image nor a video by its extension.
    pub fn resolve(spec: &str) -> Result<Input> {
        if spec.starts_with("/dev/video") {
            return Ok(Input::Device(PathBuf::from(spec)));
        }
        if let Some(pipeline) = spec.strip_prefix(live::PIPELINE_PREFIX) {
            if !pipeline.contains("appsink") {
                return Err(Error::Source {
                    input: spec.into(),
                    reason: "a GStreamer pipeline must end in appsink (e.g. gst:videotestsrc ! videoconvert ! appsink)".into(),
                });
            }
            return Ok(Input::Pipeline(pipeline.trim().to_string()));
        }
        if live::is_stream_url(spec) {
            return Ok(Input::Stream(spec.to_string()));
        }
        if let Some((scheme, _)) =
            spec.split_once("://").filter(|(s, _)| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '+'))
        {
            return Err(Error::Source {
                input: spec.into(),
                reason: format!(
                    "{scheme}:// is not a stream this program opens (it opens {}:// with FFmpeg, and gst: pipelines)",
                    live::STREAM_SCHEMES.join("://, ")
                ),
            });
        }
        let path = Path::new(spec);
        if let Some(files) = printf_sequence(spec) {
            return files.map(Input::Images);
        }
        // A name with glob characters that is a file (`a[1].png`) is that file.
        if spec.contains(['*', '?', '[']) && !path.exists() {
            let files: Vec<PathBuf> = glob::glob(spec)
                .map_err(|e| Error::InvalidParameter(format!("{spec}: bad glob pattern: {e}")))?
                .filter_map(|p| p.ok())
                .filter(|p| has_ext(p, IMAGE_EXTENSIONS))
                .collect();
            if files.is_empty() {
                return Err(Error::InvalidParameter(format!("{spec}: no images match")));
            }
            return Ok(Input::Images(sorted(files)));
        }
        if path.is_dir() {
            let files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| Error::io(path, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| has_ext(p, IMAGE_EXTENSIONS))
                .collect();
            if files.is_empty() {
                return Err(Error::InvalidParameter(format!("{spec}: the directory holds no images")));
            }
            return Ok(Input::Images(sorted(files)));
        }
        if !path.exists() {
            return Err(Error::Source { input: spec.into(), reason: "no such file or directory".into() });
        }
        if has_ext(path, VIDEO_EXTENSIONS) {
            Ok(Input::Video(path.to_path_buf()))
        } else if has_ext(path, IMAGE_EXTENSIONS) {
            Ok(Input::Images(vec![path.to_path_buf()]))
        } else if has_ext(path, &["mcap"]) {
            Err(Error::InvalidParameter(format!(
                "{spec}: an MCAP is not a source of camera frames here: the one `read --mcap` writes holds the readings and the \
                 annotated frames (drawn over, JPEG), not the camera's; give the video or the images it was read from"
            )))
        } else {
            Err(Error::InvalidParameter(format!("{spec}: neither an image nor a video (by its extension)")))
        }
    }

    /// The live source this input names, if it names one.
    pub fn live(&self) -> Option<LiveInput> {
        match self {
            Input::Device(p) => Some(LiveInput::Device(p.clone())),
            Input::Stream(url) => Some(LiveInput::Stream(url.clone())),
            Input::Pipeline(p) => Some(LiveInput::Pipeline(p.clone())),
            Input::Images(_) | Input::Video(_) => None,
        }
    }
}

/// One frame from a source.
pub struct Frame {
    /// The frame's number in its source: for a video or a device its time
    /// in frame intervals from the start, rounded ([`clock::FrameClock`]; a
    /// frame the decoder lost leaves a gap), for images its place in the list (0-based).
    pub index: u64,
    /// Seconds from the start of the source: a video's container
    /// timestamp, a device's buffer time since it was opened, an image's
    /// `index / fps`.
    pub time_s: f64,
    /// The image, or why this frame could not be had.
    pub image: Result<GrayImage>,
    /// What the source says about this frame's timing (a timestamp missing
    /// or going backwards; said once).
    pub warning: Option<String>,
    /// A live frame's capture time, drops and gap ([`live`]); `None` for files.
    pub live: Option<LiveStamp>,
    /// A video's decoder concealed errors in this frame, or in a frame it
    /// is predicted from since the last whole key frame: what it shows may
    /// be wrong (its wheels are not read as `ok`).
    pub damaged: bool,
}

/// An open source of frames.
pub struct Source {
    kind: Kind,
    index: u64,
    fps: f64,
    timebase: Timebase,
}

enum Kind {
    Images(std::vec::IntoIter<PathBuf>),
    Capture(Capture),
    Live(LiveSource),
}

/// A video file with the clock of its frames.
struct Capture {
    decoder: av::Decoder,
    name: String,
    /// Made on the first frame (a video's interval from its first timestamps).
    clock: Option<FrameClock>,
    /// Frames read ahead to find the interval: image (or why it did not
    /// decode) and timestamp (s).
    pending: VecDeque<(std::result::Result<GrayImage, String>, Option<f64>, bool)>,
}

impl Source {
    /// Opens `input`; `fps` times image sequences (and videos that report none).
    ///
    /// # Errors
    /// When a video or device cannot be opened.
    pub fn open(input: &Input, fps: f64, device: DeviceRequest) -> Result<Source> {
        Source::open_with(input, fps, LiveOptions { device, ..LiveOptions::default() })
    }

    /// Opens `input`, a live one with `live`'s reconnecting and timeouts.
    ///
    /// # Errors
    /// When a video cannot be opened, or a live source within its reconnect budget.
    pub fn open_with(input: &Input, fps: f64, live: LiveOptions) -> Result<Source> {
        let kind = match input {
            Input::Images(files) => Kind::Images(files.clone().into_iter()),
            Input::Video(path) => {
                let name = path.to_string_lossy().into_owned();
                let decoder = av::Decoder::open(&name, &av::OpenOptions::default())
                    .map_err(|reason| Error::Source { input: name.clone(), reason })?;
                Kind::Capture(Capture { decoder, name, clock: None, pending: VecDeque::new() })
            }
            Input::Device(p) => return Source::live(LiveInput::Device(p.clone()), fps, live),
            Input::Stream(url) => return Source::live(LiveInput::Stream(url.clone()), fps, live),
            Input::Pipeline(p) => return Source::live(LiveInput::Pipeline(p.clone()), fps, live),
        };
        let fps = match &kind {
            Kind::Capture(c) => c.decoder.info().fps.unwrap_or(fps),
            Kind::Images(_) | Kind::Live(_) => fps,
        };
        let timebase = match input {
            Input::Video(path) => {
                created::creation_time_ns(path).map_or_else(Timebase::default, |ns| Timebase::new(ns, StartOrigin::Container))
            }
            _ => Timebase::default(),
        };
        Ok(Source { kind, index: 0, fps, timebase })
    }

    fn live(input: LiveInput, fps: f64, options: LiveOptions) -> Result<Source> {
        let source = LiveSource::open(input, fps, options)?;
        let (fps, timebase) = (source.fps(), source.timebase());
        Ok(Source { kind: Kind::Live(source), index: 0, fps, timebase })
    }

    /// The wall-clock time the frame times start at: a device's opening
    /// time, a video's creation time from its container, else the Unix
    /// epoch ([`Timebase::epoch_ns`] gives a frame's absolute time).
    pub fn timebase(&self) -> Timebase {
        self.timebase
    }

    /// Frames per second used for times.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Number of frames when known (image lists).
    pub fn len_hint(&self) -> Option<u64> {
        match &self.kind {
            Kind::Images(it) => Some(it.len() as u64),
            Kind::Capture(c) => c.frame_count(),
            Kind::Live(_) => None,
        }
    }

    /// Whether this is a live source (a device, a stream, a pipeline).
    pub fn is_live(&self) -> bool {
        matches!(self.kind, Kind::Live(_))
    }

    /// A live source's counts (frames taken and dropped, gaps), readable
    /// after the source is consumed.
    pub fn live_counts(&self) -> Option<LiveCounts> {
        match &self.kind {
            Kind::Live(l) => Some(l.counts()),
            _ => None,
        }
    }

    /// Where a live source's messages go (stream lost, reopened); stderr by default.
    pub fn with_live_reporter(mut self, reporter: Box<dyn FnMut(&str) + Send>) -> Self {
        if let Kind::Live(l) = self.kind {
            self.kind = Kind::Live(l.with_reporter(reporter));
        }
        self
    }
}

impl Capture {
    /// The number of frames the container states, else its length times
    /// its rate (rounded).
    fn frame_count(&self) -> Option<u64> {
        let info = self.decoder.info();
        info.frames.or_else(|| {
            let n = (info.duration_s? * info.fps?).round();
            (1.0..1e12).contains(&n).then_some(n as u64)
        })
    }

    /// The next decoded frame and its timestamp (seconds from the stream's
    /// start); `None` at the end of the stream. A packet that does not
    /// decode is an error for its frame; a read that fails is an error
    /// and the end.
    fn read(&mut self) -> Option<(std::result::Result<GrayImage, String>, Option<f64>, bool)> {
        let start = self.decoder.info().start_s;
        let from_start = |t: Option<f64>| t.map(|t| t - start);
        match self.decoder.next_frame()? {
            av::Decoded::Frame { image, time_s, damaged } => Some((Ok(image), from_start(time_s), damaged)),
            av::Decoded::Bad { reason, time_s } => Some((Err(reason), from_start(time_s), false)),
            av::Decoded::Lost(reason) => Some((Err(format!("{reason}; the rest of the file is not read")), None, false)),
        }
    }

    /// The next frame with its number and time.
    fn next_frame(&mut self, fps: f64) -> Option<Frame> {
        if self.clock.is_none() {
            while self.pending.len() < clock::INTERVAL_LOOKAHEAD {
                let Some(f) = self.read() else { break };
                self.pending.push_back(f);
            }
            let times: Vec<f64> = self.pending.iter().filter_map(|f| f.1).collect();
            self.clock = Some(FrameClock::new(clock::frame_interval(fps, &times)));
        }
        let (image, time, damaged) = match self.pending.pop_front() {
            Some(f) => f,
            None => self.read()?,
        };
        let stamp = self.clock.as_mut()?.stamp(time);
        let image = image.map_err(|e| Error::Source { input: self.name.clone(), reason: format!("frame {}: {e}", stamp.index) });
        let warning = stamp.warning.map(|w| format!("{}: {w}", self.name));
        Some(Frame { index: stamp.index, time_s: stamp.time_s, image, warning, live: None, damaged })
    }
}

impl Iterator for Source {
    type Item = Frame;
    fn next(&mut self) -> Option<Frame> {
        let index = self.index;
        let time_s = index as f64 / self.fps;
        let image = match &mut self.kind {
            Kind::Images(files) => {
                let path = files.next()?;
                still::read_grey(&path)
            }
            Kind::Capture(c) => {
                let frame = c.next_frame(self.fps)?;
                self.index = frame.index + 1;
                return Some(frame);
            }
            Kind::Live(l) => return l.next(),
        };
        self.index += 1;
        Some(Frame { index, time_s, image, warning: None, live: None, damaged: false })
    }
}

/// A source read ahead on a thread of its own: the next frames are decoded
/// while the caller processes this one, so on two cores a video is read at
/// nearly the rate FFmpeg decodes it. At most `depth` frames wait, so memory
/// stays flat; dropping it stops the thread. A reader that gives no frame
/// for [`DECODER_STALL`] (FFmpeg's frame threads can deadlock when memory
/// runs out) ends the frames with an error frame saying so, and a signal
/// (Ctrl-C, SIGTERM) ends them while it is waited for.
pub struct Prefetch {
    frames: Option<std::sync::mpsc::Receiver<Frame>>,
    thread: Option<std::thread::JoinHandle<()>>,
    fps: f64,
    len_hint: Option<u64>,
    next_index: u64,
    timebase: Timebase,
    stall: std::time::Duration,
}

/// How long a file's reader may go without giving a frame before it is
/// taken as stalled: far longer than any frame of a video takes to decode.
pub const DECODER_STALL: std::time::Duration = std::time::Duration::from_secs(30);

/// How often a wait for the reader's next frame looks for a signal.
const PREFETCH_POLL: std::time::Duration = std::time::Duration::from_millis(100);

impl Source {
    /// This source read ahead by up to `depth` frames ([`Prefetch`]).
    pub fn prefetch(self, depth: usize) -> Prefetch {
        let (fps, len_hint, timebase) = (self.fps(), self.len_hint(), self.timebase());
        let mut ahead = Prefetch::new(self, fps, len_hint, depth);
        ahead.timebase = timebase;
        ahead
    }
}

impl Prefetch {
    /// `frames` read ahead on a thread of their own by up to `depth`.
    pub fn new(frames: impl Iterator<Item = Frame> + Send + 'static, fps: f64, len_hint: Option<u64>, depth: usize) -> Prefetch {
        let (tx, rx) = std::sync::mpsc::sync_channel(depth.max(1));
        let thread = std::thread::spawn(move || {
            for frame in frames {
                // The receiver is gone: nobody wants more frames.
                if tx.send(frame).is_err() {
                    break;
                }
            }
        });
        Prefetch {
            frames: Some(rx),
            thread: Some(thread),
            fps,
            len_hint,
            next_index: 0,
            timebase: Timebase::default(),
            stall: DECODER_STALL,
        }
    }

    /// The same, taking the reader as stalled after `stall` without a frame.
    pub fn with_stall(mut self, stall: std::time::Duration) -> Prefetch {
        self.stall = stall;
        self
    }

    /// The wall-clock time the frame times start at ([`Source::timebase`]).
    pub fn timebase(&self) -> Timebase {
        self.timebase
    }

    /// Frames per second used for times.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Number of frames when known.
    pub fn len_hint(&self) -> Option<u64> {
        self.len_hint
    }

    /// Stops reading without waiting for the frame being decoded (dropping
    /// waits for it): for an error before the first frame is wanted. The
    /// thread ends when that frame is decoded, or with the process.
    pub fn abandon(mut self) {
        self.frames = None;
        drop(self.thread.take());
    }
}

impl Iterator for Prefetch {
    type Item = Frame;
    fn next(&mut self) -> Option<Frame> {
        use std::sync::mpsc::RecvTimeoutError;
        let waiting = std::time::Instant::now();
        loop {
            match self.frames.as_ref()?.recv_timeout(PREFETCH_POLL) {
                Ok(frame) => {
                    self.next_index = frame.index + 1;
                    return Some(frame);
                }
                Err(RecvTimeoutError::Disconnected) => break,
                Err(RecvTimeoutError::Timeout) if crate::interrupt::requested().is_some() => return None,
                Err(RecvTimeoutError::Timeout) if waiting.elapsed() >= self.stall => {
                    // The reader is stuck in the decoder: it is left behind
                    // (joining it would hang too), and the run goes on to
                    // finish its outputs.
                    self.frames = None;
                    self.thread = None;
                    return Some(Frame {
                        index: self.next_index,
                        time_s: self.next_index as f64 / self.fps,
                        image: Err(Error::Resources(format!(
                            "frame {}: the video decoder gave no frame in {:.0} s (stalled: out of memory or threads?); the frames before it were read, the rest of the file is not",
                            self.next_index,
                            self.stall.as_secs_f64()
                        ))),
                        warning: None,
                        live: None,
                        damaged: false,
                    });
                }
                Err(RecvTimeoutError::Timeout) => {}
            }
        }
        // The reader is done: at the end of the source, or because it
        // panicked, which is said as an error for the frame it was reading.
        self.frames = None;
        let panicked = self.thread.take().is_some_and(|t| t.join().is_err());
        panicked.then(|| Frame {
            index: self.next_index,
            time_s: self.next_index as f64 / self.fps,
            image: Err(Error::InvalidParameter(format!(
                "frame {}: the frame reader stopped unexpectedly; the frames before it were read",
                self.next_index
            ))),
            warning: None,
            live: None,
            damaged: false,
        })
    }
}

impl Drop for Prefetch {
    fn drop(&mut self) {
        // Disconnect first: a reader blocked on a full queue then returns.
        self.frames = None;
        if let Some(t) = self.thread.take() {
            // A panic in the reader thread has already been reported on stderr.
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order() {
        let mut v = vec!["f10.png", "f2.png", "f1.png", "f02.png", "a.png"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, ["a.png", "f1.png", "f2.png", "f02.png", "f10.png"]);
    }

    #[test]
    fn inputs_resolve_or_say_why_not() {
        let dir = tempfile::tempdir().unwrap();
        assert!(Input::resolve(dir.path().to_str().unwrap()).unwrap_err().to_string().contains("no images"));
        let txt = dir.path().join("notes.txt");
        std::fs::write(&txt, "x").unwrap();
        assert!(Input::resolve(txt.to_str().unwrap()).unwrap_err().to_string().contains("neither an image nor a video"));
        assert!(Input::resolve("/nonexistent/x.mp4").is_err());
        assert_eq!(Input::resolve("/dev/video7").unwrap(), Input::Device("/dev/video7".into()));
        let err = Source::open(&Input::Device("/dev/video97".into()), 30.0, DeviceRequest::default()).err().unwrap();
        assert!(err.to_string().contains("/dev/video97"));
    }

    #[test]
    fn printf_patterns_expand_as_ffmpeg_reads_them() {
        assert_eq!(printf_parts("a/f_%04d.png"), Some(("a/f_".into(), 4, ".png".into())));
        assert_eq!(printf_parts("100%%_%d.png"), Some(("100%_".into(), 0, ".png".into())));
        assert_eq!(printf_parts("plain.png"), None);
        assert_eq!(printf_parts("f_%99999999999999999999d.png").map(|p| p.1), Some(usize::MAX));
        assert_eq!(printf_parts("50%%.png"), None);
        let dir = tempfile::tempdir().unwrap();
        // From 2 (within 0..4), on to the first gap.
        for n in [2, 3, 4, 6] {
            std::fs::write(dir.path().join(format!("f_{n:03}.png")), b"x").unwrap();
        }
        let spec = format!("{}/f_%03d.png", dir.path().display());
        let Input::Images(files) = Input::resolve(&spec).unwrap() else { panic!("images") };
        let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["f_002.png", "f_003.png", "f_004.png"]);
        // A first file past 4 is not found, and the message names what was looked for.
        let e = Input::resolve(&format!("{}/g_%d.png", dir.path().display())).unwrap_err().to_string();
        assert!(e.contains("g_0.png") && e.contains("g_4.png") && e.contains("ffmpeg"), "{e}");
        let e = Input::resolve("/nonexistent/x.mp4").unwrap_err().to_string();
        assert_eq!(e, "/nonexistent/x.mp4: no such file or directory");
        // Widths no name holds are refused, not a panic or a width of 0.
        for spec in ["f_%100000d.png", "f_%99999999999999999999d.png", "f_%021d.png"] {
            let e = Input::resolve(spec).unwrap_err().to_string();
            assert!(e.contains("digits wide"), "{spec}: {e}");
        }
        assert!(Input::resolve("f_%020d.png").unwrap_err().to_string().contains("no file of this pattern"));
    }

    #[test]
    fn read_ahead_frames_come_in_order_with_the_bad_ones_and_stop_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let mut files = Vec::new();
        for i in 0..12u8 {
            let p = dir.path().join(format!("f{i}.png"));
            if i == 5 {
                std::fs::write(&p, b"not a png").unwrap();
            } else {
                image::GrayImage::from_pixel(8, 6, image::Luma([i * 10])).save(&p).unwrap();
            }
            files.push(p);
        }
        let input = Input::Images(files);
        let plain: Vec<(u64, Option<u8>)> = Source::open(&input, 10.0, DeviceRequest::default())
            .unwrap()
            .map(|f| (f.index, f.image.ok().map(|im| im.get_pixel(0, 0)[0])))
            .collect();
        let ahead = Source::open(&input, 10.0, DeviceRequest::default()).unwrap().prefetch(2);
        assert_eq!(ahead.len_hint(), Some(12));
        let read: Vec<(u64, Option<u8>)> = ahead.map(|f| (f.index, f.image.ok().map(|im| im.get_pixel(0, 0)[0]))).collect();
        assert_eq!(read, plain);
        assert_eq!(read[5], (5, None));
        // Taking two frames and dropping the rest joins the reader thread
        // (blocked on its full queue) instead of hanging.
        let mut early = Source::open(&input, 10.0, DeviceRequest::default()).unwrap().prefetch(1);
        assert_eq!(early.next().map(|f| f.index), Some(0));
        assert_eq!(early.next().map(|f| f.index), Some(1));
        drop(early);
    }

    #[test]
    fn a_reader_that_stalls_ends_with_an_error_frame_after_the_frames_it_read() {
        let frames = (0..5u64).map(|i| {
            if i == 2 {
                // A decoder that never returns (bounded here, for the test's sake).
                std::thread::sleep(std::time::Duration::from_secs(20));
            }
            Frame { index: i, time_s: i as f64, image: Ok(GrayImage::new(2, 2)), warning: None, live: None, damaged: false }
        });
        let started = std::time::Instant::now();
        let got: Vec<Frame> = Prefetch::new(frames, 1.0, None, 2).with_stall(std::time::Duration::from_millis(400)).collect();
        assert!(started.elapsed() < std::time::Duration::from_secs(5), "waited {:?}", started.elapsed());
        assert_eq!(got.len(), 3);
        assert!(got[0].image.is_ok() && got[1].image.is_ok());
        let e = got[2].image.as_ref().err().unwrap().to_string();
        assert!(got[2].index == 2 && e.contains("gave no frame") && e.contains("stalled"), "{e}");
    }

    #[test]
    fn a_reader_that_panics_ends_with_an_error_frame_after_the_frames_it_read() {
        let frames = (0..5u64).map(|i| {
            assert!(i < 2, "a decoder bug");
            Frame { index: i, time_s: i as f64, image: Ok(GrayImage::new(2, 2)), warning: None, live: None, damaged: false }
        });
        let got: Vec<Frame> = Prefetch::new(frames, 1.0, None, 2).collect();
        assert_eq!(got.len(), 3);
        assert!(got[0].image.is_ok() && got[1].image.is_ok());
        assert_eq!(got[2].index, 2);
        let e = got[2].image.as_ref().err().unwrap().to_string();
        assert!(e.contains("frame 2") && e.contains("stopped"), "{e}");
    }
}
