//! The simulated aircraft's settings and the records of what it did: shared by the vehicle
//! ([`super::vehicle`]), its telemetry and the simulator's record.

use serde::Serialize;

use planner::geodesy::GeoPoint;
use planner::kinematics::KinematicLimits;

use crate::flavour::Flavour;

/// The simulated aircraft.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VehicleConfig {
    pub flavour: Flavour,
    /// Horizontal speed and acceleration limits (and the vertical speed limit).
    pub limits: KinematicLimits,
    /// Vertical acceleration limit (ArduPilot PILOT_ACCEL_Z, PX4 MPC_ACC_UP_MAX), m/s²; at most
    /// `limits.a_max_mps2`.
    pub a_max_z_mps2: f64,
    /// First-order velocity response time constant, s.
    pub tau_s: f64,
    /// Takeoff climb rate (ArduPilot's WPNAV_SPEED_UP), m/s.
    pub climb_mps: f64,
    /// LAND descent rate, m/s.
    pub descend_mps: f64,
    /// RTL horizontal speed, m/s.
    pub rtl_speed_mps: f64,
    /// ArduPilot GUID_TIMEOUT, s.
    pub guided_timeout_s: f64,
    /// PX4 COM_OF_LOSS_T, s.
    pub offboard_loss_s: f64,
    /// Yaw rate limit, rad/s.
    pub yaw_rate_radps: f64,
    /// The EKF origin at boot (a GPS fix); `None` until SET_GPS_GLOBAL_ORIGIN.
    pub origin: Option<GeoPoint>,
    /// Where the vehicle boots, LOCAL_NED metres from the origin.
    pub boot_pos_ned_m: [f64; 3],
}

impl VehicleConfig {
    pub fn new(flavour: Flavour, limits: KinematicLimits, origin: Option<GeoPoint>) -> Self {
        VehicleConfig {
            flavour,
            limits,
            a_max_z_mps2: limits.a_max_mps2,
            tau_s: 0.3,
            climb_mps: 10.0,
            descend_mps: 10.0,
            rtl_speed_mps: 15.0,
            guided_timeout_s: 3.0,
            offboard_loss_s: 1.0,
            yaw_rate_radps: 90f64.to_radians(),
            origin,
            boot_pos_ned_m: [0.0, 0.0, 0.0],
        }
    }
}

/// MAV_RESULT of a command, and the STATUSTEXT an autopilot would send with a refusal.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommandOutcome {
    /// 0 accepted, 1 temporarily rejected, 2 denied, 3 unsupported, 4 failed.
    pub result: u8,
    pub text: Option<String>,
}

impl CommandOutcome {
    pub(super) fn ok() -> Self {
        CommandOutcome {
            result: 0,
            text: None,
        }
    }
    pub(super) fn no(result: u8, text: &str) -> Self {
        CommandOutcome {
            result,
            text: Some(text.to_owned()),
        }
    }
}

/// One SET_POSITION_TARGET_LOCAL_NED as received.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SetpointRecord {
    /// Vehicle (physics) time: advances in ticks, so it is quantised to the tick period.
    pub t_s: f64,
    /// When the endpoint received it, s since the simulator started, at clock resolution (the
    /// vehicle alone fills in `t_s`; the simulator endpoint sets this on receipt). Stream jitter
    /// is measured on this, not on the tick-quantised `t_s`.
    pub received_s: f64,
    pub vel_ned_mps: [f64; 3],
    pub yaw_rad: f64,
    pub type_mask: u16,
    pub frame: u8,
    /// Where the vehicle was when it arrived, LOCAL_NED m.
    pub pos_ned_m: [f64; 3],
    /// Whether the autopilot followed it (mode, arming and frame rules).
    pub accepted: bool,
    /// Whether the type mask asks for something the vehicle does (velocity only or position
    /// only); an unsupported one is never followed.
    pub supported: bool,
}

/// Counters of rule-driven events.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct VehicleEvents {
    pub guided_timeouts: u64,
    pub offboard_losses: u64,
    pub takeoffs: u64,
    pub landings: u64,
}

/// MAV_LANDED_STATE as EXTENDED_SYS_STATE reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    OnGround,
    InAir,
    Takeoff,
    Landing,
}
