//! The attachment rmw_zenoh sends with every message and requires on every
//! message it takes (ros2/rmw_zenoh, `attachment_helpers.cpp`; Humble
//! 0.1.2, Jazzy 0.2.4 and Rolling 0.6 on): the publisher's sequence number
//! (from 1) and the source time in nanoseconds since the Unix epoch, each an
//! `int64` little endian, then the publisher's gid as Zenoh's serializer
//! writes a 16-byte array (its length, 16, as one byte, then the bytes):
//! 33 bytes.

use crate::error::{Error, Result};

/// The attachment's length.
pub const LEN: usize = 33;

/// One message's attachment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's count of its messages, from 1.
    pub sequence_number: i64,
    /// When it was published, nanoseconds since the Unix epoch.
    pub source_timestamp_ns: i64,
    /// The publisher's gid.
    pub gid: [u8; 16],
}

impl Attachment {
    /// The 33 bytes.
    pub fn encode(&self) -> [u8; LEN] {
        let mut out = [0u8; LEN];
        out[..8].copy_from_slice(&self.sequence_number.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_timestamp_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    /// Reads one.
    ///
    /// # Errors
    /// When `bytes` are not 33 bytes with a gid of 16.
    pub fn decode(bytes: &[u8]) -> Result<Self> {
        if bytes.len() != LEN || bytes[16] != 16 {
            return Err(Error::InvalidParameter(format!(
                "an rmw_zenoh attachment is {LEN} bytes with a 16-byte gid; this one is {} bytes",
                bytes.len()
            )));
        }
        let i64_at = |i: usize| i64::from_le_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&bytes[17..]);
        Ok(Attachment { sequence_number: i64_at(0), source_timestamp_ns: i64_at(8), gid })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_is_rmw_zenohs_and_round_trips() {
        let a = Attachment { sequence_number: 1, source_timestamp_ns: 1_700_000_000_000_000_000, gid: [0xac; 16] };
        let b = a.encode();
        assert_eq!(&b[..8], &[1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&b[8..16], &[0x00, 0x00, 0x2a, 0x36, 0xfe, 0x9c, 0x97, 0x17]);
        assert_eq!(b[16], 0x10);
        assert_eq!(Attachment::decode(&b).unwrap(), a);
        assert!(Attachment::decode(&b[..32]).is_err());
    }
}
