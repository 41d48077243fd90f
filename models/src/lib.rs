//! `models`: offline training for ckmpilot. Only this crate depends on the training framework.
//!
//! # Layout
//! Bottom up: each module uses only modules listed above it (and the `planner` and `inference`
//! crates); `scripts/module-deps.py` checks there is no cycle.
//! - [`activation`]: tanh as 2·σ(2x) − 1 (burn's flex tanh is libm's scalar tanhf, 3× slower).
//! - [`plots`]: SVG pictures of plain series (the radar chart, the CKM and the PPO learning
//!   curves) with a `thiserror` error; a leaf: callers convert their data to its series.
//! - [`quality`]: fidelity of synthetic samples — KSComplement, CorrelationSimilarity and the
//!   logistic detection score (SDMetrics' definitions), on plain columns.
//! - [`dataset`]: site-specific channel datasets (uniform or measurement flights) with a split by
//!   flight or region, as CSV.
//! - [`baselines`]: A2G preset, A2G least-squares fit, kNN; the accuracy metrics.
//! - [`augment`]: the augmentation baselines a generator must beat (gain jitter, samples of the
//!   fitted A2G model).
//! - [`kriging`]: the ordinary-Kriging baseline (exponential covariance, subsample).
//! - [`ckm`]: the basic, KF and KD CKM networks (burn, flex backend) and their training.
//! - [`onnx`]: a small ONNX writer over tract's prost types, and a tract runner.
//! - [`ckm_export`]: a trained CKM as ONNX (normalisation inside, BatchNorm folded) + model card.
//! - [`report`]: the CKM comparison report (JSON, markdown and its radar chart).
//! - [`wgan`]: the paper's WGAN augmentation — codec, networks and Lipschitz constraints,
//!   training, ONNX export and generation, the quality report (its own Layout lists them).
//! - [`augment_study`]: real-only vs augmented CKMs over data budgets, seeds and augmenters.
//! - [`ppo`]: PPO for the trajectory policy: settings, the training loop, checkpoints, the
//!   training log, evaluation, export, the `train-policy` session and the `eval-policy`
//!   comparison (its own Layout lists them). The planning channel comes from
//!   `inference::channel`.
//! - [`reproduce`]: one-command reproduction of the paper's Table I (with the BCD baselines of
//!   `planner`), Fig. 6 and the CKM table, as `report.md`/`report.json`.
//! - `bench`: throughput benchmarks printed by `ckmpilot-train bench`.
//!
//! The binary `ckmpilot-train` (`src/bin/ckmpilot-train/`, one file per subcommand) holds the
//! command line: clap appears only there, and its defaults come from the `Default` impls here.

pub mod activation;
pub mod augment;
pub mod augment_study;
pub mod baselines;
pub mod bench;
pub mod ckm;
pub mod ckm_export;
pub mod dataset;
pub mod kriging;
pub mod onnx;
pub mod plots;
pub mod ppo;
pub mod quality;
pub mod report;
pub mod reproduce;
pub mod seeded;
pub mod wgan;
