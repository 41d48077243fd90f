//! PPO for the trajectory policy (the paper's Algorithm 3), built up piece by piece.
//!
//! # Layout
//! - [`gae`]: generalised advantage estimation over time-major rollouts, with truncation
//!   bootstrapped from the value of the true next state.
//! - [`normalize`]: running observation statistics, saved with the policy.

pub mod gae;
pub mod normalize;
