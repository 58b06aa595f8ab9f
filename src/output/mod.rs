//! The sinks: where readings ([`crate::readings`]) go, one frame at a time
//! (files, streams, sockets, ROS 2, Foxglove), and the JSON Lines reader
//! that reads them back.

pub mod annotate;
pub mod csv;
pub mod foxglove;
pub mod jsonl;
pub mod lock;
pub mod mcap;
pub mod memory;
pub mod ros2;
pub mod topics;
pub mod udp;
pub mod unwrap;
pub mod video;

pub use jsonl::{read_json_lines, read_json_lines_cut, JsonLines, JsonLinesWriter};

use crate::camera::Camera;
use crate::error::Result;
use crate::readings::{FrameReadings, WheelWindow};
use crate::rig::Rig;

/// What every sink is given for one frame.
pub struct SinkFrame<'a> {
    /// The frame's readings line.
    pub readings: &'a FrameReadings,
    /// The frame's image, when it could be read.
    pub image: Option<&'a image::GrayImage>,
    /// The camera that took it.
    pub camera: &'a Camera,
    /// The rig it was read for.
    pub rig: &'a Rig,
    /// The windows its wheels were read through.
    pub windows: &'a [WheelWindow],
    /// The annotated frame (BGR), drawn once when a sink asks for it
    /// ([`Sink::wants_annotation`]) and the frame was read.
    pub annotated: Option<&'a opencv::core::Mat>,
}

/// Where readings go: a file, a stream, a socket. The reading loop
/// ([`crate::read::run`]) hands every sink every frame, in order.
pub trait Sink {
    /// Whether this sink needs [`SinkFrame::annotated`] (the frame is then
    /// drawn once for all).
    fn wants_annotation(&self) -> bool {
        false
    }

    /// Whether this sink reads [`SinkFrame::windows`] (to draw the frame
    /// itself); without any that does, the reading loop does not keep them
    /// for frames it holds back.
    fn wants_windows(&self) -> bool {
        self.wants_annotation()
    }

    /// Takes one frame; `warn` reports what is worth saying but no reason
    /// to stop (a lost datagram).
    ///
    /// # Errors
    /// When the output fails; the reading loop then stops.
    fn write(&mut self, frame: &SinkFrame<'_>, warn: &mut dyn FnMut(&str)) -> Result<()>;

    /// Ends the output (closes a video, writes an index); returns what to
    /// tell the user, if anything.
    ///
    /// # Errors
    /// When the output cannot be completed.
    fn finish(&mut self) -> Result<Option<String>> {
        Ok(None)
    }
}

/// A sink lent to the reading loop, kept by its owner for after the run
/// (to read back what it gathered, as [`memory::Collected`]'s frames).
impl<S: Sink + ?Sized> Sink for &mut S {
    fn wants_annotation(&self) -> bool {
        (**self).wants_annotation()
    }

    fn wants_windows(&self) -> bool {
        (**self).wants_windows()
    }

    fn write(&mut self, frame: &SinkFrame<'_>, warn: &mut dyn FnMut(&str)) -> Result<()> {
        (**self).write(frame, warn)
    }

    fn finish(&mut self) -> Result<Option<String>> {
        (**self).finish()
    }
}
