//! `models`: offline training for ckmpilot. Only this crate depends on the training framework.
//!
//! # Layout
//! - [`dataset`]: site-specific channel datasets (uniform or measurement flights) with a split by
//!   flight or region, as CSV.
//! - [`baselines`]: A2G preset, A2G least-squares fit, kNN; the accuracy metrics.
//! - [`ckm`]: the basic, KF and KD CKM networks (burn, flex backend) and their training.
//! - [`onnx`]: a small ONNX writer over tract's prost types, and a tract runner.
//! - [`ckm_export`]: a trained CKM as ONNX (normalisation inside, BatchNorm folded) + model card.
//! - [`kriging`]: the ordinary-Kriging baseline (exponential covariance, subsample).
//! - [`plots`]: the radar chart and learning curves (SVG).
//! - [`ppo`]: PPO for the trajectory policy: training, evaluation, export.
//! - [`report`]: the CKM comparison report (JSON and markdown).
//! - [`bench`]: throughput benchmarks printed by `ckmpilot-train bench`.

pub mod baselines;
pub mod bench;
pub mod ckm;
pub mod ckm_export;
pub mod dataset;
pub mod kriging;
pub mod onnx;
pub mod plots;
pub mod ppo;
pub mod report;
