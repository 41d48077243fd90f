//! A permutation-invariant encoder of the observation's GU blocks (Deep Sets, Zaheer et al.
//! 2017): one small ReLU network φ shared by every GU slot, then three pools of its outputs over
//! the present GUs — the masked mean, the masked max and an attention pool (softmax over the
//! slots of a learned score of each φ output, which lets the policy single out one GU, such as
//! the next to visit) — concatenated to the UAV features. What the MLP after it sees does not
//! depend on the order of the GUs, nor on what an empty slot holds.
//!
//! Two things make that hold by construction rather than by training:
//! - the GU columns are normalised with statistics shared by all slots, and the mask column not
//!   at all ([`tied_statistics`]), so a GU's block normalises the same way in any slot and the
//!   normalised mask is still 0 or 1;
//! - absent slots are multiplied out of the sum, pushed below φ's range (ReLU ≥ 0) for the max,
//!   and their attention scores lowered by 10⁴ (softmax weight e^−10⁴ = 0 in f32), so no pool
//!   can see what they hold (an all-empty set pools to zeros, −2 and zeros).
//!
//! Invariant exactly to what empty slots hold; to the order of the GUs up to the rounding of
//! the sums over the slots (≤ 1e-6 in the tests).
//!
//! φ is ReLU, not tanh like the MLPs: it runs on every slot (16 × the rows), and burn's flex
//! backend computes ReLU as a plain select but tanh ([`crate::activation::tanh`]) through
//! `expf`, twice (the backward pass recomputes it): with a tanh φ the update took 1.7 s per
//! 2,048 steps.
//!
//! The same computation is written as ONNX by [`SetEncoder::to_onnx`] (MatMul over the slots,
//! ReduceSum / ReduceMax / Softmax over axis 1).

use burn::module::Module;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::{relu, softmax};
use serde::{Deserialize, Serialize};

use planner::obs::ObsSpec;

use super::normalize::{NORM_EPS, RunningMeanStd};
use crate::onnx::GraphBuilder;

/// How far an empty slot's attention score is lowered (softmax weight e^−10⁴ = 0).
const ABSENT_SCORE: f32 = 1e4;

/// How far an empty slot's φ is lowered for the max pool: below ReLU's range [0, ∞).
const ABSENT_MAX_SHIFT: f32 = 2.0;

/// How the policy and value networks read the observation.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Encoder {
    /// The whole observation into the MLP (CleanRL's layout).
    #[default]
    Flat,
    /// A shared per-GU network of these hidden widths (ReLU), masked mean, max and attention
    /// pooling.
    Set(Vec<usize>),
}

impl Encoder {
    /// `flat` or `set:32-32`.
    pub fn label(&self) -> String {
        match self {
            Encoder::Flat => "flat".into(),
            Encoder::Set(w) => format!(
                "set:{}",
                w.iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join("-")
            ),
        }
    }
}

impl std::str::FromStr for Encoder {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?} is not an encoder: use flat or set:W1-W2 (widths > 0)");
        match s {
            "flat" => Ok(Encoder::Flat),
            _ => {
                let w = s.strip_prefix("set:").ok_or_else(bad)?;
                let widths = w
                    .split('-')
                    .map(|x| x.parse::<usize>().ok().filter(|v| (1..=4096).contains(v)))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(bad)?;
                Ok(Encoder::Set(widths))
            }
        }
    }
}

/// Where the GU blocks are in an observation of [`ObsSpec`]'s layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SlotLayout {
    /// Features before the first GU block.
    pub head: usize,
    /// Features per GU block.
    pub block: usize,
    pub slots: usize,
    /// Index of the 0/1 presence mask within a block.
    pub mask: usize,
}

impl SlotLayout {
    /// The layout of an observation of `obs_dim` features, if it is one of [`ObsSpec`]'s.
    pub fn for_obs_dim(obs_dim: usize) -> Option<SlotLayout> {
        let body = obs_dim.checked_sub(ObsSpec::UAV_FEATURES)?;
        (body % ObsSpec::GU_FEATURES == 0 && body > 0).then_some(SlotLayout {
            head: ObsSpec::UAV_FEATURES,
            block: ObsSpec::GU_FEATURES,
            slots: body / ObsSpec::GU_FEATURES,
            mask: ObsSpec::GU_MASK_FEATURE,
        })
    }

    pub fn dim(&self) -> usize {
        self.head + self.block * self.slots
    }
}

/// The observation statistics a set encoder needs, from per-column ones: each GU feature's
/// mean and variance pooled over the slots (every slot column has seen the same number of rows,
/// so the pooled moments are the averages of the slots' moments), the mask column left as it is
/// (mean 0, variance 1 − ε, so its scale is 1).
pub fn tied_statistics(rms: &RunningMeanStd, layout: &SlotLayout) -> RunningMeanStd {
    let mut out = rms.clone();
    let s = layout.slots as f64;
    for j in 0..layout.block {
        let cols = (0..layout.slots).map(|i| layout.head + i * layout.block + j);
        let (mean, var) = if j == layout.mask {
            (0.0, 1.0 - NORM_EPS)
        } else {
            let m = cols.clone().map(|c| rms.mean[c]).sum::<f64>() / s;
            let second = cols
                .clone()
                .map(|c| rms.var[c] + rms.mean[c] * rms.mean[c])
                .sum::<f64>()
                / s;
            (m, (second - m * m).max(0.0))
        };
        for c in cols {
            out.mean[c] = mean;
            out.var[c] = var;
        }
    }
    out
}

/// φ, shared by the GU slots, and the pooling.
#[derive(Module, Debug)]
pub struct SetEncoder {
    pub(crate) phi: Vec<Linear>,
    /// The attention pool's score of each φ output.
    pub(crate) score: Linear,
    #[module(skip)]
    pub(crate) layout: SlotLayout,
}

impl SetEncoder {
    pub fn new(layout: SlotLayout, widths: &[usize], device: &Device) -> Self {
        let mut dims = vec![layout.block];
        dims.extend_from_slice(widths);
        let phi = dims
            .windows(2)
            .map(|w| super::layer::layer(w[0], w[1], std::f64::consts::SQRT_2, device))
            .collect();
        let w = *dims.last().unwrap_or(&layout.block);
        let score = super::layer::layer(w, 1, 1.0, device);
        SetEncoder { phi, score, layout }
    }

    /// Width of the encoded observation: the UAV features and the three pools.
    pub fn out_dim(&self) -> usize {
        self.layout.head + 3 * self.width()
    }

    /// Multiply-adds of one observation row through φ (on every slot) and the attention score.
    pub fn macs_per_row(&self) -> usize {
        let per_slot: usize = self
            .phi
            .iter()
            .chain(std::iter::once(&self.score))
            .map(super::layer::macs)
            .sum();
        self.layout.slots * per_slot
    }

    /// Multiply-adds of one row through φ's first layer, the one reading the observation.
    pub fn input_layer_macs_per_row(&self) -> usize {
        self.layout.slots * self.phi.first().map_or(0, super::layer::macs)
    }

    fn width(&self) -> usize {
        self.phi
            .last()
            .map(|l| l.weight.val().dims()[1])
            .unwrap_or(self.layout.block)
    }

    /// `[n, obs_dim]` normalised observations → `[n, out_dim]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let [n, _] = x.dims();
        let l = self.layout;
        let uav = x.clone().slice([0..n, 0..l.head]);
        let gus = x
            .slice([0..n, l.head..l.dim()])
            .reshape([n, l.slots, l.block]);
        let mask = gus.clone().slice([0..n, 0..l.slots, l.mask..l.mask + 1]);

        // φ on all slots of all rows as one [n·slots, block] matrix: burn runs a 3-D input
        // through Linear as n small batched products.
        let mut h = gus.reshape([n * l.slots, l.block]);
        for layer in &self.phi {
            h = relu(layer.forward(h));
        }
        let w = self.width();
        let scores = self.score.forward(h.clone()).reshape([n, l.slots, 1]);
        let h = h.reshape([n, l.slots, w]);
        let hm = h * mask.clone();
        let count = mask.clone().sum_dim(1).reshape([n, 1]).clamp_min(1.0);
        let mean = hm.clone().sum_dim(1).reshape([n, w]) / count;
        let below = mask.sub_scalar(1.0); // 0 present, −1 absent
        let scores = scores + below.clone().mul_scalar(ABSENT_SCORE);
        let weights = softmax(scores, 1);
        let attn = (hm.clone() * weights).sum_dim(1).reshape([n, w]);
        let max = (hm + below.mul_scalar(ABSENT_MAX_SHIFT))
            .max_dim(1)
            .reshape([n, w]);
        Tensor::cat(vec![uav, mean, max, attn], 1)
    }

    /// The same as ONNX nodes on the normalised observation `x` (`[batch, obs_dim]`).
    pub fn to_onnx(&self, g: &mut GraphBuilder, x: &str) -> anyhow::Result<String> {
        let l = self.layout;
        let uav = g.columns(x, 0, l.head as i64);
        let flat = g.columns(x, l.head as i64, l.dim() as i64);
        let shape = g.constant_i64("shape", &[0, l.slots as i64, l.block as i64]);
        let gus = g.node("Reshape", &[&flat, &shape], vec![]);
        let (m0, m1, axis2) = (
            g.constant_i64("starts", &[l.mask as i64]),
            g.constant_i64("ends", &[l.mask as i64 + 1]),
            g.constant_i64("axes", &[2]),
        );
        let mask = g.node("Slice", &[&gus, &m0, &m1, &axis2], vec![]);
        let mut h = gus;
        for layer in &self.phi {
            let z = g.linear_any_rank(&h, layer)?;
            h = g.relu(&z);
        }
        let hm = g.node("Mul", &[&h, &mask], vec![]);
        let one = g.constant_f32("one", &[], &[1.0]);
        let below = g.node("Sub", &[&mask, &one], vec![]);
        let axis1 = g.constant_i64("axes", &[1]);
        let keep0 = || crate::onnx::attr_int("keepdims", 0);
        let sum = g.node("ReduceSum", &[&hm, &axis1], vec![keep0()]);
        let count = g.node("ReduceSum", &[&mask, &axis1], vec![keep0()]);
        let count = g.node("Max", &[&count, &one], vec![]);
        let mean = g.node("Div", &[&sum, &count], vec![]);
        let shift = g.constant_f32("shift", &[], &[ABSENT_MAX_SHIFT]);
        let shifted = g.node("Mul", &[&below, &shift], vec![]);
        let lowered = g.add(&hm, &shifted);
        let axes = crate::onnx::attr_ints("axes", &[1]);
        let max = g.node("ReduceMax", &[&lowered], vec![axes, keep0()]);
        let scores = g.linear_any_rank(&h, &self.score)?;
        let big = g.constant_f32("absent", &[], &[ABSENT_SCORE]);
        let penalty = g.node("Mul", &[&below, &big], vec![]);
        let scores = g.add(&scores, &penalty);
        let weights = g.node(
            "Softmax",
            &[&scores],
            vec![crate::onnx::attr_int("axis", 1)],
        );
        let weighted = g.node("Mul", &[&hm, &weights], vec![]);
        let attn = g.node("ReduceSum", &[&weighted, &axis1], vec![keep0()]);
        Ok(g.concat_columns(&[&uav, &mean, &max, &attn]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const SLOTS: usize = 5;

    fn layout() -> SlotLayout {
        SlotLayout::for_obs_dim(ObsSpec::new(SLOTS).dim()).expect("a mission layout")
    }

    fn encoder() -> SetEncoder {
        let device = Device::flex();
        crate::seeded::seeded(&device, 9, || SetEncoder::new(layout(), &[12, 10], &device))
    }

    fn encode(e: &SetEncoder, row: &[f32]) -> Vec<f32> {
        let x = Tensor::<2>::from_data(
            TensorData::new(row.to_vec(), [1, row.len()]),
            &Device::flex(),
        );
        e.forward(x)
            .into_data()
            .as_slice::<f32>()
            .expect("f32")
            .to_vec()
    }

    /// A normalised observation with `present` GUs in the first slots, features from `vals`.
    fn row(vals: &[f32], present: usize) -> Vec<f32> {
        let l = layout();
        let mut r: Vec<f32> = vals.iter().cycle().take(l.dim()).copied().collect();
        for i in 0..l.slots {
            r[l.head + i * l.block + l.mask] = f32::from(u8::from(i < present));
        }
        r
    }

    fn close(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn the_encoding_ignores_the_order_of_the_gus_and_what_empty_slots_hold(
            vals in proptest::collection::vec(-3.0f32..3.0, 61),
            present in 0usize..=SLOTS,
            perm_seed in any::<u64>(),
            junk in proptest::collection::vec(-9.0f32..9.0, 8),
        ) {
            let (l, e) = (layout(), encoder());
            let base = row(&vals, present);
            let want = encode(&e, &base);
            // Any order of the slots (present and empty ones mixed).
            let mut order: Vec<usize> = (0..l.slots).collect();
            let mut s = perm_seed;
            for i in (1..order.len()).rev() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                order.swap(i, (s >> 33) as usize % (i + 1));
            }
            let mut shuffled = base.clone();
            for (to, from) in order.iter().enumerate() {
                let (a, b) = (l.head + to * l.block, l.head + from * l.block);
                shuffled[a..a + l.block].copy_from_slice(&base[b..b + l.block]);
            }
            prop_assert!(close(&encode(&e, &shuffled), &want));
            // Anything in the empty slots' features.
            let mut filled = base.clone();
            for i in present..l.slots {
                for (k, v) in junk.iter().enumerate().take(l.block) {
                    if k != l.mask {
                        filled[l.head + i * l.block + k] = *v;
                    }
                }
            }
            prop_assert!(close(&encode(&e, &filled), &want));
            // The UAV features pass through.
            prop_assert!(close(&want[..l.head], &base[..l.head]));
        }
    }

    /// A present GU's features do matter. A fixed row, not a drawn one: with ReLU φ a drawn GU
    /// can sit where every unit is off for a small move (proptest found one), so no drawn
    /// case can promise it.
    #[test]
    fn a_present_gus_features_change_the_encoding() {
        let (l, e) = (layout(), encoder());
        let vals: Vec<f32> = (0..61)
            .map(|k| ((k * 37 % 23) as f32) / 23.0 * 6.0 - 3.0)
            .collect();
        let base = row(&vals, 3);
        let want = encode(&e, &base);
        for slot in 0..3 {
            let mut moved = base.clone();
            moved[l.head + slot * l.block] += 1.0;
            assert!(!close(&encode(&e, &moved), &want), "slot {slot}");
        }
        // An empty slot's do not.
        let mut moved = base.clone();
        moved[l.head + 3 * l.block] += 1.0;
        assert!(close(&encode(&e, &moved), &want));
    }

    #[test]
    fn tied_statistics_are_shared_by_the_slots_and_leave_the_mask_unscaled() {
        let l = layout();
        let rows: Vec<f32> = (0..40 * l.dim())
            .map(|i| ((i * 37 % 23) as f32) * 0.3 - (i % 3) as f32)
            .collect();
        let mut rms = RunningMeanStd::new(l.dim());
        rms.update(&rows);
        let tied = tied_statistics(&rms, &l);
        // The UAV columns are untouched.
        assert_eq!(tied.mean[..l.head], rms.mean[..l.head]);
        assert_eq!(tied.var[..l.head], rms.var[..l.head]);
        for j in 0..l.block {
            // Pooled over the slots: the moments of all the slots' values together.
            let vals: Vec<f64> = rows
                .chunks(l.dim())
                .flat_map(|r| (0..l.slots).map(move |i| f64::from(r[l.head + i * l.block + j])))
                .collect();
            let m = vals.iter().sum::<f64>() / vals.len() as f64;
            let v = vals.iter().map(|x| (x - m).powi(2)).sum::<f64>() / vals.len() as f64;
            for i in 0..l.slots {
                let c = l.head + i * l.block + j;
                if j == l.mask {
                    assert_eq!((tied.mean[c], tied.var[c]), (0.0, 1.0 - NORM_EPS));
                } else {
                    // The running statistics start from a tiny prior count: close, not equal.
                    assert!(
                        (tied.mean[c] - m).abs() < 1e-4,
                        "{j}: {} vs {m}",
                        tied.mean[c]
                    );
                    assert!(
                        (tied.var[c] - v).abs() < 1e-3 * v.max(1.0),
                        "{j}: {} vs {v}",
                        tied.var[c]
                    );
                }
            }
        }
        // A mask normalises to itself.
        let mut r = row(&[0.5], 2);
        tied.normalize(&mut r, 10.0);
        let masks: Vec<f32> = (0..l.slots)
            .map(|i| r[l.head + i * l.block + l.mask])
            .collect();
        assert_eq!(masks, vec![1.0, 1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn encoders_parse_and_print_alike_and_bad_ones_are_named() {
        for e in [
            Encoder::Flat,
            Encoder::Set(vec![32, 32]),
            Encoder::Set(vec![8]),
        ] {
            assert_eq!(e.label().parse::<Encoder>(), Ok(e));
        }
        for bad in ["set:", "set:0", "set:32-", "deep", "set:a-b"] {
            let err = bad.parse::<Encoder>().expect_err(bad);
            assert!(err.contains(bad), "{err}");
        }
        assert_eq!(SlotLayout::for_obs_dim(ObsSpec::UAV_FEATURES), None);
        assert_eq!(SlotLayout::for_obs_dim(ObsSpec::UAV_FEATURES + 3), None);
    }
}
