//! The reader task: a link's messages on a cancel-safe queue.

use std::sync::Arc;

use mavlink::MavHeader;
use tokio::sync::mpsc;

use super::base::{LinkError, Msg, Origin, VehicleLink};
use super::channel::CHANNEL_DEPTH;

/// Reads `link` in its own task and forwards every message, so callers can `select!` on a
/// cancel-safe queue instead of on a half-read frame. Ends when the link fails or the receiver
/// is dropped.
pub fn spawn_receiver<L: VehicleLink>(link: Arc<L>) -> mpsc::Receiver<(MavHeader, Msg)> {
    let (tx, rx) = mpsc::channel(CHANNEL_DEPTH);
    tokio::spawn(forward(link, tx, |(_, h, m)| (h, m)));
    rx
}

/// [`spawn_receiver`] with where each message came from, for an endpoint serving several peers.
pub fn spawn_receiver_from<L: VehicleLink>(
    link: Arc<L>,
) -> mpsc::Receiver<(Origin, MavHeader, Msg)> {
    let (tx, rx) = mpsc::channel(CHANNEL_DEPTH);
    tokio::spawn(forward(link, tx, |m| m));
    rx
}

/// [`spawn_receiver`] with the reading task in `tasks`, so it ends when they are aborted.
pub fn spawn_receiver_in<L: VehicleLink>(
    tasks: &mut tokio::task::JoinSet<()>,
    link: Arc<L>,
) -> mpsc::Receiver<(MavHeader, Msg)> {
    let (tx, rx) = mpsc::channel(CHANNEL_DEPTH);
    tasks.spawn(forward(link, tx, |(_, h, m)| (h, m)));
    rx
}

/// Forwards every message `link` receives to `tx` (as `pick` shapes it), until either fails.
async fn forward<L: VehicleLink, T: Send + 'static>(
    link: Arc<L>,
    tx: mpsc::Sender<T>,
    pick: fn((Origin, MavHeader, Msg)) -> T,
) {
    loop {
        match link.recv_from().await {
            Ok(m) => {
                if tx.send(pick(m)).await.is_err() {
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
