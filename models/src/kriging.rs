//! Ordinary Kriging baseline with an exponential covariance, on a subsample.
//!
//! Written by hand (no maintained Rust geostatistics crate does ordinary Kriging in more than
//! three dimensions); the linear algebra is nalgebra's Cholesky.
//!
//! A link is a point in 5-D, `v = (x_G, y_G, x_U, y_U, z_U) / X` (the GU height is constant).
//! The covariance is `C(h) = s·exp(−h/r)` plus a nugget `τ` on the diagonal, `s + τ` the sample
//! variance. With `a = C⁻¹(y − μ·1)` and the generalised-least-squares mean
//! `μ = 1ᵀC⁻¹y / 1ᵀC⁻¹1`, the ordinary-Kriging predictor is `ŷ(v) = μ + c(v)ᵀa` (the dual form
//! of the Kriging system with the unbiasedness constraint). The range `r` and the nugget share
//! are chosen on the validation split.
//!
//! Two targets: the gain itself (ordinary Kriging as the issue names it), and the residual of the
//! least-squares A2G fit (Kriging with the physics as a drift — the stronger baseline).

use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use rand::{SeedableRng, rngs::StdRng};
use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::Sample;

/// A fitted Kriging predictor.
#[derive(Debug, Clone)]
pub struct Kriging {
    points: Vec<[f64; 5]>,
    weights: Vec<f64>,
    mean: f64,
    pub params: KrigingParams,
}

/// Selected hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KrigingParams {
    /// Range `r` in units of the area side X.
    pub range: f64,
    /// Nugget share `τ / (s + τ)`.
    pub nugget_share: f64,
    /// Sample variance `s + τ` of the target, dB².
    pub variance_db2: f64,
    /// Support points.
    pub n: usize,
}

fn point(s: &Sample, size_m: f64) -> [f64; 5] {
    [s.gu.x, s.gu.y, s.uav.x, s.uav.y, s.uav.z].map(|v| v / size_m)
}

fn dist(a: &[f64; 5], b: &[f64; 5]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

impl Kriging {
    /// Fits on `points`/`y` with the given range and nugget share; `None` if the covariance
    /// matrix is not positive definite (numerically).
    pub fn fit(points: Vec<[f64; 5]>, y: &[f64], range: f64, nugget_share: f64) -> Option<Self> {
        let n = points.len();
        let m = y.iter().sum::<f64>() / n.max(1) as f64;
        let var = (y.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n.max(1) as f64).max(1e-12);
        let (sill, nugget) = (var * (1.0 - nugget_share), var * nugget_share);
        let c = DMatrix::from_fn(n, n, |i, j| {
            sill * (-dist(&points[i], &points[j]) / range).exp() + if i == j { nugget } else { 0.0 }
        });
        let chol = c.cholesky()?;
        let yv = DVector::from_column_slice(y);
        let ones = DVector::from_element(n, 1.0);
        let ci_y = chol.solve(&yv);
        let ci_1 = chol.solve(&ones);
        let mean = ci_y.sum() / ci_1.sum();
        let a = chol.solve(&(yv - ones * mean));
        Some(Kriging {
            points,
            weights: a.as_slice().to_vec(),
            mean,
            params: KrigingParams {
                range,
                nugget_share,
                variance_db2: var,
                n,
            },
        })
    }

    /// `μ + c(v)ᵀa` at every point of `at`.
    pub fn predict(&self, at: &[[f64; 5]]) -> Vec<f64> {
        let sill = self.params.variance_db2 * (1.0 - self.params.nugget_share);
        at.par_iter()
            .map(|v| {
                self.mean
                    + self
                        .points
                        .iter()
                        .zip(&self.weights)
                        .map(|(p, w)| w * sill * (-dist(p, v) / self.params.range).exp())
                        .sum::<f64>()
            })
            .collect()
    }
}

/// Fits on a random subsample of `support` training links (target `target(s)`), choosing range
/// and nugget by validation RMSE on up to 2,000 validation links.
pub fn fit_selected(
    train: &[Sample],
    val: &[Sample],
    target: impl Fn(&Sample) -> f64 + Sync,
    support: usize,
    size_m: f64,
    seed: u64,
) -> Option<Kriging> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut idx: Vec<usize> = (0..train.len()).collect();
    idx.shuffle(&mut rng);
    idx.truncate(support);
    let pts: Vec<[f64; 5]> = idx.iter().map(|&i| point(&train[i], size_m)).collect();
    let y: Vec<f64> = idx.iter().map(|&i| target(&train[i])).collect();
    let mut vidx: Vec<usize> = (0..val.len()).collect();
    vidx.shuffle(&mut rng);
    vidx.truncate(2000);
    let vp: Vec<[f64; 5]> = vidx.iter().map(|&i| point(&val[i], size_m)).collect();
    let vy: Vec<f64> = vidx.iter().map(|&i| target(&val[i])).collect();
    let mut best: Option<(f64, Kriging)> = None;
    for range in [0.02, 0.05, 0.1, 0.2, 0.5] {
        for nugget in [0.05, 0.2, 0.5] {
            let Some(k) = Kriging::fit(pts.clone(), &y, range, nugget) else {
                continue;
            };
            let p = k.predict(&vp);
            let mse = p.iter().zip(&vy).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
                / vy.len().max(1) as f64;
            if best.as_ref().is_none_or(|(m, _)| mse < *m) {
                best = Some((mse, k));
            }
        }
    }
    best.map(|(_, k)| k)
}

/// Predictions at `test` links.
pub fn predict_samples(k: &Kriging, test: &[Sample], size_m: f64) -> Vec<f64> {
    let pts: Vec<[f64; 5]> = test.iter().map(|s| point(s, size_m)).collect();
    k.predict(&pts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kriging_interpolates_a_smooth_field_and_honours_the_data_without_nugget() {
        let f = |p: &[f64; 5]| 10.0 * (3.0 * p[0]).sin() + 5.0 * p[4];
        let mut rng = StdRng::seed_from_u64(3);
        use rand::Rng;
        let pts: Vec<[f64; 5]> = (0..400)
            .map(|_| std::array::from_fn(|_| rng.random::<f64>()))
            .collect();
        let y: Vec<f64> = pts.iter().map(f).collect();
        let k = Kriging::fit(pts.clone(), &y, 0.5, 1e-6).expect("positive definite");
        // At the data: exact up to the tiny nugget.
        let at = k.predict(&pts[..20]);
        for (a, b) in at.iter().zip(&y) {
            assert!((a - b).abs() < 0.05, "{a} vs {b}");
        }
        // Between them: far better than the mean.
        let test: Vec<[f64; 5]> = (0..200)
            .map(|_| std::array::from_fn(|_| rng.random::<f64>()))
            .collect();
        let truth: Vec<f64> = test.iter().map(f).collect();
        let pred = k.predict(&test);
        let mean = y.iter().sum::<f64>() / y.len() as f64;
        let rmse = |p: &dyn Fn(usize) -> f64| {
            (truth
                .iter()
                .enumerate()
                .map(|(i, t)| (p(i) - t).powi(2))
                .sum::<f64>()
                / truth.len() as f64)
                .sqrt()
        };
        let (rk, rm) = (rmse(&|i| pred[i]), rmse(&|_| mean));
        assert!(rk < 0.3 * rm, "kriging {rk} vs mean {rm}");
    }
}
