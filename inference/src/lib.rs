//! `inference`: ckmpilot's exported models run by tract, shared by the onboard agent (which
//! flies them) and the offline side (which trains a policy against the exported CKM and
//! evaluates the exported policy exactly as it will fly). No training framework.
//!
//! # Layout
//! - [`model_file`]: reading an ONNX file with its card (beside and embedded), interface checks.
//! - [`ckm`]: the CKM behind the planner's `ChannelModel` (all GUs in one batched call).
//! - [`policy`]: the PPO policy behind the planner's `Planner`.
//! - [`channel`]: the planning channel a planner plans with (A2G, ground truth or CKM), built
//!   for a world.

pub mod channel;
pub mod choice;
pub mod ckm;
pub mod model_file;
pub mod policy;
