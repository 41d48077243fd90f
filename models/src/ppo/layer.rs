//! The linear layer every PPO network is built of: CleanRL's orthogonal initialisation of the
//! weights with a gain, zero biases.

use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;

/// A `d_in → d_out` linear layer, weights orthogonal with `gain`, biases 0.
pub(crate) fn layer(d_in: usize, d_out: usize, gain: f64, device: &Device) -> Linear {
    let mut l = LinearConfig::new(d_in, d_out)
        .with_initializer(Initializer::Orthogonal { gain })
        .with_bias(false)
        .init(device);
    l.bias = Some(Initializer::Zeros.init([d_out], device));
    l
}
