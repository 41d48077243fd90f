//! `agent`: the onboard side of ckmpilot. Must not depend on the training framework.
//!
//! # Layout
//! - [`survey`]: the scenario survey behind `ckmpilot demo` (coverage and a single-hover plan).

pub mod survey;
