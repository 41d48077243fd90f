//! The link's shared types: the dialect, identities, errors, counters and the [`VehicleLink`]
//! interface every link implements.

use std::future::Future;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};

use mavlink::MavHeader;
use serde::Serialize;

/// The dialect we speak: ardupilotmega is a superset of common, so it serves PX4 too.
pub type Msg = mavlink::dialects::ardupilotmega::MavMessage;

/// Who we are on the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Identity {
    pub system_id: u8,
    pub component_id: u8,
}

/// Link failures.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot open the MAVLink link {address}: {source}")]
    Open {
        address: String,
        source: std::io::Error,
    },
    #[error("MAVLink receive failed: {0}")]
    Read(String),
    #[error("MAVLink send failed: {0}")]
    Write(String),
    #[error("the link is closed")]
    Closed,
    #[error("signing key file {path}: {reason}")]
    Key { path: String, reason: String },
}

/// Counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct LinkStats {
    pub tx_frames: u64,
    /// Frames not sent because no peer was known yet (a listening link before the autopilot
    /// was heard).
    pub tx_no_peer: u64,
    /// Sends that failed (with several peers, one peer's failure leaves the others served).
    pub tx_errors: u64,
    /// Frames received with a valid checksum.
    pub rx_frames: u64,
    /// Frames rejected because signing is required and they were unsigned (or MAVLink 1).
    pub rx_rejected_unsigned: u64,
    /// Signed frames whose signature or timestamp did not verify.
    pub rx_rejected_bad_signature: u64,
    /// Frames with a valid checksum that did not decode as a message of the dialect.
    pub rx_undecodable: u64,
    /// Frame starts whose checksum failed (UDP only: rust-mavlink's TCP reader skips them
    /// silently).
    pub rx_bad_checksum: u64,
    /// Frames cut off by the end of their datagram (UDP).
    pub rx_truncated: u64,
    /// Received bytes that were not part of a valid frame (UDP).
    pub rx_skipped_bytes: u64,
    /// Datagrams dropped unread because they came from an address other than the pinned peer.
    pub rx_foreign_datagrams: u64,
}

impl std::fmt::Display for LinkStats {
    /// In words: what went through, then each kind of refusal that happened.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} frames sent, {} received",
            self.tx_frames, self.rx_frames
        )?;
        let refused: Vec<String> = [
            (self.rx_foreign_datagrams, "datagrams from other addresses"),
            (self.rx_rejected_unsigned, "unsigned frames"),
            (
                self.rx_rejected_bad_signature,
                "frames with a bad signature",
            ),
            (self.rx_bad_checksum, "bad checksums"),
            (self.rx_truncated, "truncated frames"),
            (self.rx_undecodable, "undecodable frames"),
            (self.rx_skipped_bytes, "stray bytes"),
        ]
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, what)| format!("{n} {what}"))
        .collect();
        if refused.is_empty() {
            f.write_str("; nothing refused")
        } else {
            write!(f, "; refused {}", refused.join(", "))
        }
    }
}

#[derive(Debug, Default)]
pub(super) struct Counters {
    pub(super) tx: AtomicU64,
    pub(super) tx_no_peer: AtomicU64,
    pub(super) tx_errors: AtomicU64,
    pub(super) rx: AtomicU64,
    pub(super) unsigned: AtomicU64,
    pub(super) bad_sig: AtomicU64,
    pub(super) undecodable: AtomicU64,
    pub(super) bad_checksum: AtomicU64,
    pub(super) truncated: AtomicU64,
    pub(super) skipped_bytes: AtomicU64,
    pub(super) foreign: AtomicU64,
}

pub(super) fn bump(c: &AtomicU64, by: u64) {
    c.fetch_add(by, Ordering::Relaxed);
}

impl Counters {
    pub(super) fn snapshot(&self) -> LinkStats {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        LinkStats {
            tx_frames: get(&self.tx),
            tx_no_peer: get(&self.tx_no_peer),
            tx_errors: get(&self.tx_errors),
            rx_frames: get(&self.rx),
            rx_rejected_unsigned: get(&self.unsigned),
            rx_rejected_bad_signature: get(&self.bad_sig),
            rx_undecodable: get(&self.undecodable),
            rx_bad_checksum: get(&self.bad_checksum),
            rx_truncated: get(&self.truncated),
            rx_skipped_bytes: get(&self.skipped_bytes),
            rx_foreign_datagrams: get(&self.foreign),
        }
    }
}

/// Where a received message came from, so that an answer can go back to its sender alone: the
/// sender's address on a UDP link that serves several; `None` where the link has one peer.
pub type Origin = Option<std::net::SocketAddr>;

/// A MAVLink message link. `send` stamps our identity and sequence number.
pub trait VehicleLink: Send + Sync + 'static {
    /// Sends to every peer of the link.
    fn send(&self, msg: &Msg) -> impl Future<Output = Result<(), LinkError>> + Send;
    fn recv(&self) -> impl Future<Output = Result<(MavHeader, Msg), LinkError>> + Send;
    /// Sends to the peer a message came from ([`VehicleLink::recv_from`]); a link with one
    /// peer sends to it.
    fn reply(&self, to: Origin, msg: &Msg) -> impl Future<Output = Result<(), LinkError>> + Send {
        let _ = to;
        self.send(msg)
    }
    /// [`VehicleLink::recv`] with where the message came from.
    fn recv_from(
        &self,
    ) -> impl Future<Output = Result<(Origin, MavHeader, Msg), LinkError>> + Send {
        async { self.recv().await.map(|(h, m)| (None, h, m)) }
    }
    fn identity(&self) -> Identity;
    fn stats(&self) -> LinkStats;
}

/// The header of our next frame: our identity and the next sequence number.
pub(super) fn next_header(id: Identity, seq: &AtomicU8) -> MavHeader {
    MavHeader {
        system_id: u32::from(id.system_id),
        component_id: id.component_id,
        sequence: seq.fetch_add(1, Ordering::Relaxed),
    }
}
