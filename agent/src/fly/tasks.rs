//! The flight's I/O tasks, all in the flight's [`JoinSet`] (dropping the flight aborts them):
//! the link reader and the receiver that files its messages, our 1 Hz HEARTBEAT, and the
//! setpoint streamer.

use std::sync::{Arc, Mutex};

use tokio::task::JoinSet;
use tokio::time::{Duration, Instant, MissedTickBehavior};

use crate::link::{Identity, Msg, VehicleLink, spawn_receiver_in};
use crate::mavmsg;

use super::config::FlyConfig;
use super::shared::{Shared, lock};

/// Our HEARTBEAT period.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);

/// Spawns the reader, the receiver, the heartbeat and the streamer into `tasks`.
pub(super) fn spawn_io<L: VehicleLink>(
    tasks: &mut JoinSet<()>,
    link: &Arc<L>,
    shared: &Arc<Mutex<Shared>>,
    cfg: FlyConfig,
) {
    // Receiver.
    let mut rx = spawn_receiver_in(tasks, link.clone());
    let s = shared.clone();
    let me = link.identity();
    tasks.spawn(async move {
        while let Some((h, msg)) = rx.recv().await {
            if let Msg::COMMAND_ACK(a) = &msg
                && !mavmsg::ack_is_for(a, me)
            {
                continue;
            }
            // A 32-bit system id (MAVLink's IFLAG_SYSID32) is nobody we fly with; truncated, 257
            // would pass for system 1.
            let Ok(system_id) = u8::try_from(h.system_id) else {
                continue;
            };
            let from = Identity {
                system_id,
                component_id: h.component_id,
            };
            lock(&s).on_message(from, msg, cfg.flavour, cfg.autopilot_system_id);
        }
    });
    // Heartbeat.
    let l = link.clone();
    tasks.spawn(async move {
        let mut tick = tokio::time::interval(HEARTBEAT_PERIOD);
        loop {
            tick.tick().await;
            if let Err(e) = l.send(&mavmsg::heartbeat_onboard()).await {
                tracing::warn!("heartbeat: {e}");
            }
        }
    });
    // Streamer.
    let l = link.clone();
    let s = shared.clone();
    tasks.spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.stream_hz));
        tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
        loop {
            tick.tick().await;
            let now = Instant::now();
            let Some(msg) = lock(&s).stream_tick(now, cfg.stall_timeout_s) else {
                continue;
            };
            if let Err(e) = l.send(&msg).await {
                tracing::warn!("setpoint: {e}");
            }
        }
    });
}
