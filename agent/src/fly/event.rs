//! What happened during a flight, as typed events; each prints (and serialises) as the line the
//! log shows.

use std::fmt;

use nalgebra::Vector3;

use crate::flavour::{Flavour, Mode};

/// One thing that happened in a flight.
#[derive(Debug, Clone, PartialEq)]
pub enum FlightEvent {
    /// The autopilot's first heartbeat: who it is.
    Autopilot {
        flavour: Flavour,
        system_id: u8,
        component_id: u8,
    },
    /// The autopilot is ready to fly (after waiting this long for it).
    Ready {
        waited_s: f64,
    },
    /// The autopilot has no EKF origin; the agent sets it to the scenario's `[geo]`.
    NoEkfOrigin,
    /// Where the EKF origin lies in the scenario's ENU frame.
    EkfOrigin {
        origin_enu_m: Vector3<f64>,
    },
    /// The autopilot's heartbeat shows a mode the agent asked for.
    ModeEntered(Mode),
    Armed,
    /// ArduPilot's NAV_TAKEOFF to this height, m.
    TakeoffTo {
        z_m: f64,
    },
    /// H_min reached (at this height, m): the mission starts.
    MissionStarts {
        z_m: f64,
    },
    /// No heartbeat for this long, s: the agent stopped commanding.
    HeartbeatLost {
        for_s: f64,
    },
    /// The heartbeat came back with the mode still the agent's.
    Resumed,
    /// Someone else changed the mode: the agent yields.
    ModeTaken {
        mode: Mode,
    },
    /// The heartbeat came back in a mode that is not the agent's: it yields.
    BackNotOurs {
        mode: Mode,
    },
    /// No fresh setpoint for this long, s: the stream stopped.
    PlannerStalled {
        for_s: f64,
    },
    /// A stalled planner produced a setpoint again.
    PlannerRecovered,
    /// The planner holds for stale telemetry: the stream pauses.
    TelemetryGap,
    /// A position report was not believed (the first of a streak).
    ImplausiblePosition {
        why: String,
    },
    /// Injected fault: the planner hangs from now on.
    PlannerHangs,
    /// The supervisor replaced an unusable output with a hold.
    SupervisorHold {
        reason: String,
    },
    /// The supervisor aborted the mission.
    SupervisorAbort {
        reason: String,
    },
    LandedAndDisarmed,
    /// The autopilot's parameter `param` limits the airframe below what the scenario asks.
    AirframeSlower {
        param: String,
        airframe: f64,
        scenario: f64,
        unit: String,
    },
    /// The journal could not be written: no more journal for this flight.
    JournalFailed {
        why: String,
    },
    /// The mission resumed from its journal at this mission time, s, with these GUs done.
    ResumedFromJournal {
        t_s: f64,
        gus_done: usize,
    },
    /// The vehicle achieves less acceleration than the scenario's a_max: the geofence now
    /// brakes by this, m/s².
    Braking {
        horizontal_mps2: f64,
        vertical_mps2: f64,
    },
    /// The supervisor's response lag: the setting plus the link's measured round trip, s.
    LookAhead {
        lag_s: f64,
        round_trip_s: f64,
    },
    /// An optional request (a telemetry rate) was refused or never acknowledged.
    OptionalRequestFailed {
        what: String,
        why: String,
    },
    /// The flight was interrupted (Ctrl-C, SIGTERM); what was done about it.
    Interrupted {
        action: String,
    },
}

impl fmt::Display for FlightEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FlightEvent::Autopilot {
                flavour,
                system_id,
                component_id,
            } => write!(
                f,
                "autopilot: {flavour} (system {system_id}, component {component_id})"
            ),
            FlightEvent::Ready { waited_s } => {
                write!(f, "autopilot ready (waited {waited_s:.1} s)")
            }
            FlightEvent::NoEkfOrigin => {
                f.write_str("the autopilot has no EKF origin: setting it to the scenario's [geo]")
            }
            FlightEvent::EkfOrigin { origin_enu_m: o } => write!(
                f,
                "EKF origin at ENU ({:.1}, {:.1}, {:.1}) m of the scenario origin",
                o.x, o.y, o.z
            ),
            FlightEvent::ModeEntered(mode) => write!(f, "mode {mode} entered"),
            FlightEvent::Armed => f.write_str("armed"),
            FlightEvent::TakeoffTo { z_m } => write!(f, "takeoff to {z_m:.0} m"),
            FlightEvent::MissionStarts { z_m } => write!(f, "at {z_m:.1} m: mission starts"),
            FlightEvent::HeartbeatLost { for_s } => write!(
                f,
                "autopilot heartbeat lost for {for_s:.1} s: stopped commanding"
            ),
            FlightEvent::Resumed => {
                f.write_str("autopilot heartbeat back, mode still ours: resuming")
            }
            FlightEvent::ModeTaken { mode } => write!(
                f,
                "mode changed to {mode} by someone else: yielding control"
            ),
            FlightEvent::BackNotOurs { mode } => {
                write!(f, "autopilot back in {mode}, not ours: yielding control")
            }
            FlightEvent::PlannerStalled { for_s } => write!(
                f,
                "planner stalled: no fresh setpoint for {for_s:.1} s, stream stopped (the autopilot's failsafe takes over)"
            ),
            FlightEvent::PlannerRecovered => f.write_str("planner recovered: streaming again"),
            FlightEvent::TelemetryGap => f.write_str("no telemetry: setpoint stream paused"),
            FlightEvent::ImplausiblePosition { why } => {
                write!(f, "position report not believed: {why}")
            }
            FlightEvent::PlannerHangs => f.write_str("fault injection: the planner hangs"),
            FlightEvent::SupervisorHold { reason } => write!(f, "supervisor hold: {reason}"),
            FlightEvent::SupervisorAbort { reason } => write!(f, "supervisor abort: {reason}"),
            FlightEvent::LandedAndDisarmed => f.write_str("landed and disarmed"),
            FlightEvent::AirframeSlower {
                param,
                airframe,
                scenario,
                unit,
            } => write!(
                f,
                "warning: {param} limits the airframe to {airframe:.1} {unit}, the scenario asks {scenario:.1} {unit}: the planner's setpoints will not be flown as planned (the fence brakes by the airframe's limit)"
            ),
            FlightEvent::JournalFailed { why } => write!(f, "journal stopped: {why}"),
            FlightEvent::ResumedFromJournal { t_s, gus_done } => write!(
                f,
                "resuming the journaled mission at {t_s:.1} s with {gus_done} GUs served"
            ),
            FlightEvent::Braking {
                horizontal_mps2,
                vertical_mps2,
            } => write!(
                f,
                "the vehicle achieves {horizontal_mps2:.1} m/s² horizontally and {vertical_mps2:.1} m/s² vertically: the fence brakes by that"
            ),
            FlightEvent::LookAhead {
                lag_s,
                round_trip_s,
            } => write!(
                f,
                "the supervisor allows {lag_s:.2} s of response lag (link round trip {round_trip_s:.2} s)"
            ),
            FlightEvent::OptionalRequestFailed { what, why } => {
                write!(f, "optional request for {what} failed ({why}); going on")
            }
            FlightEvent::Interrupted { action } => write!(f, "interrupted: {action}"),
        }
    }
}

/// Serialised as its log line (the flight report's `events` as before they were typed).
impl serde::Serialize for FlightEvent {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_print_as_the_log_lines() {
        let e = FlightEvent::EkfOrigin {
            origin_enu_m: Vector3::new(1.0, -2.26, 0.0),
        };
        assert_eq!(
            e.to_string(),
            "EKF origin at ENU (1.0, -2.3, 0.0) m of the scenario origin"
        );
        assert_eq!(
            FlightEvent::ModeEntered(Mode::Guided).to_string(),
            "mode Guided entered"
        );
        assert_eq!(
            serde_json::to_string(&FlightEvent::HeartbeatLost { for_s: 3.04 }).expect("json"),
            "\"autopilot heartbeat lost for 3.0 s: stopped commanding\""
        );
    }
}
