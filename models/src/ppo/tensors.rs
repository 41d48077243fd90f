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

/// Moves every gradient of `from` into `into`, adding where both hold one.
struct GradMerge<'a> {
    into: &'a mut GradientsParams,
    from: GradientsParams,
}

impl ModuleVisitor for GradMerge<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.from.remove::<D>(param.id) {
            let sum = match self.into.remove::<D>(param.id) {
                Some(h) => h + g,
                None => g,
            };
            self.into.register::<D>(param.id, sum);
        }
    }
}

/// `into` + `from`, parameter by parameter over `net`'s parameters: the gradient of the sum of
/// two losses from the gradients of each.
pub(crate) fn merge_grads(net: &ActorCritic, into: &mut GradientsParams, from: GradientsParams) {
    net.visit(&mut GradMerge { into, from });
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ppo::set_encoder::SlotLayout;
    use planner::mission::ACTION_DIM;
    use planner::obs::ObsSpec;

    /// Every float parameter's gradient in `grads`, in visiting order (`None`: none held).
    struct Collect<'a> {
        grads: &'a GradientsParams,
        out: Vec<Option<Vec<f32>>>,
    }

    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let g = self.grads.get::<D>(param.id).map(|g| {
                g.into_data()
                    .as_slice::<f32>()
                    .expect("f32 gradients")
                    .to_vec()
            });
            self.out.push(g);
        }
    }

    fn collect(net: &ActorCritic, grads: &GradientsParams) -> Vec<Option<Vec<f32>>> {
        let mut c = Collect { grads, out: vec![] };
        net.visit(&mut c);
        c.out
    }

    /// The update takes the actor's and the critic's backward passes apart (one thread each)
    /// and merges them: that must be the gradient of the sum of the two losses, for every
    /// parameter, encoders included.
    #[test]
    fn merged_actor_and_critic_gradients_are_the_gradient_of_their_sum() {
        let dev = Device::flex().autodiff();
        let slots = 3;
        let dim = ObsSpec::UAV_FEATURES + ObsSpec::GU_FEATURES * slots;
        let layout = SlotLayout::for_obs_dim(dim).expect("a slot layout");
        let net = crate::seeded::seeded(&dev, 5, || {
            ActorCritic::with_set_encoder(layout, &[8, 8], &[16, 16], -0.5, &dev)
        });
        let n = 4;
        let obs_rows: Vec<f32> = (0..n * dim)
            .map(|k| {
                let c = k % dim;
                let in_block = c.checked_sub(layout.head).map(|x| x % layout.block);
                match in_block {
                    // The last slot of every other row is empty.
                    Some(j) if j == layout.mask => {
                        if (k / dim) % 2 == 1 && c >= layout.head + 2 * layout.block {
                            0.0
                        } else {
                            1.0
                        }
                    }
                    _ => ((k * 37 % 101) as f32 / 50.0) - 1.0,
                }
            })
            .collect();
        let act_rows: Vec<f32> = (0..n * ACTION_DIM)
            .map(|k| ((k * 13 % 7) as f32 / 3.5) - 1.0)
            .collect();
        let inputs = || {
            (
                tensor2(obs_rows.clone(), n, dim, &dev),
                tensor2(act_rows.clone(), n, ACTION_DIM, &dev),
            )
        };
        let actor_loss = |obs, act| {
            let (mean, log_prob, entropy) = net.policy_terms(obs, act);
            log_prob.mean().neg() - entropy.mean().mul_scalar(0.01) + mean.square().mean()
        };
        let critic_loss = |obs| net.value(obs).square().mean().mul_scalar(0.5);

        let (obs, act) = inputs();
        let sum = actor_loss(obs.clone(), act) + critic_loss(obs);
        let whole = collect(&net, &GradientsParams::from_grads(sum.backward(), &net));

        let (obs, act) = inputs();
        let actor = GradientsParams::from_grads(actor_loss(obs.clone(), act).backward(), &net);
        let mut merged = GradientsParams::from_grads(critic_loss(obs).backward(), &net);
        let (actor_only, critic_only) = (collect(&net, &actor), collect(&net, &merged));
        merge_grads(&net, &mut merged, actor);
        let merged = collect(&net, &merged);

        // Each side alone holds only its own network's parameters; together, all of them.
        assert!(
            whole.iter().all(Option::is_some),
            "a parameter without gradient"
        );
        for (a, c) in actor_only.iter().zip(&critic_only) {
            assert!(
                a.is_some() != c.is_some(),
                "a parameter on both sides, or neither"
            );
        }
        for (k, (w, m)) in whole.iter().zip(&merged).enumerate() {
            let (w, m) = (w.as_ref().expect("whole"), m.as_ref().expect("merged"));
            assert_eq!(w.len(), m.len());
            for (x, y) in w.iter().zip(m) {
                assert!(
                    (x - y).abs() <= 1e-6 * x.abs().max(1.0),
                    "parameter {k}: {x} vs {y}"
                );
            }
        }
    }
}
