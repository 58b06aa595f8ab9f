//! Video decoding and encoding with FFmpeg's C API, through the small C
//! shim `csrc/av_shim.c`. FFmpeg's libraries are not linked: the shim loads
//! them with dlopen on the first [`Decoder`] or [`Encoder`] opened (libavdevice
//! only for a V4L2 device), so a command that touches no video never loads
//! them. Frames come out of the decoder as 8-bit grey: the Y plane itself
//! where the decoder gives planar 8-bit luma (with limited-range luma
//! expanded to 0-255, as a YUV to RGB to grey conversion would), else
//! through swscale. The decoder sits under [`crate::source::Source`] (video files)
//! and [`crate::source::live`] (streams and devices); the encoder under
//! [`crate::output::video`].
//!
//! The libraries are looked for under the sonames the shim was built
//! against (`libavformat.so.59` for FFmpeg 5.1), where the dynamic linker
//! looks, or in the folder `CODEWHEEL_FFMPEG_DIR` names when it is set.

use image::GrayImage;
use std::ffi::{c_char, c_int, CStr, CString};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::OnceLock;
use std::time::Duration;

/// The environment variable naming a folder to load FFmpeg's libraries
/// from instead of the dynamic linker's search path.
pub const LIBRARY_DIR_VAR: &str = "CODEWHEEL_FFMPEG_DIR";

/// Bytes for the shim's error messages.
const ERR_LEN: usize = 512;

mod ffi {
    use std::ffi::{c_char, c_int};

    pub const END: c_int = -2;
    pub const LOST: c_int = -3;
    pub const NO_CODEC: c_int = -4;

    #[repr(C)]
    pub struct Dec {
        _private: [u8; 0],
    }
    #[repr(C)]
    pub struct Enc {
        _private: [u8; 0],
    }

    #[repr(C)]
    pub struct Info {
        pub width: c_int,
        pub height: c_int,
        pub fps_avg: f64,
        pub fps_r: f64,
        pub frames: i64,
        pub duration_s: f64,
        pub start_s: f64,
        pub codec: *const c_char,
    }

    #[repr(C)]
    #[derive(Default)]
    pub struct FrameInfo {
        pub width: c_int,
        pub height: c_int,
        pub time_s: f64,
        pub has_time: c_int,
        pub luma_direct: c_int,
        pub full_range: c_int,
        pub damaged: c_int,
    }

    extern "C" {
        pub fn cw_av_majors(out: *mut c_int);
        pub fn cw_av_load(dir: *const c_char, err: *mut c_char, n: usize) -> c_int;
        pub fn cw_av_load_device(dir: *const c_char, err: *mut c_char, n: usize) -> c_int;
        #[allow(clippy::too_many_arguments)] // the C function's own parameters
        pub fn cw_dec_open(
            url: *const c_char,
            format: *const c_char,
            options: *const *const c_char,
            threads: c_int,
            slice_threads: c_int,
            timeout_us: i64,
            out: *mut *mut Dec,
            info: *mut Info,
            err: *mut c_char,
            n: usize,
        ) -> c_int;
        pub fn cw_dec_next(d: *mut Dec, f: *mut FrameInfo, err: *mut c_char, n: usize) -> c_int;
        pub fn cw_dec_grey(d: *mut Dec, dst: *mut u8, stride: c_int, limited: c_int, use_luma: c_int, err: *mut c_char, n: usize) -> c_int;
        #[cfg(test)]
        pub fn cw_limited_to_full(dst: *mut u8, src: *const u8, n: c_int, vector: c_int);
        pub fn cw_dec_close(d: *mut Dec);
        pub fn cw_log_flush();
        #[allow(clippy::too_many_arguments)] // the C function's own parameters
        pub fn cw_enc_open(
            path: *const c_char,
            codec: *const c_char,
            pix_fmt: *const c_char,
            w: c_int,
            h: c_int,
            fps_num: c_int,
            fps_den: c_int,
            gop: c_int,
            codec_opts: *const *const c_char,
            mux_opts: *const *const c_char,
            out: *mut *mut Enc,
            err: *mut c_char,
            n: usize,
        ) -> c_int;
        pub fn cw_enc_write(e: *mut Enc, data: *const u8, stride: c_int, channels: c_int, err: *mut c_char, n: usize) -> c_int;
        pub fn cw_enc_finish(e: *mut Enc, err: *mut c_char, n: usize) -> c_int;
        pub fn cw_enc_free(e: *mut Enc);
    }
}

/// A buffer for the shim's message and the text in it.
struct Message([c_char; ERR_LEN]);

impl Message {
    fn new() -> Self {
        Message([0; ERR_LEN])
    }
    fn ptr(&mut self) -> *mut c_char {
        self.0.as_mut_ptr()
    }
    fn text(&self) -> String {
        // The shim writes NUL-terminated text (vsnprintf) of at most ERR_LEN bytes.
        let end = self.0.iter().position(|&c| c == 0).unwrap_or(ERR_LEN);
        let bytes: Vec<u8> = self.0[..end].iter().map(|&c| c as u8).collect();
        String::from_utf8_lossy(&bytes).into_owned()
    }
}

/// The major versions of FFmpeg's libraries the shim was built against:
/// avutil, swscale, avcodec, avformat, avdevice.
fn majors() -> [i32; 5] {
    let mut m = [0 as c_int; 5];
    // SAFETY: the shim writes exactly five ints.
    unsafe { ffi::cw_av_majors(m.as_mut_ptr()) };
    m
}

/// The Debian packages that hold the libraries this build loads.
pub fn debian_packages() -> String {
    let [util, sws, codec, format, device] = majors();
    format!("libavformat{format} libavcodec{codec} libavutil{util} libswscale{sws} libavdevice{device}")
}

fn library_dir() -> Option<CString> {
    std::env::var_os(LIBRARY_DIR_VAR).filter(|d| !d.is_empty()).and_then(|d| CString::new(d.into_encoded_bytes()).ok())
}

fn dir_ptr(dir: &Option<CString>) -> *const c_char {
    dir.as_ref().map_or(std::ptr::null(), |d| d.as_ptr())
}

/// Loads libavformat, libavcodec, libavutil and libswscale once; the
/// loader's message when they cannot be.
fn load() -> Result<(), String> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let dir = library_dir();
            let mut err = Message::new();
            // SAFETY: called once (OnceLock); the strings outlive the call.
            match unsafe { ffi::cw_av_load(dir_ptr(&dir), err.ptr(), ERR_LEN) } {
                0 => Ok(()),
                _ => Err(err.text()),
            }
        })
        .clone()
}

/// Loads libavdevice (after [`load`]) once.
fn load_device() -> Result<(), String> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    load()?;
    LOADED
        .get_or_init(|| {
            let dir = library_dir();
            let mut err = Message::new();
            // SAFETY: called once, after the other libraries loaded.
            match unsafe { ffi::cw_av_load_device(dir_ptr(&dir), err.ptr(), ERR_LEN) } {
                0 => Ok(()),
                _ => Err(err.text()),
            }
        })
        .clone()
}

/// What loading FFmpeg failed on, said for `purpose` ("reading videos"):
/// libraries that are there but could not be mapped (the process is out of
/// memory or address space, as under `ulimit -v`) said as such, not as
/// missing.
fn missing(purpose: &str, why: &str) -> String {
    if out_of_memory(why) {
        return format!(
            "{purpose}: FFmpeg's libraries could not be loaded for want of memory ({why}): the process is out of memory or address space (a ulimit -v?)"
        );
    }
    format!("{purpose} needs FFmpeg's libraries ({why}): install ffmpeg's libraries (Debian: {})", debian_packages())
}

/// Whether the dynamic loader's message says a library was found but could
/// not be mapped into memory (glibc's "failed to map segment", ENOMEM's
/// "Cannot allocate memory").
fn out_of_memory(loader_message: &str) -> bool {
    let m = loader_message.to_ascii_lowercase();
    m.contains("failed to map segment") || m.contains("cannot allocate memory") || m.contains("out of memory")
}

/// Says, on stderr, how often FFmpeg's last message came again since it
/// was said (its messages are said once while they repeat, the count when
/// another follows), and forgets it: for the end of a run of attempts.
pub fn flush_log() {
    // SAFETY: the shim's own function; it takes its lock and touches no FFmpeg state.
    unsafe { ffi::cw_log_flush() }
}

/// Whether FFmpeg's libraries load (videos and streams can be opened).
pub fn available() -> Result<(), String> {
    load().map_err(|why| missing("reading videos", &why))
}

/// Whether libavdevice loads too (V4L2 devices can be opened).
pub fn devices_available() -> Result<(), String> {
    load_device().map_err(|why| missing("reading V4L2 devices", &why))
}

/// Limited-range (16-235) luma to full range (0-255), rounded: what a
/// YUV to RGB conversion followed by RGB to grey gives for the same pixel.
/// The shim's `cw_limited_to_full` computes it (tested equal here).
#[cfg(test)]
const LIMITED_TO_FULL: [u8; 256] = {
    let mut lut = [0u8; 256];
    let mut y = 0;
    while y < 256 {
        let v = (y as i32 - 16) * 255 * 2 + 219;
        let v = if v < 0 { 0 } else { v / (2 * 219) };
        lut[y] = if v > 255 { 255 } else { v as u8 };
        y += 1;
    }
    lut
};

/// How to open something for decoding.
#[derive(Clone, Debug, Default)]
pub struct OpenOptions {
    /// FFmpeg's input format (`video4linux2`); `None`: found from the name.
    pub format: Option<&'static str>,
    /// Options for the input (FFmpeg's names: `video_size`, `rw_timeout`, ...).
    pub options: Vec<(String, String)>,
    /// Decoder threads; 0 lets FFmpeg choose.
    pub threads: u32,
    /// Slice threads only: no frame of delay per thread (live sources).
    pub low_delay: bool,
    /// The longest opening or one read may take; `None`: no limit.
    pub timeout: Option<Duration>,
}

/// What a decoder's stream states about itself.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    /// Frame width (pixels).
    pub width: u32,
    /// Frame height (pixels).
    pub height: u32,
    /// The average frame rate, else the stream's base rate (frames/s).
    pub fps: Option<f64>,
    /// The number of frames, when the container states it.
    pub frames: Option<u64>,
    /// The stream's length (s), when stated.
    pub duration_s: Option<f64>,
    /// The stream's first timestamp (s; 0 when not stated).
    pub start_s: f64,
    /// FFmpeg's name of the decoder.
    pub codec: String,
}

/// One step of a decoder.
pub enum Decoded {
    /// A frame: the grey image and its timestamp (s, the container's
    /// clock, not moved to start at 0), when it has one.
    Frame {
        /// The grey image.
        image: GrayImage,
        /// Its timestamp.
        time_s: Option<f64>,
        /// The decoder concealed errors in it, or in a frame it is
        /// predicted from since the last whole key frame: what it shows
        /// may be wrong.
        damaged: bool,
    },
    /// A packet or frame that did not decode (decoding goes on): why, and
    /// the packet's timestamp when known.
    Bad { reason: String, time_s: Option<f64> },
    /// Reading failed (a stream lost or silent past the timeout, a file
    /// unreadable from here on): why. Nothing more will come.
    Lost(String),
}

/// An open video, stream or device, decoded frame by frame into grey.
pub struct Decoder {
    raw: NonNull<ffi::Dec>,
    info: VideoInfo,
    done: bool,
}

// SAFETY: the decoder's FFmpeg contexts belong to it alone and are used
// from one thread at a time (`&mut self`); FFmpeg ties them to no thread.
unsafe impl Send for Decoder {}

fn c_string(s: &str, what: &str) -> Result<CString, String> {
    CString::new(s).map_err(|_| format!("{what} holds a NUL byte"))
}

/// Key/value pairs as the shim's NULL-terminated list; the strings are kept
/// alive by the first vector.
fn key_values(pairs: &[(String, String)]) -> Result<(Vec<CString>, Vec<*const c_char>), String> {
    let mut owned = Vec::with_capacity(pairs.len() * 2);
    for (k, v) in pairs {
        owned.push(c_string(k, "an option")?);
        owned.push(c_string(v, "an option")?);
    }
    let mut ptrs: Vec<*const c_char> = owned.iter().map(|c| c.as_ptr()).collect();
    ptrs.push(std::ptr::null());
    Ok((owned, ptrs))
}

impl Decoder {
    /// Opens `url` (a file path, a stream URL, a device) with `options`.
    ///
    /// # Errors
    /// When FFmpeg's libraries cannot be loaded, or FFmpeg cannot open
    /// `url` or decode its video: FFmpeg's reason, without the name.
    pub fn open(url: &str, options: &OpenOptions) -> Result<Decoder, String> {
        match options.format {
            Some(_) => devices_available()?,
            None => available()?,
        }
        let url = c_string(url, "the name")?;
        let format = options.format.map(|f| c_string(f, "the format")).transpose()?;
        let (_keep, list) = key_values(&options.options)?;
        let timeout_us = options.timeout.map_or(0, |t| i64::try_from(t.as_micros()).unwrap_or(i64::MAX).max(1));
        let threads = c_int::try_from(options.threads).unwrap_or(0);
        let mut raw = std::ptr::null_mut();
        let mut info =
            ffi::Info { width: 0, height: 0, fps_avg: 0.0, fps_r: 0.0, frames: 0, duration_s: 0.0, start_s: 0.0, codec: std::ptr::null() };
        let mut err = Message::new();
        // SAFETY: every pointer is valid for the call; `list` ends in NULL.
        let r = unsafe {
            ffi::cw_dec_open(
                url.as_ptr(),
                format.as_ref().map_or(std::ptr::null(), |f| f.as_ptr()),
                list.as_ptr(),
                threads,
                c_int::from(options.low_delay),
                timeout_us,
                &mut raw,
                &mut info,
                err.ptr(),
                ERR_LEN,
            )
        };
        let raw = match (r, NonNull::new(raw)) {
            (0, Some(raw)) => raw,
            _ => return Err(err.text()),
        };
        let positive = |v: f64| Some(v).filter(|v| v.is_finite() && *v > 0.0);
        let codec = if info.codec.is_null() {
            String::new()
        } else {
            // SAFETY: the codec's name is a static C string of FFmpeg's.
            unsafe { CStr::from_ptr(info.codec) }.to_string_lossy().into_owned()
        };
        let info = VideoInfo {
            width: u32::try_from(info.width).unwrap_or(0),
            height: u32::try_from(info.height).unwrap_or(0),
            fps: positive(info.fps_avg).or(positive(info.fps_r)),
            frames: u64::try_from(info.frames).ok().filter(|n| *n > 0),
            duration_s: positive(info.duration_s),
            start_s: Some(info.start_s).filter(|s| s.is_finite()).unwrap_or(0.0),
            codec,
        };
        Ok(Decoder { raw, info, done: false })
    }

    /// What the stream states.
    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// The next frame, a frame that did not decode, or the loss of the
    /// source; `None` at the end (after the decoder is flushed).
    pub fn next_frame(&mut self) -> Option<Decoded> {
        if self.done {
            return None;
        }
        let mut f = ffi::FrameInfo::default();
        let mut err = Message::new();
        // SAFETY: `raw` is open; `f` and `err` are valid for the call.
        let r = unsafe { ffi::cw_dec_next(self.raw.as_ptr(), &mut f, err.ptr(), ERR_LEN) };
        let time_s = (f.has_time != 0 && f.time_s.is_finite()).then_some(f.time_s);
        match r {
            0 => {}
            ffi::END => {
                self.done = true;
                return None;
            }
            ffi::LOST => {
                self.done = true;
                return Some(Decoded::Lost(err.text()));
            }
            _ => return Some(Decoded::Bad { reason: err.text(), time_s }),
        }
        let (w, h) = (u32::try_from(f.width).unwrap_or(0), u32::try_from(f.height).unwrap_or(0));
        // Not zeroed first: the shim writes every byte of a frame it converts.
        let len = w as usize * h as usize;
        let mut data = Vec::<u8>::with_capacity(len);
        let use_luma = f.luma_direct != 0;
        let limited = c_int::from(use_luma && f.full_range == 0);
        // SAFETY: `data` has room for `h` rows of `w` bytes, the frame's size.
        let r =
            unsafe { ffi::cw_dec_grey(self.raw.as_ptr(), data.as_mut_ptr(), f.width, limited, c_int::from(use_luma), err.ptr(), ERR_LEN) };
        if r != 0 {
            return Some(Decoded::Bad { reason: err.text(), time_s });
        }
        // SAFETY: on success cw_dec_grey wrote all `h` rows of `w` bytes
        // (the Y plane row by row, or swscale's whole grey picture).
        unsafe { data.set_len(len) };
        match GrayImage::from_raw(w, h, data) {
            Some(image) => Some(Decoded::Frame { image, time_s, damaged: f.damaged != 0 }),
            None => Some(Decoded::Bad { reason: format!("a frame of {w}x{h} pixels"), time_s }),
        }
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        // SAFETY: `raw` came from cw_dec_open and is freed once, here.
        unsafe { ffi::cw_dec_close(self.raw.as_ptr()) }
    }
}

/// How to encode a video file.
#[derive(Clone, Debug)]
pub struct EncodeOptions {
    /// FFmpeg's encoder (`libx264`, `mpeg4`, `mjpeg`).
    pub codec: &'static str,
    /// The encoder's pixel format (`yuv420p`, `yuvj420p`).
    pub pix_fmt: &'static str,
    /// Frames per second.
    pub fps: f64,
    /// A keyframe every this many frames.
    pub gop: u32,
    /// Options for the encoder (`crf`, `preset`, `flags`, `global_quality`).
    pub codec_options: Vec<(String, String)>,
    /// Options for the muxer (`movflags`).
    pub mux_options: Vec<(String, String)>,
}

/// Why an encoder did not open.
#[derive(Debug)]
pub enum EncoderError {
    /// The encoder is missing or refuses the settings; nothing was created.
    NoCodec(String),
    /// Anything else (FFmpeg missing, the file cannot be created).
    Other(String),
}

/// A video file being written.
pub struct Encoder {
    raw: NonNull<ffi::Enc>,
    width: u32,
    height: u32,
}

// SAFETY: as for `Decoder`: the contexts are the encoder's own, used
// through `&mut self`.
unsafe impl Send for Encoder {}

/// `fps` as a fraction (numerator, denominator) of whole numbers.
fn fraction(fps: f64) -> (i32, i32) {
    let rounded = fps.round();
    if (fps - rounded).abs() < 1e-9 && rounded >= 1.0 && rounded < f64::from(i32::MAX) {
        return (rounded as i32, 1);
    }
    let den = 1000;
    (((fps * f64::from(den)).round().clamp(1.0, f64::from(i32::MAX))) as i32, den)
}

impl Encoder {
    /// Creates `path` for `width x height` frames with `options`.
    ///
    /// # Errors
    /// [`EncoderError::NoCodec`] when the encoder is missing or refuses the
    /// settings (nothing is created), else when FFmpeg cannot be loaded or
    /// the file cannot be created.
    pub fn create(path: &Path, width: u32, height: u32, options: &EncodeOptions) -> Result<Encoder, EncoderError> {
        load().map_err(|why| EncoderError::Other(missing("writing videos", &why)))?;
        let other = EncoderError::Other;
        let name = path.to_str().ok_or_else(|| other("not a UTF-8 path".into()))?;
        let name = c_string(name, "the path").map_err(other)?;
        let codec = c_string(options.codec, "the codec").map_err(other)?;
        let pix_fmt = c_string(options.pix_fmt, "the pixel format").map_err(other)?;
        let (_keep_c, codec_list) = key_values(&options.codec_options).map_err(other)?;
        let (_keep_m, mux_list) = key_values(&options.mux_options).map_err(other)?;
        let (w, h) =
            (c_int::try_from(width).map_err(|_| other("too wide".into()))?, c_int::try_from(height).map_err(|_| other("too tall".into()))?);
        let (num, den) = fraction(options.fps);
        let mut raw = std::ptr::null_mut();
        let mut err = Message::new();
        // SAFETY: every pointer is valid for the call; the lists end in NULL.
        let r = unsafe {
            ffi::cw_enc_open(
                name.as_ptr(),
                codec.as_ptr(),
                pix_fmt.as_ptr(),
                w,
                h,
                num,
                den,
                c_int::try_from(options.gop.max(1)).unwrap_or(c_int::MAX),
                codec_list.as_ptr(),
                mux_list.as_ptr(),
                &mut raw,
                err.ptr(),
                ERR_LEN,
            )
        };
        match (r, NonNull::new(raw)) {
            (0, Some(raw)) => Ok(Encoder { raw, width, height }),
            (ffi::NO_CODEC, _) => Err(EncoderError::NoCodec(err.text())),
            _ => Err(EncoderError::Other(err.text())),
        }
    }

    /// Appends a frame of `channels` bytes a pixel (1 grey, 3 BGR, 4 BGRA),
    /// `stride` bytes a row, of the size given at creation.
    ///
    /// # Errors
    /// When `data` is too short for the frame, or encoding or writing
    /// fails (a full disk): FFmpeg's reason.
    pub fn write(&mut self, data: &[u8], stride: usize, channels: u32) -> Result<(), String> {
        if !matches!(channels, 1 | 3 | 4) {
            return Err(format!("frames of {channels} channels are not written"));
        }
        let row = self.width as usize * channels as usize;
        let need = stride * (self.height as usize).saturating_sub(1) + row;
        if stride < row || data.len() < need {
            return Err(format!("a frame of {} bytes is short for {}x{} pixels", data.len(), self.width, self.height));
        }
        let stride = c_int::try_from(stride).map_err(|_| "rows too long".to_string())?;
        let mut err = Message::new();
        // SAFETY: `data` holds the frame's rows (checked above).
        match unsafe { ffi::cw_enc_write(self.raw.as_ptr(), data.as_ptr(), stride, channels as c_int, err.ptr(), ERR_LEN) } {
            0 => Ok(()),
            _ => Err(err.text()),
        }
    }

    /// Writes the frames the encoder still holds and the end of the file,
    /// and closes it. Later calls do nothing.
    ///
    /// # Errors
    /// When encoding, writing or closing fails: FFmpeg's reason.
    pub fn finish(&mut self) -> Result<(), String> {
        let mut err = Message::new();
        // SAFETY: `raw` is valid; finishing twice is a no-op in the shim.
        match unsafe { ffi::cw_enc_finish(self.raw.as_ptr(), err.ptr(), ERR_LEN) } {
            0 => Ok(()),
            _ => Err(err.text()),
        }
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        // An encoder dropped without `finish` (an error elsewhere) still
        // ends its file, as far as it can: the error has been said already.
        let _ = self.finish();
        // SAFETY: `raw` came from cw_enc_open and is freed once, here.
        unsafe { ffi::cw_enc_free(self.raw.as_ptr()) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_library_that_cannot_be_mapped_is_out_of_memory_not_missing() {
        let mapped = missing("reading videos", "libavcodec.so.59: libx265.so.199: failed to map segment from shared object");
        assert!(mapped.contains("want of memory") && !mapped.contains("install"), "{mapped}");
        let absent = missing("reading videos", "libavformat.so.59: cannot open shared object file: No such file or directory");
        assert!(absent.contains("install ffmpeg's libraries") && !absent.contains("memory"), "{absent}");
    }

    #[test]
    fn limited_range_luma_expands_to_full_range() {
        assert_eq!(LIMITED_TO_FULL[0], 0);
        assert_eq!(LIMITED_TO_FULL[16], 0);
        assert_eq!(LIMITED_TO_FULL[235], 255);
        assert_eq!(LIMITED_TO_FULL[255], 255);
        for (y, &full) in LIMITED_TO_FULL.iter().enumerate().take(236).skip(16) {
            let exact = (y as f64 - 16.0) * 255.0 / 219.0;
            assert!((f64::from(full) - exact).abs() <= 0.5 + 1e-9, "{y}");
        }
        // The shim's vectorised arithmetic gives the table, for every value
        // and at every offset of a row (the vector loop and its tail).
        let src: Vec<u8> = (0..=255u8).chain((0..=255u8).rev()).chain(7..40).collect();
        for vector in [0, 1] {
            for n in [1, 15, 16, 17, 31, 33, 255, 256, src.len()] {
                let mut out = vec![0u8; n];
                // SAFETY: `out` and `src` hold at least `n` bytes.
                unsafe { ffi::cw_limited_to_full(out.as_mut_ptr(), src.as_ptr(), n as c_int, vector) };
                let want: Vec<u8> = src[..n].iter().map(|&y| LIMITED_TO_FULL[usize::from(y)]).collect();
                assert_eq!(out, want, "{n} values, vector path {vector}");
            }
        }
    }

    #[test]
    fn frame_rates_become_fractions() {
        assert_eq!(fraction(30.0), (30, 1));
        assert_eq!(fraction(29.97), (29970, 1000));
        assert_eq!(fraction(0.0), (1, 1000));
    }

    #[test]
    fn the_missing_library_message_names_the_packages() {
        let m = missing("reading videos", "libavformat.so.59: cannot open shared object file");
        assert!(m.starts_with("reading videos needs FFmpeg's libraries (libavformat.so.59"), "{m}");
        assert!(m.contains("Debian: libavformat") && m.contains("libswscale"), "{m}");
    }
}
