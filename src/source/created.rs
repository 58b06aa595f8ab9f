//! A video file's creation time from its container, read without FFmpeg
//! (OpenCV 4.6 does not expose a container's metadata): the `mvhd` box of
//! MP4 / QuickTime files (`creation_time`, seconds since 1904) and the
//! `DateUTC` element of Matroska / WebM files (ns since 2001). Only the
//! boxes and elements on the way are read, by seeking, never the media.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Seconds from 1904-01-01 (QuickTime's epoch) to 1970-01-01.
const MP4_EPOCH_OFFSET_S: u64 = 2_082_844_800;
/// Seconds from 1970-01-01 to 2001-01-01 (Matroska's epoch).
const MATROSKA_EPOCH_S: i64 = 978_307_200;
/// Boxes or elements looked at before giving up (a damaged file).
const MAX_RECORDS: usize = 4096;

/// The creation time of the video at `path`, ns since the Unix epoch, when
/// its container holds one (a zero time, as many muxers write when they
/// know none, counts as none).
pub fn creation_time_ns(path: &Path) -> Option<u64> {
    let mut f = File::open(path).ok()?;
    let mut magic = [0u8; 4];
    f.read_exact(&mut magic).ok()?;
    f.seek(SeekFrom::Start(0)).ok()?;
    if magic == [0x1A, 0x45, 0xDF, 0xA3] {
        matroska_date(&mut f)
    } else {
        mp4_creation(&mut f)
    }
}

fn read_u32(f: &mut File) -> Option<u32> {
    let mut b = [0u8; 4];
    f.read_exact(&mut b).ok()?;
    Some(u32::from_be_bytes(b))
}

fn read_u64(f: &mut File) -> Option<u64> {
    let mut b = [0u8; 8];
    f.read_exact(&mut b).ok()?;
    Some(u64::from_be_bytes(b))
}

/// Walks the boxes in `[start, end)` to the first of type `kind`; returns
/// the offset of its payload and its end.
fn find_box(f: &mut File, start: u64, end: u64, kind: &[u8; 4]) -> Option<(u64, u64)> {
    let mut at = start;
    for _ in 0..MAX_RECORDS {
        if at + 8 > end {
            return None;
        }
        f.seek(SeekFrom::Start(at)).ok()?;
        let size = u64::from(read_u32(f)?);
        let mut t = [0u8; 4];
        f.read_exact(&mut t).ok()?;
        let (header, size) = match size {
            1 => (16, read_u64(f)?),
            0 => (8, end - at),
            s => (8, s),
        };
        if size < header || at.checked_add(size)? > end {
            return None;
        }
        if &t == kind {
            return Some((at + header, at + size));
        }
        at += size;
    }
    None
}

fn mp4_creation(f: &mut File) -> Option<u64> {
    let len = f.metadata().ok()?.len();
    let (moov, moov_end) = find_box(f, 0, len, b"moov")?;
    let (mvhd, _) = find_box(f, moov, moov_end, b"mvhd")?;
    f.seek(SeekFrom::Start(mvhd)).ok()?;
    let version = read_u32(f)? >> 24;
    let created = if version == 1 { read_u64(f)? } else { u64::from(read_u32(f)?) };
    (created > MP4_EPOCH_OFFSET_S).then(|| (created - MP4_EPOCH_OFFSET_S).saturating_mul(1_000_000_000))
}

/// An EBML variable-length integer: (value, length); `keep_marker` keeps the
/// length bit (element ids are written with it).
fn vint(f: &mut File, keep_marker: bool) -> Option<(u64, usize)> {
    let mut first = [0u8; 1];
    f.read_exact(&mut first).ok()?;
    let n = first[0].leading_zeros() as usize + 1;
    if n > 8 {
        return None;
    }
    // The length bit cleared (an 8-byte integer's first byte holds no value bits).
    let mut v = u64::from(if keep_marker { first[0] } else { first[0] & (0xFFu16 >> n) as u8 });
    let mut rest = [0u8; 7];
    f.read_exact(&mut rest[..n - 1]).ok()?;
    for b in &rest[..n - 1] {
        v = (v << 8) | u64::from(*b);
    }
    Some((v, n))
}

/// Walks the EBML elements in `[start, end)` to the first with id `want`;
/// returns the offset of its data and its size (`None` when unknown-sized).
fn find_element(f: &mut File, start: u64, end: u64, want: u64) -> Option<(u64, Option<u64>)> {
    const CLUSTER: u64 = 0x1F43_B675;
    let mut at = start;
    for _ in 0..MAX_RECORDS {
        if at >= end {
            return None;
        }
        f.seek(SeekFrom::Start(at)).ok()?;
        let (id, id_len) = vint(f, true)?;
        let (size, size_len) = vint(f, false)?;
        let unknown = size == (1u64 << (7 * size_len)) - 1;
        let data = at + (id_len + size_len) as u64;
        if id == want {
            return Some((data, (!unknown).then_some(size)));
        }
        // The media start here; the header elements come before them.
        if id == CLUSTER || unknown {
            return None;
        }
        at = data.checked_add(size)?;
    }
    None
}

fn matroska_date(f: &mut File) -> Option<u64> {
    const EBML: u64 = 0x1A45_DFA3;
    const SEGMENT: u64 = 0x1853_8067;
    const INFO: u64 = 0x1549_A966;
    const DATE_UTC: u64 = 0x4461;
    let len = f.metadata().ok()?.len();
    let (ebml, ebml_size) = find_element(f, 0, len, EBML)?;
    let (segment, segment_size) = find_element(f, ebml + ebml_size?, len, SEGMENT)?;
    let segment_end = segment_size.map_or(len, |s| (segment + s).min(len));
    let (info, info_size) = find_element(f, segment, segment_end, INFO)?;
    let (date, date_size) = find_element(f, info, info + info_size?, DATE_UTC)?;
    if date_size != Some(8) {
        return None;
    }
    f.seek(SeekFrom::Start(date)).ok()?;
    let ns_since_2001 = read_u64(f)? as i64;
    let ns = i128::from(MATROSKA_EPOCH_S) * 1_000_000_000 + i128::from(ns_since_2001);
    (ns_since_2001 != 0 && ns > 0).then_some(ns as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAY_2024_S: u64 = 1_714_564_800;

    #[test]
    fn an_mp4s_movie_header_gives_its_creation_time() {
        let dir = tempfile::tempdir().unwrap();
        let mut mvhd = vec![0u8; 4]; // version 0, flags
        mvhd.extend_from_slice(&((MAY_2024_S + MP4_EPOCH_OFFSET_S) as u32).to_be_bytes());
        mvhd.extend_from_slice(&[0u8; 12]);
        let boxed = |kind: &[u8; 4], body: &[u8]| [&(body.len() as u32 + 8).to_be_bytes()[..], kind, body].concat();
        let file = [boxed(b"ftyp", b"isom\0\0\0\0"), boxed(b"mdat", &[7u8; 100]), boxed(b"moov", &boxed(b"mvhd", &mvhd))].concat();
        let p = dir.path().join("a.mp4");
        std::fs::write(&p, &file).unwrap();
        assert_eq!(creation_time_ns(&p), Some(MAY_2024_S * 1_000_000_000));
        // A zero creation time (what muxers write when they know none) is none.
        let zero = [boxed(b"ftyp", b"isom\0\0\0\0"), boxed(b"moov", &boxed(b"mvhd", &[0u8; 20]))].concat();
        std::fs::write(&p, zero).unwrap();
        assert_eq!(creation_time_ns(&p), None);
        // A truncated box says nothing rather than reading past the file.
        std::fs::write(&p, &file[..file.len() - 10]).unwrap();
        assert_eq!(creation_time_ns(&p), None);
    }

    #[test]
    fn a_matroska_files_date_utc_gives_its_creation_time() {
        let dir = tempfile::tempdir().unwrap();
        let ns_2001 = (MAY_2024_S as i64 - MATROSKA_EPOCH_S) * 1_000_000_000;
        let mut file = vec![0x1A, 0x45, 0xDF, 0xA3, 0x80]; // EBML header, empty
        file.extend_from_slice(&[0x18, 0x53, 0x80, 0x67, 0x01, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]); // Segment, unknown size
        file.extend_from_slice(&[0xEC, 0x01, 0, 0, 0, 0, 0, 0, 2, 0, 0]); // Void with an 8-byte size
        file.extend_from_slice(&[0x15, 0x49, 0xA9, 0x66, 0x8B, 0x44, 0x61, 0x88]); // Info > DateUTC
        file.extend_from_slice(&ns_2001.to_be_bytes());
        let p = dir.path().join("a.mkv");
        std::fs::write(&p, &file).unwrap();
        assert_eq!(creation_time_ns(&p), Some(MAY_2024_S * 1_000_000_000));
        std::fs::write(&p, &file[..file.len() - 3]).unwrap();
        assert_eq!(creation_time_ns(&p), None);
    }
}
