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
//! Modules, bottom up: `faults`, [`vehicle`] (the aircraft and its rules), [`telemetry`],
//! [`params`], [`mission`], [`auto`], `endpoint` (the MAVLink endpoint), then this file (the
//! configuration, the record and the run loop).
//!
//! Fault injection ([`Faults`]): random packet loss both ways, added latency on everything it
//! sends, a silence window (it sends nothing: heartbeat and telemetry stop), and a mode change
//! "by the pilot" at a given time.

pub mod auto;
mod endpoint;
mod faults;
pub mod mission;
pub mod params;
pub mod proxy;
pub mod telemetry;
pub mod vehicle;

pub use faults::{
    FaultParseError, Faults, LatencyMs, LossProbability, PilotModeChange, SilenceWindow,
};

use std::sync::{Arc, Mutex};

use serde::Serialize;
use tokio::time::{Duration, Instant, MissedTickBehavior};

use planner::geodesy::GeoPoint;

use crate::link::{Identity, LinkError, VehicleLink, spawn_receiver_from};
use endpoint::Endpoint;
use vehicle::{SetpointRecord, VehicleConfig, VehicleEvents};

/// The simulator's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SimConfig {
    pub vehicle: VehicleConfig,
    pub identity: Identity,
    pub faults: Faults,
    /// Physics and scheduling tick, s.
    pub tick_s: f64,
    /// The geodetic frame the LOCAL_NED origin is placed in (for GLOBAL_POSITION_INT).
    pub geo_fallback: GeoPoint,
    /// Seconds after boot before the vehicle is ready, as a real autopilot aligning its EKF and
    /// acquiring GPS is not: until then no LOCAL_POSITION_NED, GPS without a fix (if it has
    /// one) and SYS_STATUS with the pre-arm check failing. 0: ready at once.
    pub ready_after_s: f64,
    /// Simulated seconds per wall-clock second (SITL's `--speedup`); 1 in real time.
    pub speedup: f64,
}

impl SimConfig {
    pub fn new(vehicle: VehicleConfig, geo_fallback: GeoPoint) -> Self {
        SimConfig {
            vehicle,
            identity: Identity {
                system_id: 1,
                component_id: 1,
            },
            faults: Faults::default(),
            tick_s: 0.02,
            geo_fallback,
            ready_after_s: 0.0,
            speedup: 1.0,
        }
    }
}

/// Where the vehicle was.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub t_s: f64,
    pub pos_ned_m: [f64; 3],
    pub vel_ned_mps: [f64; 3],
    pub armed: bool,
    pub custom_mode: u32,
}

/// What the simulator saw and did, for tests and reports.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SimRecord {
    pub setpoints: Vec<SetpointRecord>,
    /// The vehicle at every tick.
    pub track: Vec<TrackPoint>,
    /// (time, custom mode) at every mode change.
    pub modes: Vec<(f64, u32)>,
    /// (time, command id, MAV_RESULT) of every COMMAND_LONG.
    pub commands: Vec<(f64, u32, u8)>,
    pub events: VehicleEvents,
    pub heartbeats_sent: u64,
    pub peer_heartbeats: u64,
    pub dropped_in: u64,
    pub dropped_out: u64,
    /// Messages the simulator ignored because they were addressed to another system.
    pub not_for_us: u64,
    /// Missions stored (uploads and clears).
    pub missions_stored: u64,
    /// MISSION_ITEM_REACHED sequence numbers, in order.
    pub mission_reached: Vec<u16>,
}

impl SimRecord {
    /// The tracked position that lay farthest outside `fence` (ENU box; the NED track converted
    /// with its origin at the ENU origin) between `from_s` and `to_s`: (distance outside in m,
    /// negative while inside; time; ENU position). `None` without a tracked point in the window.
    pub fn worst_fence_point(
        &self,
        fence: &planner::kinematics::FlightBox,
        from_s: f64,
        to_s: f64,
    ) -> Option<(f64, f64, nalgebra::Vector3<f64>)> {
        self.track
            .iter()
            .filter(|p| p.t_s >= from_s && p.t_s < to_s)
            .map(|p| {
                let e = crate::frame::vec_enu([
                    p.pos_ned_m[0] as f32,
                    p.pos_ned_m[1] as f32,
                    p.pos_ned_m[2] as f32,
                ]);
                let out = (0..3)
                    .map(|k| (fence.min_enu_m[k] - e[k]).max(e[k] - fence.max_enu_m[k]))
                    .fold(f64::NEG_INFINITY, f64::max);
                (out, p.t_s, e)
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))
    }
}

/// Runs the simulated autopilot on `link` until the link closes. Everything it observes is
/// appended to `record`.
pub async fn run<L: VehicleLink>(
    link: Arc<L>,
    cfg: SimConfig,
    record: Arc<Mutex<SimRecord>>,
) -> Result<(), LinkError> {
    let mut rx = spawn_receiver_from(link.clone());
    let mut ep = Endpoint::new(link, cfg, record);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(cfg.tick_s));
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
