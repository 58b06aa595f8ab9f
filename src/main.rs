//! The `codewheel` binary: parses the command line and hands it to [`cli`].

mod cli;

use clap::Parser;
use std::process::ExitCode;

/// OpenCV's priority of its GStreamer video back end; 0 turns it off.
const GSTREAMER_PRIORITY: &str = "OPENCV_VIDEOIO_PRIORITY_GSTREAMER";

fn main() -> ExitCode {
    // FFmpeg reads the files and V4L2 the devices; OpenCV's GStreamer back
    // end, tried next when FFmpeg cannot open a file, only adds a screen of
    // warnings to the error. A user's own setting of the variable is kept.
    // Set before any OpenCV call, while the process has one thread.
    if std::env::var_os(GSTREAMER_PRIORITY).is_none() {
        std::env::set_var(GSTREAMER_PRIORITY, "0");
    }
    match cli::Cli::parse().run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
