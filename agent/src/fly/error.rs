//! Why a flight could not go on.

use crate::flavour::Flavour;
use crate::link::LinkError;

/// Why a flight could not go on (a pilot taking over is an outcome, not an error).
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error(
        "no autopilot heartbeat within {0:.0} s (is the autopilot on the link, and is it ArduPilot or PX4?)"
    )]
    NoHeartbeat(f64),
    #[error(
        "several autopilots on the link (system ids {}): give the one to fly with (--autopilot-sysid)",
        .0.iter().map(u8::to_string).collect::<Vec<_>>().join(", ")
    )]
    SeveralAutopilots(Vec<u8>),
    #[error("the autopilot is {found}, but --autopilot says {expected}")]
    FlavourMismatch { expected: Flavour, found: Flavour },
    #[error("command {command} was refused: {result}{}", text.as_ref().map(|t| format!(" ({t})")).unwrap_or_default())]
    CommandFailed {
        command: String,
        result: String,
        text: Option<String>,
    },
    #[error("command {command}: no COMMAND_ACK after {attempts} attempts of {timeout_s:.1} s")]
    CommandTimeout {
        command: String,
        attempts: u32,
        timeout_s: f64,
    },
    #[error(
        "the autopilot did not enter {wanted} within {timeout_s:.1} s (heartbeat shows {shown})"
    )]
    ModeNotEntered {
        wanted: String,
        shown: String,
        timeout_s: f64,
    },
    #[error("EKF origin: {0}")]
    Origin(String),
    #[error("no LOCAL_POSITION_NED from the autopilot within {0:.0} s")]
    NoPosition(f64),
    #[error("the autopilot was not ready within {waited_s:.0} s: still waiting for {missing}")]
    NotReady { waited_s: f64, missing: String },
    #[error(
        "the vehicle is {distance_m:.0} m from the scenario's start (at most {tolerance_m:.0} m allowed)"
    )]
    StartTooFar { distance_m: f64, tolerance_m: f64 },
    #[error("takeoff did not reach {target_m:.0} m within {timeout_s:.0} s (at {reached_m:.1} m)")]
    Takeoff {
        target_m: f64,
        reached_m: f64,
        timeout_s: f64,
    },
    /// The supervisor refused the PX4 climb setpoint.
    #[error("supervisor: climb rejected: {0}")]
    ClimbRejected(String),
    /// The planner step's blocking task panicked or was cancelled.
    #[error("planner step failed: {0}")]
    PlannerStep(#[source] tokio::task::JoinError),
    /// The planner's state did not come back from its step.
    #[error("the planner state was lost")]
    PlannerLost,
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error(transparent)]
    Journal(#[from] super::journal::JournalError),
    /// `--resume` found the vehicle in no state to take over.
    #[error("cannot resume the mission: {0}")]
    ResumeRefused(String),
}
