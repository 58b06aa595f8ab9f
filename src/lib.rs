//! codewheel reads the absolute angle of robot wheels from camera frames.
//!
//! Each wheel carries error-tolerant cyclic sequences printed around its
//! tread (Wolfe and Chirikjian, "Error-Tolerant Cyclic Sequences for
//! Vision-Based Absolute Encoders"). This library holds every stage; the
//! `codewheel` binary is a thin command line over it.
//!
//! - [`sequence`]: `(n, d)`-sequences and their search (the paper's Sections 2-3);
//! - [`codebook`]: parallel sequences, their phasing (Section 4) and the codebook file;
//! - [`artwork`]: printable tread strips (SVG, PDF, PNG).

pub mod analysis;
pub mod artwork;
pub mod calibration;
pub mod camera;
pub mod codebook;
pub mod decode;
pub mod error;
pub mod fiducial;
pub mod geometry;
pub mod output;
pub mod pipeline;
pub mod projection;
pub mod read;
pub mod rig;
pub mod sampling;
pub mod sequence;
pub mod sim;
pub mod source;

pub use error::{Error, Result};
