//! What a flight tells its caller: the progress as it flies and the report at the end.

use std::sync::Arc;

use nalgebra::Vector3;
use serde::Serialize;

use crate::controller::Phase;
use crate::flavour::Flavour;
use crate::link::LinkStats;
use crate::supervisor::{Clamps, Setpoint, SupervisorStats};

use super::event::FlightEvent;

/// How a flight ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Outcome {
    /// Every payload delivered, back at the start, landed (or RTL done).
    Completed,
    /// The pilot (or an autopilot failsafe) changed the mode: we stopped commanding.
    Yielded { mode: String, at_s: f64 },
    /// The supervisor aborted the mission to RTL.
    Aborted { reason: String },
    /// The planner stalled and the stream was stopped; the autopilot's failsafe took over.
    Stalled { at_s: f64 },
    /// Timed out waiting for the vehicle to land.
    LandTimeout,
}

/// One planner step as flown.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlownStep {
    pub t_s: f64,
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_mps: Vector3<f64>,
    pub setpoint: Setpoint,
    /// Which supervisor limits shaped the setpoint.
    pub clamps: Clamps,
    pub phase: Phase,
    pub gus_done: usize,
    /// Cumulative bits each GU has acknowledged, as of this step.
    pub delivered_bits: Vec<f64>,
    /// Which GUs were associated over the interval that ended at this step.
    pub associated: Vec<bool>,
}

/// What happened in a flight.
#[derive(Debug, Clone, Serialize)]
pub struct FlightReport {
    pub flavour: Option<Flavour>,
    pub outcome: Outcome,
    /// Mission start (after takeoff) to back at the start, s.
    pub mission_time_s: Option<f64>,
    /// Mission start to the last payload delivered, s.
    pub payload_complete_s: Option<f64>,
    pub delivered_bits: Vec<f64>,
    pub gus_done: usize,
    pub steps: Vec<FlownStep>,
    pub setpoints_sent: u64,
    /// Intervals between consecutive setpoint sends, s.
    pub stream_intervals_s: Vec<f64>,
    pub supervisor: SupervisorStats,
    pub link: LinkStats,
    /// (seconds since connect, what happened).
    pub events: Vec<(f64, FlightEvent)>,
    pub suspensions: u32,
    pub planner: String,
    pub planning_channel: String,
    pub radio: String,
}

/// The progress a caller can show.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Progress {
    pub stage: String,
    pub mission_t_s: f64,
    pub gus_done: usize,
    pub gus: usize,
    pub pos_enu_m: Vector3<f64>,
    pub tx_power_dbm: f64,
}

/// A progress callback.
pub type ProgressFn = Arc<dyn Fn(&Progress) + Send + Sync>;
