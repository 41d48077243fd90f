//! The flight: connect to the autopilot, take control, take off, run the mission loop, fly back
//! and land. Generic over [`VehicleLink`], so the same loop flies a real autopilot over UDP, the
//! simulated one over UDP loopback, and the simulated one in process (dry runs).
//!
//! # Tasks
//! All in one [`tokio::task::JoinSet`] owned by the flight: when [`fly`] returns, is dropped
//! or its shutdown future fires, they are aborted.
//! - reader and receiver ([`tasks`], filing in [`shared`]): every frame from the link into the
//!   shared state (only the autopilot's system/component once it is known);
//! - heartbeat: our HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID);
//! - streamer: at `stream_hz` (≥ 10 Hz) re-sends the latest setpoint — unless it is older than
//!   `stall_timeout_s` (the planner stalled: streaming stops so the autopilot's own failsafe takes
//!   over; a stale velocity is never replayed) or we do not hold authority;
//! - main ([`sequence`], [`mission_loop`]): the sequence below; every planner step `dt`, radio →
//!   controller → supervisor on the blocking pool, publishing a fresh setpoint with its time;
//!   and the authority watch ([`authority`], a pure state machine): autopilot heartbeat lost for
//!   `heartbeat_timeout_s` → stop commanding; back with our mode → resume; any mode we did not
//!   ask for → yield for good (never fight the pilot or a failsafe).
//!
//! # Sequence
//! heartbeat (gathered 1.5 s: one autopilot only, unless its system id is given) → flavour →
//! telemetry intervals (optional) → the airframe's speed/acceleration parameters → EKF origin
//! (read it, or set it to the scenario's
//! `[geo]` with SET_GPS_GLOBAL_ORIGIN) → ArduPilot: GUIDED, arm, NAV_TAKEOFF to H_min;
//! PX4: stream a hold for 1.5 s, OFFBOARD, arm, climb by velocity → mission → back at the start →
//! LAND or RTL → disarmed. A mode counts as entered only once the autopilot's HEARTBEAT shows it.
//! Commands ([`command`]) retry until their COMMAND_ACK; every wait is a [`FlyConfig`] field.
//! Every mission step is journaled ([`journal`]); `Mission::resume` replaces start position and
//! take-off by taking over the airborne vehicle (`resume`) and goes on from the journal.
//! The shutdown future (Ctrl-C, SIGTERM in the binary) ends the sequence wherever it is and
//! [`interrupt`] makes the vehicle safe: a zero-velocity setpoint, then the
//! [`OnInterrupt`] mode (LOITER/HOLD, RTL or LAND) if it is armed and ours, and the report.

pub mod authority;
mod command;
mod config;
mod error;
mod event;
mod flight;
mod interrupt;
pub mod journal;
mod mission_loop;
pub mod plausibility;
mod ready;
mod report;
mod resume;
mod sequence;
mod shared;
mod tasks;

use std::future::Future;
use std::sync::Arc;

pub use command::result_name;
pub use config::{Finish, FlyConfig, Mission, OnInterrupt};
pub use error::FlyError;
pub use event::FlightEvent;
pub use report::{FlightReport, FlownStep, Outcome, Progress, ProgressFn, landed_outcome};

use crate::link::VehicleLink;
use flight::Flight;
use report::ReportMeta;

/// Flies `mission` over `link` until it ends or `shutdown` completes; either way every task of
/// the flight is stopped. On `shutdown` the mission stops, an armed vehicle that is ours is put
/// in the [`OnInterrupt`] mode, and the report says [`Outcome::Interrupted`]. Errors are
/// failures to start or to command; a pilot taking over is an [`Outcome`], not an error.
pub async fn fly<L: VehicleLink>(
    link: Arc<L>,
    mission: Mission,
    cfg: FlyConfig,
    shutdown: impl Future,
) -> Result<FlightReport, FlyError> {
    fly_with_progress(link, mission, cfg, None, shutdown).await
}

/// [`fly`], calling `progress` as the flight goes.
pub async fn fly_with_progress<L: VehicleLink>(
    link: Arc<L>,
    mission: Mission,
    cfg: FlyConfig,
    progress: Option<ProgressFn>,
    shutdown: impl Future,
) -> Result<FlightReport, FlyError> {
    let meta = ReportMeta {
        planner: mission.planner.name().to_owned(),
        planning_channel: mission.channel.name().to_owned(),
        radio: mission.radio.name().to_owned(),
        gus: mission.gus_enu_m.len(),
    };
    let journal = match (&mission.resume, &mission.journal) {
        (Some(r), _) => Some(journal::Journal::append_to(&r.path)?),
        (None, Some(path)) => Some(journal::Journal::create(
            path,
            &journal::JournalHeader::of(&mission.params, &mission.gus_enu_m, &meta.planner),
        )?),
        (None, None) => None,
    };
    // Positions beyond the geofence's farthest corner (from the scenario origin, near the EKF
    // origin) plus a margin cannot be this mission's.
    let f = &mission.params.fence;
    let corner = |k: usize| f.min_enu_m[k].abs().max(f.max_enu_m[k].abs());
    let max_range_m =
        (0..3).map(|k| corner(k).powi(2)).sum::<f64>().sqrt() + cfg.implausible_range_margin_m;
    let mut flight = Flight::new(link, cfg, progress, meta, max_range_m);
    flight.journal = std::sync::Mutex::new(journal);
    tokio::select! {
        r = flight.run(mission) => return r,
        _ = shutdown => {}
    }
    Ok(flight.interrupt().await)
    // `flight` drops here, and its JoinSet aborts the tasks.
}

#[cfg(test)]
mod tests;
