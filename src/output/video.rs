//! Video files written with FFmpeg's encoders and muxers (through
//! [`crate::av`]): one place that maps a file's extension to a
//! codec, for the simulator's frames and the annotated readings alike.
//!
//! - `.mp4`: H.264 (libx264, quality-based: CRF 18, preset `veryfast`),
//!   which browsers play; MPEG-4 part 2 with a warning where libx264 is
//!   missing or refuses the frame size. The mp4 is fragmented (an empty
//!   index first, then a fragment at each keyframe, one a second): a killed
//!   run (SIGKILL, power loss) leaves a file that plays up to about its last
//!   second.
//! - `.mkv`: MPEG-4 part 2 in Matroska, which stays readable up to about the
//!   last frames written when the run is killed.
//! - `.avi`: Motion JPEG, also readable without its index after a kill.
//!
//! Every failed write (a full disk, a file-size limit) is an error naming
//! the file, from the frame it happened on or from [`VideoFile::finish`].

use crate::av::{EncodeOptions, Encoder, EncoderError};
use crate::error::{Error, Result};
use image::GrayImage;
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// The extensions [`VideoFile::create`] writes, with their codecs.
pub const VIDEO_EXTENSIONS: &str = ".mp4 (H.264), .avi (Motion JPEG) or .mkv (MPEG-4 part 2)";

/// H.264's constant rate factor: visually lossless for the frames drawn
/// here (sharp black-and-white edges), a few hundred kB a second at 640x480.
const H264_CRF: &str = "18";

/// x264's speed preset: several times faster than `medium` for a file a
/// little larger, so that writing keeps up with reading.
const H264_PRESET: &str = "veryfast";

/// The quantiser of MPEG-4 part 2 and Motion JPEG (2 best, 31 worst):
/// about what OpenCV's writer gave, edges kept sharp.
const QSCALE: u32 = 3;

/// FFmpeg's lambda for one quantiser step (`FF_QP2LAMBDA`).
const QP2LAMBDA: u32 = 118;

/// Seconds between keyframes: an mp4 fragment each, the most a killed run
/// loses of its file.
const KEYFRAME_INTERVAL_S: f64 = 1.0;

/// Whether `path` names a video by its extension.
pub fn is_video(path: &Path) -> bool {
    !codecs(path).is_empty()
}

/// One way to write a file: FFmpeg's encoder and pixel format, its name
/// for people, its options, the muxer's.
struct Codec {
    encoder: &'static str,
    pix_fmt: &'static str,
    name: &'static str,
    options: &'static [(&'static str, &'static str)],
    mux: &'static [(&'static str, &'static str)],
}

/// The fragmented mp4 of the module docs.
const FRAGMENTED: &[(&str, &str)] = &[("movflags", "frag_keyframe+empty_moov+default_base_moof")];

/// The codecs to try for `path`, best first.
fn codecs(path: &Path) -> &'static [Codec] {
    const H264: Codec = Codec {
        encoder: "libx264",
        pix_fmt: "yuv420p",
        name: "H.264",
        options: &[("crf", H264_CRF), ("preset", H264_PRESET)],
        mux: FRAGMENTED,
    };
    const MP4V: Codec = Codec { encoder: "mpeg4", pix_fmt: "yuv420p", name: "MPEG-4 part 2", options: &[], mux: FRAGMENTED };
    const XVID: Codec = Codec { encoder: "mpeg4", pix_fmt: "yuv420p", name: "MPEG-4 part 2", options: &[], mux: &[] };
    const MJPG: Codec = Codec { encoder: "mjpeg", pix_fmt: "yuvj420p", name: "Motion JPEG", options: &[], mux: &[] };
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("mp4") => &[H264, MP4V],
        Some("avi") => &[MJPG],
        Some("mkv") => &[XVID],
        _ => &[],
    }
}

/// A video being written, frame by frame (frames of one size).
pub struct VideoFile {
    path: PathBuf,
    encoder: Encoder,
    codec: &'static str,
    fallback: Option<String>,
    frames: u64,
}

impl VideoFile {
    /// Opens `path` for `width x height` frames at `fps`, with the first of
    /// its extension's codecs that FFmpeg can open ([`VideoFile::fallback`]
    /// says when that was not the first).
    ///
    /// # Errors
    /// On an extension that is not a video's, when FFmpeg's libraries are
    /// missing, or when the file cannot be created.
    pub fn create(path: &Path, fps: f64, width: u32, height: u32) -> Result<Self> {
        let bad = |reason: String| Error::io(path, std::io::Error::other(reason));
        let choices = codecs(path);
        if choices.is_empty() {
            return Err(bad(format!("unknown video format (use {VIDEO_EXTENSIONS})")));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(bad(format!("a video at {fps} frames/s")));
        }
        let gop = (fps * KEYFRAME_INTERVAL_S).round().max(1.0) as u32;
        let mut refused = Vec::new();
        for (i, codec) in choices.iter().enumerate() {
            let pairs = |list: &[(&str, &str)]| list.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect::<Vec<_>>();
            let mut codec_options = pairs(codec.options);
            if codec.encoder != "libx264" {
                codec_options.push(("flags".into(), "+qscale".into()));
                codec_options.push(("global_quality".into(), (QSCALE * QP2LAMBDA).to_string()));
            }
            let options =
                EncodeOptions { codec: codec.encoder, pix_fmt: codec.pix_fmt, fps, gop, codec_options, mux_options: pairs(codec.mux) };
            match Encoder::create(path, width, height, &options) {
                Ok(encoder) => {
                    let fallback = (i > 0).then(|| {
                        format!(
                            "{}: FFmpeg cannot write {} here ({}); writing {}, which browsers may not play",
                            path.display(),
                            choices[0].name,
                            refused.join("; "),
                            codec.name
                        )
                    });
                    return Ok(VideoFile { path: path.to_path_buf(), encoder, codec: codec.name, fallback, frames: 0 });
                }
                Err(EncoderError::NoCodec(why)) => refused.push(why),
                Err(EncoderError::Other(why)) => return Err(bad(why)),
            }
        }
        Err(bad(format!("FFmpeg cannot encode this video: {}", refused.join("; "))))
    }

    /// Appends one BGR frame (8-bit, 3 channels; 1 channel is taken as grey).
    ///
    /// # Errors
    /// When the frame is not 8-bit, or encoding or writing fails (a full
    /// disk): the error names the file.
    pub fn write(&mut self, frame: &Mat) -> Result<()> {
        let bad = |reason: String| Error::io(&self.path, std::io::Error::other(reason));
        if frame.depth() != opencv::core::CV_8U {
            return Err(bad("frames to write are 8-bit".into()));
        }
        let channels = u32::try_from(frame.channels()).unwrap_or(0);
        let owned;
        let frame = if frame.is_continuous() {
            frame
        } else {
            owned = frame.try_clone()?;
            &owned
        };
        let stride = frame.cols().max(0) as usize * channels as usize;
        self.encoder.write(frame.data_bytes()?, stride, channels).map_err(bad)?;
        self.frames += 1;
        Ok(())
    }

    /// Appends one grey frame.
    ///
    /// # Errors
    /// As [`VideoFile::write`].
    pub fn write_grey(&mut self, frame: &GrayImage) -> Result<()> {
        let stride = frame.width() as usize;
        self.encoder.write(frame.as_raw(), stride, 1).map_err(|e| Error::io(&self.path, std::io::Error::other(e)))?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the frames the encoder still holds and the end of the file,
    /// and closes it.
    ///
    /// # Errors
    /// When a write or the closing fails (a full disk, a file-size limit):
    /// the error names the file and says how many frames were given.
    pub fn finish(&mut self) -> Result<()> {
        self.encoder
            .finish()
            .map_err(|e| Error::io(&self.path, std::io::Error::other(format!("{e} ({} frames were written to it)", self.frames))))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The codec being written.
    pub fn codec(&self) -> &'static str {
        self.codec
    }

    /// Why the codec is not the extension's first choice, when it is not.
    pub fn fallback(&self) -> Option<&str> {
        self.fallback.as_deref()
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }
}
