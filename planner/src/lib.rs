//! `planner`: the pure domain core of ckmpilot — no sockets, no async, no ML framework.
//!
//! Coordinates are ENU metres (x east, y north, z up) as in the paper; the UAV starts at
//! `(0, 0, H_min)`. Conversion to NED for MAVLink happens in the agent, in one place.
//!
//! # Layout
//! - [`a2g`]: the probabilistic A2G channel (paper eqs. 1–9): FSPL, LoS S-curve, rate, noise.
//! - [`bounds`]: a lower bound on mission time, for each plan's ratio to it.
//! - [`site`]: buildings, the spatial index and the exact segment–building LoS query;
//!   [`site::synthetic`] (ITU-R P.1410 city) and [`site::geojson`] (real footprints).
//! - [`diffraction`]: ITU-R P.526 knife-edge loss and the Deygout construction.
//! - [`shadowing`]: correlated log-normal shadowing over link end points.
//! - [`truth`]: the site-specific ground-truth channel every planner is scored by.
//! - [`kinematics`]: DCM, speed/acceleration limits, the flight-box geofence (eqs. 10–16).
//! - [`layouts`]: random GU layouts on the site (training) and held-out ones (evaluation).
//! - [`channel`]: the planning channel as a trait (A2G model, ground truth, later the CKM).
//! - [`env`]: the mission MDP (observation, action, association, reward, termination).
//! - [`evaluate`]: replaying any trajectory under the ground truth, with constraint margins.
//! - [`export`]: mission outputs (CSV, GeoJSON, QGC WPL, QGC .plan, summary.json).
//! - [`features`]: the CKM's input features, shared by training and onboard inference.
//! - [`model_card`]: the CKM model card, the contract between the exporter and the loader.
//! - [`policy_card`]: the same contract for the exported PPO policy.
//! - [`vec_env`]: many environments stepped together with rayon.
//! - [`planners`]: the planner trait, the mission loop and the hover-and-fly heuristic.
//! - [`scenario`]: mission scenarios in TOML, validated, built into a [`scenario::World`].
//! - [`geodesy`]: WGS-84 ⇄ local ENU.
//! - [`seed`]: deriving every RNG's seed from one `seed: u64`.
//! - [`service`]: service time of a hovering UAV sharing its bandwidth.

pub mod a2g;
pub mod bounds;
pub mod channel;
pub mod diffraction;
pub mod env;
pub mod evaluate;
pub mod export;
pub mod features;
pub mod geodesy;
pub mod kinematics;
pub mod layouts;
pub mod model_card;
pub mod planners;
pub mod policy_card;
pub mod scenario;
pub mod seed;
pub mod service;
pub mod shadowing;
pub mod site;
pub mod truth;
pub mod vec_env;
