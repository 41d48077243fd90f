//! MAVLink frames out of one UDP datagram.
//!
//! Hand-written (the scan below) because rust-mavlink's readers treat a UDP socket as a byte
//! stream: a frame may be assembled from the tail of one datagram and the head of the next (two
//! different senders), and a frame whose checksum fails is skipped without telling anyone. Here
//! each datagram is scanned on its own, the frame layout and checksum still come from
//! rust-mavlink's raw frame types, and every byte that is not part of a valid frame is counted.

use mavlink::{MAVLinkMessageRaw, MAVLinkV1MessageRaw, MAVLinkV2MessageRaw};

use super::base::Msg;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// STX + the shortest header: enough to know a frame's length and message id.
const MIN_V2_PREFIX: usize = 10;
const MIN_V1_PREFIX: usize = 6;

/// What one datagram held.
#[derive(Default)]
pub struct Scan {
    /// Frames whose checksum (with the dialect's CRC_EXTRA) verified, in order.
    pub frames: Vec<MAVLinkMessageRaw>,
    /// Frame starts whose checksum failed (corrupt frames, unknown message ids, or a stray start
    /// byte in junk).
    pub bad_checksum: u64,
    /// Frames cut off by the end of the datagram.
    pub truncated: u64,
    /// Bytes that were not part of any valid frame.
    pub skipped_bytes: u64,
}

impl std::fmt::Debug for Scan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scan")
            .field("frames", &self.frames.len())
            .field("bad_checksum", &self.bad_checksum)
            .field("truncated", &self.truncated)
            .field("skipped_bytes", &self.skipped_bytes)
            .finish()
    }
}

/// Splits `datagram` into its valid frames. Never panics, for any input.
pub fn scan_datagram(datagram: &[u8]) -> Scan {
    let mut scan = Scan::default();
    let mut used = 0usize;
    let mut i = 0usize;
    while i < datagram.len() {
        let rest = &datagram[i..];
        let found = match rest[0] {
            STX_V2 => frame_v2(rest),
            STX_V1 => frame_v1(rest),
            _ => {
                i += 1;
                continue;
            }
        };
        match found {
            Found::Frame(raw, len) => {
                scan.frames.push(*raw);
                used += len;
                i += len;
            }
            Found::BadChecksum => {
                scan.bad_checksum += 1;
                i += 1;
            }
            Found::Truncated => {
                scan.truncated += 1;
                i += 1;
            }
        }
    }
    scan.skipped_bytes = (datagram.len() - used) as u64;
    scan
}

enum Found {
    Frame(Box<MAVLinkMessageRaw>, usize),
    BadChecksum,
    Truncated,
}

fn frame_v2(rest: &[u8]) -> Found {
    if rest.len() < MIN_V2_PREFIX {
        return Found::Truncated;
    }
    let mut raw = MAVLinkV2MessageRaw::new();
    let buf = raw.as_mut_slice();
    let n = rest.len().min(buf.len());
    buf[..n].copy_from_slice(&rest[..n]);
    // The length follows from the length byte and the flags alone.
    let len = raw.raw_bytes().len();
    if len > n {
        return Found::Truncated;
    }
    if !raw.has_valid_crc::<Msg>() {
        return Found::BadChecksum;
    }
    // Clear what lies beyond the frame, so the stored frame is exactly the bytes received.
    raw.as_mut_slice()[len..].fill(0);
    Found::Frame(Box::new(MAVLinkMessageRaw::V2(raw)), len)
}

fn frame_v1(rest: &[u8]) -> Found {
    if rest.len() < MIN_V1_PREFIX {
        return Found::Truncated;
    }
    let mut raw = MAVLinkV1MessageRaw::new();
    let buf = raw.as_mut_slice();
    let n = rest.len().min(buf.len());
    buf[..n].copy_from_slice(&rest[..n]);
    let len = raw.raw_bytes().len();
    if len > n {
        return Found::Truncated;
    }
    if !raw.has_valid_crc::<Msg>() {
        return Found::BadChecksum;
    }
    raw.as_mut_slice()[len..].fill(0);
    Found::Frame(Box::new(MAVLinkMessageRaw::V1(raw)), len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mavmsg;
    use mavlink::{MavHeader, Message};
    use proptest::prelude::*;

    fn v2_frame(seq: u8) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        raw.serialize_message(header, &mavmsg::heartbeat_onboard());
        raw.raw_bytes().to_vec()
    }

    fn v1_frame() -> Vec<u8> {
        let mut raw = MAVLinkV1MessageRaw::new();
        raw.serialize_message(MavHeader::default(), &mavmsg::heartbeat_onboard());
        raw.raw_bytes().to_vec()
    }

    fn decodes(raw: &MAVLinkMessageRaw) -> bool {
        Msg::parse(raw.version(), raw.message_id(), raw.payload()).is_ok()
    }

    #[test]
    fn several_frames_in_one_datagram_all_come_out() {
        let mut d = v2_frame(1);
        d.extend(v1_frame());
        d.extend(v2_frame(2));
        let s = scan_datagram(&d);
        assert_eq!(s.frames.len(), 3);
        assert!(s.frames.iter().all(decodes));
        assert_eq!(s.frames[2].sequence(), 2);
        assert_eq!((s.bad_checksum, s.truncated, s.skipped_bytes), (0, 0, 0));
    }

    #[test]
    fn a_corrupt_frame_is_counted_and_the_next_one_still_found() {
        let mut bad = v2_frame(1);
        bad[12] ^= 0x40; // a payload byte
        let good = v2_frame(2);
        let d = [b"junk".as_slice(), &bad, &good].concat();
        let s = scan_datagram(&d);
        assert_eq!(s.frames.len(), 1);
        assert_eq!(s.frames[0].sequence(), 2);
        assert_eq!(s.bad_checksum, 1);
        assert_eq!(s.skipped_bytes as usize, 4 + bad.len());
    }

    #[test]
    fn a_frame_cut_by_the_datagram_end_is_truncated_not_joined_with_the_next() {
        let f = v2_frame(1);
        let s = scan_datagram(&f[..f.len() - 3]);
        assert!(s.frames.is_empty());
        assert!(s.truncated >= 1, "{s:?}");
        assert_eq!(s.skipped_bytes as usize, f.len() - 3);
    }

    proptest! {
        #[test]
        fn any_bytes_scan_without_panic_and_account_for_every_byte(
            junk in proptest::collection::vec(any::<u8>(), 0..600),
            at in 0usize..600,
        ) {
            // Random bytes without start markers, with one valid frame spliced in somewhere:
            // the frame comes out whole and every other byte is skipped.
            let junk: Vec<u8> = junk.into_iter().filter(|b| *b != STX_V1 && *b != STX_V2).collect();
            let at = at.min(junk.len());
            let frame = v2_frame(7);
            let d = [&junk[..at], &frame, &junk[at..]].concat();
            let s = scan_datagram(&d);
            prop_assert_eq!(s.frames.len(), 1);
            prop_assert_eq!(s.frames[0].sequence(), 7);
            prop_assert_eq!(s.skipped_bytes as usize, junk.len());
        }

        #[test]
        fn arbitrary_datagrams_never_panic(d in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let s = scan_datagram(&d);
            let used: usize = s.frames.iter().map(|f| match f {
                MAVLinkMessageRaw::V1(m) => m.raw_bytes().len(),
                MAVLinkMessageRaw::V2(m) => m.raw_bytes().len(),
            }).sum();
            prop_assert_eq!(used + s.skipped_bytes as usize, d.len());
        }
    }
}
