//! A GStreamer pipeline read without OpenCV: the pipeline (gst-launch
//! syntax, ending in an `appsink`) runs in GStreamer's own threads, its
//! appsink is asked for 8-bit grey or RGB (`video/x-raw,format={GRAY8,RGB}`,
//! so a `videoconvert !` before it converts any video: grey stays grey,
//! colour becomes RGB), and [`GstCapture::read`] pulls one frame at a time
//! with a timeout and makes it grey with OpenCV's weights
//! ([`super::still::grey_of_rgb`]). RGB rather than GStreamer's own GRAY8
//! for colour: videoconvert makes GRAY8 of YUV video by copying its Y plane
//! as it is, so a camera's limited-range video would read with less contrast
//! (Y from 16 to 235) than the full-range grey OpenCV gives. It gives the frames that
//! OpenCV's GStreamer back end gave, grey within one level, and is what
//! [`super::live`] opens `gst:` inputs with.
//!
//! The C side is `csrc/gst_shim.c`. It loads `libgstreamer-1.0.so.0` and
//! `libgstapp-1.0.so.0` with `dlopen` at the first pipeline, so the program
//! starts without them and a machine without GStreamer fails only when a
//! pipeline is opened, with a message naming the packages.
//!
//! The caller's pipeline decides how frames queue: the appsink keeps its
//! defaults (an unbounded queue, nothing dropped) unless the pipeline sets
//! `max-buffers` or `drop` on it.

use super::live::PIPELINE_PREFIX;
use crate::error::{Error, Result};
use image::GrayImage;
use std::ffi::{c_char, c_int, CStr, CString};
use std::time::Duration;

/// `cw_gst_pull`'s results (csrc/gst_shim.c).
const PULL_ERROR: c_int = -1;
const PULL_TIMEOUT: c_int = 0;
const PULL_FRAME: c_int = 1;
const PULL_EOS: c_int = 2;

/// Room for GStreamer's messages; a longer one is cut.
const MESSAGE_BYTES: usize = 1024;

#[repr(C)]
struct Shim {
    _private: [u8; 0],
}

#[repr(C)]
#[derive(Default)]
struct FrameInfo {
    width: i32,
    height: i32,
    channels: i32,
    pts_ns: i64,
}

extern "C" {
    fn cw_gst_open(description: *const c_char, err: *mut c_char, len: usize) -> *mut Shim;
    fn cw_gst_pull(g: *mut Shim, timeout_ns: i64, frame: *mut FrameInfo, err: *mut c_char, len: usize) -> c_int;
    fn cw_gst_copy(g: *mut Shim, dst: *mut u8, dst_len: usize, err: *mut c_char, len: usize) -> c_int;
    fn cw_gst_close(g: *mut Shim);
    fn cw_gst_available(err: *mut c_char, len: usize) -> c_int;
}

/// What [`GstCapture::read`] got.
#[derive(Debug)]
pub enum GstRead {
    /// The next frame, 8-bit grey, with its buffer's presentation time in
    /// seconds (GStreamer's stream time; `None` when the buffer has none).
    Frame {
        /// The frame's pixels.
        image: GrayImage,
        /// The buffer's presentation timestamp, seconds.
        pts_s: Option<f64>,
    },
    /// The pipeline ended (end of stream): no more frames.
    Eos,
    /// No frame came within the timeout; the pipeline is still running.
    Timeout,
}

/// A running GStreamer pipeline whose appsink gives grey frames.
///
/// Dropping it stops the pipeline (the NULL state) and frees it.
pub struct GstCapture {
    shim: *mut Shim,
    /// The input as the errors name it (`gst:PIPELINE`).
    name: String,
}

// SAFETY: the handle is owned by this value alone and only used through
// `&mut self` (or in `drop`), so no two threads touch it at once. GStreamer
// objects are thread-safe and reference-counted, and none of the calls the
// shim makes (state changes, appsink pulls, bus pops, buffer maps) is tied to
// the thread that made the pipeline: GStreamer runs the pipeline in its own
// streaming threads whichever thread calls in. The shim's one piece of
// global state, the library handles and `gst_init`, is set up once under
// `pthread_once`. So moving a capture to another thread is sound.
unsafe impl Send for GstCapture {}

/// The text the shim wrote into `buf`.
fn message(buf: &[c_char]) -> String {
    // SAFETY: the shim writes with snprintf, which always ends the text
    // with a NUL inside the buffer; a buffer it did not write is all zeros.
    let text = unsafe { CStr::from_ptr(buf.as_ptr()) };
    let text = text.to_string_lossy().trim().to_string();
    if text.is_empty() {
        "GStreamer gave no reason".into()
    } else {
        text
    }
}

/// Whether GStreamer's libraries load and start (loading them once for the
/// process): `Err` with the reason, naming the libraries, when not.
pub fn available() -> std::result::Result<(), String> {
    let mut err = [0 as c_char; MESSAGE_BYTES];
    // SAFETY: `err` holds `len` bytes; the shim keeps no pointer.
    match unsafe { cw_gst_available(err.as_mut_ptr(), err.len()) } {
        0 => Ok(()),
        _ => Err(message(&err)),
    }
}

impl GstCapture {
    /// Parses `pipeline` (gst-launch syntax, without the `gst:` prefix),
    /// sets its appsink's caps to GRAY8 or RGB and starts it (PLAYING).
    ///
    /// # Errors
    /// [`Error::Source`] naming the pipeline: GStreamer's libraries cannot be
    /// loaded, the pipeline does not parse (GStreamer's message, e.g. no
    /// element of a name), it has no appsink or more than one, or it will
    /// not start.
    pub fn open(pipeline: &str) -> Result<GstCapture> {
        let name = format!("{PIPELINE_PREFIX}{pipeline}");
        let fail = |reason: String| Error::Source { input: name.clone(), reason };
        let description = CString::new(pipeline).map_err(|_| fail("the pipeline holds a NUL byte".into()))?;
        let mut err = [0 as c_char; MESSAGE_BYTES];
        // SAFETY: both pointers are valid for the call; `err` holds `len` bytes.
        let shim = unsafe { cw_gst_open(description.as_ptr(), err.as_mut_ptr(), err.len()) };
        if shim.is_null() {
            return Err(fail(message(&err)));
        }
        Ok(GstCapture { shim, name })
    }

    /// The input as the errors name it: `gst:` and the pipeline.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Waits up to `timeout` for the next frame.
    ///
    /// # Errors
    /// [`Error::Source`] naming the pipeline with the first error message
    /// GStreamer posted (an element failed, the caps could not be
    /// negotiated: e.g. video that cannot become GRAY8 without a
    /// `videoconvert`), or when a frame is not the GRAY8 or RGB video asked for.
    /// After an error the pipeline has stopped streaming: open it again.
    pub fn read(&mut self, timeout: Duration) -> Result<GstRead> {
        let timeout_ns = i64::try_from(timeout.as_nanos()).unwrap_or(i64::MAX);
        let mut info = FrameInfo::default();
        let mut err = [0 as c_char; MESSAGE_BYTES];
        // SAFETY: `self.shim` is a live handle from `cw_gst_open`; the other
        // pointers are valid for the call.
        let got = unsafe { cw_gst_pull(self.shim, timeout_ns, &mut info, err.as_mut_ptr(), err.len()) };
        match got {
            PULL_FRAME => {}
            PULL_EOS => return Ok(GstRead::Eos),
            PULL_TIMEOUT => return Ok(GstRead::Timeout),
            PULL_ERROR => return Err(self.fail(message(&err))),
            other => return Err(self.fail(format!("the shim answered {other}"))),
        }
        let (w, h) = (u32::try_from(info.width), u32::try_from(info.height));
        let (Ok(w), Ok(h)) = (w, h) else {
            return Err(self.fail(format!("a frame of {}x{}", info.width, info.height)));
        };
        let channels = match info.channels {
            1 => 1usize,
            3 => 3,
            n => return Err(self.fail(format!("a frame of {n} channels"))),
        };
        let mut data = vec![0u8; w as usize * h as usize * channels];
        // SAFETY: the handle holds the frame just pulled; `data` holds `len` bytes.
        let copied = unsafe { cw_gst_copy(self.shim, data.as_mut_ptr(), data.len(), err.as_mut_ptr(), err.len()) };
        if copied != 0 {
            return Err(self.fail(message(&err)));
        }
        if channels == 3 {
            data = data.chunks_exact(3).map(|p| super::still::grey_of_rgb(p[0], p[1], p[2])).collect();
        }
        let image = GrayImage::from_raw(w, h, data).ok_or_else(|| self.fail(format!("a {w}x{h} frame without its pixels")))?;
        let pts_s = (info.pts_ns >= 0).then(|| info.pts_ns as f64 / 1e9);
        Ok(GstRead::Frame { image, pts_s })
    }

    fn fail(&self, reason: String) -> Error {
        Error::Source { input: self.name.clone(), reason }
    }
}

impl Drop for GstCapture {
    fn drop(&mut self) {
        // SAFETY: the handle came from `cw_gst_open` and is closed once, here.
        unsafe { cw_gst_close(self.shim) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pipeline_with_a_nul_byte_is_refused_before_gstreamer_sees_it() {
        let e = GstCapture::open("videotestsrc\0 ! appsink").err().unwrap().to_string();
        assert!(e.starts_with("gst:videotestsrc") && e.contains("NUL"), "{e}");
    }

    #[test]
    fn messages_are_read_up_to_their_end_and_an_empty_one_says_so() {
        let mut buf = [0 as c_char; 16];
        assert_eq!(message(&buf), "GStreamer gave no reason");
        for (i, b) in b"no element".iter().enumerate() {
            buf[i] = *b as c_char;
        }
        assert_eq!(message(&buf), "no element");
    }
}
