//! `agent`: the onboard side of ckmpilot. Must not depend on the training framework.
//!
//! # Layout
//! - [`fly`]: the flight (connect, take control, take off, mission loop, return, land) over any
//!   [`link::VehicleLink`].
//! - [`controller`]: the mission controller, a plain `step(view) -> setpoint` (no I/O).
//! - [`supervisor`]: the safety supervisor every setpoint passes through.
//! - [`link`]: the vehicle link: MAVLink 2 over UDP/TCP (with signing) and the in-process pair.
//! - [`mavmsg`]: MAVLink ids and message constructors shared by the agent and the simulator.
//! - [`flavour`]: ArduPilot and PX4 mode numbers and mode-change commands.
//! - [`frame`]: the one place where ENU meets NED.
//! - [`radio`]: the payload radio (transmit power in, acknowledged bits out).
//! - [`setup`]: wiring shared by the CLI and tests (mission from a world, loopback pairs).
//! - [`sim`]: the simulated autopilot ([`sim::vehicle`]: the aircraft and its rules).
//! - [`bench`]: control-step latency and stream jitter (`ckmpilot bench`).
//! - [`ckm`], [`policy`]: the exported CKM and PPO policy (ONNX, run by tract), from the
//!   `inference` crate.
//! - [`survey`]: the scenario survey (coverage and a single-hover plan).
//! - [`plan`]: the dry run behind `ckmpilot plan` (plan, fly against the truth, score, write).
//! - [`plot`]: the mission picture (SVG).

pub mod bench;
pub use inference::{ckm, policy};
pub mod controller;
pub mod flavour;
pub mod fly;
pub mod frame;
pub mod link;
pub mod mavmsg;
pub mod plan;
pub mod plot;
pub mod radio;
pub mod setup;
pub mod sim;
pub mod supervisor;
pub mod survey;
