//! What the whole-process benches share: the rigs and cameras of their
//! simulated arenas.

use std::path::{Path, PathBuf};

// The tests' own helpers: the rig of many robots is theirs.
#[path = "../../tests/common/mod.rs"]
mod tests_common;

/// A rig of `n` copies of the demo's robot, tags 0 to n - 1.
pub fn rig(dir: &Path, n: usize) -> PathBuf {
    tests_common::many_robots_rig(dir, n)
}

/// Robots past which the matrix's camera has a wider lens ([`calib`]).
pub const WIDE_LENS_PAST: usize = 16;

/// The simulator's camera at `w x h`: `sim-640x480.yaml` scaled, the same
/// field of view across; for more than [`WIDE_LENS_PAST`] robots a wider
/// lens, its focal length scaled by the height instead (1181 px at
/// 1920x1080: 27-pixel tags from 2.2 m, as an arena camera sees them).
pub fn calib(dir: &Path, w: u32, h: u32, n: usize) -> PathBuf {
    let path = dir.join(format!("sim-{w}x{h}-{n}.yaml"));
    let f = if n > WIDE_LENS_PAST { 700.0 * f64::from(h) / 640.0 } else { 700.0 * f64::from(w) / 640.0 };
    codewheel::camera::Camera::centred(w, h, f, [-0.05, 0.01, 0.0, 0.0, 0.0]).save(&path).unwrap();
    path
}
