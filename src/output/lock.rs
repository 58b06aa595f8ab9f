//! Advisory locks on output files: a run holds an exclusive `flock` on each
//! file it writes (readings, CSV, MCAP, the annotated video or folder), so a
//! second run given the same output is refused before it truncates or
//! writes anything, instead of mixing its lines or chunks into the first
//! run's. The lock goes with the process (also when it is killed).

use crate::error::{Error, Result};
use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// Whether a file is a character device or a FIFO (`/dev/null`): no file
/// two runs or two outputs could mix, so it is not locked and may take
/// several outputs.
pub fn is_shared_sink(m: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::FileTypeExt;
    m.file_type().is_char_device() || m.file_type().is_fifo()
}

/// A held lock; dropping it releases the lock.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    _file: File,
}

impl OutputLock {
    /// Locks the file at `path`, creating it (empty) when it is not there
    /// and leaving its contents alone; a folder (an existing one, or with
    /// `folder` one made here) is locked as a folder.
    ///
    /// # Errors
    /// When another process holds the lock (the error names the file), or
    /// the file cannot be opened.
    pub fn acquire(path: &Path, folder: bool) -> Result<Self> {
        let file = if folder || path.is_dir() {
            std::fs::create_dir_all(path).map_err(|e| Error::io(path, e))?;
            File::open(path)
        } else {
            OpenOptions::new().write(true).create(true).truncate(false).open(path)
        }
        .map_err(|e| Error::io(path, e))?;
        if file.metadata().is_ok_and(|m| is_shared_sink(&m)) {
            return Ok(OutputLock { path: path.to_path_buf(), _file: file });
        }
        // SAFETY: flock on a descriptor this function owns; no memory is shared.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let e = std::io::Error::last_os_error();
            return Err(Error::io(
                path,
                if e.kind() == std::io::ErrorKind::WouldBlock {
                    std::io::Error::other("another process is writing this output (it holds the file's lock); refusing to write it too")
                } else {
                    e
                },
            ));
        }
        Ok(OutputLock { path: path.to_path_buf(), _file: file })
    }

    /// The locked file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_file_is_refused_and_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.jsonl");
        std::fs::write(&p, "kept\n").unwrap();
        let first = OutputLock::acquire(&p, false).unwrap();
        // A second open file description conflicts even within one process.
        let err = OutputLock::acquire(&p, false).unwrap_err().to_string();
        assert!(err.contains("out.jsonl") && err.contains("another process"), "{err}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "kept\n", "taking a lock must not truncate");
        drop(first);
        assert!(OutputLock::acquire(&p, false).is_ok());
    }

    #[test]
    fn dev_null_is_not_locked() {
        let null = Path::new("/dev/null");
        let _first = OutputLock::acquire(null, false).unwrap();
        assert!(OutputLock::acquire(null, false).is_ok());
    }

    #[test]
    fn folders_are_locked_too() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("frames");
        let _first = OutputLock::acquire(&p, true).unwrap();
        assert!(p.is_dir());
        assert!(OutputLock::acquire(&p, true).is_err());
    }
}
