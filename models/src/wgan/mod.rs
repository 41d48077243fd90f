//! The paper's AIGC stage: a WGAN that generates channel samples from few measurements
//! (Algorithm 1), its ONNX export, and what it is judged by.
//!
//! # Layout
//! Bottom up:
//! - [`codec`]: column transforms between samples and model space (the paper's min–max, or
//!   positions bounded to their box and the excess loss over free space), joint or conditional.
//! - [`nets`]: the generator and critic MLPs, weight clipping, spectral normalisation and the
//!   closed-form input gradient of the gradient penalty.
//! - [`train`]: the training loop, settings and sampling.

pub mod codec;
pub mod nets;
pub mod train;

pub use codec::{Codec, Mode, Transform};
pub use nets::Lipschitz;
pub use train::{EpochLog, TrainedWgan, WganConfig, WganError};

#[cfg(test)]
mod tests;
