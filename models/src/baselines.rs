//! Honest baselines for the CKM, fitted on the same training split and scored on the same test
//! split, plus the metrics every model is reported with.
//!
//! - **A2G preset**: eq. (3) with the scenario's Al-Hourani parameters, untouched.
//! - **A2G fitted**: eq. (3) with (a, b, η_LoS, η_NLoS) fitted to the training data by least
//!   squares. For fixed (a, b) the model is linear in the excess losses,
//!   `L − FSPL = η_NLoS + (η_LoS − η_NLoS)·P_LoS(θ; a, b)`, so those have a closed form
//!   (variable projection); (a, b) are searched on a coarse log grid, then refined on a finer
//!   grid around the best cell.
//! - **kNN**: inverse-distance-weighted mean of the k nearest training links in the normalised
//!   (GU, UAV) position space (6-D).

use rayon::prelude::*;
use serde::Serialize;

use planner::a2g::{A2gParams, elevation_deg, fspl_db};

use crate::dataset::Sample;

/// Accuracy of a predictor on a set of links (gains in dB).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Metrics {
    pub n: usize,
    pub rmse_db: f64,
    pub mse_db2: f64,
    /// Mean absolute percentage error of the gain, %.
    pub mape_percent: f64,
    pub mean_error_db: f64,
}

/// Metrics of `pred` against `truth` (same length, gains in dB).
pub fn metrics(pred: &[f64], truth: &[f64]) -> Metrics {
    let n = pred.len().min(truth.len()).max(1);
    let (mut se, mut ape, mut e) = (0.0, 0.0, 0.0);
    for (p, t) in pred.iter().zip(truth) {
        se += (p - t).powi(2);
        ape += ((p - t) / t).abs();
        e += p - t;
    }
    let mse = se / n as f64;
    Metrics {
        n: pred.len().min(truth.len()),
        rmse_db: mse.sqrt(),
        mse_db2: mse,
        mape_percent: 100.0 * ape / n as f64,
        mean_error_db: e / n as f64,
    }
}

/// Gain predicted by an A2G model (−L̂).
pub fn a2g_gain_db(p: &A2gParams, carrier_hz: f64, s: &Sample) -> f64 {
    -p.mean_loss_db(carrier_hz, &s.uav, &s.gu)
}

/// Least-squares fit of (a, b, η_LoS, η_NLoS) to the training samples.
pub fn fit_a2g(train: &[Sample], carrier_hz: f64) -> A2gParams {
    let obs: Vec<(f64, f64)> = train
        .iter()
        .map(|s| {
            let excess = -s.gain_db - fspl_db(carrier_hz, (s.uav - s.gu).norm());
            (elevation_deg(&s.uav, &s.gu), excess)
        })
        .collect();
    // SSE and the closed-form (η_NLoS, η_LoS) for given (a, b).
    let solve = |a: f64, b: f64| -> (f64, f64, f64) {
        let (mut sp, mut spp, mut sy, mut spy, n) = (0.0, 0.0, 0.0, 0.0, obs.len() as f64);
        for &(th, y) in &obs {
            let p = 1.0 / (1.0 + a * (-b * (th - a)).exp());
            sp += p;
            spp += p * p;
            sy += y;
            spy += p * y;
        }
        let det = n * spp - sp * sp;
        if det.abs() < 1e-12 {
            return (f64::INFINITY, 0.0, 0.0);
        }
        let c1 = (n * spy - sp * sy) / det; // η_LoS − η_NLoS
        let c0 = (sy - c1 * sp) / n; // η_NLoS
        let sse: f64 = obs
            .iter()
            .map(|&(th, y)| {
                let p = 1.0 / (1.0 + a * (-b * (th - a)).exp());
                (y - c0 - c1 * p).powi(2)
            })
            .sum();
        (sse, c0, c1)
    };
    let log_grid = |lo: f64, hi: f64, n: usize| -> Vec<f64> {
        (0..n)
            .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
            .collect()
    };
    let search = |as_: &[f64], bs: &[f64]| -> (f64, f64, f64) {
        let cands: Vec<(f64, f64)> = as_
            .iter()
            .flat_map(|&a| bs.iter().map(move |&b| (a, b)))
            .collect();
        cands
            .par_iter()
            .map(|&(a, b)| (solve(a, b).0, a, b))
            .reduce(
                || (f64::INFINITY, 1.0, 0.1),
                |x, y| if y.0 < x.0 { y } else { x },
            )
    };
    let (_, a0, b0) = search(&log_grid(0.5, 60.0, 40), &log_grid(0.01, 2.0, 40));
    let (_, a1, b1) = search(
        &log_grid(a0 / 1.2, a0 * 1.2, 25),
        &log_grid(b0 / 1.2, b0 * 1.2, 25),
    );
    let (_, c0, c1) = solve(a1, b1);
    A2gParams {
        a: a1,
        b: b1,
        eta_los_db: c0 + c1,
        eta_nlos_db: c0,
    }
}

fn key(s: &Sample, size_m: f64, h_max_m: f64) -> [f64; 6] {
    [
        s.gu.x / size_m,
        s.gu.y / size_m,
        s.gu.z / h_max_m,
        s.uav.x / size_m,
        s.uav.y / size_m,
        s.uav.z / h_max_m,
    ]
}

/// kNN predictions (inverse-distance weighted) for `queries` from `train`.
pub fn knn_predict(
    train: &[Sample],
    queries: &[Sample],
    k: usize,
    size_m: f64,
    h_max_m: f64,
) -> Vec<f64> {
    let keys: Vec<[f64; 6]> = train.iter().map(|s| key(s, size_m, h_max_m)).collect();
    let k = k.clamp(1, train.len().max(1));
    queries
        .par_iter()
        .map(|q| {
            let qk = key(q, size_m, h_max_m);
            // The k smallest squared distances, kept sorted (k is small).
            let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
            for (i, t) in keys.iter().enumerate() {
                let d2: f64 = (0..6).map(|j| (t[j] - qk[j]).powi(2)).sum();
                if best.len() < k || d2 < best[best.len() - 1].0 {
                    let pos = best.partition_point(|b| b.0 < d2);
                    best.insert(pos, (d2, i));
                    best.truncate(k);
                }
            }
            let (mut wsum, mut vsum) = (0.0, 0.0);
            for (d2, i) in best {
                let w = 1.0 / (d2.sqrt() + 1e-6);
                wsum += w;
                vsum += w * train[i].gain_db;
            }
            vsum / wsum
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Split;
    use nalgebra::Vector3;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    #[test]
    fn metrics_by_hand() {
        let m = metrics(&[-100.0, -110.0], &[-102.0, -108.0]);
        assert!((m.rmse_db - 2.0).abs() < 1e-12);
        assert!((m.mse_db2 - 4.0).abs() < 1e-12);
        assert!((m.mape_percent - 100.0 * (2.0 / 102.0 + 2.0 / 108.0) / 2.0).abs() < 1e-9);
        assert!(m.mean_error_db.abs() < 1e-12);
    }

    #[test]
    fn fit_recovers_the_parameters_of_synthetic_a2g_data() {
        let truth = planner::a2g::A2gEnvironment::DenseUrban.params();
        let mut rng = StdRng::seed_from_u64(3);
        let samples: Vec<Sample> = (0..4000)
            .map(|_| {
                let gu = Vector3::new(
                    rng.random_range(0.0..1000.0),
                    rng.random_range(0.0..1000.0),
                    1.5,
                );
                let uav = Vector3::new(
                    rng.random_range(0.0..1000.0),
                    rng.random_range(0.0..1000.0),
                    rng.random_range(250.0..750.0),
                );
                let mut s = Sample {
                    gu,
                    uav,
                    gain_db: 0.0,
                    group: 0,
                    split: Split::Train,
                };
                s.gain_db = a2g_gain_db(&truth, 2e9, &s);
                s
            })
            .collect();
        let fit = fit_a2g(&samples, 2e9);
        let pred: Vec<f64> = samples.iter().map(|s| a2g_gain_db(&fit, 2e9, s)).collect();
        let m = metrics(
            &pred,
            &samples.iter().map(|s| s.gain_db).collect::<Vec<_>>(),
        );
        assert!(m.rmse_db < 0.05, "{fit:?} {m:?}");
    }

    #[test]
    fn knn_interpolates_a_smooth_field() {
        let mut rng = StdRng::seed_from_u64(4);
        let mk = |rng: &mut StdRng| {
            let gu = Vector3::new(
                rng.random_range(0.0..1000.0),
                rng.random_range(0.0..1000.0),
                1.5,
            );
            let uav = Vector3::new(
                rng.random_range(0.0..1000.0),
                rng.random_range(0.0..1000.0),
                500.0,
            );
            Sample {
                gain_db: -100.0 - 10.0 * (gu.x / 1000.0) - 5.0 * (uav.y / 1000.0),
                gu,
                uav,
                group: 0,
                split: Split::Train,
            }
        };
        let train: Vec<Sample> = (0..20000).map(|_| mk(&mut rng)).collect();
        let test: Vec<Sample> = (0..200).map(|_| mk(&mut rng)).collect();
        let pred = knn_predict(&train, &test, 8, 1000.0, 750.0);
        let m = metrics(&pred, &test.iter().map(|s| s.gain_db).collect::<Vec<_>>());
        assert!(m.rmse_db < 1.0, "{m:?}");
    }
}
