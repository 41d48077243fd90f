//! Training-level tests on a toy distribution and on channel data.

use super::nets::Lipschitz;
use super::train::{Rows, WganConfig, train_rows};
use crate::quality::ks_complement;
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};

/// A 2-D toy: x ~ N(0.5, 0.1²), y ~ N(−0.3, 0.2²), correlated.
fn toy(n: usize) -> Rows {
    let mut rng = StdRng::seed_from_u64(11);
    let (a, b) = (
        Normal::new(0.5, 0.1).expect("n"),
        Normal::new(0.0, 0.15).expect("n"),
    );
    let mut x = vec![];
    for _ in 0..n {
        let u: f64 = a.sample(&mut rng);
        x.push(u as f32);
        x.push((-0.3 + (u - 0.5) + b.sample(&mut rng)) as f32);
    }
    Rows {
        n,
        d: 2,
        x,
        d_cond: 0,
        cond: vec![],
    }
}

/// The exact W₁ between two 1-D empirical distributions of equal size.
fn w1(a: &[f64], b: &[f64]) -> f64 {
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64
}

fn generated(g: &super::nets::Generator, n: usize, nz: usize) -> Vec<f32> {
    use burn::prelude::*;
    let device = Device::flex();
    let mut rng = StdRng::seed_from_u64(99);
    let z: Vec<f32> = (0..n * nz)
        .map(|_| rand_distr::StandardNormal.sample(&mut rng))
        .collect();
    g.forward(
        Tensor::from_data(TensorData::new(z, [n, nz]), &device),
        &[false, false],
    )
    .into_data()
    .as_slice::<f32>()
    .expect("f32")
    .to_vec()
}

fn column(rows: &[f32], k: usize) -> Vec<f64> {
    rows.chunks(2).map(|r| f64::from(r[k])).collect()
}

#[test]
fn a_short_run_moves_the_generator_towards_a_toy_distribution_for_every_constraint() {
    let real = toy(2048);
    for lipschitz in [
        Lipschitz::Clip { c: 0.05 },
        Lipschitz::Spectral,
        Lipschitz::Gp { lambda: 10.0 },
    ] {
        let cfg = WganConfig {
            lipschitz,
            noise_dim: 8,
            generator_widths: vec![64, 64],
            critic_widths: vec![64, 64],
            lr: 3e-4,
            beta1: 0.5,
            beta2: 0.9,
            batch: 128,
            n_critic: 5,
            epochs: 1,
            ..WganConfig::default()
        };
        let (g0, _) = train_rows(&real, &[false, false], &cfg, |_| {}).expect("train");
        let long = WganConfig {
            epochs: 300,
            ..cfg.clone()
        };
        let (g, curve) = train_rows(&real, &[false, false], &long, |_| {}).expect("train");
        let (before, after) = (generated(&g0, 2048, 8), generated(&g, 2048, 8));
        for k in 0..2 {
            let r = column(&real.x, k);
            let (w_before, w_after) = (w1(&r, &column(&before, k)), w1(&r, &column(&after, k)));
            let ks_before = ks_complement(&r, &column(&before, k)).expect("ks");
            let ks_after = ks_complement(&r, &column(&after, k)).expect("ks");
            assert!(
                w_after < 0.5 * w_before,
                "{lipschitz:?} column {k}: W1 {w_before} → {w_after}"
            );
            assert!(
                ks_after > ks_before + 0.2,
                "{lipschitz:?} column {k}: KS {ks_before} → {ks_after}"
            );
        }
        // The critic's own estimate falls from its peak.
        let peak = curve
            .iter()
            .map(|c| c.wasserstein)
            .fold(f64::NEG_INFINITY, f64::max);
        let last = curve.last().expect("curve").wasserstein;
        assert!(
            last < 0.5 * peak,
            "{lipschitz:?}: W estimate peak {peak}, last {last}"
        );
    }
}

#[test]
fn bad_settings_are_refused_by_name() {
    let real = toy(10);
    for (cfg, field) in [
        (
            WganConfig {
                batch: 0,
                ..WganConfig::default()
            },
            "batch",
        ),
        (
            WganConfig {
                lr: f64::NAN,
                ..WganConfig::default()
            },
            "lr",
        ),
        (
            WganConfig {
                lipschitz: Lipschitz::Clip { c: -1.0 },
                ..WganConfig::default()
            },
            "clip",
        ),
        (
            WganConfig {
                critic_widths: vec![],
                ..WganConfig::default()
            },
            "critic_widths",
        ),
        (
            WganConfig {
                beta2: 1.0,
                ..WganConfig::default()
            },
            "beta2",
        ),
    ] {
        let e = train_rows(&real, &[false, false], &cfg, |_| {})
            .expect_err("refused")
            .to_string();
        assert!(e.contains(field), "{e}");
    }
    let empty = Rows { n: 0, ..toy(1) };
    assert!(train_rows(&empty, &[false, false], &WganConfig::default(), |_| {}).is_err());
}
