//! PPO for the trajectory policy (the paper's Algorithm 3).
//!
//! # Layout
//! - [`gae`]: generalised advantage estimation over time-major rollouts, with truncation
//!   bootstrapped from the value of the true next state.
//! - [`normalize`]: running observation statistics, saved with the policy.
//! - [`layer`]: the orthogonally initialised linear layer.
//! - [`set_encoder`]: the permutation-invariant GU encoder (Deep Sets) and its tied
//!   observation statistics.
//! - [`net`]: the Gaussian actor-critic (burn), flat or over the set encoder.
//! - [`tensors`]: host vectors to tensors and back, global gradient-norm clipping.
//! - [`config`]: PPO's settings ([`config::PpoConfig`], CleanRL's defaults).
//! - [`checkpoint`]: weights, Adam state and statistics saved and restored.
//! - [`log`]: the figures of each update, as `train_log.csv` rows, and the rows read back.
//! - [`demos`]: demonstrations for behaviour cloning (an expert planner flown through the
//!   policy's actions).
//! - [`train`]: the loop: rollouts over random GU layouts, GAE, the clipped-surrogate update and
//!   the logged figures.
//! - [`bc`]: behaviour cloning on the trainer (before PPO, and as a decaying loss term).
//! - `anchor`: the cloned policy kept frozen, and the constant pull toward it on PPO's states.
//! - [`eval`]: the trained policy as a planner, and whole-mission outcomes.
//! - [`export`]: the deterministic policy as ONNX with its card.
//! - [`session`]: a whole `train-policy` run (logs, validation, checkpoints, export).
//! - [`compare`]: the held-out comparison behind `eval-policy`.

mod anchor;
mod batch;
pub mod bc;
pub mod checkpoint;
pub mod compare;
pub mod config;
pub mod demos;
pub mod eval;
pub mod export;
pub mod gae;
pub mod layer;
pub mod log;
pub mod net;
pub mod normalize;
mod optimise;
pub mod session;
pub mod set_encoder;
pub mod tensors;
pub mod train;
