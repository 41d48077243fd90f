//! The augmentation baselines a generator must beat (issue 15): more samples made without any
//! learning, so that "augmentation helps" is measured against what is free.
//!
//! - [`jitter`]: real samples drawn with replacement, their gain perturbed by Gaussian noise of
//!   the data's own residual scale (positions kept: moving them would break the geometry the
//!   gain belongs to).
//! - [`a2g_samples`]: the real links' positions drawn with replacement, each given a gain from
//!   the A2G model fitted on the real samples: LoS or NLoS drawn with P_LoS(elevation), the
//!   model's excess loss, and Gaussian shadowing ([`shadow_sigma_db`]: the fit's residual spread
//!   less the LoS/NLoS mixture's).

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use planner::a2g::{A2gParams, elevation_deg, fspl_db};

use crate::baselines::{a2g_gain_db, fit_a2g};
use crate::dataset::Sample;

/// Why samples could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AugmentError {
    #[error("no real samples to augment")]
    NoSamples,
    #[error("{field} must be finite and ≥ 0, got {value}")]
    BadValue { field: &'static str, value: f64 },
}

fn non_negative(field: &'static str, value: f64) -> Result<f64, AugmentError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(AugmentError::BadValue { field, value })
    }
}

/// `n` samples of `real`, drawn with replacement, each gain plus N(0, `gain_sigma_db`²).
pub fn jitter(
    real: &[Sample],
    n: usize,
    gain_sigma_db: f64,
    seed: u64,
) -> Result<Vec<Sample>, AugmentError> {
    let sigma = non_negative("gain_sigma_db", gain_sigma_db)?;
    if real.is_empty() {
        return Err(AugmentError::NoSamples);
    }
    let noise = Normal::new(0.0, sigma).map_err(|_| AugmentError::BadValue {
        field: "gain_sigma_db",
        value: sigma,
    })?;
    let mut rng = StdRng::seed_from_u64(seed);
    Ok((0..n)
        .map(|_| {
            let mut s = real[rng.random_range(0..real.len())].clone();
            s.gain_db += noise.sample(&mut rng);
            s
        })
        .collect())
}

/// The standard deviation of `real`'s gains around the A2G model `p`, dB.
pub fn residual_sigma_db(real: &[Sample], p: &A2gParams, carrier_hz: f64) -> f64 {
    let n = real.len().max(1) as f64;
    let r: Vec<f64> = real
        .iter()
        .map(|s| s.gain_db - a2g_gain_db(p, carrier_hz, s))
        .collect();
    let mean = r.iter().sum::<f64>() / n;
    (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// The shadowing of `real` around the A2G model `p`, dB: the residual variance around the mean
/// model less what the LoS/NLoS mixture itself spreads (E[p(1−p)]·(η_NLoS − η_LoS)²), so that
/// drawing the state and then the shadowing gives back the real data's spread.
pub fn shadow_sigma_db(real: &[Sample], p: &A2gParams, carrier_hz: f64) -> f64 {
    let n = real.len().max(1) as f64;
    let mixture = real
        .iter()
        .map(|s| {
            let q = p.los_probability(elevation_deg(&s.uav, &s.gu));
            q * (1.0 - q)
        })
        .sum::<f64>()
        / n
        * (p.eta_nlos_db - p.eta_los_db).powi(2);
    (residual_sigma_db(real, p, carrier_hz).powi(2) - mixture)
        .max(0.0)
        .sqrt()
}

/// `n` links at positions of `real` (drawn with replacement) with gains from the A2G model fitted
/// on `real`; returns them and the fitted model.
pub fn a2g_samples(
    real: &[Sample],
    carrier_hz: f64,
    n: usize,
    seed: u64,
) -> Result<(Vec<Sample>, A2gParams), AugmentError> {
    if real.is_empty() {
        return Err(AugmentError::NoSamples);
    }
    let p = fit_a2g(real, carrier_hz);
    let sigma = shadow_sigma_db(real, &p, carrier_hz);
    let shadow = Normal::new(0.0, sigma).map_err(|_| AugmentError::BadValue {
        field: "the fit's residual sigma",
        value: sigma,
    })?;
    let mut rng = StdRng::seed_from_u64(seed);
    let out = (0..n)
        .map(|_| {
            let mut s = real[rng.random_range(0..real.len())].clone();
            let los = rng.random::<f64>() < p.los_probability(elevation_deg(&s.uav, &s.gu));
            let excess = if los { p.eta_los_db } else { p.eta_nlos_db };
            let loss = fspl_db(carrier_hz, (s.uav - s.gu).norm()) + excess;
            s.gain_db = -loss + shadow.sample(&mut rng);
            s
        })
        .collect();
    Ok((out, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Split;
    use nalgebra::Vector3;

    const CARRIER_HZ: f64 = 2e9;

    /// Links from an A2G world (LoS excess 1 dB, NLoS 20 dB) with 2 dB of noise.
    fn real(n: usize) -> Vec<Sample> {
        let p = A2gParams {
            a: 9.61,
            b: 0.16,
            eta_los_db: 1.0,
            eta_nlos_db: 20.0,
        };
        let mut rng = StdRng::seed_from_u64(11);
        let noise = Normal::new(0.0, 2.0).expect("normal");
        (0..n)
            .map(|_| {
                let uav = Vector3::new(
                    rng.random::<f64>() * 800.0,
                    rng.random::<f64>() * 800.0,
                    250.0,
                );
                let gu = Vector3::new(
                    rng.random::<f64>() * 800.0,
                    rng.random::<f64>() * 800.0,
                    0.0,
                );
                let los = rng.random::<f64>() < p.los_probability(elevation_deg(&uav, &gu));
                let loss = fspl_db(CARRIER_HZ, (uav - gu).norm())
                    + if los { p.eta_los_db } else { p.eta_nlos_db };
                Sample {
                    gu,
                    uav,
                    gain_db: -loss + noise.sample(&mut rng),
                    group: 0,
                    split: Split::Train,
                }
            })
            .collect()
    }

    #[test]
    fn jitter_keeps_positions_and_adds_the_asked_noise() {
        let r = real(500);
        let j = jitter(&r, 4000, 3.0, 1).expect("jitter");
        assert_eq!(j.len(), 4000);
        // Every jittered sample sits on a real link; its gain moved by N(0, 3²).
        let d: Vec<f64> = j
            .iter()
            .map(|s| {
                let o = r
                    .iter()
                    .find(|o| o.uav == s.uav && o.gu == s.gu)
                    .expect("a real link");
                s.gain_db - o.gain_db
            })
            .collect();
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.2 && (sd - 3.0).abs() < 0.15, "{mean} {sd}");
        assert_eq!(
            jitter(&r, 10, 3.0, 1).expect("again"),
            jitter(&r, 10, 3.0, 1).expect("same")
        );
    }

    #[test]
    fn a2g_samples_follow_the_fitted_model() {
        let r = real(3000);
        let (s, p) = a2g_samples(&r, CARRIER_HZ, 3000, 2).expect("a2g");
        // The synthetic gains scatter around the fitted model as the real ones do.
        let mean_resid = |v: &[Sample]| {
            v.iter()
                .map(|x| x.gain_db - a2g_gain_db(&p, CARRIER_HZ, x))
                .sum::<f64>()
                / v.len() as f64
        };
        assert!(mean_resid(&s).abs() < 0.6, "{}", mean_resid(&s));
        let (rs, ss) = (
            residual_sigma_db(&r, &p, CARRIER_HZ),
            residual_sigma_db(&s, &p, CARRIER_HZ),
        );
        assert!((rs - ss).abs() < 0.15 * rs, "{rs} {ss}");
    }

    #[test]
    fn bad_settings_are_named() {
        let r = real(10);
        let e = jitter(&r, 5, -1.0, 1).expect_err("negative").to_string();
        assert!(e.contains("gain_sigma_db") && e.contains("-1"), "{e}");
        assert!(jitter(&r, 5, f64::NAN, 1).is_err());
        assert!(matches!(
            jitter(&[], 5, 1.0, 1),
            Err(AugmentError::NoSamples)
        ));
        assert!(matches!(
            a2g_samples(&[], CARRIER_HZ, 5, 1),
            Err(AugmentError::NoSamples)
        ));
    }
}
