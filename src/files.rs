//! Reading the text files a run is given (rigs, calibrations, codebooks,
//! sequence lists, scenes, readings) with a cap on their size, so that an
//! endless or wrong file (`/dev/zero`, a video given as a rig) is refused
//! with its name and the cap instead of read until memory runs out.

use crate::error::{Error, Result};
use std::io::Read;
use std::path::Path;

/// Most bytes read of a rig, calibration, codebook, sequence list or scene
/// file. The committed ones are a few KB; a codebook of four strips of
/// 65536 symbols is 256 KB, a scene of 100 000 robot-frames about 10 MB.
pub const MAX_INPUT_BYTES: u64 = 16 << 20;

/// Most bytes read of a readings or truth file (JSON Lines). A frame's line
/// is about 500 bytes a robot, so this holds some 4 hours of two robots at
/// 30 fps; the frames parsed from it take a few times as much memory.
pub const MAX_READINGS_BYTES: u64 = 256 << 20;

/// Reads the UTF-8 text of `path`, at most `cap` bytes; `what` names the
/// kind of file in the error ("rig", "readings", ...). A byte-order mark
/// at the start (which some Windows editors write) is dropped, so that the
/// parsers see the text as written.
///
/// # Errors
/// When the file cannot be opened or read, is longer than `cap` (the error
/// names the file and the cap), or is not UTF-8.
pub fn read_text(path: &Path, cap: u64, what: &'static str) -> Result<String> {
    let mut bytes = read_bytes(path, cap, what)?;
    if bytes.starts_with(UTF8_BOM) {
        bytes.drain(..UTF8_BOM.len());
    }
    String::from_utf8(bytes)
        .map_err(|_| Error::io(path, std::io::Error::new(std::io::ErrorKind::InvalidData, "stream did not contain valid UTF-8")))
}

/// The UTF-8 encoding of U+FEFF, the byte-order mark.
const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

/// Most bytes read of an image file: 256 MiB (a 16-bit 8K TIFF is about
/// 200 MB). An image symlinked to `/dev/zero` is refused at the cap.
pub const MAX_IMAGE_BYTES: u64 = 256 << 20;

/// Reads the bytes of `path`, at most `cap`; `what` names the kind of file
/// in the error.
///
/// # Errors
/// When the file cannot be opened or read, or is longer than `cap`.
pub fn read_bytes(path: &Path, cap: u64, what: &'static str) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    // A regular file too long is refused unread; a device or pipe is read up to the cap.
    if file.metadata().is_ok_and(|m| m.is_file() && m.len() > cap) {
        return Err(Error::TooLarge { path: path.to_path_buf(), cap, what });
    }
    let mut bytes = Vec::new();
    file.take(cap.saturating_add(1)).read_to_end(&mut bytes).map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > cap {
        return Err(Error::TooLarge { path: path.to_path_buf(), cap, what });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_linked_to_dev_zero_is_refused_at_the_cap() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("frame.png");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let e = crate::source::still::read_grey(&link).unwrap_err().to_string();
        assert!(e.contains("frame.png") && e.contains("image file"), "{e}");
        let e = read_bytes(&link, 1 << 10, "image").unwrap_err().to_string();
        assert!(e.contains("frame.png"), "{e}");
    }

    #[test]
    fn an_endless_file_stops_at_the_cap_with_its_name() {
        let e = read_text(Path::new("/dev/zero"), 1 << 20, "rig").unwrap_err().to_string();
        assert!(e.contains("/dev/zero") && e.contains("1 MiB") && e.contains("rig"), "{e}");
    }

    #[test]
    fn files_up_to_the_cap_are_read_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.json");
        std::fs::write(&path, "0123456789").unwrap();
        assert_eq!(read_text(&path, 10, "rig").unwrap(), "0123456789");
        assert!(matches!(read_text(&path, 9, "rig"), Err(Error::TooLarge { cap: 9, .. })));
        std::fs::write(&path, b"\xEF\xBB\xBF{}").unwrap();
        assert_eq!(read_text(&path, 10, "rig").unwrap(), "{}");
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert!(read_text(&path, 10, "rig").unwrap_err().to_string().contains("UTF-8"));
        assert!(read_text(&dir.path().join("none"), 10, "rig").unwrap_err().to_string().contains("none"));
    }
}
