//! Readings kept in memory: the sink of a caller that wants every frame's
//! readings back after the run (`read` scoring against a truth at the end,
//! a library user, a test). The smallest sink: a model for a new one.

use super::{Sink, SinkFrame};
use crate::error::Result;
use crate::readings::FrameReadings;

/// Every frame's readings line, in the order read.
#[derive(Clone, Debug, Default)]
pub struct Collected {
    /// The lines.
    pub frames: Vec<FrameReadings>,
}

impl Sink for Collected {
    fn write(&mut self, frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> Result<()> {
        self.frames.push(frame.readings.clone());
        Ok(())
    }
}
