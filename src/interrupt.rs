//! SIGINT and SIGTERM as a request to stop: [`install`] turns the first
//! signal into a flag that the reading loop ([`crate::read::run`]) and the
//! simulator's frame loop check after every frame, so they stop after the
//! current frame and finish every output (the MCAP summary and footer, the
//! video's index, the last JSON line). A second signal while the first is
//! being handled ends the process at once (exit status 1), for a run stuck
//! on a device that sends no frame.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// The signal received (0: none), shared with the handlers.
static STOP: OnceLock<Arc<AtomicUsize>> = OnceLock::new();

/// Installs the handlers (once; later calls do nothing).
///
/// # Errors
/// When the operating system refuses a handler.
pub fn install() -> std::io::Result<()> {
    if STOP.get().is_some() {
        return Ok(());
    }
    let which = Arc::new(AtomicUsize::new(0));
    let seen = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // Registered before the flag, so it sees the flag as the signal
        // before this one left it: only a second signal ends the process.
        signal_hook::flag::register_conditional_shutdown(sig, 1, seen.clone())?;
        signal_hook::flag::register(sig, seen.clone())?;
        signal_hook::flag::register_usize(sig, which.clone(), sig as usize)?;
    }
    let _ = STOP.set(which);
    Ok(())
}

/// The signal that asked to stop (`SIGINT` = 2, `SIGTERM` = 15), if one did.
pub fn requested() -> Option<i32> {
    STOP.get().map(|f| f.load(Ordering::SeqCst)).filter(|&s| s != 0).map(|s| s as i32)
}

/// The conventional name of a signal number.
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        _ => "a signal",
    }
}
