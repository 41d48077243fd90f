//! The linear layer every PPO network is built of: CleanRL's orthogonal initialisation of the
//! weights with a gain, zero biases; and its multiply-adds per row (the learner's arithmetic).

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

/// Multiply-adds of one input row through `l` (`d_in · d_out`).
pub(crate) fn macs(l: &Linear) -> usize {
    let [d_in, d_out] = l.weight.val().dims();
    d_in * d_out
}
