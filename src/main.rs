//! The `codewheel` binary: parses the command line and hands it to [`cli`].

mod cli;

use clap::Parser;
use std::process::ExitCode;

/// OpenCV's priority of its GStreamer video back end; 0 turns it off.
const GSTREAMER_PRIORITY: &str = "OPENCV_VIDEOIO_PRIORITY_GSTREAMER";

fn main() -> ExitCode {
    // A file-size limit (ulimit -f) makes a write fail with EFBIG, reported
    // with the file's name, instead of killing the process with SIGXFSZ.
    // SAFETY: setting a signal to be ignored, before any thread starts.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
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
            if let Some(cli::Interrupted(sig)) = e.downcast_ref() {
                eprintln!("{e}");
                return ExitCode::from((128 + sig).clamp(0, 255) as u8);
            }
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
