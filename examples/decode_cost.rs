//! The decoder's cost per frame: `cargo run --release --example
//! decode_cost -- VIDEO` opens VIDEO with `codewheel::av`, decodes
//! every frame to grey, and prints the time to the first frame (FFmpeg's
//! libraries loaded, the file opened, one frame decoded) and the mean time
//! a frame after it (docs/performance.md, "Grey frames" and "Start-up").

use codewheel::av::{Decoded, Decoder, OpenOptions};
use std::time::Instant;

fn main() {
    let Some(video) = std::env::args().nth(1) else {
        eprintln!("usage: decode_cost VIDEO");
        std::process::exit(2);
    };
    let started = Instant::now();
    let mut decoder = match Decoder::open(&video, &OpenOptions::default()) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("{video}: {e}");
            std::process::exit(1);
        }
    };
    let opened = started.elapsed();
    let mut first = None;
    let mut frames = 0u64;
    let after_first = loop {
        match decoder.next_frame() {
            Some(Decoded::Frame { .. }) => {
                frames += 1;
                if first.is_none() {
                    first = Some(started.elapsed());
                }
            }
            Some(Decoded::Bad { reason, .. }) => eprintln!("{video}: {reason}"),
            Some(Decoded::Lost(reason)) => {
                eprintln!("{video}: {reason}");
                break started.elapsed();
            }
            None => break started.elapsed(),
        }
    };
    let first = first.unwrap_or(after_first);
    let per_frame = (after_first - first).as_secs_f64() / (frames.max(2) - 1) as f64;
    println!(
        "{frames} frames; opened in {:.1} ms, first frame at {:.1} ms, then {:.3} ms a frame",
        opened.as_secs_f64() * 1e3,
        first.as_secs_f64() * 1e3,
        per_frame * 1e3
    );
}
