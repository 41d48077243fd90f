//! `agent`: the onboard side of ckmpilot. Must not depend on the training framework.
//!
//! # Layout
//! - [`ckm`]: the exported CKM (ONNX) run by tract behind the planner's `ChannelModel`.
//! - [`survey`]: the scenario survey behind `ckmpilot demo` (coverage and a single-hover plan).
//! - [`plan`]: the dry run behind `ckmpilot plan` (plan, fly against the truth, score, write).
//! - [`plot`]: the mission picture (SVG).

pub mod ckm;
pub mod plan;
pub mod plot;
pub mod survey;
