//! The simulator's configuration and its record of what it saw and did.

use serde::Serialize;

use planner::geodesy::GeoPoint;

use super::faults::Faults;
use super::vehicle::{SetpointRecord, VehicleConfig, VehicleEvents};
use crate::link::Identity;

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
    /// Sends that failed (a peer that could not be reached).
    pub send_errors: u64,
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
