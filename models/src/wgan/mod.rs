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
//! - [`pictures`]: the report's SVGs (marginals, gain vs distance/elevation, curves).
//! - [`report`]: the quality report (fidelity, physical check, train-on-synthetic).
//! - [`export`]: the generator as ONNX (decoding inside) with its card, and generation through
//!   tract.

pub mod codec;
pub mod export;
pub mod nets;
pub mod pictures;
pub mod report;
pub mod train;

pub use codec::{Codec, Mode, Transform};
pub use nets::Lipschitz;
pub use train::{EpochLog, TrainedWgan, WganConfig, WganError};

/// The settings of the shipped generator (`models/pretrained/augmentation/`), chosen by the
/// comparison in its README: the gain for given positions (conditional, from the positions'
/// CKM features), the physical transform, and the gradient penalty with WGAN-GP's optimiser
/// (β = (0.5, 0.9), n_critic 5; lr 3e-4, the rate at which the toy test converges).
pub fn shipped_config() -> WganConfig {
    WganConfig {
        mode: Mode::Conditional,
        transform: Transform::Physical,
        lipschitz: Lipschitz::Gp { lambda: 10.0 },
        lr: 3e-4,
        beta1: 0.5,
        beta2: 0.9,
        n_critic: 5,
        epochs: 150,
        ..WganConfig::default()
    }
}

#[cfg(test)]
mod tests;
