//! Readings as JSON Lines (docs/design.md, "Readings"): written one line a
//! frame, flushed as it goes, to a file or to stdout; and read back.

use super::{Sink, SinkFrame};
use crate::error::{Error, Result};
use crate::readings::FrameReadings;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes frames as JSON Lines, flushing every line so an interrupted run
/// keeps what it wrote.
pub struct JsonLinesWriter {
    /// Where the lines go, for errors (`-` for stdout).
    path: PathBuf,
    out: Box<dyn Write + Send>,
}

impl JsonLinesWriter {
    /// Creates (truncates) `path`.
    ///
    /// # Errors
    /// When the file cannot be created.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
        Ok(JsonLinesWriter { path, out: Box::new(std::io::BufWriter::new(file)) })
    }

    /// Lines to stdout (each flushed: a live reader sees every frame at once).
    pub fn stdout() -> Self {
        JsonLinesWriter { path: PathBuf::from("-"), out: Box::new(std::io::stdout()) }
    }

    /// Appends one frame.
    ///
    /// # Errors
    /// When writing fails.
    pub fn write(&mut self, frame: &FrameReadings) -> Result<()> {
        let line = serde_json::to_string(frame).map_err(|e| Error::Json { path: self.path.clone(), error: e })?;
        writeln!(self.out, "{line}").and_then(|_| self.out.flush()).map_err(|e| Error::io(&self.path, e))
    }
}

/// Reads a JSON Lines file of frames.
///
/// # Errors
/// When the file cannot be read or a line is not a frame (the error names the line).
pub fn read_json_lines(path: impl AsRef<Path>) -> Result<Vec<FrameReadings>> {
    let path = path.as_ref();
    let text = crate::files::read_text(path, crate::files::MAX_READINGS_BYTES, "JSON Lines")?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| serde_json::from_str(l).map_err(|e| Error::Readings { path: path.to_path_buf(), line: i + 1, reason: e.to_string() }))
        .collect()
}

/// A JSON Lines file of frames read by [`read_json_lines_cut`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JsonLines {
    /// The frames of every complete line.
    pub frames: Vec<FrameReadings>,
    /// The number of the last line when it was cut short (no newline after
    /// it and not a frame: a run stopped by a full disk or a kill) and left out.
    pub cut_line: Option<usize>,
}

/// Reads a JSON Lines file of frames as [`read_json_lines`] does, except that
/// a last line cut short (the file ends inside it, without a newline) is
/// left out and said in [`JsonLines::cut_line`] instead of refusing the
/// file; a malformed line anywhere else is still an error.
///
/// # Errors
/// When the file cannot be read or a line before the last is not a frame.
pub fn read_json_lines_cut(path: impl AsRef<Path>) -> Result<JsonLines> {
    let path = path.as_ref();
    let text = crate::files::read_text(path, crate::files::MAX_READINGS_BYTES, "JSON Lines")?;
    let lines: Vec<(usize, &str)> = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).collect();
    let mut out = JsonLines::default();
    for (n, &(i, l)) in lines.iter().enumerate() {
        match serde_json::from_str(l) {
            Ok(f) => out.frames.push(f),
            Err(_) if n + 1 == lines.len() && !text.ends_with('\n') => out.cut_line = Some(i + 1),
            Err(e) => return Err(Error::Readings { path: path.to_path_buf(), line: i + 1, reason: e.to_string() }),
        }
    }
    Ok(out)
}

impl Sink for JsonLinesWriter {
    fn write(&mut self, frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> Result<()> {
        JsonLinesWriter::write(self, frame.readings)
    }
}
