//! The vehicle link: one [`VehicleLink`] interface over MAVLink messages, with the real
//! MAVLink 2 / UDP (or TCP) implementation [`MavLink`] and the in-process [`ChannelLink`] pair, so
//! the same control loop and the same simulated autopilot run over sockets or in memory.
//!
//! [`MavLink`] reads raw frames and checks MAVLink 2 signatures itself (with rust-mavlink's
//! [`mavlink::SigningData`]) rather than letting the connection drop bad frames silently: every
//! rejected frame is counted in [`LinkStats`], as the safety requirements ask. Over UDP it also
//! owns the socket ([`wire`] scans each datagram on its own) and answers one peer only
//! ([`PeerPolicy`]): rust-mavlink's `udpin` re-targets its replies at whoever sent the latest
//! datagram, so any host that can reach the port could take the command stream.
//!
//! Modules, bottom up: `base` (the dialect, identities, errors, counters, the [`VehicleLink`]
//! interface), [`wire`] (frames out of a datagram), [`signing`] (keys and policy), `mav` (the
//! socket link), `channel` (the in-process pair), `reader` (the reader task).

mod base;
mod channel;
mod mav;
mod reader;
pub mod signing;
pub mod wire;

pub use base::{Identity, LinkError, LinkStats, Msg, Origin, VehicleLink};
pub use channel::ChannelLink;
pub use mav::{MAX_PEERS, MavLink, PeerPolicy, PeerRule};
pub use reader::{spawn_receiver, spawn_receiver_from, spawn_receiver_in};
pub use signing::{Signing, SigningKey};
