//! [`ChannelLink`]: the in-process link pair (tests and the virtual-time dry runs).

use std::sync::atomic::AtomicU8;

use mavlink::MavHeader;
use tokio::sync::{Mutex, mpsc};

use super::base::{Counters, Identity, LinkError, LinkStats, Msg, VehicleLink, bump, next_header};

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
pub(super) const CHANNEL_DEPTH: usize = 4096;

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
                bump(&self.counters.tx, 1);
                Ok(())
            }
            Err(mpsc::error::TrySendError::Closed(_)) => Err(LinkError::Closed),
        }
    }

    async fn recv(&self) -> Result<(MavHeader, Msg), LinkError> {
        let m = self.rx.lock().await.recv().await.ok_or(LinkError::Closed)?;
        bump(&self.counters.rx, 1);
        Ok(m)
    }

    fn identity(&self) -> Identity {
        self.id
    }

    fn stats(&self) -> LinkStats {
        self.counters.snapshot()
    }
}
