//! The Gaussian actor-critic of the paper's Algorithm 3, with CleanRL's continuous-PPO layout:
//! separate policy and value MLPs (two tanh hidden layers each), a state-independent log σ, and
//! orthogonal initialisation (gain √2 for hidden layers, 0.01 for the policy head, 1 for the value
//! head; biases 0).
//!
//! One change from CleanRL: the mean passes through tanh, `μ = tanh(W·h + b)`, so the
//! deterministic action is already in the environment's [−1, 1] box and the exported graph's
//! output is the same function the policy was trained with (CleanRL leaves μ unbounded and lets the
//! environment clip). Sampled actions `a ~ N(μ, σ²)` are clipped by the environment
//! ([`planner::mission::map_action`]); the log-probability is that of the unclipped sample, as in
//! CleanRL.

use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;

use super::layer::layer;
use super::set_encoder::{SetEncoder, SlotLayout};
use crate::activation::tanh;

use planner::mission::ACTION_DIM;

/// ln √(2π), for the Gaussian log-density.
const HALF_LN_2PI: f32 = 0.918_938_5;

/// An MLP with tanh hidden layers and a linear output.
#[derive(Module, Debug)]
pub struct Mlp {
    pub(crate) layers: Vec<Linear>,
}

impl Mlp {
    fn new(d_in: usize, hidden: &[usize], d_out: usize, head_gain: f64, device: &Device) -> Self {
        let mut dims = vec![d_in];
        dims.extend_from_slice(hidden);
        let mut layers: Vec<Linear> = dims
            .windows(2)
            .map(|w| layer(w[0], w[1], std::f64::consts::SQRT_2, device))
            .collect();
        layers.push(layer(
            *dims.last().unwrap_or(&d_in),
            d_out,
            head_gain,
            device,
        ));
        Mlp { layers }
    }

    fn macs_per_row(&self) -> usize {
        self.layers.iter().map(super::layer::macs).sum()
    }

    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        let mut h = x;
        for (k, l) in self.layers.iter().enumerate() {
            h = l.forward(h);
            if k + 1 < n {
                h = tanh(h);
            }
        }
        h
    }
}

/// The observation itself, or its set encoding when there is an encoder.
fn encoded(encoder: &Option<SetEncoder>, obs: Tensor<2>) -> Tensor<2> {
    match encoder {
        Some(e) => e.forward(obs),
        None => obs,
    }
}

/// Policy and value networks, each over its own set encoder when there is one.
#[derive(Module, Debug)]
pub struct ActorCritic {
    pub(crate) actor_encoder: Option<SetEncoder>,
    pub(crate) actor: Mlp,
    pub(crate) critic_encoder: Option<SetEncoder>,
    pub(crate) critic: Mlp,
    /// log σ per action dimension (state independent).
    pub(crate) log_std: Param<Tensor<1>>,
}

/// What the update needs from one forward pass over a minibatch.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// μ(s), `[n, ACTION_DIM]`.
    pub mean: Tensor<2>,
    /// log π(a|s), `[n]`.
    pub log_prob: Tensor<1>,
    /// Entropy of π(·|s), `[n]`.
    pub entropy: Tensor<1>,
    /// V(s), `[n]`.
    pub value: Tensor<1>,
}

impl ActorCritic {
    /// `hidden`: widths of the hidden layers (CleanRL: 64, 64); `log_std0`: initial log σ
    /// (CleanRL: 0).
    pub fn new(obs_dim: usize, hidden: &[usize], log_std0: f32, device: &Device) -> Self {
        Self::build(obs_dim, None, hidden, log_std0, device)
    }

    /// Both networks over their own set encoder of φ widths `widths` ([`SetEncoder`]).
    pub fn with_set_encoder(
        layout: SlotLayout,
        widths: &[usize],
        hidden: &[usize],
        log_std0: f32,
        device: &Device,
    ) -> Self {
        let encoders = (
            SetEncoder::new(layout, widths, device),
            SetEncoder::new(layout, widths, device),
        );
        Self::build(layout.dim(), Some(encoders), hidden, log_std0, device)
    }

    fn build(
        obs_dim: usize,
        encoders: Option<(SetEncoder, SetEncoder)>,
        hidden: &[usize],
        log_std0: f32,
        device: &Device,
    ) -> Self {
        let d_in = encoders.as_ref().map_or(obs_dim, |(a, _)| a.out_dim());
        let (actor_encoder, critic_encoder) = encoders.unzip();
        ActorCritic {
            actor_encoder,
            actor: Mlp::new(d_in, hidden, ACTION_DIM, 0.01, device),
            critic_encoder,
            critic: Mlp::new(d_in, hidden, 1, 1.0, device),
            log_std: Param::from_tensor(Tensor::full([ACTION_DIM], log_std0, device)),
        }
    }

    /// The critic's output `[n, 1]`, through its encoder if it has one.
    fn critic_forward(&self, obs: Tensor<2>) -> Tensor<2> {
        self.critic.forward(encoded(&self.critic_encoder, obs))
    }

    /// The deterministic action μ(s) ∈ (−1, 1), `[n, ACTION_DIM]`, for normalised observations.
    pub fn mean(&self, obs: Tensor<2>) -> Tensor<2> {
        tanh(self.actor.forward(encoded(&self.actor_encoder, obs)))
    }

    /// V(s), `[n]`.
    pub fn value(&self, obs: Tensor<2>) -> Tensor<1> {
        let v = self.critic_forward(obs);
        let [n, _] = v.dims();
        v.reshape([n])
    }

    /// σ per action dimension.
    pub fn std(&self) -> Tensor<1> {
        self.log_std.val().exp()
    }

    /// μ(obs), the log-probability and entropy of `actions` under π(·|obs), and V(obs).
    pub fn evaluate(&self, obs: Tensor<2>, actions: Tensor<2>) -> Evaluated {
        let (mean, log_prob, entropy) = self.policy_terms(obs.clone(), actions);
        Evaluated {
            mean,
            log_prob,
            entropy,
            value: self.value(obs),
        }
    }

    /// μ(obs) `[n, ACTION_DIM]`, log π(actions|obs) and the entropy of π(·|obs) (both `[n]`):
    /// the actor's side of [`Self::evaluate`], without the critic.
    pub fn policy_terms(
        &self,
        obs: Tensor<2>,
        actions: Tensor<2>,
    ) -> (Tensor<2>, Tensor<1>, Tensor<1>) {
        let mean = self.mean(obs);
        let (log_prob, entropy) = self.gaussian_terms(mean.clone(), actions);
        (mean, log_prob, entropy)
    }

    /// log N(actions; mean, σ) and the entropy of N(mean, σ), both `[n]`.
    fn gaussian_terms(&self, mean: Tensor<2>, actions: Tensor<2>) -> (Tensor<1>, Tensor<1>) {
        let [n, a] = actions.dims();
        let log_std: Tensor<2> = self.log_std.val().unsqueeze_dim::<2>(0).expand([n, a]);
        let z = (actions - mean) / log_std.clone().exp();
        // log N(a; μ, σ) = −z²/2 − log σ − ln√(2π), summed over independent dimensions.
        let log_prob = (z.square().mul_scalar(-0.5) - log_std.clone())
            .sub_scalar(HALF_LN_2PI)
            .sum_dim(1)
            .reshape([n]);
        let entropy = log_std
            .add_scalar(0.5 + HALF_LN_2PI)
            .sum_dim(1)
            .reshape([n]);
        (log_prob, entropy)
    }

    /// Parameters in all.
    pub fn params(&self) -> usize {
        self.num_params()
    }

    /// Multiply-adds of one observation row through both networks (encoders included; the
    /// Gaussian head's elementwise terms left out): the forward pass's arithmetic.
    pub fn macs_per_row(&self) -> usize {
        let enc = |e: &Option<SetEncoder>| e.as_ref().map_or(0, SetEncoder::macs_per_row);
        enc(&self.actor_encoder)
            + self.actor.macs_per_row()
            + enc(&self.critic_encoder)
            + self.critic.macs_per_row()
    }

    /// Multiply-adds of one row through a forward and a backward pass of both networks: the
    /// backward pass computes every layer's weight gradient (as many multiply-adds as the
    /// forward) and every layer's input gradient but the layers that read the observation
    /// itself, which needs none.
    pub fn train_macs_per_row(&self) -> usize {
        let first = |e: &Option<SetEncoder>, mlp: &Mlp| match e {
            Some(e) => e.input_layer_macs_per_row(),
            None => mlp.layers.first().map_or(0, super::layer::macs),
        };
        3 * self.macs_per_row()
            - first(&self.actor_encoder, &self.actor)
            - first(&self.critic_encoder, &self.critic)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(t: Tensor<1>) -> Vec<f32> {
        t.into_data().as_slice::<f32>().expect("f32").to_vec()
    }

    #[test]
    fn log_prob_and_entropy_match_the_closed_form() {
        let device = Device::flex();
        let net = crate::seeded::seeded(&device, 1, || ActorCritic::new(3, &[8, 8], -0.5, &device));
        let obs = Tensor::<2>::from_data(
            TensorData::new(vec![0.1f32, -0.2, 0.3, 1.0, 0.0, -1.0], [2, 3]),
            &device,
        );
        let mu: Vec<f32> = net
            .mean(obs.clone())
            .into_data()
            .as_slice::<f32>()
            .expect("f32")
            .to_vec();
        let acts: Vec<f32> = mu
            .iter()
            .enumerate()
            .map(|(k, m)| m + 0.1 * k as f32)
            .collect();
        let e = net.evaluate(
            obs,
            Tensor::from_data(TensorData::new(acts.clone(), [2, ACTION_DIM]), &device),
        );
        let sigma = (-0.5f64).exp();
        for (r, lp) in rows(e.log_prob).iter().enumerate() {
            let want: f64 = (0..ACTION_DIM)
                .map(|k| {
                    let z = f64::from(acts[r * ACTION_DIM + k] - mu[r * ACTION_DIM + k]) / sigma;
                    -0.5 * z * z - sigma.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
                })
                .sum();
            assert!((f64::from(*lp) - want).abs() < 1e-4, "{lp} vs {want}");
        }
        let h = ACTION_DIM as f64 * (0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() - 0.5);
        for v in rows(e.entropy) {
            assert!((f64::from(v) - h).abs() < 1e-4, "{v} vs {h}");
        }
    }

    /// The arithmetic count, by hand: a flat 5 → 16 → 16 → (4 | 1) pair, and a set encoder of
    /// 5 slots (φ 8 → 8 → 8 and the score 8 → 1 on each) under 16-16 MLPs of 18 + 3·8 inputs;
    /// training leaves out the input gradient of the layers reading the observation.
    #[test]
    fn multiply_adds_per_row_count_every_layer_and_every_slot() {
        let device = Device::flex();
        let flat = ActorCritic::new(5, &[16, 16], 0.0, &device);
        let forward = (80 + 256 + 64) + (80 + 256 + 16);
        assert_eq!(flat.macs_per_row(), forward);
        assert_eq!(flat.train_macs_per_row(), 3 * forward - 2 * 80);
        let dim = planner::obs::ObsSpec::UAV_FEATURES + 5 * planner::obs::ObsSpec::GU_FEATURES;
        let layout = SlotLayout::for_obs_dim(dim).expect("layout");
        let set = ActorCritic::with_set_encoder(layout, &[8, 8], &[16, 16], 0.0, &device);
        let encoder = 5 * (8 * 8 + 8 * 8 + 8);
        let d_in = 18 + 3 * 8;
        let forward = 2 * encoder + (d_in * 16 + 256 + 64) + (d_in * 16 + 256 + 16);
        assert_eq!(set.macs_per_row(), forward);
        assert_eq!(set.train_macs_per_row(), 3 * forward - 2 * 5 * (8 * 8));
    }

    #[test]
    fn the_initial_policy_is_near_zero_and_bounded() {
        let device = Device::flex();
        let net =
            crate::seeded::seeded(&device, 2, || ActorCritic::new(5, &[16, 16], 0.0, &device));
        let obs = Tensor::<2>::from_data(TensorData::new(vec![3.0f32; 10], [2, 5]), &device);
        let m = net
            .mean(obs)
            .into_data()
            .as_slice::<f32>()
            .expect("f32")
            .to_vec();
        // Head gain 0.01: the first actions are close to the middle of the box.
        assert!(m.iter().all(|v| v.abs() < 0.2), "{m:?}");
    }
}
