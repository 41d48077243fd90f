//! A trajectory as every planner produces and every scorer reads it: one point per step.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The UAV at the end of one step, and the transmit power it used during the step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    pub t_s: f64,
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_mps: Vector3<f64>,
    pub heading_rad: f64,
    pub pitch_rad: f64,
    pub tx_power_dbm: f64,
}

/// A flown or planned trajectory: one point per step of `dt_s`, the first at `t = dt_s`
/// (the start point itself, at t = 0, is the scenario's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub planner: String,
    pub dt_s: f64,
    pub points: Vec<TrajectoryPoint>,
}
