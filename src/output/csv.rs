//! Readings as CSV, a row per wheel and frame (the `csv` crate: names with
//! commas or quotes are quoted), flushed after every frame.

use super::{Sink, SinkFrame};
use crate::error::{Error, Result};
use crate::readings::FrameReadings;
use std::path::{Path, PathBuf};

/// The header row.
pub const HEADER: [&str; 9] = ["frame", "time_s", "robot", "tag_id", "wheel", "status", "angle_rad", "angle_deg", "confidence"];

/// The columns a live run adds after [`HEADER`]'s (the readings' live
/// fields, docs/design.md "Live sources"; empty where a line has none).
pub const LIVE_COLUMNS: [&str; 3] = ["capture_s", "dropped_before", "gap_before_s"];

/// Writes readings as CSV.
pub struct CsvWriter {
    path: PathBuf,
    out: csv::Writer<std::fs::File>,
    live: bool,
}

impl CsvWriter {
    /// Creates (truncates) `path` and writes the header.
    ///
    /// # Errors
    /// When the file cannot be created or written.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        CsvWriter::create_with(path, false)
    }

    /// As [`CsvWriter::create`], with the [`LIVE_COLUMNS`] after the others.
    ///
    /// # Errors
    /// When the file cannot be created or written.
    pub fn create_live(path: impl AsRef<Path>) -> Result<Self> {
        CsvWriter::create_with(path, true)
    }

    fn create_with(path: impl AsRef<Path>, live: bool) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
        let mut w = CsvWriter { out: csv::Writer::from_writer(file), path, live };
        let header: Vec<&str> = HEADER.iter().chain(LIVE_COLUMNS.iter().filter(|_| live)).copied().collect();
        w.out.write_record(&header).map_err(|e| w.error(e))?;
        Ok(w)
    }

    fn error(&self, e: csv::Error) -> Error {
        Error::io(&self.path, std::io::Error::other(e))
    }

    /// Appends one frame's rows.
    ///
    /// # Errors
    /// When writing fails.
    pub fn write(&mut self, f: &FrameReadings) -> Result<()> {
        let number = |v: Option<f64>| v.map(|x| format!("{x:.6}")).unwrap_or_default();
        for r in &f.robots {
            for w in &r.wheels {
                let status = serde_json::to_value(w.status).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
                let mut row = vec![
                    f.frame.to_string(),
                    format!("{:.6}", f.time_s),
                    r.name.clone(),
                    r.tag_id.to_string(),
                    w.name.clone(),
                    status,
                    number(w.angle_rad),
                    number(w.angle_deg),
                    format!("{:.4}", w.confidence),
                ];
                if self.live {
                    row.extend([number(f.capture_s), f.dropped_before.map(|d| d.to_string()).unwrap_or_default(), number(f.gap_before_s)]);
                }
                self.out.write_record(&row).map_err(|e| self.error(e))?;
            }
        }
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }
}

impl Sink for CsvWriter {
    fn write(&mut self, frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> Result<()> {
        CsvWriter::write(self, frame.readings)
    }
}
