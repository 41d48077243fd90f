//! The probabilistic air-to-ground (A2G) channel of the paper, eqs. (1)–(9).
//!
//! Free-space path loss plus a LoS/NLoS excess weighted by the Al-Hourani et al. (2014) S-curve
//! LoS probability, `P_LoS(θ) = 1 / (1 + a·exp(−b(θ − a)))` with θ the elevation angle **in
//! degrees** (the parameters were fitted in degrees; passing radians is a classic bug).
//! Received power is `P_r = P_T − L` in dBm and the rate is Shannon's `B·log2(1 + P_r/σ²)` with
//! `σ²` from the thermal noise density, the allocated bandwidth and the receiver noise figure.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Speed of light in vacuum, m/s.
pub const SPEED_OF_LIGHT_MPS: f64 = 299_792_458.0;

/// Thermal noise density at 290 K, dBm/Hz.
pub const THERMAL_NOISE_DBM_PER_HZ: f64 = -174.0;

/// Links shorter than this are evaluated at this distance: the far-field formula diverges at 0.
pub const MIN_LINK_DISTANCE_M: f64 = 1.0;

/// Environment presets of Al-Hourani et al. 2014 at 2 GHz.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum A2gEnvironment {
    Suburban,
    Urban,
    DenseUrban,
    HighRiseUrban,
}

impl A2gEnvironment {
    /// All presets, in order of increasing obstruction.
    pub const ALL: [A2gEnvironment; 4] = [
        A2gEnvironment::Suburban,
        A2gEnvironment::Urban,
        A2gEnvironment::DenseUrban,
        A2gEnvironment::HighRiseUrban,
    ];

    /// S-curve and excess-loss parameters of the preset.
    pub fn params(self) -> A2gParams {
        let (a, b, eta_los_db, eta_nlos_db) = match self {
            A2gEnvironment::Suburban => (4.88, 0.43, 0.1, 21.0),
            A2gEnvironment::Urban => (9.61, 0.16, 1.0, 20.0),
            A2gEnvironment::DenseUrban => (12.08, 0.11, 1.6, 23.0),
            A2gEnvironment::HighRiseUrban => (27.23, 0.08, 2.3, 34.0),
        };
        A2gParams {
            a,
            b,
            eta_los_db,
            eta_nlos_db,
        }
    }
}

/// Parameters of the probabilistic A2G model (eq. 3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct A2gParams {
    /// S-curve parameter `a` (degrees).
    pub a: f64,
    /// S-curve parameter `b` (1/degree).
    pub b: f64,
    /// Mean excess loss in LoS, dB.
    pub eta_los_db: f64,
    /// Mean excess loss in NLoS, dB.
    pub eta_nlos_db: f64,
}

/// Free-space path loss `20·log10(4π f d / c)` in dB (eq. 1 without the excess term).
pub fn fspl_db(carrier_hz: f64, distance_m: f64) -> f64 {
    let d = distance_m.max(MIN_LINK_DISTANCE_M);
    20.0 * (4.0 * std::f64::consts::PI * carrier_hz * d / SPEED_OF_LIGHT_MPS).log10()
}

/// Elevation angle of the UAV seen from the GU, in **degrees**: `atan(h / r)` (eqs. 4–5).
pub fn elevation_deg(uav_enu_m: &Vector3<f64>, gu_enu_m: &Vector3<f64>) -> f64 {
    let d = uav_enu_m - gu_enu_m;
    let r = (d.x * d.x + d.y * d.y).sqrt();
    d.z.abs().atan2(r).to_degrees()
}

impl A2gParams {
    /// LoS probability at elevation `elevation_deg` (degrees), in [0, 1].
    pub fn los_probability(&self, elevation_deg: f64) -> f64 {
        1.0 / (1.0 + self.a * (-self.b * (elevation_deg - self.a)).exp())
    }

    /// Mean loss `L̂` of eq. (3) in dB between a UAV and a GU.
    pub fn mean_loss_db(
        &self,
        carrier_hz: f64,
        uav_enu_m: &Vector3<f64>,
        gu_enu_m: &Vector3<f64>,
    ) -> f64 {
        let d = (uav_enu_m - gu_enu_m).norm();
        let p_los = self.los_probability(elevation_deg(uav_enu_m, gu_enu_m));
        (self.eta_los_db - self.eta_nlos_db) * p_los + fspl_db(carrier_hz, d) + self.eta_nlos_db
    }
}

/// Noise power `σ²` in dBm over `bandwidth_hz` with receiver noise figure `noise_figure_db`.
pub fn noise_power_dbm(bandwidth_hz: f64, noise_figure_db: f64) -> f64 {
    THERMAL_NOISE_DBM_PER_HZ + 10.0 * bandwidth_hz.log10() + noise_figure_db
}

/// Received power `P_r = P_T − L`, dBm (eq. 6).
pub fn received_power_dbm(tx_power_dbm: f64, loss_db: f64) -> f64 {
    tx_power_dbm - loss_db
}

/// Shannon rate `B·log2(1 + P_r/σ²)` in bit/s (eq. 7); powers in dBm, converted with /10.
pub fn rate_bps(bandwidth_hz: f64, rx_power_dbm: f64, noise_power_dbm: f64) -> f64 {
    if bandwidth_hz <= 0.0 {
        return 0.0;
    }
    let snr_linear = 10f64.powf((rx_power_dbm - noise_power_dbm) / 10.0);
    bandwidth_hz * (1.0 + snr_linear).log2()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn fspl_at_1km_2ghz_is_98_5_db() {
        // 20·log10(4π·2e9·1000/c) = 98.46 dB by hand.
        let l = fspl_db(2.0e9, 1000.0);
        assert!(close(l, 98.46, 0.01), "{l}");
        // Doubling the distance adds 6.02 dB.
        assert!(close(fspl_db(2.0e9, 2000.0) - l, 6.0206, 1e-3));
    }

    #[test]
    fn s_curve_limits_match_the_excess_losses() {
        let p = A2gEnvironment::Urban.params();
        let gu = Vector3::new(0.0, 0.0, 0.0);
        // Straight overhead: P_LoS → 1, so L̂ → FSPL + η_LoS.
        let overhead = Vector3::new(0.0, 0.0, 500.0);
        let l = p.mean_loss_db(2.0e9, &overhead, &gu);
        let p90 = p.los_probability(90.0);
        assert!(p90 > 0.9999, "{p90}");
        assert!(close(l, fspl_db(2.0e9, 500.0) + 1.0, 1e-3), "{l}");
        // Grazing: P_LoS(0) = 1/(1 + a·e^{ab}) is small, so L̂ ≈ FSPL + η_NLoS.
        let p0 = p.los_probability(0.0);
        let expected_p0 = 1.0 / (1.0 + 9.61 * (0.16f64 * 9.61).exp());
        assert!(close(p0, expected_p0, 1e-12));
        assert!(p0 < 0.03);
        // At θ = a the curve is 1/(1 + a).
        assert!(close(p.los_probability(9.61), 1.0 / 10.61, 1e-12));
    }

    #[test]
    fn elevation_is_in_degrees() {
        let gu = Vector3::new(0.0, 0.0, 0.0);
        let uav = Vector3::new(100.0, 0.0, 100.0);
        assert!(close(elevation_deg(&uav, &gu), 45.0, 1e-12));
    }

    #[test]
    fn rate_at_known_snr() {
        // SNR 0 dB → 1 bit/s/Hz; SNR 30 dB → log2(1001) = 9.967 bit/s/Hz.
        assert!(close(rate_bps(1.0e6, -100.0, -100.0), 1.0e6, 1e-6));
        assert!(close(rate_bps(1.0e6, -70.0, -100.0), 9.967_226e6, 1.0));
        assert_eq!(rate_bps(0.0, -70.0, -100.0), 0.0);
    }

    #[test]
    fn noise_power_of_1_mhz() {
        // −174 + 60 + 7 = −107 dBm.
        assert!(close(noise_power_dbm(1.0e6, 7.0), -107.0, 1e-9));
    }

    proptest! {
        #[test]
        fn los_probability_is_a_nondecreasing_probability(
            env in prop::sample::select(A2gEnvironment::ALL.to_vec()),
            e1 in 0.0f64..90.0, e2 in 0.0f64..90.0,
        ) {
            let p = env.params();
            let (lo, hi) = if e1 <= e2 { (e1, e2) } else { (e2, e1) };
            let (plo, phi) = (p.los_probability(lo), p.los_probability(hi));
            prop_assert!((0.0..=1.0).contains(&plo));
            prop_assert!((0.0..=1.0).contains(&phi));
            prop_assert!(plo <= phi);
        }
    }
}
