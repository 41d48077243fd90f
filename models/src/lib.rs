//! `models`: offline training for ckmpilot. Only this crate depends on the training framework.
//!
//! # Layout
//! - [`dataset`]: site-specific channel datasets (uniform or measurement flights) with a split by
//!   flight or region, as CSV.
//! - [`baselines`]: A2G preset, A2G least-squares fit, kNN; the accuracy metrics.
//! - [`ckm`]: the basic, KF and KD CKM networks (burn, flex backend) and their training.
//! - [`report`]: the CKM comparison report (JSON and markdown).
//! - [`bench`]: throughput benchmarks printed by `ckmpilot-train bench`.

pub mod baselines;
pub mod bench;
pub mod ckm;
pub mod dataset;
pub mod report;
