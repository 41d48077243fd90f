//! [`MavLink`]: the MAVLink link over a socket. UDP is handled here (our own socket, one peer,
//! each datagram scanned by [`super::wire`]); TCP goes through rust-mavlink's connection, where
//! the stream itself is the peer.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::AtomicU8;

use mavlink::AsyncMavConnection as _;
use mavlink::{
    MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig,
    SigningData,
};
use tokio::net::UdpSocket;

use super::base::{
    Counters, Identity, LinkError, LinkStats, Msg, Origin, VehicleLink, bump, next_header,
};
use super::signing::Signing;
use super::wire::scan_datagram;

/// Says whether a received message identifies the peer to pin.
pub type PeerRule = Box<dyn Fn(&MavHeader, &Msg) -> bool + Send + Sync>;

/// Messages of the datagram being read (with its sender), and the receive buffer.
struct Reader {
    pending: VecDeque<(Origin, MavHeader, Msg)>,
    buf: Vec<u8>,
}

/// Whom a listening (`udpin`) UDP link answers. A sending (`udpout`) link answers the address
/// it sends to and drops datagrams from any other.
pub enum PeerPolicy {
    /// Pin the address of the first datagram holding an accepted frame (it passed the signing
    /// policy) for which the rule says yes — the agent's rule: the heartbeat of the autopilot
    /// it will fly with. From then on datagrams from any other address are dropped unread and
    /// counted; before, nothing is sent (counted as `tx_no_peer`).
    PinFirst(PeerRule),
    /// Serve every address that sent an accepted frame, and the `push_to` addresses from the
    /// start (a vehicle with several ground stations, as SITL's `--out` and mavlink-router
    /// do): [`VehicleLink::send`] goes to all of them, [`VehicleLink::reply`] to the sender of
    /// the message answered. At most [`MAX_PEERS`] heard addresses are kept (the one heard
    /// longest ago gives way). Junk and rejected frames add no peer.
    ServeAll { push_to: Vec<SocketAddr> },
}

/// Most addresses a [`PeerPolicy::ServeAll`] link serves besides its `push_to` ones.
pub const MAX_PEERS: usize = 16;

impl PeerPolicy {
    /// [`PeerPolicy::ServeAll`] with no address pushed to before it is heard.
    pub fn serve_all() -> Self {
        PeerPolicy::ServeAll { push_to: vec![] }
    }
}

impl std::fmt::Debug for PeerPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PeerPolicy::PinFirst(_) => f.write_str("PinFirst(..)"),
            PeerPolicy::ServeAll { push_to } => write!(f, "ServeAll {{ push_to: {push_to:?} }}"),
        }
    }
}

/// Where a UDP link sends, and which datagrams it reads.
enum Peer {
    /// `udpout`, or pinned: only this address.
    Fixed(SocketAddr),
    /// `udpin` before the rule matched.
    Waiting(PeerRule),
    /// `udpin` serving everyone: the pushed addresses, then the heard ones, oldest first.
    All {
        push_to: Vec<SocketAddr>,
        heard: VecDeque<SocketAddr>,
    },
}

impl Peer {
    /// Every address a message to all goes to.
    fn destinations(&self) -> Vec<SocketAddr> {
        match self {
            Peer::Fixed(a) => vec![*a],
            Peer::Waiting(_) => vec![],
            Peer::All { push_to, heard } => {
                let mut all = push_to.clone();
                all.extend(heard.iter().filter(|a| !push_to.contains(a)));
                all
            }
        }
    }
}

/// Largest UDP payload.
const MAX_DATAGRAM: usize = 65_536;
/// The UDP receive buffer asked for, bytes (the kernel caps it at `net.core.rmem_max`): a burst
/// of a few thousand frames — a telemetry flood, a parameter download — must not push the
/// autopilot's COMMAND_ACKs out of a default ~200 kB buffer.
const RECV_BUFFER_BYTES: usize = 4 << 20;

struct Udp {
    socket: UdpSocket,
    peer: std::sync::Mutex<Peer>,
    /// One reader at a time.
    reader: tokio::sync::Mutex<Reader>,
}

enum Transport {
    Udp(Udp),
    Stream(mavlink::AsyncConnection<Msg>),
}

/// The real link (MAVLink 2 out; MAVLink 1 in is accepted only without signing).
pub struct MavLink {
    transport: Transport,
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
            .field("peer", &self.peer())
            .finish_non_exhaustive()
    }
}

fn open_error(address: &str) -> impl Fn(std::io::Error) -> LinkError + '_ {
    move |source| LinkError::Open {
        address: address.to_owned(),
        source,
    }
}

impl MavLink {
    /// Opens `address`: `udpin:HOST:PORT` listens and answers the peer `policy` picks;
    /// `udpout:HOST:PORT` sends to that address and reads only from it; `tcpout:`/`tcpin:` go
    /// through rust-mavlink.
    pub async fn connect(
        address: &str,
        id: Identity,
        signing: Option<Signing>,
        policy: PeerPolicy,
    ) -> Result<Self, LinkError> {
        let open = open_error(address);
        let transport = if let Some(host) = address.strip_prefix("udpin:") {
            let socket = UdpSocket::bind(host).await.map_err(&open)?;
            Transport::Udp(Udp::new(socket, listening(policy)))
        } else if let Some(host) = address.strip_prefix("udpout:") {
            let dest = tokio::net::lookup_host(host)
                .await
                .map_err(&open)?
                .next()
                .ok_or_else(|| open(std::io::Error::other("the host name has no address")))?;
            let any: SocketAddr = if dest.is_ipv4() {
                ([0, 0, 0, 0], 0).into()
            } else {
                (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
            };
            let socket = UdpSocket::bind(any).await.map_err(&open)?;
            Transport::Udp(Udp::new(socket, Peer::Fixed(dest)))
        } else {
            let mut conn = mavlink::connect_async::<Msg>(address)
                .await
                .map_err(&open)?;
            conn.set_protocol_version(MavlinkVersion::V2);
            conn.set_allow_recv_any_version(true);
            Transport::Stream(conn)
        };
        Ok(Self::wrap(transport, id, signing))
    }

    /// A UDP link over a socket the caller bound (tests bind `127.0.0.1:0` and read the port).
    /// `listen`: how a listening socket picks its peer; `None`: the socket must be connected,
    /// and its peer is the only one. (Async only because tokio adopts the socket into the
    /// running reactor.)
    pub async fn from_socket(
        socket: std::net::UdpSocket,
        listen: Option<PeerPolicy>,
        id: Identity,
        signing: Option<Signing>,
    ) -> Result<Self, LinkError> {
        let address = socket
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        let open = open_error(&address);
        let peer = match listen {
            Some(policy) => listening(policy),
            None => Peer::Fixed(socket.peer_addr().map_err(&open)?),
        };
        socket.set_nonblocking(true).map_err(&open)?;
        let socket = UdpSocket::from_std(socket).map_err(&open)?;
        Ok(Self::wrap(
            Transport::Udp(Udp::new(socket, peer)),
            id,
            signing,
        ))
    }

    fn wrap(transport: Transport, id: Identity, signing: Option<Signing>) -> Self {
        MavLink {
            transport,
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

    /// The address replies go to (UDP), if there is exactly one.
    pub fn peer(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp(u) => match lock(&u.peer).destinations()[..] {
                [one] => Some(one),
                _ => None,
            },
            Transport::Stream(_) => None,
        }
    }

    /// The local address of a UDP link (a listening one bound to port 0 learns its port here).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp(u) => u.socket.local_addr().ok(),
            Transport::Stream(_) => None,
        }
    }

    /// Every address a message goes to (UDP).
    pub fn peers(&self) -> Vec<SocketAddr> {
        match &self.transport {
            Transport::Udp(u) => lock(&u.peer).destinations(),
            Transport::Stream(_) => vec![],
        }
    }

    /// Also writes every frame sent and every valid frame received to `path` as a telemetry
    /// log (`.tlog`: for each frame a big-endian u64 of microseconds since the Unix epoch, then
    /// the frame's bytes), the format MAVProxy and QGroundControl write and pymavlink reads.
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
        let mut w = lock(c);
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
                bump(&self.counters.unsigned, 1);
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
                bump(c, 1);
                false
            }
        }
    }

    /// A received frame that passed the checksum: captured, counted, checked against the
    /// signing policy and decoded.
    fn admit(&self, raw: &MAVLinkMessageRaw) -> Option<(MavHeader, Msg)> {
        bump(&self.counters.rx, 1);
        self.capture(match raw {
            MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
            MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
        });
        if !self.accept(raw) {
            return None;
        }
        match Msg::parse(raw.version(), raw.message_id(), raw.payload()) {
            Ok(msg) => Some((
                MavHeader {
                    system_id: raw.system_id(),
                    component_id: raw.component_id(),
                    sequence: raw.sequence(),
                },
                msg,
            )),
            Err(e) => {
                bump(&self.counters.undecodable, 1);
                tracing::debug!(id = raw.message_id(), "undecodable MAVLink frame: {e}");
                None
            }
        }
    }

    async fn recv_udp(&self, udp: &Udp) -> Result<(Origin, MavHeader, Msg), LinkError> {
        let mut reader = udp.reader.lock().await;
        let Reader { pending, buf } = &mut *reader;
        loop {
            if let Some(m) = pending.pop_front() {
                return Ok(m);
            }
            let (n, from) = udp
                .socket
                .recv_from(buf)
                .await
                .map_err(|e| LinkError::Read(e.to_string()))?;
            if !udp.reads_from(from) {
                bump(&self.counters.foreign, 1);
                continue;
            }
            let scan = scan_datagram(&buf[..n]);
            bump(&self.counters.bad_checksum, scan.bad_checksum);
            bump(&self.counters.truncated, scan.truncated);
            bump(&self.counters.skipped_bytes, scan.skipped_bytes);
            let before = pending.len();
            pending.extend(
                scan.frames
                    .iter()
                    .filter_map(|raw| self.admit(raw))
                    .map(|(h, m)| (Some(from), h, m)),
            );
            udp.heard(from, pending.range(before..));
        }
    }
}

/// The peer state of a listening link under `policy`.
fn listening(policy: PeerPolicy) -> Peer {
    match policy {
        PeerPolicy::PinFirst(rule) => Peer::Waiting(rule),
        PeerPolicy::ServeAll { push_to } => Peer::All {
            push_to,
            heard: VecDeque::new(),
        },
    }
}

fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Udp {
    fn new(socket: UdpSocket, peer: Peer) -> Self {
        if let Err(e) = socket2::SockRef::from(&socket).set_recv_buffer_size(RECV_BUFFER_BYTES) {
            tracing::warn!("UDP receive buffer stays at the default: {e}");
        }
        Udp {
            socket,
            peer: std::sync::Mutex::new(peer),
            reader: tokio::sync::Mutex::new(Reader {
                pending: VecDeque::new(),
                buf: vec![0; MAX_DATAGRAM],
            }),
        }
    }

    /// Whether a datagram from `from` is read at all.
    fn reads_from(&self, from: SocketAddr) -> bool {
        match &*lock(&self.peer) {
            Peer::Fixed(a) => *a == from,
            Peer::Waiting(_) | Peer::All { .. } => true,
        }
    }

    /// A datagram from `from` held the accepted messages `msgs`: pin, or add a peer.
    fn heard<'a>(
        &self,
        from: SocketAddr,
        mut msgs: impl ExactSizeIterator<Item = &'a (Origin, MavHeader, Msg)>,
    ) {
        if msgs.len() == 0 {
            return;
        }
        let mut peer = lock(&self.peer);
        match &mut *peer {
            Peer::Waiting(rule) if msgs.any(|(_, h, m)| rule(h, m)) => {
                tracing::info!("link: answering {from} only from now on");
                *peer = Peer::Fixed(from);
            }
            Peer::All { push_to, heard } => {
                if let Some(k) = heard.iter().position(|a| *a == from) {
                    heard.remove(k);
                } else if !push_to.contains(&from) {
                    tracing::info!("link: serving {from} too");
                    if heard.len() == MAX_PEERS {
                        heard.pop_front();
                    }
                }
                heard.push_back(from);
            }
            _ => {}
        }
    }
}

impl MavLink {
    /// Our next frame holding `msg`, signed if the link signs.
    fn frame(&self, msg: &Msg) -> MAVLinkV2MessageRaw {
        let header = next_header(self.id, &self.seq);
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signing {
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                s.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, msg),
        }
        raw
    }

    /// Sends `msg` to `to` (a UDP peer), or to every peer.
    async fn send_udp(
        &self,
        udp: &Udp,
        msg: &Msg,
        to: Option<SocketAddr>,
    ) -> Result<(), LinkError> {
        let dests = match to {
            Some(a) => vec![a],
            None => lock(&udp.peer).destinations(),
        };
        if dests.is_empty() {
            bump(&self.counters.tx_no_peer, 1);
            return Ok(());
        }
        let raw = self.frame(msg);
        self.capture(raw.raw_bytes());
        // With several peers one unreachable address (a vanished ground station, a broadcast
        // `--out` without permission) must not silence the others: its failures are counted and
        // a send to one peer fails as before.
        let mut last_err = None;
        let several = dests.len() > 1;
        for dest in dests {
            match udp.socket.send_to(raw.raw_bytes(), dest).await {
                Ok(_) => bump(&self.counters.tx, 1),
                Err(e) => {
                    bump(&self.counters.tx_errors, 1);
                    if several {
                        tracing::debug!("link: sending to {dest}: {e}");
                    }
                    last_err = Some(e);
                }
            }
        }
        match last_err {
            Some(e) if !several => Err(LinkError::Write(e.to_string())),
            _ => Ok(()),
        }
    }
}

impl VehicleLink for MavLink {
    async fn send(&self, msg: &Msg) -> Result<(), LinkError> {
        match &self.transport {
            Transport::Udp(udp) => self.send_udp(udp, msg, None).await,
            Transport::Stream(conn) => {
                let raw = self.frame(msg);
                self.capture(raw.raw_bytes());
                conn.send_raw(&MAVLinkMessageRaw::V2(raw))
                    .await
                    .map_err(|e| LinkError::Write(e.to_string()))?;
                bump(&self.counters.tx, 1);
                Ok(())
            }
        }
    }

    async fn reply(&self, to: Origin, msg: &Msg) -> Result<(), LinkError> {
        match (&self.transport, to) {
            // Only to an address this link serves (a pinned link has one); else to all.
            (Transport::Udp(udp), Some(addr)) if lock(&udp.peer).destinations().contains(&addr) => {
                self.send_udp(udp, msg, Some(addr)).await
            }
            _ => self.send(msg).await,
        }
    }

    async fn recv(&self) -> Result<(MavHeader, Msg), LinkError> {
        self.recv_from().await.map(|(_, h, m)| (h, m))
    }

    async fn recv_from(&self) -> Result<(Origin, MavHeader, Msg), LinkError> {
        match &self.transport {
            Transport::Udp(udp) => self.recv_udp(udp).await,
            Transport::Stream(conn) => loop {
                let raw = conn
                    .recv_raw()
                    .await
                    .map_err(|e| LinkError::Read(e.to_string()))?;
                if let Some((h, m)) = self.admit(&raw) {
                    return Ok((None, h, m));
                }
            },
        }
    }

    fn identity(&self) -> Identity {
        self.id
    }

    fn stats(&self) -> LinkStats {
        self.counters.snapshot()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mavmsg;

    const ME: Identity = Identity {
        system_id: 1,
        component_id: 191,
    };

    fn frame(msg: &Msg) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(MavHeader::default(), msg);
        raw.raw_bytes().to_vec()
    }

    fn is_autopilot() -> PeerPolicy {
        PeerPolicy::PinFirst(Box::new(
            |_, m| matches!(m, Msg::HEARTBEAT(hb) if hb.autopilot as u8 == 3),
        ))
    }

    async fn bound() -> UdpSocket {
        UdpSocket::bind("127.0.0.1:0").await.expect("bind")
    }

    #[tokio::test]
    async fn a_listening_link_pins_the_first_matching_sender_and_ignores_the_rest() {
        let link = MavLink::connect("udpin:127.0.0.1:0", ME, None, is_autopilot())
            .await
            .expect("link");
        let Transport::Udp(udp) = &link.transport else {
            panic!("udp")
        };
        let at = udp.socket.local_addr().expect("addr");
        let (gcs, autopilot) = (bound().await, bound().await);
        // Before anyone matched, nothing can be sent.
        link.send(&mavmsg::heartbeat_onboard()).await.expect("send");
        assert_eq!(link.stats().tx_no_peer, 1);
        // A ground station's heartbeat is read but does not pin.
        gcs.send_to(&frame(&mavmsg::heartbeat_onboard()), at)
            .await
            .expect("tx");
        let (_, m) = link.recv().await.expect("rx");
        assert!(matches!(m, Msg::HEARTBEAT(_)));
        assert_eq!(link.peer(), None);
        let ap_hb = frame(&mavmsg::heartbeat_autopilot(3, 1, 4, false));
        autopilot.send_to(&ap_hb, at).await.expect("tx");
        link.recv().await.expect("rx");
        assert_eq!(link.peer(), Some(autopilot.local_addr().expect("addr")));
        // From now on the ground station is dropped unread, and replies go to the autopilot.
        gcs.send_to(&ap_hb, at).await.expect("tx");
        autopilot.send_to(&ap_hb, at).await.expect("tx");
        link.recv().await.expect("rx");
        assert_eq!(link.stats().rx_foreign_datagrams, 1);
        link.send(&mavmsg::heartbeat_onboard()).await.expect("send");
        let mut buf = [0u8; 300];
        let n = autopilot.recv(&mut buf).await.expect("reply");
        assert!(n > 10);
        assert!(
            gcs.try_recv(&mut buf).is_err(),
            "the ground station got a reply"
        );
    }

    #[tokio::test]
    async fn a_sending_link_reads_only_its_destination_and_counts_bad_frames() {
        let autopilot = bound().await;
        let address = format!("udpout:{}", autopilot.local_addr().expect("addr"));
        let link = MavLink::connect(&address, ME, None, PeerPolicy::serve_all())
            .await
            .expect("link");
        link.send(&mavmsg::heartbeat_onboard()).await.expect("send");
        let mut buf = [0u8; 300];
        let (_, me) = autopilot.recv_from(&mut buf).await.expect("rx");
        let stranger = bound().await;
        let hb = frame(&mavmsg::heartbeat_autopilot(3, 1, 4, false));
        stranger.send_to(&hb, me).await.expect("tx");
        let mut corrupt = hb.clone();
        corrupt[12] ^= 1;
        autopilot
            .send_to(&[corrupt, hb].concat(), me)
            .await
            .expect("tx");
        link.recv().await.expect("rx");
        let s = link.stats();
        assert_eq!(
            (s.rx_foreign_datagrams, s.rx_bad_checksum, s.rx_frames),
            (1, 1, 1)
        );
    }

    #[tokio::test]
    async fn a_serving_link_sends_to_every_peer_and_replies_to_one() {
        let watcher = bound().await;
        let link = MavLink::connect(
            "udpin:127.0.0.1:0",
            ME,
            None,
            PeerPolicy::ServeAll {
                push_to: vec![watcher.local_addr().expect("addr")],
            },
        )
        .await
        .expect("link");
        let at = link.local_addr().expect("bound");
        let mut buf = [0u8; 300];
        // Before anyone spoke, the pushed address is served.
        link.send(&mavmsg::heartbeat_onboard()).await.expect("send");
        assert!(watcher.recv(&mut buf).await.expect("pushed") > 10);
        let (gcs_a, gcs_b) = (bound().await, bound().await);
        for g in [&gcs_a, &gcs_b] {
            g.send_to(&frame(&mavmsg::heartbeat_onboard()), at)
                .await
                .expect("tx");
        }
        let (from_a, _, _) = link.recv_from().await.expect("rx");
        let (from_b, _, _) = link.recv_from().await.expect("rx");
        assert_eq!(link.peers().len(), 3);
        // To all: each of the three gets it.
        link.send(&mavmsg::heartbeat_onboard()).await.expect("send");
        for s in [&watcher, &gcs_a, &gcs_b] {
            assert!(s.recv(&mut buf).await.expect("broadcast") > 10);
        }
        // A reply goes to its asker alone.
        let asker = if from_a == Some(gcs_a.local_addr().expect("addr")) {
            from_a
        } else {
            from_b
        };
        link.reply(asker, &mavmsg::heartbeat_onboard())
            .await
            .expect("reply");
        assert!(gcs_a.recv(&mut buf).await.expect("reply") > 10);
        assert!(
            gcs_b.try_recv(&mut buf).is_err(),
            "the other station got the reply"
        );
        assert!(
            watcher.try_recv(&mut buf).is_err(),
            "the watcher got the reply"
        );
        // A reply to an address the link does not serve goes to everyone instead of a stranger.
        let stranger = bound().await;
        link.reply(
            Some(stranger.local_addr().expect("addr")),
            &mavmsg::heartbeat_onboard(),
        )
        .await
        .expect("reply");
        assert!(stranger.try_recv(&mut buf).is_err());
    }
}
