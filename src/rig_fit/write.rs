//! Writing a fitted rig as a textual update of the rough rig's file: the
//! numbers of each wheel's `center`, `axle`, `up`, `radius` and
//! `zero_offset` (added after `radius` when the file has none), and a
//! codebook path where the output sits in another folder, are replaced in
//! place, so every other byte (field order, layout, YAML comments) is kept.
//! JSON and YAML (block or flow style; a vector as `[x, y, z]` or as a
//! block list of three numbers) are both handled by one small scanner that
//! skips strings and comments. The output is loaded back and checked to
//! hold exactly the values asked for.

use crate::error::{Error, Result};
use crate::rig::Rig;
use nalgebra::Vector3;
use std::path::Path;

/// New values for one wheel (rig order: robots, then their wheels).
#[derive(Clone, Debug, PartialEq)]
pub struct WheelUpdate {
    /// Centre (metres, tag frame).
    pub center: Vector3<f64>,
    /// Axle (unit).
    pub axle: Vector3<f64>,
    /// Up (unit, perpendicular to the axle).
    pub up: Vector3<f64>,
    /// Radius (metres).
    pub radius: f64,
    /// Zero offset (radians).
    pub zero_offset: f64,
}

/// A number as written: rounded to 1e-7 (a tenth of a micrometre, or of a microradian).
fn num(v: f64) -> String {
    let r = (v * 1e7).round() / 1e7;
    let r = if r == 0.0 { 0.0 } else { r };
    let s = format!("{r}");
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}

/// A key and where its value starts.
struct Key {
    name: String,
    /// Byte offset of the key's first character.
    start: usize,
    /// Byte offset just after the `:`.
    value: usize,
}

/// The keys of a JSON or YAML document in order, outside strings and comments.
fn keys(text: &str, yaml: bool) -> Vec<Key> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let after_colon = |mut j: usize| -> Option<usize> {
        while j < b.len() && (b[j] == b' ' || b[j] == b'\t') {
            j += 1;
        }
        (j < b.len() && b[j] == b':' && (!yaml || j + 1 >= b.len() || matches!(b[j + 1], b' ' | b'\t' | b'\n' | b'\r'))).then_some(j + 1)
    };
    while i < b.len() {
        match b[i] {
            b'"' | b'\'' => {
                let q = b[i];
                let start = i;
                i += 1;
                while i < b.len() && b[i] != q {
                    if b[i] == b'\\' && q == b'"' {
                        i += 1;
                    }
                    i += 1;
                }
                let end = i.min(b.len());
                i += 1;
                if let Some(v) = after_colon(i) {
                    out.push(Key { name: text[start + 1..end].to_string(), start, value: v });
                    i = v;
                }
            }
            b'#' if yaml && (i == 0 || matches!(b[i - 1], b' ' | b'\t' | b'\n')) => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            c if yaml
                && (c.is_ascii_alphabetic() || c == b'_')
                && (i == 0 || matches!(b[i - 1], b' ' | b'\t' | b'\n' | b'{' | b',' | b'-')) =>
            {
                let start = i;
                while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                    i += 1;
                }
                if let Some(v) = after_colon(i) {
                    out.push(Key { name: text[start..i].to_string(), start, value: v });
                    i = v;
                }
            }
            _ => i += 1,
        }
    }
    out
}

/// The byte ranges of a value starting at `at`: one range for a scalar,
/// three for a vector of three (flow `[..]` or a YAML block list).
fn value_spans(text: &str, at: usize) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut i = at;
    while i < b.len() && (b[i] == b' ' || b[i] == b'\t') {
        i += 1;
    }
    let scalar_end = |mut j: usize| {
        while j < b.len() && !matches!(b[j], b',' | b'}' | b']' | b'\n' | b'\r' | b'#' | b' ' | b'\t') {
            j += 1;
        }
        j
    };
    if i < b.len() && b[i] == b'[' {
        let mut spans = Vec::new();
        let mut j = i + 1;
        loop {
            while j < b.len() && matches!(b[j], b' ' | b'\t' | b'\n' | b'\r') {
                j += 1;
            }
            if j >= b.len() || b[j] == b']' {
                return spans;
            }
            let e = scalar_end(j);
            spans.push((j, e));
            j = e;
            while j < b.len() && matches!(b[j], b' ' | b'\t' | b'\n' | b'\r') {
                j += 1;
            }
            if j < b.len() && b[j] == b',' {
                j += 1;
            } else {
                return spans;
            }
        }
    }
    if i < b.len() && b[i] == b'"' {
        let mut j = i + 1;
        while j < b.len() && b[j] != b'"' {
            if b[j] == b'\\' {
                j += 1;
            }
            j += 1;
        }
        return vec![(i, (j + 1).min(b.len()))];
    }
    if i < b.len() && !matches!(b[i], b'\n' | b'\r' | b'#') {
        return vec![(i, scalar_end(i))];
    }
    // A YAML block list: the next lines that start with `- `.
    let mut spans = Vec::new();
    let mut j = i;
    while j < b.len() && b[j] != b'\n' {
        j += 1;
    }
    while j < b.len() {
        let mut k = j + 1;
        while k < b.len() && (b[k] == b' ' || b[k] == b'\t') {
            k += 1;
        }
        if k + 1 < b.len() && b[k] == b'-' && matches!(b[k + 1], b' ' | b'\t') {
            let mut s = k + 1;
            while s < b.len() && (b[s] == b' ' || b[s] == b'\t') {
                s += 1;
            }
            spans.push((s, scalar_end(s)));
            j = s;
            while j < b.len() && b[j] != b'\n' {
                j += 1;
            }
        } else {
            break;
        }
    }
    spans
}

/// Writes `input` with each wheel's values replaced by `updates` (rig
/// order) to `output`, with codebook paths made to resolve from the
/// output's folder, and checks that the output loads with those values.
///
/// # Errors
/// When the input cannot be read or its layout is not understood, the
/// output cannot be written, or it does not load back with the new values.
pub fn write_rig(input: &Path, output: &Path, updates: &[WheelUpdate]) -> Result<()> {
    let bad = |r: String| Error::rig(input, r);
    let text = crate::files::read_text(input, crate::files::MAX_INPUT_BYTES, "rig")?;
    let yaml = matches!(input.extension().and_then(|e| e.to_str()), Some("yaml" | "yml"));
    let out_yaml = matches!(output.extension().and_then(|e| e.to_str()), Some("yaml" | "yml"));
    if yaml != out_yaml {
        return Err(Error::rig(output, "the fitted rig is written in its input's format: give the output the input's extension"));
    }
    let keys = keys(&text, yaml);
    let of = |name: &str| keys.iter().filter(|k| k.name == name).collect::<Vec<_>>();
    let (centers, axles, ups, radii, books, zeros) = (of("center"), of("axle"), of("up"), of("radius"), of("codebook"), of("zero_offset"));
    let n = updates.len();
    if [centers.len(), axles.len(), ups.len(), radii.len(), books.len()].iter().any(|&c| c != n) {
        return Err(bad(format!("expected each of center, axle, up, radius and codebook once for each of the {n} wheels")));
    }
    // Each wheel's extent in the text, from its known keys, to place its zero_offset.
    let extent: Vec<(usize, usize)> = (0..n)
        .map(|w| {
            let s = [centers[w].start, axles[w].start, ups[w].start, radii[w].start, books[w].start];
            (*s.iter().min().unwrap_or(&0), *s.iter().max().unwrap_or(&0))
        })
        .collect();
    let mut zero_of: Vec<Option<&Key>> = vec![None; n];
    for z in &zeros {
        let dist = |&(a, b): &(usize, usize)| if z.start < a { a - z.start } else { z.start.saturating_sub(b) };
        if let Some(w) = (0..n).min_by_key(|&w| dist(&extent[w])) {
            zero_of[w] = Some(z);
        }
    }
    let from = input.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let to = output.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let same_folder = from.canonicalize().ok().zip(to.canonicalize().ok()).is_some_and(|(a, b)| a == b);
    // Edits as (start, end, replacement), applied from the back.
    let mut edits: Vec<(usize, usize, String)> = Vec::new();
    let vector = |key: &Key, v: &Vector3<f64>, what: &str, edits: &mut Vec<(usize, usize, String)>| -> Result<()> {
        let spans = value_spans(&text, key.value);
        if spans.len() != 3 {
            return Err(bad(format!("{what} is not a list of three numbers")));
        }
        for (s, c) in spans.iter().zip(v.iter()) {
            edits.push((s.0, s.1, num(*c)));
        }
        Ok(())
    };
    for (w, u) in updates.iter().enumerate() {
        vector(centers[w], &u.center, "center", &mut edits)?;
        vector(axles[w], &u.axle, "axle", &mut edits)?;
        vector(ups[w], &u.up, "up", &mut edits)?;
        let r = value_spans(&text, radii[w].value);
        let [(rs, re)] = r[..] else { return Err(bad("radius is not a number".into())) };
        edits.push((rs, re, num(u.radius)));
        match zero_of[w] {
            Some(z) => {
                let [(zs, ze)] = value_spans(&text, z.value)[..] else { return Err(bad("zero_offset is not a number".into())) };
                edits.push((zs, ze, num(u.zero_offset)));
            }
            None if u.zero_offset != 0.0 => {
                let b = text.as_bytes();
                let mut j = re;
                while j < b.len() && (b[j] == b' ' || b[j] == b'\t') {
                    j += 1;
                }
                let flow = !yaml || (j < b.len() && matches!(b[j], b',' | b'}'));
                if flow {
                    let key = if yaml { "zero_offset" } else { "\"zero_offset\"" };
                    edits.push((re, re, format!(", {key}: {}", num(u.zero_offset))));
                } else {
                    let line_start = text[..radii[w].start].rfind('\n').map_or(0, |p| p + 1);
                    let indent = " ".repeat(radii[w].start - line_start);
                    let eol = text[re..].find('\n').map_or(text.len(), |p| re + p);
                    edits.push((eol, eol, format!("\n{indent}zero_offset: {}", num(u.zero_offset))));
                }
            }
            None => {}
        }
        if !same_folder {
            let [(bs, be)] = value_spans(&text, books[w].value)[..] else { return Err(bad("codebook is not a path".into())) };
            let raw = &text[bs..be];
            let path: String = if raw.starts_with('"') {
                serde_json::from_str(raw).map_err(|e| bad(format!("codebook path: {e}")))?
            } else {
                raw.to_string()
            };
            let moved = crate::rig::relative_to(&from.join(&path), to).to_string_lossy().into_owned();
            edits.push((bs, be, serde_json::to_string(&moved).map_err(|e| bad(format!("codebook path: {e}")))?));
        }
    }
    edits.sort_by_key(|e| (e.0, e.1));
    if edits.windows(2).any(|p| p[0].1 > p[1].0) {
        return Err(bad("the values' places in the file overlap; is the layout unusual?".into()));
    }
    let mut out = text.clone();
    for (s, e, r) in edits.iter().rev() {
        out.replace_range(*s..*e, r);
    }
    std::fs::write(output, out).map_err(|e| Error::io(output, e))?;
    let back = Rig::load(output)?;
    let loaded: Vec<_> = back.robots.iter().flat_map(|r| r.wheels.iter()).collect();
    let close = |a: &Vector3<f64>, b: &Vector3<f64>| (a - b).norm() < 1e-6;
    for (w, u) in loaded.iter().zip(updates) {
        let zero = u.zero_offset.rem_euclid(std::f64::consts::TAU);
        let zero_ok = (w.zero_offset - zero).abs() < 1e-6 || (w.zero_offset - zero).abs() > std::f64::consts::TAU - 1e-6;
        if !(close(&w.center, &u.center) && close(&w.axle, &u.axle.normalize()) && (w.radius - u.radius).abs() < 1e-6 && zero_ok) {
            return Err(Error::rig(
                output,
                format!("wheel {:?} did not come out as fitted (the input's layout was not understood)", w.name),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn book() -> String {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/codebooks/2x10-2.json").display().to_string()
    }

    fn update(x: f64) -> WheelUpdate {
        WheelUpdate {
            center: Vector3::new(0.001 + x, 0.0612, -0.0298),
            axle: Vector3::new(0.0, 1.0, 0.0),
            up: Vector3::new(0.0, 0.0, 1.0),
            radius: 0.0551,
            zero_offset: 0.25,
        }
    }

    #[test]
    fn yaml_comments_and_order_are_kept_and_the_zero_offset_added() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("rough.yaml");
        let text = format!(
            "# measured with a ruler\nformat: codewheel-rig/2\ntag_family: tag36h11\nrobots:\n  - name: center   # a robot called center\n    tag_id: 0\n    tag_size: 0.05\n    wheels:\n      - name: left\n        radius: 0.055 # tread\n        center: [0.0, 0.06, -0.03]\n        axle:\n          - 0.0\n          - 1.0\n          - 0.0\n        up: [0.0, 0.0, 1.0]\n        width: 0.012\n        codebook: {}\n      - {{ name: right, center: [0.0, -0.06, -0.03], axle: [0.0, 1.0, 0.0], up: [0.0, 0.0, 1.0], radius: 0.055, width: 0.012, codebook: \"{}\" }}\n",
            book(),
            book()
        );
        std::fs::write(&input, &text).unwrap();
        let out = dir.path().join("fitted.yaml");
        write_rig(&input, &out, &[update(0.0), update(0.002)]).unwrap();
        let written = std::fs::read_to_string(&out).unwrap();
        assert!(written.contains("# measured with a ruler") && written.contains("# a robot called center") && written.contains("# tread"));
        assert!(written.find("radius").unwrap() < written.find("center: [").unwrap());
        let rig = Rig::load(&out).unwrap();
        let w = &rig.robots[0].wheels;
        assert!((w[0].center - update(0.0).center).norm() < 1e-9 && (w[1].center - update(0.002).center).norm() < 1e-9);
        assert!((w[0].zero_offset - 0.25).abs() < 1e-9 && (w[1].zero_offset - 0.25).abs() < 1e-9);
    }

    #[test]
    fn json_into_another_folder_keeps_the_codebook_resolving() {
        let dir = tempfile::tempdir().unwrap();
        let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/demo/rig.json");
        let out = dir.path().join("fitted.json");
        write_rig(&input, &out, &[update(0.0), update(0.001)]).unwrap();
        let rig = Rig::load(&out).unwrap();
        assert!((rig.robots[0].wheels[1].radius - 0.0551).abs() < 1e-9);
        let original = std::fs::read_to_string(&input).unwrap();
        let written = std::fs::read_to_string(&out).unwrap();
        // Same layout: the same number of lines, the keys in the same order.
        assert_eq!(original.lines().count(), written.lines().count());
        let order = |t: &str| keys(t, false).into_iter().map(|k| k.name).filter(|k| k != "zero_offset").collect::<Vec<_>>();
        assert_eq!(order(&original), order(&written));
    }
}
