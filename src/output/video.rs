//! Video files written with OpenCV's VideoWriter: one place that maps a
//! file's extension to a codec, for the simulator's frames and the
//! annotated readings alike.
//!
//! - `.mp4`: H.264 (`avc1`, libx264 through OpenCV's FFmpeg back end), which
//!   browsers play; MPEG-4 part 2 (`mp4v`) with a warning where H.264 cannot
//!   be opened. An mp4's index (the `moov` atom) is written when the file is
//!   closed: a killed run (SIGKILL, power loss) leaves an unplayable file.
//!   OpenCV 4.6 passes no muxer options to FFmpeg, so fragmented MP4 is not
//!   to be had.
//! - `.mkv`: MPEG-4 part 2 (XVID) in Matroska, which stays readable up to
//!   about the last frames written when the run is killed.
//! - `.avi`: Motion JPEG, also readable without its index after a kill.
//!
//! OpenCV's `VideoWriter::write` reports no error (a full disk, a file-size
//! limit), so [`VideoFile::finish`] opens the closed file again and checks
//! that it holds the frames written.

use crate::error::{Error, Result};
use opencv::core::{Mat, Size};
use opencv::prelude::*;
use opencv::videoio::{VideoCapture, VideoWriter, CAP_FFMPEG, CAP_PROP_FRAME_COUNT};
use std::path::{Path, PathBuf};

/// The extensions [`VideoFile::create`] writes, with their codecs.
pub const VIDEO_EXTENSIONS: &str = ".mp4 (H.264), .avi (Motion JPEG) or .mkv (MPEG-4 part 2, XVID)";

/// Whether `path` names a video by its extension.
pub fn is_video(path: &Path) -> bool {
    !codecs(path).is_empty()
}

/// The codecs to try for `path`, best first, with their names.
fn codecs(path: &Path) -> &'static [([char; 4], &'static str)] {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("mp4") => &[(['a', 'v', 'c', '1'], "H.264"), (['m', 'p', '4', 'v'], "MPEG-4 part 2")],
        Some("avi") => &[(['M', 'J', 'P', 'G'], "Motion JPEG")],
        Some("mkv") => &[(['X', 'V', 'I', 'D'], "MPEG-4 part 2")],
        _ => &[],
    }
}

/// A video being written, frame by frame (BGR frames of one size).
pub struct VideoFile {
    path: PathBuf,
    writer: VideoWriter,
    codec: &'static str,
    fallback: Option<String>,
    frames: u64,
}

impl VideoFile {
    /// Opens `path` for `width x height` colour frames at `fps`, with the
    /// first of its extension's codecs that OpenCV can open
    /// ([`VideoFile::fallback`] says when that was not the first).
    ///
    /// # Errors
    /// On an extension that is not a video's, or when OpenCV cannot open it.
    pub fn create(path: &Path, fps: f64, width: u32, height: u32) -> Result<Self> {
        let bad = |reason: String| Error::io(path, std::io::Error::other(reason));
        let choices = codecs(path);
        if choices.is_empty() {
            return Err(bad(format!("unknown video format (use {VIDEO_EXTENSIONS})")));
        }
        let name = path.to_str().ok_or_else(|| bad("not a UTF-8 path".into()))?;
        for (i, ([a, b, c, d], codec)) in choices.iter().enumerate() {
            let code = VideoWriter::fourcc(*a, *b, *c, *d)?;
            let writer = VideoWriter::new_with_backend(name, CAP_FFMPEG, code, fps, Size::new(width as i32, height as i32), true)?;
            if writer.is_opened()? {
                let fallback = (i > 0).then(|| {
                    format!(
                        "{}: OpenCV's FFmpeg back end cannot write {} here; writing {codec}, which browsers may not play",
                        path.display(),
                        choices[0].1
                    )
                });
                return Ok(VideoFile { path: path.to_path_buf(), writer, codec, fallback, frames: 0 });
            }
        }
        Err(bad("OpenCV cannot open a video writer there (is the folder there and writable?)".into()))
    }

    /// Appends one BGR frame.
    ///
    /// # Errors
    /// When OpenCV fails.
    pub fn write(&mut self, frame: &Mat) -> Result<()> {
        self.writer.write(frame)?;
        self.frames += 1;
        Ok(())
    }

    /// Closes the file and checks that it reads back with every frame
    /// written (OpenCV does not report a failed write).
    ///
    /// # Errors
    /// When OpenCV fails, or the file does not hold the frames written (a
    /// full disk, a file-size limit): the error names the file.
    pub fn finish(&mut self) -> Result<()> {
        self.writer.release()?;
        let bad = |reason: String| Error::io(&self.path, std::io::Error::other(reason));
        let name = self.path.to_str().ok_or_else(|| bad("not a UTF-8 path".into()))?;
        let cap = VideoCapture::from_file(name, CAP_FFMPEG)?;
        if !cap.is_opened()? {
            return Err(bad(format!(
                "{} frames were written but the closed video cannot be opened (a full disk or a file-size limit?)",
                self.frames
            )));
        }
        let found = cap.get(CAP_PROP_FRAME_COUNT)?.max(0.0).round() as u64;
        if found < self.frames {
            return Err(bad(format!(
                "the closed video holds {found} of the {} frames written (a full disk or a file-size limit?)",
                self.frames
            )));
        }
        Ok(())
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
