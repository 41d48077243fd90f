//! The vehicle link: one [`VehicleLink`] interface over MAVLink messages, with the real
//! MAVLink 2 / UDP (or TCP) implementation [`MavLink`] and the in-process [`ChannelLink`] pair, so
//! the same control loop and the same simulated autopilot run over sockets or in memory.
//!
//! [`MavLink`] reads raw frames and checks MAVLink 2 signatures itself (with rust-mavlink's
//! [`SigningData`]) rather than letting the connection drop bad frames silently: every rejected
//! frame is counted in [`LinkStats`], as the safety requirements ask.

use std::future::Future;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};

use mavlink::{
    AsyncConnectable, AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader,
    MavlinkVersion, Message, SigningConfig, SigningData, UdpConfig, UdpMode,
};
use serde::Serialize;
use tokio::sync::{Mutex, mpsc};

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
    pub rx_frames: u64,
    /// Frames rejected because signing is required and they were unsigned (or MAVLink 1).
    pub rx_rejected_unsigned: u64,
    /// Signed frames whose signature or timestamp did not verify.
    pub rx_rejected_bad_signature: u64,
    /// Frames with a valid checksum that did not decode as a message of the dialect.
    pub rx_undecodable: u64,
}

#[derive(Debug, Default)]
struct Counters {
    tx: AtomicU64,
    rx: AtomicU64,
    unsigned: AtomicU64,
    bad_sig: AtomicU64,
    undecodable: AtomicU64,
}

impl Counters {
    fn snapshot(&self) -> LinkStats {
        LinkStats {
            tx_frames: self.tx.load(Ordering::Relaxed),
            rx_frames: self.rx.load(Ordering::Relaxed),
            rx_rejected_unsigned: self.unsigned.load(Ordering::Relaxed),
            rx_rejected_bad_signature: self.bad_sig.load(Ordering::Relaxed),
            rx_undecodable: self.undecodable.load(Ordering::Relaxed),
        }
    }
}

/// A MAVLink message link. `send` stamps our identity and sequence number.
pub trait VehicleLink: Send + Sync + 'static {
    fn send(&self, msg: &Msg) -> impl Future<Output = Result<(), LinkError>> + Send;
    fn recv(&self) -> impl Future<Output = Result<(MavHeader, Msg), LinkError>> + Send;
    fn identity(&self) -> Identity;
    fn stats(&self) -> LinkStats;
}

/// A MAVLink 2 signing key: 32 bytes, from a file holding 64 hex digits (pymavlink and
/// MAVProxy print keys that way) or the 32 raw bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey(pub [u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

impl SigningKey {
    pub fn load(path: &Path) -> Result<Self, LinkError> {
        let err = |reason: String| LinkError::Key {
            path: path.display().to_string(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        if bytes.len() == 32 {
            let mut k = [0u8; 32];
            k.copy_from_slice(&bytes);
            return Ok(SigningKey(k));
        }
        let text = String::from_utf8_lossy(&bytes);
        let hex = text.trim();
        if hex.len() != 64 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(err(format!(
                "expected 64 hex digits or 32 raw bytes, found {} bytes",
                bytes.len()
            )));
        }
        let mut k = [0u8; 32];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|e| err(e.to_string()))?;
        }
        Ok(SigningKey(k))
    }

    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Signing on a link: outgoing frames are signed with `link_id`; incoming frames must be signed
/// with the same key unless `allow_unsigned`.
#[derive(Debug, Clone)]
pub struct Signing {
    pub key: SigningKey,
    pub link_id: u8,
    pub allow_unsigned: bool,
}

/// The real link: rust-mavlink's async connection (MAVLink 2 out; MAVLink 1 in is accepted only
/// without signing).
pub struct MavLink {
    conn: mavlink::AsyncConnection<Msg>,
    id: Identity,
    seq: AtomicU8,
    signing: Option<SigningData>,
    allow_unsigned: bool,
    counters: Counters,
    capture: Option<std::sync::Mutex<std::io::BufWriter<std::fs::File>>>,
}

impl std::fmt::Debug for MavLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MavLink")
            .field("id", &self.id)
            .field("signed", &self.signing.is_some())
            .finish_non_exhaustive()
    }
}

impl MavLink {
    /// Opens `address` (`udpin:HOST:PORT` waits for the peer's first datagram before it can
    /// send; `udpout:HOST:PORT` sends to the peer; `tcpout:`/`tcpin:` work too).
    pub async fn connect(
        address: &str,
        id: Identity,
        signing: Option<Signing>,
    ) -> Result<Self, LinkError> {
        let conn = mavlink::connect_async::<Msg>(address)
            .await
            .map_err(|source| LinkError::Open {
                address: address.to_owned(),
                source,
            })?;
        Ok(Self::wrap(conn, id, signing))
    }

    /// A UDP link over a socket the caller bound (tests bind `127.0.0.1:0` and read the port).
    /// `listen`: wait for the peer (`udpin`); else the socket must be connected (`udpout`).
    pub async fn from_socket(
        socket: std::net::UdpSocket,
        listen: bool,
        id: Identity,
        signing: Option<Signing>,
    ) -> Result<Self, LinkError> {
        let address = socket
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        let open = |source| LinkError::Open {
            address: address.clone(),
            source,
        };
        let mode = if listen {
            UdpMode::Udpin
        } else {
            UdpMode::Udpout
        };
        let conn = UdpConfig::from_socket(socket, mode)
            .map_err(open)?
            .connect_async::<Msg>()
            .await
            .map_err(open)?;
        Ok(Self::wrap(conn, id, signing))
    }

    fn wrap(
        mut conn: mavlink::AsyncConnection<Msg>,
        id: Identity,
        signing: Option<Signing>,
    ) -> Self {
        conn.set_protocol_version(MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
        MavLink {
            conn,
            id,
            seq: AtomicU8::new(0),
            allow_unsigned: signing.as_ref().is_none_or(|s| s.allow_unsigned),
            signing: signing.map(|s| {
                SigningData::from_config(SigningConfig::new(
                    s.key.0,
                    s.link_id,
                    true,
                    s.allow_unsigned,
                ))
            }),
            counters: Counters::default(),
            capture: None,
        }
    }

    /// Also writes every frame sent and received to `path` as a telemetry log (`.tlog`: for each
    /// frame a big-endian u64 of microseconds since the Unix epoch, then the frame's bytes), the
    /// format MAVProxy and QGroundControl write and pymavlink reads.
    pub fn with_capture(mut self, path: &Path) -> Result<Self, LinkError> {
        let f = std::fs::File::create(path).map_err(|source| LinkError::Open {
            address: format!("capture file {}", path.display()),
            source,
        })?;
        self.capture = Some(std::sync::Mutex::new(std::io::BufWriter::new(f)));
        Ok(self)
    }

    fn capture(&self, frame: &[u8]) {
        use std::io::Write as _;
        let Some(c) = &self.capture else { return };
        let us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        let mut w = c.lock().unwrap_or_else(|e| e.into_inner());
        let ok = w
            .write_all(&us.to_be_bytes())
            .and_then(|()| w.write_all(frame));
        if let Err(e) = ok.and_then(|()| w.flush()) {
            tracing::warn!("capture: {e}");
        }
    }

    pub fn is_signed(&self) -> bool {
        self.signing.is_some()
    }

    /// Whether a received frame passes the signing policy (counting the rejections).
    fn accept(&self, raw: &MAVLinkMessageRaw) -> bool {
        let Some(signing) = &self.signing else {
            return true;
        };
        match raw {
            MAVLinkMessageRaw::V1(_) => {
                if self.allow_unsigned {
                    return true;
                }
                self.counters.unsigned.fetch_add(1, Ordering::Relaxed);
                false
            }
            MAVLinkMessageRaw::V2(v2) => {
                let signed = v2.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0;
                if signing.verify_signature(v2) {
                    return true;
                }
                let c = if signed {
                    &self.counters.bad_sig
                } else {
                    &self.counters.unsigned
                };
                c.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }
}

/// The header of our next frame: our identity and the next sequence number.
fn next_header(id: Identity, seq: &AtomicU8) -> MavHeader {
    MavHeader {
        system_id: u32::from(id.system_id),
        component_id: id.component_id,
        sequence: seq.fetch_add(1, Ordering::Relaxed),
    }
}

impl VehicleLink for MavLink {
    async fn send(&self, msg: &Msg) -> Result<(), LinkError> {
        let header = next_header(self.id, &self.seq);
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signing {
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                s.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, msg),
        }
        self.capture(raw.raw_bytes());
        self.conn
            .send_raw(&MAVLinkMessageRaw::V2(raw))
            .await
            .map_err(|e| LinkError::Write(e.to_string()))?;
        self.counters.tx.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    async fn recv(&self) -> Result<(MavHeader, Msg), LinkError> {
        loop {
            let raw = self
                .conn
                .recv_raw()
                .await
                .map_err(|e| LinkError::Read(e.to_string()))?;
            self.counters.rx.fetch_add(1, Ordering::Relaxed);
            self.capture(match &raw {
                MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
                MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
            });
            if !self.accept(&raw) {
                continue;
            }
            match Msg::parse(raw.version(), raw.message_id(), raw.payload()) {
                Ok(msg) => {
                    let header = MavHeader {
                        system_id: raw.system_id(),
                        component_id: raw.component_id(),
                        sequence: raw.sequence(),
                    };
                    return Ok((header, msg));
                }
                Err(e) => {
                    self.counters.undecodable.fetch_add(1, Ordering::Relaxed);
                    tracing::debug!(id = raw.message_id(), "undecodable MAVLink frame: {e}");
                }
            }
        }
    }

    fn identity(&self) -> Identity {
        self.id
    }

    fn stats(&self) -> LinkStats {
        self.counters.snapshot()
    }
}

/// One end of an in-process link: messages go through a bounded queue (a full queue drops, as
/// a UDP socket buffer would).
#[derive(Debug)]
pub struct ChannelLink {
    tx: mpsc::Sender<(MavHeader, Msg)>,
    rx: Mutex<mpsc::Receiver<(MavHeader, Msg)>>,
    id: Identity,
    seq: AtomicU8,
    counters: Counters,
}

/// Queue depth of [`ChannelLink`]: a few seconds of the agent's and the simulator's traffic.
const CHANNEL_DEPTH: usize = 4096;

impl ChannelLink {
    /// Two connected ends, `a` speaking as `id_a`, `b` as `id_b`.
    pub fn pair(id_a: Identity, id_b: Identity) -> (ChannelLink, ChannelLink) {
        let (tx_ab, rx_ab) = mpsc::channel(CHANNEL_DEPTH);
        let (tx_ba, rx_ba) = mpsc::channel(CHANNEL_DEPTH);
        let end = |tx, rx, id| ChannelLink {
            tx,
            rx: Mutex::new(rx),
            id,
            seq: AtomicU8::new(0),
            counters: Counters::default(),
        };
        (end(tx_ab, rx_ba, id_a), end(tx_ba, rx_ab, id_b))
    }
}

impl VehicleLink for ChannelLink {
    async fn send(&self, msg: &Msg) -> Result<(), LinkError> {
        let header = next_header(self.id, &self.seq);
        match self.tx.try_send((header, msg.clone())) {
            Ok(()) | Err(mpsc::error::TrySendError::Full(_)) => {
                self.counters.tx.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(mpsc::error::TrySendError::Closed(_)) => Err(LinkError::Closed),
        }
    }

    async fn recv(&self) -> Result<(MavHeader, Msg), LinkError> {
        let m = self.rx.lock().await.recv().await.ok_or(LinkError::Closed)?;
        self.counters.rx.fetch_add(1, Ordering::Relaxed);
        Ok(m)
    }

    fn identity(&self) -> Identity {
        self.id
    }

    fn stats(&self) -> LinkStats {
        self.counters.snapshot()
    }
}

/// Reads `link` in its own task and forwards every message, so callers can `select!` on a
/// cancel-safe queue instead of on a half-read frame. Ends when the link fails or the receiver
/// is dropped.
pub fn spawn_receiver<L: VehicleLink>(link: Arc<L>) -> mpsc::Receiver<(MavHeader, Msg)> {
    let (tx, rx) = mpsc::channel(CHANNEL_DEPTH);
    tokio::spawn(forward(link, tx));
    rx
}

/// [`spawn_receiver`] with the reading task in `tasks`, so it ends when they are aborted.
pub fn spawn_receiver_in<L: VehicleLink>(
    tasks: &mut tokio::task::JoinSet<()>,
    link: Arc<L>,
) -> mpsc::Receiver<(MavHeader, Msg)> {
    let (tx, rx) = mpsc::channel(CHANNEL_DEPTH);
    tasks.spawn(forward(link, tx));
    rx
}

/// Forwards every message `link` receives to `tx`, until either fails.
async fn forward<L: VehicleLink>(link: Arc<L>, tx: mpsc::Sender<(MavHeader, Msg)>) {
    loop {
        match link.recv().await {
            Ok(m) => {
                if tx.send(m).await.is_err() {
                    break;
                }
            }
            Err(LinkError::Closed) => break,
            Err(e) => {
                tracing::warn!("link receive: {e}");
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_load_from_hex_or_raw_and_bad_files_are_named() {
        let dir = tempfile::tempdir().expect("tmp");
        let hex = dir.path().join("k.hex");
        std::fs::write(&hex, format!("{}\n", "ab".repeat(32))).expect("write");
        assert_eq!(SigningKey::load(&hex).expect("hex").0, [0xab; 32]);
        let raw = dir.path().join("k.bin");
        std::fs::write(&raw, [7u8; 32]).expect("write");
        assert_eq!(SigningKey::load(&raw).expect("raw").0, [7; 32]);
        let bad = dir.path().join("bad.key");
        std::fs::write(&bad, "not a key").expect("write");
        let e = SigningKey::load(&bad).expect_err("bad").to_string();
        assert!(e.contains("bad.key") && e.contains("64 hex digits"), "{e}");
    }
}
