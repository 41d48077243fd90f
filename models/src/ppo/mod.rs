//! PPO for the trajectory policy (the paper's Algorithm 3).
//!
//! # Layout
//! - [`gae`]: generalised advantage estimation over time-major rollouts, with truncation
//!   bootstrapped from the value of the true next state.
//! - [`normalize`]: running observation statistics, saved with the policy.
//! - [`net`]: the Gaussian actor-critic (burn).
//! - [`train`]: rollouts over random GU layouts and the clipped-surrogate update.
//! - [`eval`]: the trained policy as a planner, and whole-mission outcomes.
//! - [`export`]: the deterministic policy as ONNX with its card.
//! - [`session`]: a whole `train-policy` run (logs, validation, checkpoints, export).
//! - [`compare`]: the held-out comparison behind `eval-policy`.

pub mod compare;
pub mod eval;
pub mod export;
pub mod gae;
pub mod net;
pub mod normalize;
pub mod session;
pub mod train;
