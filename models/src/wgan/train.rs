//! The WGAN training loop (the paper's Algorithm 1) and sampling from a trained generator.
//!
//! Per generator step: `n_critic` critic steps, each on a fresh real batch (an epoch is one
//! pass of the critic over the real rows), descending `mean D(G(z)) − mean D(x)` (+ the gradient
//! penalty), then clipping (clip) — spectral normalisation refreshes its power iteration before
//! each critic step; then one generator step descending `−mean D(G(z))`. Noise and batches come
//! from the run's seed only, so the same seed gives the same generator.

use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use planner::features::CKM_FEATURES;
use planner::scenario::World;
use planner::seed::derive_seed;

use super::codec::{Codec, Mode, SYNTHETIC_GROUP, Transform};
use super::nets::{Generator, Lipschitz, Mlp, Spectral, critic_forward, gradient_penalty};
use crate::dataset::{Sample, Split, feature_spec};

/// Why a WGAN could not be trained or sampled.
#[derive(Debug, thiserror::Error)]
pub enum WganError {
    #[error("no real samples to learn from")]
    NoSamples,
    #[error("setting `{field}` = {value}: {why}")]
    BadSetting {
        field: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("sample {index}: `{column}` is {value}, not a finite number")]
    NonFinite {
        index: usize,
        column: &'static str,
        value: f64,
    },
    #[error("building the conditional generator's features: {0}")]
    Features(String),
}

/// Training settings (saved beside the generator).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WganConfig {
    pub mode: Mode,
    pub transform: Transform,
    pub lipschitz: Lipschitz,
    /// Length of the noise vector z.
    pub noise_dim: usize,
    pub generator_widths: Vec<usize>,
    pub critic_widths: Vec<usize>,
    /// Adam, both networks.
    pub lr: f64,
    pub beta1: f32,
    pub beta2: f32,
    pub batch: usize,
    /// Critic steps per generator step.
    pub n_critic: usize,
    /// Passes of the critic over the real rows.
    pub epochs: usize,
    pub seed: u64,
}

impl Default for WganConfig {
    /// The paper's Algorithm 1 and section IV: weight clipping 0.01, Adam lr 1e-4 (PyTorch's
    /// default betas), batch 256, n_critic 3; the whole tuple, min–max scaled.
    fn default() -> Self {
        WganConfig {
            mode: Mode::Joint,
            transform: Transform::MinMax,
            lipschitz: Lipschitz::Clip { c: 0.01 },
            noise_dim: 64,
            generator_widths: vec![256, 256],
            critic_widths: vec![256, 256],
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            batch: 256,
            n_critic: 3,
            epochs: 100,
            seed: 1,
        }
    }
}

fn bad(field: &'static str, value: impl ToString, why: &'static str) -> WganError {
    WganError::BadSetting {
        field,
        value: value.to_string(),
        why,
    }
}

/// Every generator kind: mode × transform.
pub const KINDS: [(Mode, Transform); 4] = [
    (Mode::Joint, Transform::MinMax),
    (Mode::Joint, Transform::Physical),
    (Mode::Conditional, Transform::MinMax),
    (Mode::Conditional, Transform::Physical),
];

impl WganConfig {
    /// Tiny settings for smoke runs and interface tests (2 epochs, 32-wide networks): a
    /// generator of the right shape, not a good one.
    pub fn smoke(mode: Mode, transform: Transform) -> Self {
        WganConfig {
            mode,
            transform,
            epochs: 2,
            generator_widths: vec![32, 32],
            critic_widths: vec![32],
            ..WganConfig::default()
        }
    }

    /// Refuses settings that cannot train.
    pub fn validate(&self) -> Result<(), WganError> {
        let positive = |field, v: usize| {
            if v == 0 {
                Err(bad(field, v, "must be at least 1"))
            } else {
                Ok(())
            }
        };
        positive("noise_dim", self.noise_dim)?;
        positive("batch", self.batch)?;
        positive("n_critic", self.n_critic)?;
        positive("epochs", self.epochs)?;
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(bad("lr", self.lr, "must be a positive number"));
        }
        for (field, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return Err(bad(field, b, "must be in [0, 1)"));
            }
        }
        for (field, w) in [
            ("generator_widths", &self.generator_widths),
            ("critic_widths", &self.critic_widths),
        ] {
            if w.is_empty() || w.contains(&0) {
                return Err(bad(
                    field,
                    format!("{w:?}"),
                    "needs at least one layer, none of width 0",
                ));
            }
        }
        match self.lipschitz {
            Lipschitz::Clip { c } if !(c.is_finite() && c > 0.0) => {
                Err(bad("clip", c, "must be a positive number"))
            }
            Lipschitz::Gp { lambda } if !(lambda.is_finite() && lambda >= 0.0) => {
                Err(bad("gp_lambda", lambda, "must be a number ≥ 0"))
            }
            _ => Ok(()),
        }
    }
}

/// One epoch of the training curve (means over its steps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: usize,
    /// The critic's loss `mean D(fake) − mean D(real)` (+ penalty).
    pub critic_loss: f64,
    /// The critic's Wasserstein estimate `mean D(real) − mean D(fake)`.
    pub wasserstein: f64,
    pub generator_loss: f64,
    /// The gradient penalty (gp only; 0 otherwise).
    pub penalty: f64,
}

/// Model-space training rows: `n × d` values and, for a conditional model, `n × d_cond`
/// conditions.
#[derive(Debug, Clone)]
pub struct Rows {
    pub n: usize,
    pub d: usize,
    pub x: Vec<f32>,
    pub d_cond: usize,
    pub cond: Vec<f32>,
}

fn scalar(t: Tensor<1>) -> f64 {
    t.into_data()
        .as_slice::<f32>()
        .ok()
        .and_then(|v| v.first().copied())
        .map_or(f64::NAN, f64::from)
}

fn noise(rng: &mut StdRng, n: usize, d: usize) -> Vec<f32> {
    (0..n * d).map(|_| StandardNormal.sample(rng)).collect()
}

fn matrix(data: Vec<f32>, n: usize, d: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, [n, d]), device)
}

fn gather(src: &[f32], d: usize, idx: &[usize]) -> Vec<f32> {
    idx.iter()
        .flat_map(|&i| src[i * d..(i + 1) * d].iter().copied())
        .collect()
}

/// Trains a generator on `rows`; `tanh_out` marks its tanh outputs. `progress` sees each epoch.
/// Returns the generator (on the plain flex device) and the curve.
pub fn train_rows(
    rows: &Rows,
    tanh_out: &[bool],
    cfg: &WganConfig,
    mut progress: impl FnMut(&EpochLog),
) -> Result<(Generator, Vec<EpochLog>), WganError> {
    cfg.validate()?;
    if rows.n == 0 {
        return Err(WganError::NoSamples);
    }
    let device = Device::flex().autodiff();
    let (d, dc, nz) = (rows.d, rows.d_cond, cfg.noise_dim);
    let mut generator =
        crate::seeded::seeded(&device, derive_seed(cfg.seed, "wgan-generator"), || {
            Generator::new(nz + dc, &cfg.generator_widths, d, &device)
        });
    let mut critic = crate::seeded::seeded(&device, derive_seed(cfg.seed, "wgan-critic"), || {
        Mlp::new(dc + d, &cfg.critic_widths, 1, &device)
    });
    if let Lipschitz::Clip { c } = cfg.lipschitz {
        critic = critic.clipped(c);
    }
    let mut spectral = matches!(cfg.lipschitz, Lipschitz::Spectral)
        .then(|| Spectral::new(&critic, derive_seed(cfg.seed, "wgan-spectral"), &device));
    let adam = || {
        AdamConfig::new()
            .with_beta_1(cfg.beta1)
            .with_beta_2(cfg.beta2)
            .init()
    };
    let (mut opt_g, mut opt_d) = (adam(), adam());
    let mut rng = StdRng::seed_from_u64(derive_seed(cfg.seed, "wgan-batches"));
    let mut idx: Vec<usize> = (0..rows.n).collect();
    let mut curve = vec![];
    // Real rows as the critic sees them: [condition, value].
    let real_rows = |chunk: &[usize]| -> Vec<f32> {
        chunk
            .iter()
            .flat_map(|&i| {
                rows.cond[i * dc..(i + 1) * dc]
                    .iter()
                    .chain(&rows.x[i * d..(i + 1) * d])
                    .copied()
            })
            .collect()
    };
    // `b` generated rows as the critic sees them, [condition, G(z, condition)], for the `b`
    // conditions `cond` (empty when unconditional); `detach` cuts the generator from the graph
    // (the critic's steps).
    let fake_rows =
        |generator: &Generator, cond: Vec<f32>, b: usize, detach: bool, rng: &mut StdRng| {
            let z = matrix(noise(rng, b, nz), b, nz, &device);
            let cond = (dc > 0).then(|| matrix(cond, b, dc, &device));
            let g_in = match &cond {
                Some(c) => Tensor::cat(vec![z, c.clone()], 1),
                None => z,
            };
            let out = generator.forward(g_in, tanh_out);
            let out = if detach { out.detach() } else { out };
            match cond {
                Some(c) => Tensor::cat(vec![c, out], 1),
                None => out,
            }
        };
    for epoch in 1..=cfg.epochs {
        idx.shuffle(&mut rng);
        let chunks: Vec<&[usize]> = idx.chunks(cfg.batch).collect();
        let (mut sums, mut critic_steps, mut gen_steps) = ([0.0f64; 4], 0usize, 0usize);
        for group in chunks.chunks(cfg.n_critic) {
            let mut last_cond = vec![];
            for chunk in group {
                let b = chunk.len();
                let cond = gather(&rows.cond, dc, chunk);
                let real = matrix(real_rows(chunk), b, dc + d, &device);
                let fake = fake_rows(&generator, cond.clone(), b, true, &mut rng);
                if let Some(s) = spectral.as_mut() {
                    s.iterate(&critic);
                }
                let layers = critic.effective(spectral.as_ref());
                let d_real = critic_forward(&layers, real.clone()).mean();
                let d_fake = critic_forward(&layers, fake.clone()).mean();
                let w = d_real.clone() - d_fake.clone();
                let mut loss = d_fake - d_real;
                let mut pen = 0.0;
                if let Lipschitz::Gp { lambda } = cfg.lipschitz {
                    let eps: Vec<f32> =
                        (0..b).map(|_| rand::Rng::random::<f32>(&mut rng)).collect();
                    let eps = matrix(eps, b, 1, &device).expand([b, dc + d]);
                    let one_minus = eps.clone().neg().add_scalar(1.0);
                    let x_hat = real * eps + fake * one_minus;
                    let gp = gradient_penalty(&layers, x_hat, lambda);
                    pen = scalar(gp.clone().detach());
                    loss = loss + gp;
                }
                sums[0] += scalar(loss.clone().detach());
                sums[1] += scalar(w.detach());
                sums[3] += pen;
                let grads = GradientsParams::from_grads(loss.backward(), &critic);
                critic = opt_d.step(cfg.lr, critic, grads);
                if let Lipschitz::Clip { c } = cfg.lipschitz {
                    critic = critic.clipped(c);
                }
                critic_steps += 1;
                last_cond = cond;
            }
            let b = group[group.len() - 1].len();
            let fake = fake_rows(&generator, last_cond, b, false, &mut rng);
            let layers = critic.effective(spectral.as_ref());
            let loss_g = critic_forward(&layers, fake).mean().neg();
            sums[2] += scalar(loss_g.clone().detach());
            let grads = GradientsParams::from_grads(loss_g.backward(), &generator);
            generator = opt_g.step(cfg.lr, generator, grads);
            gen_steps += 1;
        }
        let per = |v: f64, n: usize| v / n.max(1) as f64;
        let log = EpochLog {
            epoch,
            critic_loss: per(sums[0], critic_steps),
            wasserstein: per(sums[1], critic_steps),
            generator_loss: per(sums[2], gen_steps),
            penalty: per(sums[3], critic_steps),
        };
        progress(&log);
        curve.push(log);
    }
    Ok((generator.valid().to_device(&Device::flex()), curve))
}

/// A trained generator and what it needs to make samples.
#[derive(Debug)]
pub struct TrainedWgan {
    pub codec: Codec,
    pub generator: Generator,
    pub cfg: WganConfig,
    pub curve: Vec<EpochLog>,
    pub n_real: usize,
    pub train_time_s: f64,
}

/// Refuses samples with a non-finite value.
pub fn check_finite(samples: &[Sample]) -> Result<(), WganError> {
    for (index, s) in samples.iter().enumerate() {
        let cols = crate::quality::COLUMNS;
        for (column, value) in cols.iter().zip(crate::quality::row(s)) {
            if !value.is_finite() {
                return Err(WganError::NonFinite {
                    index,
                    column,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// The conditions (shared CKM features) of links, `n × CKM_FEATURES`.
pub fn conditions(
    world: &World,
    links: &[(nalgebra::Vector3<f64>, nalgebra::Vector3<f64>)],
) -> Vec<f32> {
    crate::ckm::link_features(
        &world.site,
        &feature_spec(world),
        links.iter().map(|(gu, uav)| (gu, uav)),
    )
}

/// Trains a WGAN of `cfg.mode` on `real`.
pub fn train(
    world: &World,
    real: &[Sample],
    cfg: &WganConfig,
    progress: impl FnMut(&EpochLog),
) -> Result<TrainedWgan, WganError> {
    let t0 = Instant::now();
    cfg.validate()?;
    if real.is_empty() {
        return Err(WganError::NoSamples);
    }
    check_finite(real)?;
    let codec = Codec::fit(cfg.mode, cfg.transform, world, real);
    let rows = match cfg.mode {
        Mode::Joint => Rows {
            n: real.len(),
            d: codec.out_dim(),
            x: real.iter().flat_map(|s| codec.encode_joint(s)).collect(),
            d_cond: 0,
            cond: vec![],
        },
        Mode::Conditional => {
            let links: Vec<_> = real.iter().map(|s| (s.gu, s.uav)).collect();
            Rows {
                n: real.len(),
                d: 1,
                x: real.iter().map(|s| codec.encode_value(s) as f32).collect(),
                d_cond: CKM_FEATURES,
                cond: conditions(world, &links),
            }
        }
    };
    let (generator, curve) = train_rows(&rows, &codec.tanh_outputs(), cfg, progress)?;
    Ok(TrainedWgan {
        codec,
        generator,
        cfg: cfg.clone(),
        curve,
        n_real: real.len(),
        train_time_s: t0.elapsed().as_secs_f64(),
    })
}

/// The generator's model-space outputs for inputs `[z, cond]` (`n × (noise_dim + d_cond)`).
pub fn run_generator(model: &TrainedWgan, inputs: &[f32], n: usize) -> Vec<f32> {
    let device = Device::flex();
    let d_in = inputs.len() / n.max(1);
    let tanh = model.codec.tanh_outputs();
    let mut out = Vec::with_capacity(n * model.codec.out_dim());
    for chunk in inputs.chunks(4096 * d_in.max(1)) {
        let rows = chunk.len() / d_in.max(1);
        let y = model
            .generator
            .forward(matrix(chunk.to_vec(), rows, d_in, &device), &tanh)
            .into_data();
        out.extend_from_slice(y.as_slice::<f32>().unwrap_or(&[]));
    }
    out
}

/// The noise of `n` samples from `seed` (what `generate` feeds the ONNX graph too).
pub fn noise_for(seed: u64, n: usize, noise_dim: usize) -> Vec<f32> {
    let mut rng = StdRng::seed_from_u64(derive_seed(seed, "wgan-generate"));
    noise(&mut rng, n, noise_dim)
}

/// `n` joint samples from `seed`.
pub fn sample_joint(model: &TrainedWgan, n: usize, seed: u64) -> Vec<Sample> {
    let z = noise_for(seed, n, model.cfg.noise_dim);
    let out = run_generator(model, &z, n);
    out.chunks(model.codec.out_dim())
        .map(|r| model.codec.decode_joint(r))
        .collect()
}

/// Gains for the given (GU, UAV) links, from `seed`.
pub fn sample_conditional(
    model: &TrainedWgan,
    world: &World,
    links: &[(nalgebra::Vector3<f64>, nalgebra::Vector3<f64>)],
    seed: u64,
) -> Vec<Sample> {
    let n = links.len();
    let nz = model.cfg.noise_dim;
    let z = noise_for(seed, n, nz);
    let cond = conditions(world, links);
    let inputs: Vec<f32> = (0..n)
        .flat_map(|i| {
            z[i * nz..(i + 1) * nz]
                .iter()
                .chain(&cond[i * CKM_FEATURES..(i + 1) * CKM_FEATURES])
                .copied()
        })
        .collect();
    let out = run_generator(model, &inputs, n);
    links
        .iter()
        .zip(out)
        .map(|((gu, uav), m)| Sample {
            gain_db: model.codec.decode_gain(f64::from(m), uav, gu),
            gu: *gu,
            uav: *uav,
            group: SYNTHETIC_GROUP,
            split: Split::Train,
        })
        .collect()
}
