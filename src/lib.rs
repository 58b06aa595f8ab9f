//! codewheel reads the absolute angle of robot wheels from camera frames.
//!
//! Each wheel carries error-tolerant cyclic sequences printed around its
//! tread (Wolfe and Chirikjian, "Error-Tolerant Cyclic Sequences for
//! Vision-Based Absolute Encoders", "the paper"); an AprilTag on each robot
//! gives the pose from which each tread is found in the image, sampled and
//! decoded. This library holds every stage; the `codewheel` binary is a thin
//! command line over it. Conventions and file formats: `docs/design.md`.
//!
//! ```text
//! source ──frames──> pipeline ──FrameRead──> read::run ──SinkFrame──> output sinks
//!   image files,       fiducial   detect (+ tracker), pose       the loop     JSON Lines, CSV, annotated
//!   glob, pattern,     projection tread window in the image                   video or PNGs, MCAP, UDP,
//!   video (av),        sampling   samples along and across                    Foxglove, ROS 2 (ros2)
//!   V4L2, stream,      decode     correlation -> angle (+ temporal)
//!   gst: pipeline      (pipeline::wheel: one wheel's reader)        readings: the schema they all share
//!
//! sequence, codebook ──> artwork (treads, tags, boards)     sim ──> frames + truth ──> analysis, rig_fit
//! world (floor tags, camera poses) ──> read --camera-pose ──ROS 2──> fuse ──> one stream per arena
//! ```
//!
//! | the paper | modules |
//! |---|---|
//! | Section 2, (n,d)-sequences | [`sequence`] |
//! | Section 3, Algorithm 1 and the search | [`sequence::bfs`], [`sequence::exact`], [`sequence::search`](mod@sequence::search) |
//! | Table 1 | [`sequence::table`] |
//! | Section 4, parallel sequences and phasing (Eq. 1) | [`codebook`] |
//! | Section 5, sampling and correlation decoding | [`projection`], [`sampling`], [`decode`] |
//! | Section 6, the imaging simulation | [`sim`] |
//! | Fig. 7, accuracy against noise | [`analysis::evaluate`] |
//!
//! Past the paper: the tag and its pose ([`fiducial`]: the corners, the
//! whole tag aligned to the image in [`fiducial::photometric`], the floor
//! prior and the pose methods in [`fiducial::estimator`]), the reading
//! [`pipeline`] and its loop ([`read`]), the [`readings`] it makes, camera
//! [`calibration`], the outputs ([`output`]) and the printable [`artwork`].
//! docs/design.md's module map names every module and where a new detector,
//! sink, pose method or subcommand goes.

pub mod analysis;
pub mod artwork;
pub mod av;
pub mod calibration;
pub mod camera;
pub mod codebook;
pub mod decode;
pub mod error;
pub mod fiducial;
pub mod files;
pub mod fuse;
pub mod geometry;
pub mod interrupt;
pub mod number;
pub mod output;
pub mod pipeline;
pub mod projection;
pub mod read;
pub mod readings;
pub mod response;
pub mod rig;
pub mod rig_fit;
pub mod ros2;
pub mod sampling;
pub mod sequence;
pub mod sim;
pub mod source;
pub mod workers;
pub mod world;

pub use error::{Error, Result};
