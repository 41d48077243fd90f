//! Tensor helpers of the PPO loop: host vectors to burn tensors and back, and PyTorch-style
//! global gradient-norm clipping.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;

use super::net::ActorCritic;

/// A `[rows, cols]` tensor of row-major `data` on `device`.
pub(crate) fn tensor2(data: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, [rows, cols]), device)
}

/// A vector tensor of `data` on `device`.
pub(crate) fn tensor1(data: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = data.len();
    Tensor::from_data(TensorData::new(data, [n]), device)
}

/// A vector tensor's values on the host.
pub(crate) fn host(t: Tensor<1>) -> Vec<f32> {
    t.into_data()
        .as_slice::<f32>()
        .map(|s| s.to_vec())
        .unwrap_or_default()
}

/// A matrix tensor's values on the host, row-major.
pub(crate) fn host2(t: Tensor<2>) -> Vec<f32> {
    t.into_data()
        .as_slice::<f32>()
        .map(|s| s.to_vec())
        .unwrap_or_default()
}

/// Sums the squares of every gradient (for global-norm clipping, as PyTorch's
/// `clip_grad_norm_`; burn's own norm clipping works per tensor).
struct GradNorm<'a> {
    grads: &'a GradientsParams,
    sum_sq: f64,
}

impl ModuleVisitor for GradNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.sum_sq += f64::from(g.square().sum().into_scalar::<f32>());
        }
    }
}

/// Scales every gradient by `k`.
struct GradScale<'a> {
    grads: &'a mut GradientsParams,
    k: f32,
}

impl ModuleVisitor for GradScale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register::<D>(param.id, g.mul_scalar(self.k));
        }
    }
}

/// Clips the global gradient norm to `max_norm`; returns the norm before clipping.
pub(crate) fn clip_global_norm(
    net: &ActorCritic,
    grads: &mut GradientsParams,
    max_norm: f32,
) -> f64 {
    let mut n = GradNorm { grads, sum_sq: 0.0 };
    net.visit(&mut n);
    let norm = n.sum_sq.sqrt();
    if norm > f64::from(max_norm) {
        let k = (f64::from(max_norm) / (norm + 1e-6)) as f32;
        net.visit(&mut GradScale { grads, k });
    }
    norm
}
