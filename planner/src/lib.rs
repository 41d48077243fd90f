//! `planner`: the pure domain core of ckmpilot — no sockets, no async, no ML framework.
//!
//! Coordinates are ENU metres (x east, y north, z up) as in the paper; the UAV starts at
//! `(0, 0, H_min)`. Conversion to NED for MAVLink happens in the agent, in one place.
//!
//! # Layout
//! Modules are listed bottom up: each uses only modules above it in this list
//! (`scripts/module-deps.py` checks that no two modules use each other).
//!
//! **Physics** (no mission notions):
//! - [`a2g`]: the probabilistic A2G channel (paper eqs. 1–9): FSPL, LoS S-curve, rate, noise.
//! - [`kinematics`]: DCM and velocity ⇄ heading/pitch ([`kinematics::heading_pitch_of`]),
//!   speed/acceleration limits, the flight-box geofence (eqs. 10–16), rest-to-rest travel time
//!   and the two braking rules ([`kinematics::max_approach_speed_mps`] for discrete steps,
//!   [`kinematics::max_speed_towards_wall`] for the onboard supervisor).
//! - [`diffraction`]: ITU-R P.526 knife-edge loss and the Deygout construction.
//! - [`shadowing`]: correlated log-normal shadowing over link end points.
//! - [`service`]: the equal bandwidth share and the service time of a hovering UAV.
//! - [`geodesy`]: WGS-84 ⇄ local ENU. [`seed`]: deriving every RNG's seed from one `seed: u64`.
//!
//! **The site and its channels**:
//! - [`site`]: buildings, the spatial index and the exact segment–building LoS query;
//!   [`site::synthetic`] (ITU-R P.1410 city) and [`site::geojson`] (real footprints).
//! - [`truth`]: the site-specific ground-truth channel every planner is scored by.
//! - [`features`]: the CKM's input features, shared by training and onboard inference.
//! - [`channel`]: the planning channel as a trait (A2G model, ground truth; the CKM in
//!   `inference`).
//!
//! **The mission** (the paper's section III):
//! - [`mission`]: the mission constants, the action space and its mapping ([`mission::map_action`],
//!   13c/13h, and its inverse), association and delivery ([`mission::deliver_step`], 13i–13k),
//!   the planner contract ([`mission::Planner`]), and the rules "a GU is finished"
//!   ([`mission::gu_finished`], its tolerance [`mission::PAYLOAD_TOLERANCE_BITS`]), "back at
//!   the start" ([`mission::is_home`]), "mission complete" ([`mission::mission_complete`]) and
//!   "the target" ([`mission::target_gu`], by a [`mission::TargetRule`]).
//! - [`tour`]: service points covering the GUs and the tour through them (the hover-and-fly
//!   planners' geometry), and the visit ranks the tour target follows.
//! - [`trajectory`]: a trajectory, one point per step.
//! - [`manoeuvre`]: fly to a point and stop there ([`manoeuvre::fly_towards`]), hover.
//! - [`homeward`]: would the flight home, without hovering, deliver the rest
//!   ([`homeward::way_home_finishes`])?
//! - [`obs`]: the observation layout ([`obs::ObsSpec`], versioned) and its one builder.
//! - [`reward`]: the reward weights, the shaping potential and the per-step reward (r1–r4).
//! - [`policy_actions`]: how a learned policy's action is read (relative heading, fence braking,
//!   stall guard, automatic and early return), for training, evaluation and flight;
//!   [`policy_driver`]: the runner that applies it step by step, with the stall guard.
//! - [`env`]: the mission MDP (state, step, termination) over any planning channel.
//! - [`vec_env`]: many environments stepped together with rayon.
//! - [`layouts`]: random GU layouts on the site (training) and held-out ones (evaluation).
//! - [`scenario`]: mission scenarios in TOML, validated, built into a [`scenario::World`] (and
//!   the environment of a world).
//! - [`rollout`]: running a planner through the environment ([`rollout::run_mission`]).
//! - [`planners`]: the non-learned planners ([`planners::heuristic`]).
//! - [`stop_pool`]: training layouts planned ahead with the closed tour's stops (the stops
//!   target's training layouts).
//! - [`evaluate`]: replaying any trajectory under the ground truth, with constraint margins.
//! - [`bounds`]: a lower bound on mission time, for each plan's ratio to it.
//! - [`model_card`], [`policy_card`]: the contracts between the exporters and the loaders of the
//!   CKM and the PPO policy.
//! - [`export`]: mission outputs (CSV, GeoJSON, QGC WPL, QGC .plan, summary.json).
//!
//! There is no I/O edge here beyond reading scenario and GeoJSON files ([`scenario`],
//! [`site::geojson`]) and the writers of [`export`], which return text for the caller to write.

pub mod a2g;
pub mod bounds;
pub mod channel;
pub mod diffraction;
pub mod env;
pub mod evaluate;
pub mod export;
pub mod features;
pub mod geodesy;
pub mod homeward;
pub mod kinematics;
pub mod layouts;
pub mod manoeuvre;
pub mod mission;
pub mod model_card;
pub mod named;
pub mod obs;
pub mod planners;
pub mod policy_actions;
pub mod policy_card;
pub mod policy_driver;
pub mod reward;
pub mod rollout;
pub mod scenario;
pub mod seed;
pub mod service;
pub mod shadowing;
pub mod site;
pub mod stop_pool;
pub mod tour;
pub mod trajectory;
pub mod truth;
pub mod vec_env;
