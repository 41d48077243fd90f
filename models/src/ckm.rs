//! The three CKM networks of the paper (section III.B, Algorithm 2) and their training, in burn
//! (flex backend).
//!
//! Inputs are the shared features of [`planner::features`]: 8 position/geometry values and the
//! environment block (clearance profile, density). Architecture:
//! - **environment encoder**: Dense(64) → BatchNorm → ReLU → Dense(32) → BatchNorm → ReLU;
//! - **main network**: Dense(512) → ReLU, then residual blocks 512→256, 256→128, 128→64, each
//!   `ReLU(W₂·ReLU(W₁·h)) + P·h` (P a projection, since the width changes), then Dense(1);
//! - **basic**: input = [positions, encoded environment];
//! - **KF** (knowledge-featured): the A2G mean loss L̂ of eq. (3) is one more input;
//! - **KD** (knowledge-driven): the output of the final residual block is added to L̂,
//!   `out = L̂ + res(x)`, so the network learns the correction to the physics.
//!
//! Gains are min–max normalised over the training split; L̂ enters in the same units. L2
//! regularisation is Adam's weight decay; the learning rate is halved when validation stalls
//! (reduce on plateau) and training stops after `patience` epochs without improvement.

use std::time::Instant;

use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::activation::relu;
use nalgebra::Vector3;
use rand::seq::SliceRandom;
use rand::{SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};

use planner::a2g::A2gParams;
use planner::features::{CKM_FEATURES, FeatureSpec, ckm_features};
use planner::site::Site;

use crate::dataset::Sample;

/// Position and geometry features at the head of the feature vector.
pub const POS_FEATURES: usize = 8;
/// Environment features after them.
pub const ENV_FEATURES: usize = CKM_FEATURES - POS_FEATURES;

/// Which CKM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    Basic,
    Kf,
    Kd,
}

impl Variant {
    pub const ALL: [Variant; 3] = [Variant::Basic, Variant::Kf, Variant::Kd];

    pub fn name(self) -> &'static str {
        match self {
            Variant::Basic => "basic",
            Variant::Kf => "kf",
            Variant::Kd => "kd",
        }
    }
}

/// Min–max normalisation of gains (dB) fitted on the training split.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GainNorm {
    pub min_db: f64,
    pub max_db: f64,
}

impl GainNorm {
    pub fn fit(gains_db: &[f64]) -> Self {
        let min_db = gains_db.iter().copied().fold(f64::INFINITY, f64::min);
        let max_db = gains_db.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        GainNorm {
            min_db,
            max_db: if max_db > min_db {
                max_db
            } else {
                min_db + 1.0
            },
        }
    }

    pub fn to_unit(&self, g_db: f64) -> f64 {
        (g_db - self.min_db) / (self.max_db - self.min_db)
    }

    pub fn from_unit(&self, u: f64) -> f64 {
        self.min_db + u * (self.max_db - self.min_db)
    }
}

/// The shared CKM features of (GU, UAV) links, `n × CKM_FEATURES` row-major.
pub fn link_features<'a>(
    site: &Site,
    spec: &FeatureSpec,
    links: impl ExactSizeIterator<Item = (&'a Vector3<f64>, &'a Vector3<f64>)>,
) -> Vec<f32> {
    let mut x = vec![0.0f32; links.len() * CKM_FEATURES];
    for ((gu, uav), row) in links.zip(x.chunks_mut(CKM_FEATURES)) {
        ckm_features(site, spec, gu, uav, row);
    }
    x
}

/// Features, A2G prior and target of a set of links, ready for the network.
#[derive(Debug, Clone)]
pub struct CkmData {
    pub n: usize,
    /// `n × CKM_FEATURES`, row-major.
    pub x: Vec<f32>,
    /// A2G prior gain −L̂ per link, dB.
    pub a2g_gain_db: Vec<f64>,
    /// Measured gain per link, dB.
    pub gain_db: Vec<f64>,
}

impl CkmData {
    pub fn build(
        site: &Site,
        spec: &FeatureSpec,
        a2g: &A2gParams,
        carrier_hz: f64,
        samples: &[Sample],
    ) -> Self {
        let n = samples.len();
        CkmData {
            n,
            x: link_features(site, spec, samples.iter().map(|s| (&s.gu, &s.uav))),
            a2g_gain_db: samples
                .iter()
                .map(|s| -a2g.mean_loss_db(carrier_hz, &s.uav, &s.gu))
                .collect(),
            gain_db: samples.iter().map(|s| s.gain_db).collect(),
        }
    }
}

#[derive(Module, Debug)]
pub struct ResBlock {
    pub(crate) fc1: Linear,
    pub(crate) fc2: Linear,
    pub(crate) skip: Linear,
}

impl ResBlock {
    fn new(d_in: usize, d_out: usize, device: &Device) -> Self {
        ResBlock {
            fc1: LinearConfig::new(d_in, d_out).init(device),
            fc2: LinearConfig::new(d_out, d_out).init(device),
            skip: LinearConfig::new(d_in, d_out).init(device),
        }
    }

    fn forward(&self, h: Tensor<2>) -> Tensor<2> {
        relu(self.fc2.forward(relu(self.fc1.forward(h.clone())))) + self.skip.forward(h)
    }
}

/// A CKM network.
#[derive(Module, Debug)]
pub struct CkmNet {
    pub(crate) enc1: Linear,
    pub(crate) bn1: BatchNorm,
    pub(crate) enc2: Linear,
    pub(crate) bn2: BatchNorm,
    pub(crate) input: Linear,
    pub(crate) blocks: Vec<ResBlock>,
    pub(crate) head: Linear,
    /// 0 basic, 1 KF, 2 KD.
    pub(crate) variant: usize,
}

/// Widths of the main network (the paper's 512, 256, 128, 64).
pub const WIDTHS: [usize; 4] = [512, 256, 128, 64];
/// Widths of the compact network flown onboard: the same layout with ~1/4 of the paper's
/// per-link multiply-adds, so 15 GUs fit the agent's 0.5 ms control step (issue 4).
pub const COMPACT_WIDTHS: [usize; 4] = [128, 64, 32, 16];

/// Width of the main network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Size {
    /// The paper's widths, [`WIDTHS`].
    Paper,
    /// [`COMPACT_WIDTHS`], for onboard inference.
    Compact,
}

impl Size {
    pub fn widths(self) -> [usize; 4] {
        match self {
            Size::Paper => WIDTHS,
            Size::Compact => COMPACT_WIDTHS,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Size::Paper => "paper",
            Size::Compact => "compact",
        }
    }

    /// File stem of a model of this size: `ckm_<variant>` (paper) or `ckm_<variant>_compact`.
    pub fn stem(self, variant: Variant) -> String {
        match self {
            Size::Paper => format!("ckm_{}", variant.name()),
            Size::Compact => format!("ckm_{}_compact", variant.name()),
        }
    }
}
/// Widths of the environment encoder.
pub const ENCODER: [usize; 2] = [64, 32];

impl CkmNet {
    pub fn new(variant: Variant, size: Size, device: &Device) -> Self {
        let widths = size.widths();
        let extra = usize::from(variant == Variant::Kf);
        CkmNet {
            enc1: LinearConfig::new(ENV_FEATURES, ENCODER[0]).init(device),
            bn1: BatchNormConfig::new(ENCODER[0]).init(device),
            enc2: LinearConfig::new(ENCODER[0], ENCODER[1]).init(device),
            bn2: BatchNormConfig::new(ENCODER[1]).init(device),
            input: LinearConfig::new(POS_FEATURES + ENCODER[1] + extra, widths[0]).init(device),
            blocks: widths
                .windows(2)
                .map(|w| ResBlock::new(w[0], w[1], device))
                .collect(),
            head: LinearConfig::new(widths[3], 1).init(device),
            variant: match variant {
                Variant::Basic => 0,
                Variant::Kf => 1,
                Variant::Kd => 2,
            },
        }
    }

    /// `x`: `[n, CKM_FEATURES]`; `prior`: `[n, 1]`, the A2G gain in normalised units.
    /// Returns the normalised gain, `[n, 1]`.
    pub fn forward(&self, x: Tensor<2>, prior: Tensor<2>) -> Tensor<2> {
        let pos = x.clone().narrow(1, 0, POS_FEATURES);
        let env = x.narrow(1, POS_FEATURES, ENV_FEATURES);
        let e = relu(self.bn1.forward(self.enc1.forward(env)));
        let e = relu(self.bn2.forward(self.enc2.forward(e)));
        let mut parts = vec![pos, e];
        if self.variant == 1 {
            parts.push(prior.clone());
        }
        let mut h = relu(self.input.forward(Tensor::cat(parts, 1)));
        for b in &self.blocks {
            h = b.forward(h);
        }
        let out = self.head.forward(h);
        if self.variant == 2 { out + prior } else { out }
    }
}

/// Training settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub max_epochs: usize,
    /// Early stopping: epochs without validation improvement.
    pub patience: usize,
    pub batch: usize,
    pub lr: f64,
    /// L2 regularisation (Adam weight decay).
    pub weight_decay: f32,
    /// Halve the learning rate after this many epochs without improvement.
    pub plateau_patience: usize,
    pub min_lr: f64,
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            max_epochs: 500,
            patience: 10,
            batch: 256,
            lr: 1e-3,
            weight_decay: 1e-4,
            plateau_patience: 4,
            min_lr: 1e-5,
            seed: 1,
        }
    }
}

/// One epoch of the learning curve (normalised MSE).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub train_mse: f64,
    pub val_mse: f64,
    pub lr: f64,
}

/// A trained CKM (in validation mode, on the plain flex device).
#[derive(Debug)]
pub struct TrainedCkm {
    pub variant: Variant,
    pub size: Size,
    pub net: CkmNet,
    pub norm: GainNorm,
    pub curve: Vec<EpochLog>,
    pub best_epoch: usize,
    pub train_time_s: f64,
    pub params: usize,
}

fn inputs(
    data: &CkmData,
    idx: &[usize],
    norm: &GainNorm,
    device: &Device,
) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let b = idx.len();
    let mut x = Vec::with_capacity(b * CKM_FEATURES);
    let (mut p, mut y) = (Vec::with_capacity(b), Vec::with_capacity(b));
    for &i in idx {
        x.extend_from_slice(&data.x[i * CKM_FEATURES..(i + 1) * CKM_FEATURES]);
        p.push(norm.to_unit(data.a2g_gain_db[i]) as f32);
        y.push(norm.to_unit(data.gain_db[i]) as f32);
    }
    (
        Tensor::from_data(TensorData::new(x, [b, CKM_FEATURES]), device),
        Tensor::from_data(TensorData::new(p, [b, 1]), device),
        Tensor::from_data(TensorData::new(y, [b, 1]), device),
    )
}

/// Normalised predictions of `net` (validation mode) for every link of `data`.
pub fn predict_unit(net: &CkmNet, data: &CkmData, norm: &GainNorm) -> Vec<f64> {
    let device = Device::flex();
    let idx: Vec<usize> = (0..data.n).collect();
    let mut out = Vec::with_capacity(data.n);
    for chunk in idx.chunks(4096) {
        let (x, p, _) = inputs(data, chunk, norm, &device);
        let v = net.forward(x, p).into_data();
        out.extend(
            v.as_slice::<f32>()
                .unwrap_or(&[])
                .iter()
                .map(|v| f64::from(*v)),
        );
    }
    out
}

/// Predicted gains in dB.
pub fn predict_db(model: &TrainedCkm, data: &CkmData) -> Vec<f64> {
    predict_unit(&model.net, data, &model.norm)
        .into_iter()
        .map(|u| model.norm.from_unit(u))
        .collect()
}

fn mse_unit(net: &CkmNet, data: &CkmData, norm: &GainNorm) -> f64 {
    let pred = predict_unit(net, data, norm);
    pred.iter()
        .zip(&data.gain_db)
        .map(|(p, g)| (p - norm.to_unit(*g)).powi(2))
        .sum::<f64>()
        / data.n.max(1) as f64
}

/// Trains one variant. `progress(epoch, log)` is called after each epoch.
pub fn train(
    variant: Variant,
    size: Size,
    train_set: &CkmData,
    val_set: &CkmData,
    cfg: &TrainConfig,
    mut progress: impl FnMut(&EpochLog),
) -> TrainedCkm {
    let t0 = Instant::now();
    let device = Device::flex().autodiff();
    let norm = GainNorm::fit(&train_set.gain_db);
    let mut net = crate::seeded::seeded(&device, cfg.seed, || CkmNet::new(variant, size, &device));
    let params = net.num_params();
    let mut optim = AdamConfig::new()
        .with_weight_decay(Some(WeightDecayConfig::new(cfg.weight_decay)))
        .init();
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let mut idx: Vec<usize> = (0..train_set.n).collect();
    let (mut lr, mut best, mut best_epoch, mut since_best, mut since_lr) =
        (cfg.lr, f64::INFINITY, 0, 0, 0);
    let mut best_net = net.valid();
    let mut curve = vec![];
    for epoch in 1..=cfg.max_epochs {
        idx.shuffle(&mut rng);
        let (mut loss_sum, mut batches) = (0.0, 0usize);
        // BatchNorm needs at least two rows per batch.
        for chunk in idx.chunks(cfg.batch.max(2)).filter(|c| c.len() >= 2) {
            let (x, p, y) = inputs(train_set, chunk, &norm, &device);
            let loss = (net.forward(x, p) - y).powf_scalar(2.0).mean();
            loss_sum += f64::from(
                loss.clone()
                    .into_data()
                    .as_slice::<f32>()
                    .map(|v| v[0])
                    .unwrap_or(f32::NAN),
            );
            batches += 1;
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(lr, net, grads);
        }
        let val_mse = mse_unit(&net.valid(), val_set, &norm);
        let log = EpochLog {
            epoch,
            train_mse: loss_sum / batches.max(1) as f64,
            val_mse,
            lr,
        };
        progress(&log);
        curve.push(log);
        if val_mse < best {
            best = val_mse;
            best_epoch = epoch;
            best_net = net.valid();
            since_best = 0;
            since_lr = 0;
        } else {
            since_best += 1;
            since_lr += 1;
            if since_best >= cfg.patience {
                break;
            }
            if since_lr >= cfg.plateau_patience && lr > cfg.min_lr {
                lr = (lr * 0.5).max(cfg.min_lr);
                since_lr = 0;
            }
        }
    }
    TrainedCkm {
        variant,
        size,
        net: best_net.to_device(&Device::flex()),
        norm,
        curve,
        best_epoch,
        train_time_s: t0.elapsed().as_secs_f64(),
        params,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{DatasetConfig, Split, generate};
    use planner::scenario::Scenario;

    fn small(split: Split, n: usize) -> (CkmData, CkmData) {
        let world = Scenario::paper().build().expect("world");
        let samples = generate(
            &world,
            &DatasetConfig {
                samples: 3000,
                gus_per_flight: 2,
                ..DatasetConfig::default()
            },
            |_| {},
        )
        .expect("data");
        let spec = crate::dataset::feature_spec(&world);
        let fc = world.scenario.radio.carrier_hz;
        let tr: Vec<Sample> = samples
            .iter()
            .filter(|s| s.split != split)
            .take(n)
            .cloned()
            .collect();
        let va: Vec<Sample> = samples
            .iter()
            .filter(|s| s.split == split)
            .cloned()
            .collect();
        (
            CkmData::build(&world.site, &spec, &world.a2g, fc, &tr),
            CkmData::build(&world.site, &spec, &world.a2g, fc, &va),
        )
    }

    #[test]
    fn a_short_training_run_lowers_validation_loss_for_every_variant() {
        let (tr, va) = small(Split::Test, 800);
        for v in Variant::ALL {
            let cfg = TrainConfig {
                max_epochs: 6,
                patience: 100,
                batch: 64,
                ..TrainConfig::default()
            };
            let m = train(v, Size::Paper, &tr, &va, &cfg, |_| {});
            let first = m.curve[0].val_mse;
            let best = m
                .curve
                .iter()
                .map(|c| c.val_mse)
                .fold(f64::INFINITY, f64::min);
            assert!(best < first, "{v:?}: {:?}", m.curve);
            assert!(m.params > 100_000);
            assert_eq!(predict_db(&m, &va).len(), va.n);
        }
    }

    #[test]
    fn the_kd_network_starts_near_the_physics_prior() {
        // out = L̂ + res(x): with the head scaled to zero the output is exactly the prior.
        let (tr, _) = small(Split::Test, 64);
        let device = Device::flex();
        let norm = GainNorm::fit(&tr.gain_db);
        let mut net = crate::seeded::seeded(&device, 3, || {
            CkmNet::new(Variant::Kd, Size::Paper, &device)
        });
        net.head = LinearConfig::new(WIDTHS[3], 1)
            .with_initializer(burn::nn::Initializer::Zeros)
            .init(&device);
        let pred = predict_unit(&net.valid(), &tr, &norm);
        for (p, a) in pred.iter().zip(&tr.a2g_gain_db) {
            assert!(
                (p - norm.to_unit(*a)).abs() < 1e-5,
                "{p} vs {}",
                norm.to_unit(*a)
            );
        }
    }
}
