//! The `codewheel` binary: parses the command line and hands it to [`cli`].

mod cli;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // A file-size limit (ulimit -f) makes a write fail with EFBIG, reported
    // with the file's name, instead of killing the process with SIGXFSZ.
    // SAFETY: setting a signal to be ignored, before any thread starts.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    // Video files are opened with FFmpeg's C API (`source::av`), never with
    // GStreamer; OpenCV's GStreamer back end stays enabled for `gst:` inputs (OPENCV_VIDEOIO_PRIORITY_GSTREAMER=0 would
    // take it out of OpenCV's registry, an explicit CAP_GSTREAMER included).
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
