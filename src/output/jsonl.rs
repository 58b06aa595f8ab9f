//! Readings as JSON Lines (docs/design.md, "Readings"): written one line a
//! frame, flushed as it goes, to a file or to stdout; and read back.

use super::{FrameReadings, Sink, SinkFrame};
use crate::error::{Error, Result};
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
        let line = serde_json::to_string(frame).map_err(|e| Error::Json { path: self.path.clone(), source: e })?;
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

impl Sink for JsonLinesWriter {
    fn write(&mut self, frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> Result<()> {
        JsonLinesWriter::write(self, frame.readings)
    }
}
