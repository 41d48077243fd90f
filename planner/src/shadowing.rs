//! Spatially correlated log-normal shadowing of a link, as a deterministic function of the
//! GU and UAV positions and a seed.
//!
//! Gudmundson's model gives shadowing an exponential autocorrelation `exp(−Δ/d_c)` in the distance
//! a terminal moves. For a link with two ends the field is a function of both positions; we use
//! the product kernel `ρ = exp(−|Δ_GU|/d_GU)·exp(−|Δ_UAV|/d_UAV)`, so moving either end by its
//! decorrelation distance decorrelates the link to 1/e. The field is drawn with random Fourier
//! features (Rahimi & Recht 2007): by Bochner's theorem the spectrum of `exp(−|Δ|/d)` in 3-D is
//! a multivariate Cauchy law, sampled as `z / (d·|g|)` with `z ~ N(0, I₃)`, `g ~ N(0, 1)`, and
//! `f(x) = √(2/M)·Σ cos(wᵢ·x + bᵢ)` has exactly that covariance in expectation over the draw,
//! zero mean and unit variance. It costs `M` cosines per link, needs no grid and is continuous.
//!
//! Written by hand: no crate draws RFF fields with a product kernel over link end points.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::StdRng};
use rand_distr::StandardNormal;

/// Frequencies are drawn from a Cauchy law, whose tail would occasionally give a plane wave of
/// sub-millimetre wavelength; the draw of `|g|` is floored so `|w| ≤ |z|/(d·G_FLOOR)`. This only
/// removes structure far below a metre.
const G_FLOOR: f64 = 0.02;

/// `cos x` to within 1e-8 absolute, for |x| < 1e6, in straight-line arithmetic.
///
/// The field costs `M` cosines per link and libm's `cos` was 90 % of a ground-truth evaluation
/// (measured: 27 ns each with arguments of a few thousand radians). Range reduction to
/// `[−π, π]` by rounding `x/2π` (the 1.5·2⁵² trick rounds to nearest without a libm call), a fold
/// to `[0, π/2]`, then Taylor terms to z¹⁴: the remainder is below z¹⁶/16! ≈ 7e-11 at π/2; the
/// reduction loses about |x|·1e-16. Field arguments stay below ~1e4 rad.
/// Written by hand: no crate offers a branch-free f64 cosine that the compiler can vectorise.
#[inline]
pub fn fast_cos(x: f64) -> f64 {
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5·2^52
    let r = x * (1.0 / std::f64::consts::TAU);
    let r = r - ((r + ROUND) - ROUND);
    let z = (r * std::f64::consts::TAU).abs();
    let fold = z > std::f64::consts::FRAC_PI_2;
    let z = if fold { std::f64::consts::PI - z } else { z };
    let z2 = z * z;
    let c = 1.0
        + z2 * (-1.0 / 2.0
            + z2 * (1.0 / 24.0
                + z2 * (-1.0 / 720.0
                    + z2 * (1.0 / 40_320.0
                        + z2 * (-1.0 / 3_628_800.0
                            + z2 * (1.0 / 479_001_600.0 + z2 * (-1.0 / 87_178_291_200.0)))))));
    if fold { -c } else { c }
}

/// A unit-variance, zero-mean shadowing field over (GU position, UAV position).
#[derive(Debug, Clone)]
pub struct ShadowingField {
    /// Frequencies and phases, one array per component so the sum vectorises.
    w: [Vec<f64>; 7],
    scale: f64,
}

impl ShadowingField {
    pub fn new(
        seed: u64,
        n_features: usize,
        decorrelation_gu_m: f64,
        decorrelation_uav_m: f64,
    ) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let n = n_features.max(1);
        let cauchy3 = |d: f64, rng: &mut StdRng| {
            let g: f64 = rng.sample::<f64, _>(StandardNormal).abs().max(G_FLOOR);
            let z: [f64; 3] = [
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
            ];
            [z[0] / (d * g), z[1] / (d * g), z[2] / (d * g)]
        };
        let mut w: [Vec<f64>; 7] = Default::default();
        for _ in 0..n {
            let wg = cauchy3(decorrelation_gu_m, &mut rng);
            let wu = cauchy3(decorrelation_uav_m, &mut rng);
            let b = rng.random::<f64>() * std::f64::consts::TAU;
            for (k, v) in [wg[0], wg[1], wg[2], wu[0], wu[1], wu[2], b]
                .into_iter()
                .enumerate()
            {
                w[k].push(v);
            }
        }
        ShadowingField {
            w,
            scale: (2.0 / n as f64).sqrt(),
        }
    }

    /// The field's value (unit variance) for the link between `gu` and `uav`.
    pub fn value(&self, gu: &Vector3<f64>, uav: &Vector3<f64>) -> f64 {
        let [w0, w1, w2, w3, w4, w5, w6] = &self.w;
        let n = w0.len();
        let (w1, w2, w3, w4, w5, w6) = (&w1[..n], &w2[..n], &w3[..n], &w4[..n], &w5[..n], &w6[..n]);
        let mut s = 0.0;
        for k in 0..n {
            let arg = w0[k] * gu.x
                + w1[k] * gu.y
                + w2[k] * gu.z
                + w3[k] * uav.x
                + w4[k] * uav.y
                + w5[k] * uav.z
                + w6[k];
            s += fast_cos(arg);
        }
        s * self.scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sample variance and correlation at a given separation, pooled over many seeds (one RFF draw
    /// with M features is itself a random field whose own statistics scatter).
    fn pooled_stats(sep_gu: f64, sep_uav: f64) -> (f64, f64) {
        let (mut sxx, mut sxy, mut n) = (0.0, 0.0, 0.0);
        for seed in 0..40 {
            let f = ShadowingField::new(seed, 128, 40.0, 100.0);
            for k in 0..50 {
                let gu = Vector3::new(37.0 * k as f64, 11.0 * k as f64, 1.5);
                let uav = Vector3::new(500.0 - 13.0 * k as f64, 300.0, 400.0);
                let a = f.value(&gu, &uav);
                let b = f.value(
                    &(gu + Vector3::new(sep_gu, 0.0, 0.0)),
                    &(uav + Vector3::new(0.0, sep_uav, 0.0)),
                );
                sxx += a * a;
                sxy += a * b;
                n += 1.0;
            }
        }
        (sxx / n, sxy / sxx)
    }

    #[test]
    fn unit_variance_and_exponential_correlation() {
        let (var, rho0) = pooled_stats(0.0, 0.0);
        assert!((var - 1.0).abs() < 0.1, "variance {var}");
        assert!((rho0 - 1.0).abs() < 1e-12);
        // One GU decorrelation distance: e^-1 = 0.368.
        let (_, rho_gu) = pooled_stats(40.0, 0.0);
        assert!((rho_gu - 0.368).abs() < 0.1, "rho at d_GU {rho_gu}");
        // One of each: e^-2 = 0.135.
        let (_, rho_both) = pooled_stats(40.0, 100.0);
        assert!((rho_both - 0.135).abs() < 0.1, "rho at both {rho_both}");
        // Far apart: uncorrelated.
        let (_, rho_far) = pooled_stats(400.0, 0.0);
        assert!(rho_far.abs() < 0.1, "rho far {rho_far}");
    }

    #[test]
    fn fast_cos_matches_libm() {
        let mut worst: f64 = 0.0;
        for i in -200_000..200_000 {
            let x = i as f64 * 0.0137 + 1e-3 * (i % 7) as f64;
            worst = worst.max((fast_cos(x) - x.cos()).abs());
        }
        for x in [0.0, 1e4 + 0.3, -7.5e5, std::f64::consts::FRAC_PI_2] {
            worst = worst.max((fast_cos(x) - x.cos()).abs());
        }
        assert!(worst < 1e-8, "worst error {worst}");
    }

    #[test]
    fn deterministic_for_seed_and_positions() {
        let gu = Vector3::new(10.0, 20.0, 1.5);
        let uav = Vector3::new(300.0, 200.0, 500.0);
        let a = ShadowingField::new(9, 64, 40.0, 100.0).value(&gu, &uav);
        let b = ShadowingField::new(9, 64, 40.0, 100.0).value(&gu, &uav);
        let c = ShadowingField::new(10, 64, 40.0, 100.0).value(&gu, &uav);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
