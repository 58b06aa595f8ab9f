//! The `codewheel` binary: parses the command line and hands it to [`cli`].

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // A file-size limit (ulimit -f) makes a write fail with EFBIG, reported
    // with the file's name, instead of killing the process with SIGXFSZ.
    // SAFETY: setting a signal to be ignored, before any thread starts.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    // FFmpeg's and GStreamer's libraries are loaded when a video, stream,
    // device or pipeline is first opened (or `--help` says what opens here).
    match cli::Cli::parse_args().run() {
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
