//! `models`: offline training for ckmpilot. Only this crate depends on the training framework.
//!
//! # Layout
//! - [`bench`]: throughput benchmarks printed by `ckmpilot-train bench`.

pub mod bench;
