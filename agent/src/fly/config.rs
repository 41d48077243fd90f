//! What a flight needs: its settings ([`FlyConfig`], every timeout a named field) and the
//! [`Mission`] it flies.

use std::sync::Arc;

use nalgebra::Vector3;
use serde::Serialize;

use planner::channel::ChannelModel;
use planner::env::EnvConfig;
use planner::geodesy::GeoPoint;
use planner::mission::MissionParams;
use planner::mission::Planner;
use planner::policy_actions::FenceKeepOut;

use crate::flavour::{Flavour, Mode};
use crate::link::{Identity, Msg, PeerPolicy};
use crate::named::Named;
use crate::radio::Radio;
use crate::supervisor::SupervisorConfig;

/// What to do once back at the start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Finish {
    Land,
    Rtl,
}

impl Named for Finish {
    const WHAT: &'static str = "finish";
    const ALL: &'static [Finish] = &[Finish::Land, Finish::Rtl];
    fn name(self) -> &'static str {
        match self {
            Finish::Land => "land",
            Finish::Rtl => "rtl",
        }
    }
    fn help(self) -> &'static str {
        ""
    }
}

impl std::fmt::Display for Finish {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What to command when the flight is interrupted (Ctrl-C, SIGTERM: the shutdown future) while
/// the vehicle is armed and ours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OnInterrupt {
    /// Stop and hold position (ArduPilot LOITER, PX4 HOLD).
    Hold,
    /// Return to launch and land there.
    Rtl,
    /// Land where it is.
    Land,
}

impl OnInterrupt {
    /// The autopilot mode it commands.
    pub fn mode(self) -> Mode {
        match self {
            OnInterrupt::Hold => Mode::Loiter,
            OnInterrupt::Rtl => Mode::Rtl,
            OnInterrupt::Land => Mode::Land,
        }
    }
}

impl Named for OnInterrupt {
    const WHAT: &'static str = "on-interrupt action";
    const ALL: &'static [OnInterrupt] = &[OnInterrupt::Hold, OnInterrupt::Rtl, OnInterrupt::Land];
    fn name(self) -> &'static str {
        match self {
            OnInterrupt::Hold => "hold",
            OnInterrupt::Rtl => "rtl",
            OnInterrupt::Land => "land",
        }
    }
    fn help(self) -> &'static str {
        match self {
            OnInterrupt::Hold => "stop and hold position (ArduPilot LOITER, PX4 HOLD)",
            OnInterrupt::Rtl => "return to launch and land",
            OnInterrupt::Land => "land where it is",
        }
    }
}

impl std::fmt::Display for OnInterrupt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The flight's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlyConfig {
    pub identity: Identity,
    /// Expected autopilot; `None` detects it from the heartbeat.
    pub flavour: Option<Flavour>,
    /// Setpoint stream rate, Hz (≥ 10: PX4 drops OFFBOARD below 2 Hz).
    pub stream_hz: f64,
    /// The autopilot's heartbeat missing this long → stop commanding, s.
    pub heartbeat_timeout_s: f64,
    /// A lost heartbeat counts as back once the latest one is at most this old, s.
    pub heartbeat_back_s: f64,
    /// While the autopilot's other messages keep arriving, missing heartbeats count as a lossy
    /// link, not a lost one, for at most this long, s.
    pub max_heartbeat_gap_s: f64,
    /// No fresh setpoint for this long → stop streaming, s.
    pub stall_timeout_s: f64,
    /// The stream stopped for a stall this many `stall_timeout_s` → the flight ends `Stalled`.
    pub stall_give_up_factor: f64,
    /// Time for a COMMAND_ACK, s.
    pub command_timeout_s: f64,
    /// Attempts per command (the first plus retries).
    pub command_attempts: u32,
    /// Wait after a TEMPORARILY_REJECTED before trying again, s.
    pub command_retry_delay_s: f64,
    /// Wait after a refusal for the STATUSTEXT that explains it, s.
    pub refusal_text_wait_s: f64,
    /// Time for the autopilot's first heartbeat, s.
    pub connect_timeout_s: f64,
    /// Time for a mode change to show in the heartbeat, s.
    pub mode_timeout_s: f64,
    /// Time for the first LOCAL_POSITION_NED once the frame is known, s.
    pub position_timeout_s: f64,
    /// How long to wait for the autopilot to be ready (GPS 3-D fix if it has a GPS, pre-arm
    /// checks passing if it reports them, a position estimate), s: an autopilot just booted
    /// aligns its EKF and looks for GPS for 30–60 s.
    pub ready_timeout_s: f64,
    /// LOCAL_POSITION_NED older than this is stale (no view of the vehicle), s.
    pub telemetry_stale_s: f64,
    /// LOCAL_POSITION_NED rate requested, Hz.
    pub telemetry_hz: f64,
    pub finish: Finish,
    /// The vehicle must start within this horizontal distance of the scenario's start, m.
    pub start_tolerance_m: f64,
    /// PX4: how long a hold is streamed before OFFBOARD is asked for, s.
    pub offboard_prestream_s: f64,
    /// PX4 climb rate to H_min, m/s.
    pub climb_mps: f64,
    /// Time to reach H_min after the takeoff starts, s.
    pub takeoff_timeout_s: f64,
    /// The mission is aborted this long after its T_max, s.
    pub mission_overrun_s: f64,
    /// Time to land (or RTL) and disarm, s.
    pub land_timeout_s: f64,
    /// Autopilot velocity response lag, added to the supervisor's look-ahead, s.
    pub response_lag_s: f64,
    /// Keep this far inside the geofence, m.
    pub fence_margin_m: f64,
    /// Consecutive bad planner outputs that make the supervisor abort the mission.
    pub max_bad_outputs: u32,
    /// The autopilot's MAVLink system id; `None`: the first autopilot heartbeat's, then pinned.
    /// Anything else that claims to be an autopilot is ignored.
    pub autopilot_system_id: Option<u8>,
    /// Position reports faster than this, or that jump further than it allows since the last
    /// believed one, are not believed, m/s (a margin over any scenario's V_max: an airframe
    /// may fly faster than the scenario asks).
    pub implausible_speed_mps: f64,
    /// Extra distance any position report may move (estimator noise, delayed bursts), m.
    pub implausible_jump_slack_m: f64,
    /// GLOBAL_POSITION_INT and LOCAL_POSITION_NED may disagree by this much horizontally (plus
    /// what the speed allows between them) before the position counts as implausible, m.
    pub position_disagreement_m: f64,
    /// Position reports farther than this outside the mission's geofence (from the EKF origin)
    /// are not believed, m.
    pub implausible_range_margin_m: f64,
    /// Before the autopilot is taken, heartbeats are gathered this long: several autopilot
    /// systems on the link (without `autopilot_system_id`) refuse the flight rather than guess, s.
    pub autopilot_settle_s: f64,
    /// Implausible position reports in a row that abort the mission (RTL).
    pub max_implausible_positions: u32,
    /// What an interrupt commands while the vehicle is armed and ours.
    pub on_interrupt: OnInterrupt,
    /// Fault injection for drills and tests: the planner task hangs this many mission seconds
    /// in.
    pub stall_planner_after_s: Option<f64>,
}

impl Default for FlyConfig {
    fn default() -> Self {
        FlyConfig {
            identity: Identity {
                system_id: 1,
                component_id: 191,
            },
            flavour: None,
            stream_hz: 10.0,
            heartbeat_timeout_s: 3.0,
            heartbeat_back_s: 1.5,
            max_heartbeat_gap_s: 10.0,
            stall_timeout_s: 1.5,
            stall_give_up_factor: 3.0,
            command_timeout_s: 1.0,
            command_attempts: 5,
            command_retry_delay_s: 0.5,
            refusal_text_wait_s: 0.2,
            connect_timeout_s: 30.0,
            mode_timeout_s: 3.0,
            position_timeout_s: 5.0,
            ready_timeout_s: 180.0,
            telemetry_stale_s: 1.0,
            telemetry_hz: 20.0,
            finish: Finish::Land,
            start_tolerance_m: 25.0,
            offboard_prestream_s: 1.5,
            climb_mps: 10.0,
            takeoff_timeout_s: 180.0,
            mission_overrun_s: 120.0,
            land_timeout_s: 240.0,
            // The policies' fence braking is trained with the same keep-out.
            response_lag_s: FenceKeepOut::ONBOARD.lag_s,
            fence_margin_m: FenceKeepOut::ONBOARD.margin_m,
            max_bad_outputs: 3,
            autopilot_system_id: None,
            implausible_speed_mps: 150.0,
            implausible_jump_slack_m: 10.0,
            max_implausible_positions: 10,
            implausible_range_margin_m: 1_000.0,
            position_disagreement_m: 30.0,
            autopilot_settle_s: 1.5,
            on_interrupt: OnInterrupt::Hold,
            stall_planner_after_s: None,
        }
    }
}

/// The one rule for "this is the autopilot to fly with": a heartbeat of an ArduPilot or PX4
/// autopilot, of the wanted flavour and system id where they are set. The flight picks its
/// autopilot by it ([`super::shared`]) and a listening link pins its peer by it
/// ([`FlyConfig::peer_policy`]).
pub fn autopilot_of(
    system_id: u8,
    msg: &Msg,
    want: Option<Flavour>,
    want_system: Option<u8>,
) -> Option<Flavour> {
    let Msg::HEARTBEAT(hb) = msg else {
        return None;
    };
    Flavour::from_mav_autopilot(hb.autopilot as u8)
        .filter(|fl| want.is_none_or(|w| w == *fl) && want_system.is_none_or(|id| id == system_id))
}

impl FlyConfig {
    /// How a listening link picks its peer for this flight: the address the autopilot's first
    /// heartbeat came from ([`autopilot_of`]), then only that address.
    pub fn peer_policy(&self) -> PeerPolicy {
        let (want, want_system) = (self.flavour, self.autopilot_system_id);
        PeerPolicy::PinFirst(Box::new(move |h, m| {
            u8::try_from(h.system_id)
                .is_ok_and(|id| autopilot_of(id, m, want, want_system).is_some())
        }))
    }

    /// The safety supervisor's limits for a mission flown with these settings: the mission's
    /// kinematic limits and fence, the planner step as look-ahead plus the response lag, and
    /// the radio's power range below P_max.
    pub fn supervisor(&self, params: &MissionParams, env: &EnvConfig) -> SupervisorConfig {
        SupervisorConfig {
            limits: params.limits,
            fence: params.fence,
            margin_m: self.fence_margin_m,
            horizon_s: params.dt_s,
            lag_s: self.response_lag_s,
            tx_power_min_dbm: params.p_max_dbm - env.power_range_db,
            tx_power_max_dbm: params.p_max_dbm,
            max_bad_outputs: self.max_bad_outputs,
            airframe_a_max_mps2: None,
        }
    }

    /// A stream stopped for a stall this long ends the flight as `Stalled`, s.
    pub fn stall_give_up_s(&self) -> f64 {
        self.stall_give_up_factor * self.stall_timeout_s
    }
}

/// Everything a flight needs besides the link.
pub struct Mission {
    pub params: MissionParams,
    pub env: EnvConfig,
    pub gus_enu_m: Vec<Vector3<f64>>,
    /// The scenario's geodetic origin (`[geo]`).
    pub geo: GeoPoint,
    pub planner: Box<dyn Planner>,
    pub channel: Arc<dyn ChannelModel>,
    pub radio: Box<dyn Radio>,
    /// Journal the mission here ([`super::journal`]), step by step.
    pub journal: Option<std::path::PathBuf>,
    /// Resume the mission this journal tells of, taking over the airborne vehicle (its journal
    /// is appended to; `journal` is then ignored).
    pub resume: Option<super::journal::JournalState>,
}

impl std::fmt::Debug for Mission {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mission")
            .field("planner", &self.planner.name())
            .field("channel", &self.channel.name())
            .finish_non_exhaustive()
    }
}
