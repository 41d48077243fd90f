//! The simulated autopilot (`ckmpilot sim`): a MAVLink endpoint that stands in for the aircraft.
//!
//! It speaks over any [`VehicleLink`] — UDP for `ckmpilot sim`, `demo` and the end-to-end tests
//! (serving every ground station that talks to it, and `--out` addresses), an in-process
//! [`crate::link::ChannelLink`] for dry runs — and answers as ArduPilot Copter or PX4 would, so
//! that the agent and ordinary ground software (pymavlink, MAVSDK, MAVProxy, QGroundControl)
//! can fly it:
//!
//! - a 1 Hz HEARTBEAT with the flavour's mode numbers; the flavour's default telemetry streams,
//!   SET_MESSAGE_INTERVAL, REQUEST_MESSAGE and (ArduPilot) REQUEST_DATA_STREAM ([`telemetry`]):
//!   SYS_STATUS with sensor health and the pre-arm bit, GPS_RAW_INT, EXTENDED_SYS_STATE,
//!   BATTERY_STATUS, VFR_HUD, positions, attitude, home, origin, MISSION_CURRENT;
//! - COMMAND_LONG and COMMAND_INT: DO_SET_MODE (and SET_MODE), arm/disarm, NAV_TAKEOFF
//!   (ArduPilot in GUIDED; PX4 AUTO.TAKEOFF), LAND, RTL, MISSION_START, DO_REPOSITION,
//!   message intervals and requests, AUTOPILOT_VERSION; each answered with a COMMAND_ACK
//!   addressed to its sender (and a STATUSTEXT reason on refusal); PING, TIMESYNC;
//! - the parameter protocol over the `sitl-configs/` files' values ([`params`]);
//! - the mission protocol ([`mission`]) and AUTO flying the uploaded mission ([`auto`]);
//! - velocity or position setpoints under the flavour's rules ([`vehicle`]); any other type
//!   mask is answered once with a STATUSTEXT saying it is not supported.
//!
//! Time runs `speedup` times faster than the wall clock (as SITL's `--speedup`).
//!
//! Modules, bottom up: `faults`, `airframe` (the aircraft's settings and records), [`vehicle`] (the aircraft and its rules), [`telemetry`],
//! [`params`], [`mission`], [`auto`], `record` (the configuration and what was seen), `endpoint`
//! (the MAVLink endpoint), then this file (the run loop).
//!
//! Fault injection ([`Faults`]): random packet loss both ways, added latency on everything it
//! sends, a silence window (it sends nothing: heartbeat and telemetry stop), and a mode change
//! "by the pilot" at a given time.

mod airframe;
pub mod auto;
mod endpoint;
mod faults;
pub mod mission;
pub mod params;
pub mod proxy;
mod record;
pub mod telemetry;
pub mod vehicle;

pub use faults::{
    FaultParseError, Faults, LatencyMs, LossProbability, PilotModeChange, SilenceWindow,
};

pub use record::{SimConfig, SimRecord, TrackPoint};

use std::sync::{Arc, Mutex};

use tokio::time::{Duration, Instant, MissedTickBehavior};

use crate::link::{LinkError, VehicleLink, spawn_receiver_from};
use endpoint::Endpoint;

/// Runs the simulated autopilot on `link` until the link closes. Everything it observes is
/// appended to `record`.
pub async fn run<L: VehicleLink>(
    link: Arc<L>,
    cfg: SimConfig,
    record: Arc<Mutex<SimRecord>>,
) -> Result<(), LinkError> {
    let mut rx = spawn_receiver_from(link.clone());
    let mut ep = Endpoint::new(link, cfg, record);
    // The physics step stays `tick_s` of simulated time; a speed-up ticks faster.
    let mut tick = tokio::time::interval(Duration::from_secs_f64(cfg.tick_s / cfg.speedup));
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut last = Instant::now();
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let now = Instant::now();
                let dt = (now - last).as_secs_f64();
                last = now;
                ep.tick(dt).await?;
            }
            m = rx.recv() => match m {
                Some((origin, h, msg)) => ep.handle(origin, h, msg).await?,
                None => return Ok(()),
            },
        }
    }
}

#[cfg(test)]
mod tests;
