//! Output paths, checked before anything is written or truncated: no output
//! may be one of the inputs, and no two outputs of one command may be one
//! file. Files are compared by device and inode, so a hard link, a symlink,
//! `./` or `..` is caught alike; an output not written yet is compared by
//! its resolved folder and name.

use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

/// What a path names.
#[derive(Debug, PartialEq, Eq)]
enum Identity {
    /// An existing file or folder: its device and inode.
    Inode(u64, u64),
    /// A file not there yet: its folder resolved, and its name.
    Unwritten(PathBuf),
}

/// The identity of `p`, and whether it is a file that many outputs may
/// share without harm (a character device or a FIFO: `/dev/null`).
fn identity(p: &Path) -> Option<(Identity, bool)> {
    use std::os::unix::fs::MetadataExt;
    if let Ok(m) = std::fs::metadata(p) {
        return Some((Identity::Inode(m.dev(), m.ino()), codewheel::output::lock::is_shared_sink(&m)));
    }
    let parent = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    Some((Identity::Unwritten(parent.canonicalize().ok()?.join(p.file_name()?)), false))
}

/// Whether two paths name one existing file (the same device and inode).
pub(super) fn same_file(a: &Path, b: &Path) -> bool {
    matches!((identity(a), identity(b)), (Some((x @ Identity::Inode(..), _)), Some((y, _))) if x == y)
}

/// Refuses an output that is one of the inputs, and two outputs that are
/// one file (the second would be written over the first). Inputs that name
/// many files (a folder or a glob of images) are given as their files
/// ([`input_files`]).
pub(crate) fn refuse_overwrite(inputs: &[&Path], outputs: &[&Path]) -> Result<()> {
    let inputs: Vec<(&Path, Identity)> = inputs.iter().filter_map(|p| Some((*p, identity(p)?.0))).collect();
    let mut seen: Vec<(&Path, Identity)> = Vec::new();
    for out in outputs {
        let Some((o, shared)) = identity(out) else { continue };
        if let Some((i, _)) = inputs.iter().find(|(_, i)| *i == o) {
            bail!("{}: the output would overwrite the input {}", out.display(), i.display());
        }
        if shared {
            continue;
        }
        if let Some((first, _)) = seen.iter().find(|(_, s)| *s == o) {
            bail!(
                "{}: given as two outputs ({} and {} are one file): the second would be written over the first",
                out.display(),
                first.display(),
                out.display()
            );
        }
        seen.push((out, o));
    }
    Ok(())
}

/// The files an input argument reads: each image of a folder, a glob or
/// a printf pattern, else the path itself (a video, a device, a file that
/// does not resolve; a stream URL or a pipeline names no file here).
pub(crate) fn input_files(spec: &str) -> Vec<PathBuf> {
    use codewheel::source::Input;
    match Input::resolve(spec) {
        Ok(Input::Images(files)) => files,
        Ok(Input::Video(p) | Input::Device(p)) => vec![p],
        Ok(Input::Stream(_) | Input::Pipeline(_)) => Vec::new(),
        Err(_) => vec![PathBuf::from(spec)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hard_link_of_an_input_is_refused_as_an_output() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.json");
        std::fs::write(&input, "{}").unwrap();
        let hard = dir.path().join("in_hard.json");
        std::fs::hard_link(&input, &hard).unwrap();
        let err = refuse_overwrite(&[&input], &[&hard]).unwrap_err().to_string();
        assert!(err.contains("in_hard.json") && err.contains("overwrite the input"), "{err}");
        assert!(refuse_overwrite(&[&input], &[&dir.path().join("other.json")]).is_ok());
    }

    #[test]
    fn two_outputs_that_are_one_file_are_refused_written_or_not() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("f.json");
        let b = dir.path().join("sub/../f.json");
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let err = refuse_overwrite(&[], &[&a, &b]).unwrap_err().to_string();
        assert!(err.contains("two outputs"), "{err}");
        std::fs::write(&a, "x").unwrap();
        let hard = dir.path().join("g.json");
        std::fs::hard_link(&a, &hard).unwrap();
        assert!(refuse_overwrite(&[], &[&a, &hard]).is_err());
        assert!(refuse_overwrite(&[], &[&a, &dir.path().join("h.json")]).is_ok());
    }

    #[test]
    fn dev_null_may_take_several_outputs() {
        let null = Path::new("/dev/null");
        assert!(refuse_overwrite(&[], &[null, null]).is_ok());
    }

    #[test]
    fn a_glob_input_is_its_images() {
        let dir = tempfile::tempdir().unwrap();
        for n in ["v1.png", "v2.png", "notes.txt"] {
            std::fs::write(dir.path().join(n), "x").unwrap();
        }
        let files = input_files(&format!("{}/v*.png", dir.path().display()));
        assert_eq!(files.len(), 2);
        let inputs: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
        assert!(refuse_overwrite(&inputs, &[&dir.path().join("v1.png")]).is_err());
        let folder = input_files(&dir.path().display().to_string());
        assert_eq!(folder.len(), 2);
    }
}
