//! What the whole-process benches share: the rigs and cameras of their
//! simulated arenas.

use std::path::{Path, PathBuf};

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A rig of `n` copies of the demo's robot, tags 0 to n - 1.
pub fn rig(dir: &Path, n: usize) -> PathBuf {
    let codebook = root("fixtures/codebooks/2x10-2.json");
    let wheel = |name: &str, y: f64| {
        format!(
            r#"{{ "name": "{name}", "center": [0.0, {y}, -0.03], "axle": [0.0, 1.0, 0.0], "up": [0.0, 0.0, 1.0], "radius": 0.055, "width": 0.012, "codebook": {:?} }}"#,
            codebook.to_str().unwrap()
        )
    };
    let robots: Vec<String> = (0..n)
        .map(|k| {
            format!(
                r#"{{ "name": "r{k}", "tag_id": {k}, "tag_size": 0.05, "wheels": [{}, {}] }}"#,
                wheel("left", 0.06),
                wheel("right", -0.06)
            )
        })
        .collect();
    let path = dir.join(format!("rig-{n}.json"));
    std::fs::write(&path, format!(r#"{{ "format": "codewheel-rig/2", "tag_family": "tag36h11", "robots": [{}] }}"#, robots.join(", ")))
        .unwrap();
    path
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
