//! Video files written with OpenCV's VideoWriter: one place that maps a
//! file's extension to a codec, for the simulator's frames and the
//! annotated readings alike.

use crate::error::{Error, Result};
use opencv::core::{Mat, Size};
use opencv::prelude::*;
use opencv::videoio::VideoWriter;
use std::path::{Path, PathBuf};

/// The extensions [`VideoFile::create`] writes, with their codecs.
pub const VIDEO_EXTENSIONS: &str = ".mp4 (MPEG-4 part 2), .avi (Motion JPEG) or .mkv (MPEG-4 part 2, XVID)";

/// Whether `path` names a video by its extension.
pub fn is_video(path: &Path) -> bool {
    fourcc(path).is_some()
}

fn fourcc(path: &Path) -> Option<(char, char, char, char)> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("mp4") => Some(('m', 'p', '4', 'v')),
        Some("avi") => Some(('M', 'J', 'P', 'G')),
        Some("mkv") => Some(('X', 'V', 'I', 'D')),
        _ => None,
    }
}

/// A video being written, frame by frame (BGR frames of one size).
pub struct VideoFile {
    path: PathBuf,
    writer: VideoWriter,
}

impl VideoFile {
    /// Opens `path` for `width x height` colour frames at `fps`.
    ///
    /// # Errors
    /// On an extension that is not a video's, or when OpenCV cannot open it.
    pub fn create(path: &Path, fps: f64, width: u32, height: u32) -> Result<Self> {
        let bad = |reason: String| Error::io(path, std::io::Error::other(reason));
        let (a, b, c, d) = fourcc(path).ok_or_else(|| bad(format!("unknown video format (use {VIDEO_EXTENSIONS})")))?;
        let code = VideoWriter::fourcc(a, b, c, d)?;
        let name = path.to_str().ok_or_else(|| bad("not a UTF-8 path".into()))?;
        let writer = VideoWriter::new(name, code, fps, Size::new(width as i32, height as i32), true)?;
        if !writer.is_opened()? {
            return Err(bad("OpenCV cannot open a video writer there".into()));
        }
        Ok(VideoFile { path: path.to_path_buf(), writer })
    }

    /// Appends one BGR frame.
    ///
    /// # Errors
    /// When OpenCV fails.
    pub fn write(&mut self, frame: &Mat) -> Result<()> {
        Ok(self.writer.write(frame)?)
    }

    /// Closes the file.
    ///
    /// # Errors
    /// When OpenCV fails.
    pub fn finish(&mut self) -> Result<()> {
        Ok(self.writer.release()?)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}
