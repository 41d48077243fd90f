//! `agent`: the onboard side of ckmpilot. Must not depend on the training framework.
//!
//! # Layout
//! Bottom up: small shared types, then the pure logic, then the I/O edges, then orchestration.
//! Module dependencies point one way (`scripts/module-deps.py agent` checks it).
//!
//! Shared types and rules (no I/O):
//! - [`named`]: enumerations chosen by name ([`named::Named`]: parse, list, describe); the
//!   binary builds its command-line choices from it.
//! - [`frame`]: the one place where ENU meets NED (positions, velocities, yaw).
//! - [`flavour`]: ArduPilot and PX4 — MAV_AUTOPILOT numbers, mode numbers, DO_SET_MODE params
//!   (also the QGC `firmwareType` of `ckmpilot plan`).
//! - [`stats`]: the percentile rule (flight summary, `ckmpilot bench`).
//! - [`controller`]: the mission controller, a plain `step(view) -> setpoint` (observation,
//!   planner, DCM velocity, Serving → Returning → Arrived).
//! - [`response`]: the acceleration the vehicle really achieves (the fence brakes by it).
//! - [`supervisor`]: the safety supervisor every setpoint passes through (speed, acceleration,
//!   geofence braking, power; holds and aborts on bad outputs).
//! - [`fly::authority`]: who commands the vehicle, a state machine stepped with the heartbeat's
//!   age and mode (lost → suspend, back → resume, someone else's mode → yield).
//! - [`radio`]: the payload radio (transmit power in, acknowledged bits out).
//!
//! I/O edges:
//! - [`link`]: the vehicle link — MAVLink 2 over UDP (our socket: one pinned peer, each datagram
//!   scanned by [`link::wire`]) or TCP, signing checked, everything refused counted, and the
//!   in-process pair; [`mavmsg`]: every MAVLink frame the agent and the simulator build.
//! - [`fly`]: the flight over any [`link::VehicleLink`]: its tasks (reader, heartbeat, setpoint
//!   streamer) in one `JoinSet`, commands with their COMMAND_ACK, the sequence connect → origin
//!   → takeoff → mission → land, the mission loop, typed [`fly::FlightEvent`]s and the report;
//!   `fly(link, mission, cfg, shutdown)`, every timeout a [`fly::FlyConfig`] field; the
//!   interrupt (shutdown → safe mode), the [`fly::journal`] and the resume.
//! - [`sim`]: the simulated autopilot ([`sim::vehicle`]: the aircraft and its rules; fault
//!   injection and its text forms in [`sim::Faults`] and friends; [`sim::proxy`]: a hostile
//!   relay for the fault harness).
//! - [`ckm`], [`policy`]: the exported CKM and PPO policy (ONNX, run by tract), from the
//!   `inference` crate.
//!
//! Orchestration:
//! - [`setup`]: wiring shared by the CLI and tests — the planner and planning channel by name,
//!   a [`fly::Mission`] from a world, the simulator's settings, loopback pairs, the
//!   virtual-clock runtime.
//! - [`plan`]: the dry run behind `ckmpilot plan` (plan, fly against the truth, score, write).
//! - [`bench`]: control-step latency, stream jitter (also under a flood) and the decoder fuzz run
//!   (`ckmpilot bench`).
//! - [`drill`]: the fault matrix, each flight judged by the simulator's record (`ckmpilot drill`).
//! - [`survey`]: the scenario survey (coverage and a single-hover plan).
//! - [`plot`]: the mission picture (SVG).
//!
//! The `ckmpilot` binary (`src/bin/ckmpilot/`, one file per subcommand) is the only place the
//! command line (`clap`) and `anyhow` appear (besides tests); its defaults come from the library's `Default`
//! impls.

pub mod bench;
pub mod drill;
pub use inference::{ckm, policy};
pub mod controller;
pub mod flavour;
pub mod fly;
pub mod frame;
pub mod link;
pub mod mavmsg;
/// Enumerations chosen by name (moved to the planner, shared with the Python package).
pub use planner::named;
pub mod plan;
pub mod plot;
pub mod radio;
pub mod response;
pub mod setup;
pub mod sim;
pub mod stats;
pub mod supervisor;
pub mod survey;
