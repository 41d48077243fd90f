//! What a flight tells its caller: the progress as it flies and the report at the end.

use std::sync::Arc;

use nalgebra::Vector3;
use serde::Serialize;

use planner::evaluate::ConstraintMargins;
use planner::mission::{MissionParams, gu_finished, is_home};

use crate::controller::Phase;
use crate::flavour::Flavour;
use crate::link::LinkStats;
use crate::supervisor::{Clamps, Setpoint, SupervisorStats};

use super::event::FlightEvent;

/// How a flight ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Outcome {
    /// The mission's success rule held ([`landed_outcome`]): every payload delivered, back at
    /// the start by T_max, landed there (or RTL done).
    Completed,
    /// Flown and landed, but the mission's success rule does not hold (GUs unserved when T_max
    /// ran out, back too late, or landed away from the start).
    Incomplete { reason: String },
    /// The pilot (or an autopilot failsafe) changed the mode: we stopped commanding.
    Yielded { mode: String, at_s: f64 },
    /// The supervisor aborted the mission to RTL.
    Aborted { reason: String },
    /// The planner stalled and the stream was stopped; the autopilot's failsafe took over.
    Stalled { at_s: f64 },
    /// Timed out waiting for the vehicle to land.
    LandTimeout,
    /// Interrupted (Ctrl-C, SIGTERM) `at_s` after connecting; `action`: what was commanded
    /// and whether the autopilot acknowledged it.
    Interrupted { at_s: f64, action: String },
}

impl Outcome {
    /// The exit code of `ckmpilot fly` (and `demo`) for this outcome: 0 only for `Completed`.
    pub fn exit_code(&self) -> u8 {
        match self {
            Outcome::Completed => 0,
            Outcome::Yielded { .. } => 3,
            Outcome::Aborted { .. } | Outcome::Stalled { .. } | Outcome::LandTimeout => 4,
            Outcome::Incomplete { .. } => 5,
            Outcome::Interrupted { .. } => 6,
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outcome::Completed => write!(f, "completed"),
            Outcome::Incomplete { reason } => write!(f, "not completed: {reason}"),
            Outcome::Yielded { mode, at_s } => {
                write!(f, "yielded to {mode} {at_s:.1} s after connecting")
            }
            Outcome::Aborted { reason } => write!(f, "aborted: {reason}"),
            Outcome::Stalled { at_s } => write!(f, "planner stalled at {at_s:.1} s"),
            Outcome::LandTimeout => write!(f, "timed out waiting for the landing"),
            Outcome::Interrupted { at_s, action } => {
                write!(f, "interrupted {at_s:.1} s after connecting; {action}")
            }
        }
    }
}

/// The outcome of a flight whose mission loop ended by itself and whose vehicle then landed:
/// `Completed` only by the mission's own success rule, the one `ckmpilot plan` scores with
/// ([`planner::evaluate::evaluate`]): every GU finished ([`gu_finished`]), back at the start
/// ([`is_home`]) by T_max, and landed within the return radius of the start (horizontally);
/// otherwise `Incomplete`, saying why. `landed_enu_m`: the position telemetry after landing.
pub fn landed_outcome(
    delivered_bits: &[f64],
    params: &MissionParams,
    return_radius_m: f64,
    arrived_at_s: Option<f64>,
    landed_enu_m: Option<Vector3<f64>>,
) -> Outcome {
    let n = delivered_bits.len();
    let done = delivered_bits
        .iter()
        .filter(|d| gu_finished(**d, params.payload_bits))
        .count();
    let start = params.start_enu_m;
    let reason = if done < n {
        format!("{done} of {n} GUs received their payload")
    } else if let Some(t) = arrived_at_s {
        if t > params.t_max_s + ConstraintMargins::TOLERANCE {
            format!(
                "back at the start at {t:.1} s, after T_max = {:.1} s",
                params.t_max_s
            )
        } else {
            match landed_enu_m {
                None => "no position telemetry after landing".to_owned(),
                Some(q) if !is_home(&Vector3::new(q.x, q.y, start.z), &start, return_radius_m) => {
                    format!(
                        "landed {:.0} m from the start (return radius {return_radius_m:.0} m)",
                        (q - start).xy().norm()
                    )
                }
                Some(_) => return Outcome::Completed,
            }
        }
    } else {
        "never back at the start".to_owned()
    };
    Outcome::Incomplete { reason }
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
    /// Position reports not believed (implausible: NaN, too fast, a jump).
    pub implausible_positions: u64,
    pub planner: String,
    pub planning_channel: String,
    pub radio: String,
}

/// What the mission loop has flown so far, kept in the flight's shared state so that a report
/// can be written at any moment (an interrupt included).
#[derive(Debug, Clone, Default)]
pub(super) struct MissionRecord {
    pub steps: Vec<FlownStep>,
    pub delivered_bits: Vec<f64>,
    pub gus_done: usize,
    /// Mission time every payload was complete, s.
    pub payload_at: Option<f64>,
    /// Mission time back at the start, s.
    pub arrived_at: Option<f64>,
    pub supervisor: SupervisorStats,
}

impl MissionRecord {
    pub fn new(gus: usize) -> Self {
        MissionRecord {
            delivered_bits: vec![0.0; gus],
            ..MissionRecord::default()
        }
    }

    /// Files one flown step: its delivery becomes the mission's.
    pub fn push(&mut self, step: FlownStep) {
        self.delivered_bits.clone_from(&step.delivered_bits);
        self.gus_done = step.gus_done;
        self.steps.push(step);
    }
}

/// What the report says about the mission itself, taken when the flight starts.
#[derive(Debug, Clone)]
pub(super) struct ReportMeta {
    pub planner: String,
    pub planning_channel: String,
    pub radio: String,
    pub gus: usize,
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

#[cfg(test)]
mod tests {
    use super::*;
    use planner::scenario::Scenario;

    #[test]
    fn only_the_missions_success_rule_completes_a_landed_flight() {
        let world = Scenario::paper().build().expect("paper world");
        let p = MissionParams::from_world(&world);
        let r = world.scenario.env.return_radius_m;
        let all = vec![p.payload_bits; 3];
        let home = Vector3::new(p.start_enu_m.x + 3.0, p.start_enu_m.y, 0.0);
        let outcome = |d: &[f64], at: Option<f64>, landed: Option<Vector3<f64>>| {
            landed_outcome(d, &p, r, at, landed)
        };
        assert_eq!(outcome(&all, Some(60.0), Some(home)), Outcome::Completed);
        let why = |o: Outcome| match o {
            Outcome::Incomplete { reason } => reason,
            other => panic!("{other:?}"),
        };
        // T_max ran out with GUs unserved (the UAV still flew home).
        let some = [p.payload_bits, 0.3 * p.payload_bits, p.payload_bits];
        assert_eq!(
            why(outcome(&some, Some(60.0), Some(home))),
            "2 of 3 GUs received their payload"
        );
        assert!(why(outcome(&all, Some(p.t_max_s + 5.0), Some(home))).contains("after T_max"));
        assert_eq!(
            why(outcome(&all, None, Some(home))),
            "never back at the start"
        );
        let away = Vector3::new(p.start_enu_m.x + 620.0, p.start_enu_m.y, 0.0);
        assert!(why(outcome(&all, Some(60.0), Some(away))).starts_with("landed 620 m"));
        assert!(why(outcome(&all, Some(60.0), None)).contains("no position"));
    }
}
