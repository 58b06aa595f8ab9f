//! The library's error type. Every variant names what went wrong and, where a
//! file is involved, which file: the binary prints the chain and exits non-zero.

use std::path::PathBuf;

/// Errors of the codewheel library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is outside what the operation supports (an alphabet of 1,
    /// a window of 0, a graph too large to hold in memory, ...).
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),

    /// A sequence string is malformed (a foreign symbol, too short, ...).
    #[error("invalid sequence: {0}")]
    InvalidSequence(String),

    /// A codebook file or value breaks one of the rules of docs/design.md.
    #[error("invalid codebook {}: {reason}", path.display())]
    InvalidCodebook { path: PathBuf, reason: String },

    /// A camera calibration file is malformed or unusable.
    #[error("invalid calibration {}: {reason}", path.display())]
    InvalidCalibration { path: PathBuf, reason: String },

    /// A rig file is malformed or unusable.
    #[error("invalid rig {}: {reason}", path.display())]
    InvalidRig { path: PathBuf, reason: String },

    /// A world file (`codewheel-world/1`) that cannot be used.
    #[error("invalid world file {}: {reason}", path.display())]
    InvalidWorld { path: PathBuf, reason: String },

    /// A camera pose file (`codewheel-camera-pose/1`) that cannot be used.
    #[error("invalid camera pose {}: {reason}", path.display())]
    InvalidCameraPose { path: PathBuf, reason: String },

    /// The floor tags seen do not give the camera's pose.
    #[error("cannot locate the camera: {0}")]
    Locate(String),

    /// The recording does not determine a wheel's geometry (`codewheel rig fit`).
    #[error("cannot fit {wheel}: {reason}")]
    RigFit { wheel: String, reason: String },

    /// A search ended without finding a sequence with the requested properties.
    #[error("no sequence found: {0}")]
    NotFound(String),

    /// Reading or writing a file failed. The message holds the I/O error's
    /// text, so it is not also given as the error's source (a chain printed
    /// with `{:#}` would say it twice).
    #[error("{}: {error}", shown(path))]
    Io { path: PathBuf, error: std::io::Error },

    /// An input file is longer than the most read of its kind (an endless
    /// file such as `/dev/zero`, or the wrong file).
    #[error("{}: larger than {}, the most read of a {what} file", path.display(), size_text(*cap))]
    TooLarge { path: PathBuf, cap: u64, what: &'static str },

    /// A JSON document could not be parsed (the parser's text is in the
    /// message, not the source).
    #[error("{}: malformed JSON: {error}", path.display())]
    Json { path: PathBuf, error: serde_json::Error },

    /// An image could not be encoded or decoded (the codec's text is in
    /// the message, not the source).
    #[error("{}: {error}", path.display())]
    Image { path: PathBuf, error: image::ImageError },

    /// Writing an MCAP recording failed.
    #[error("{}: MCAP: {reason}", path.display())]
    Mcap { path: PathBuf, reason: String },

    /// The live Foxglove server could not start or publish.
    #[error("Foxglove server {addr}: {reason}")]
    Foxglove { addr: String, reason: String },

    /// ROS 2 over Zenoh: a session, an endpoint or a message.
    #[error("ROS 2 over Zenoh ({what}): {reason}")]
    Zenoh { what: String, reason: String },

    /// A tag detector could not be created or failed on a frame.
    #[error("tag detector: {0}")]
    Detector(String),

    /// A frame the pipeline cannot read for its size.
    #[error("frame of {width}x{height}: {reason}")]
    FrameSize { width: u32, height: u32, reason: String },

    /// A tag's pose could not be solved.
    #[error("tag pose: {0}")]
    Pose(String),

    /// A frame source (file, device, stream) failed.
    #[error("{}: {reason}", shown(std::path::Path::new(input)))]
    Source { input: String, reason: String },

    /// A line of a readings file is malformed.
    #[error("{}: line {line}: {reason}", path.display())]
    Readings { path: PathBuf, line: usize, reason: String },

    /// A name that is none of its kind's (a reader, a pose method, a
    /// detector): `choices` lists those there are.
    #[error("unknown {what} {given:?}: one of {choices}")]
    Unknown { what: &'static str, given: String, choices: String },

    /// The system ran out of what a stage needs (threads, memory): fewer
    /// threads, a smaller input or a higher limit may do.
    #[error("out of resources: {0}")]
    Resources(String),

    /// A fault of codewheel itself (a worker that panicked, a buffer of the
    /// wrong size), not of its input: a bug to report.
    #[error("internal error (a bug of codewheel): {0}")]
    Internal(String),

    /// An OpenCV call failed (its text is in the message, not the source).
    #[error("OpenCV: {0}")]
    OpenCv(opencv::Error),
}

/// A path as the errors write it: an empty one (`--rig ''`) said so.
fn shown(path: &std::path::Path) -> String {
    if path.as_os_str().is_empty() {
        "an empty path \"\"".into()
    } else {
        path.display().to_string()
    }
}

/// A byte count as the errors write it: whole MiB, or bytes below one.
fn size_text(bytes: u64) -> String {
    if bytes >= 1 << 20 && bytes.is_multiple_of(1 << 20) {
        format!("{} MiB", bytes >> 20)
    } else {
        format!("{bytes} bytes")
    }
}

impl From<opencv::Error> for Error {
    fn from(e: opencv::Error) -> Self {
        Error::OpenCv(e)
    }
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Error::Io { path: path.into(), error }
    }

    /// A calibration error with the path it concerns.
    pub fn calibration(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::InvalidCalibration { path: path.into(), reason: reason.into() }
    }

    /// A rig error with the path it concerns.
    pub fn rig(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::InvalidRig { path: path.into(), reason: reason.into() }
    }

    /// A codebook error with the path it concerns.
    pub fn codebook(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::InvalidCodebook { path: path.into(), reason: reason.into() }
    }
}
