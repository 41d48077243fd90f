//! The planning rate of los-BCD and its successive-convex-approximation terms.
//!
//! The planning channel is the probabilistic A2G model ([`crate::a2g`], eq. 3):
//! `L = FSPL(d) + η_NLoS − Δ·P_LoS(θ)`, `Δ = η_NLoS − η_LoS`, at full power (the power block of
//! the BCD has the closed form `p = P_max` under a peak-power limit: the rate and the association
//! both increase with `p`). The rate of a scheduled GU is TDMA's `α·B·log2(1 + SNR)` with the
//! noise over the whole band ([Wu, Zeng, Zhang 2018]); the mission's own equal-share rule
//! ([`crate::mission::deliver_step`]) delivers at least that sum rate, so the plan is
//! conservative. A GU can be scheduled only where it associates (`P_max − L ≥ P_min`, 13i).
//!
//! Units inside the optimiser: positions in km, rates in Mbit/s, payloads in Mbit (the reference
//! notes' scaling, so every number the solver sees is O(1)).
//!
//! **SCA term** (the notes' §3(b), option 2). With `s = ln SNR = c − ln z + (ln10/10)·Δ·P(θ)`,
//! `z = ‖q − w‖²`, the rate `(B/ln2)·softplus(s)` is convex in `s`, so its tangent at `s_r` lies
//! below it; `−ln z ≥ −ln z_r − (z − z_r)/z_r`; and `P(θ(q))` is linearised at `q_r`
//! (`dP/dθ = b·P(1−P)` per degree). The result
//! `R̃(q) = R_r − β·(‖q − w‖² − z_r) + γᵀ(q − q_r)` is concave in `q` and exact at `q_r`; it is a
//! lower bound only when the LoS term is frozen, which is why the trajectory step accepts a
//! point only when the *true* objective has not decreased (a trust region shrinks otherwise).

use nalgebra::Vector3;

use crate::a2g::{noise_power_dbm, rate_bps, received_power_dbm};
use crate::channel::A2gChannel;
use crate::mission::MissionParams;

/// Metres per optimiser length unit.
pub const M_PER_KM: f64 = 1000.0;
/// Bits per optimiser data unit.
pub const BITS_PER_MBIT: f64 = 1e6;

/// The linearised rate of one GU around one slot's position: `R̃(q) = r − β(‖q − w‖² − z_r) +
/// γᵀ(q − q_r)`, positions in km, rates in Mbit/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaTerm {
    /// The true rate at `q_r`, Mbit/s.
    pub rate_mbps: f64,
    /// β ≥ 0, Mbit/s per km².
    pub beta: f64,
    /// γ, Mbit/s per km.
    pub gamma: Vector3<f64>,
    /// `z_r = ‖q_r − w‖²`, km².
    pub z_r_km2: f64,
}

impl ScaTerm {
    /// `R̃` at `q_km`, with `q_r_km` and `w_km` the linearisation point and the GU.
    pub fn value(&self, q_km: &Vector3<f64>, q_r_km: &Vector3<f64>, w_km: &Vector3<f64>) -> f64 {
        self.rate_mbps - self.beta * ((q_km - w_km).norm_squared() - self.z_r_km2)
            + self.gamma.dot(&(q_km - q_r_km))
    }
}

/// The los-BCD planning model of one mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateModel {
    pub channel: A2gChannel,
    pub p_max_dbm: f64,
    pub p_min_dbm: f64,
    pub bandwidth_hz: f64,
    /// Noise over the whole band, dBm.
    pub noise_dbm: f64,
}

impl RateModel {
    pub fn new(params: &MissionParams, channel: A2gChannel) -> Self {
        RateModel {
            channel,
            p_max_dbm: params.p_max_dbm,
            p_min_dbm: params.p_min_dbm,
            bandwidth_hz: params.bandwidth_hz,
            noise_dbm: noise_power_dbm(params.bandwidth_hz, params.noise_figure_db),
        }
    }

    /// Planning loss at full power, dB (positions in metres).
    pub fn loss_db(&self, uav_m: &Vector3<f64>, gu_m: &Vector3<f64>) -> f64 {
        self.channel
            .params
            .mean_loss_db(self.channel.carrier_hz, uav_m, gu_m)
    }

    /// Whether the GU associates at full power (13i), by the planning loss.
    pub fn associates(&self, uav_m: &Vector3<f64>, gu_m: &Vector3<f64>) -> bool {
        received_power_dbm(self.p_max_dbm, self.loss_db(uav_m, gu_m)) >= self.p_min_dbm
    }

    /// The whole band's rate to one GU, Mbit/s; 0 where it does not associate.
    pub fn rate_mbps(&self, uav_m: &Vector3<f64>, gu_m: &Vector3<f64>) -> f64 {
        let rx = received_power_dbm(self.p_max_dbm, self.loss_db(uav_m, gu_m));
        if rx < self.p_min_dbm {
            return 0.0;
        }
        rate_bps(self.bandwidth_hz, rx, self.noise_dbm) / BITS_PER_MBIT
    }

    /// The SCA term around `q_r_m` (metres in, km-scaled term out).
    pub fn sca(&self, q_r_m: &Vector3<f64>, gu_m: &Vector3<f64>) -> ScaTerm {
        let p = &self.channel.params;
        let rx = received_power_dbm(self.p_max_dbm, self.loss_db(q_r_m, gu_m));
        let snr = 10f64.powf((rx - self.noise_dbm) / 10.0);
        let rate = self.bandwidth_hz * (1.0 + snr).log2() / BITS_PER_MBIT;
        let c1 = self.bandwidth_hz / BITS_PER_MBIT / std::f64::consts::LN_2 * snr / (1.0 + snr);
        let d = (q_r_m - gu_m) / M_PER_KM;
        let z_r = d.norm_squared().max(1e-12);
        // θ = atan2(h, r) in rad; its gradient in rad per km.
        let (h, r) = (d.z, d.xy().norm());
        let rr = r * r + h * h;
        let mut grad_theta = Vector3::new(0.0, 0.0, r / rr);
        if r > 1e-12 {
            let radial = -h / rr / r;
            grad_theta.x = radial * d.x;
            grad_theta.y = radial * d.y;
        }
        let theta_deg = h.abs().atan2(r).to_degrees();
        let p_los = p.los_probability(theta_deg);
        let delta = p.eta_nlos_db - p.eta_los_db;
        let dp_dtheta_rad = p.b * p_los * (1.0 - p_los) * 180.0 / std::f64::consts::PI;
        let ds_dq = std::f64::consts::LN_10 / 10.0 * delta * dp_dtheta_rad * grad_theta;
        ScaTerm {
            rate_mbps: rate,
            beta: c1 / z_r,
            gamma: c1 * ds_dq,
            z_r_km2: z_r,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::scenario::Scenario;

    /// The paper scenario's planning model (its Urban preset at 2 GHz).
    pub(crate) fn model() -> RateModel {
        let world = Scenario::paper().build().expect("world");
        RateModel::new(&MissionParams::from_world(&world), world.a2g_channel())
    }

    fn unassociated_rate(m: &RateModel, q: &Vector3<f64>, w: &Vector3<f64>) -> f64 {
        let rx = received_power_dbm(m.p_max_dbm, m.loss_db(q, w));
        rate_bps(m.bandwidth_hz, rx, m.noise_dbm) / BITS_PER_MBIT
    }

    #[test]
    fn the_sca_term_is_exact_at_its_point_and_has_the_true_gradient() {
        let m = model();
        let w = Vector3::new(300.0, 200.0, 1.5);
        for q in [
            Vector3::new(500.0, 600.0, 250.0),
            Vector3::new(310.0, 190.0, 400.0),
            Vector3::new(900.0, 100.0, 700.0),
        ] {
            let t = m.sca(&q, &w);
            let (qk, wk) = (q / M_PER_KM, w / M_PER_KM);
            assert!((t.value(&qk, &qk, &wk) - unassociated_rate(&m, &q, &w)).abs() < 1e-12);
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = 1e-3; // 1 m
                let fd = (unassociated_rate(&m, &(q + e), &w)
                    - unassociated_rate(&m, &(q - e), &w))
                    / 2.0;
                let model_fd = (t.value(&(qk + e / M_PER_KM), &qk, &wk)
                    - t.value(&(qk - e / M_PER_KM), &qk, &wk))
                    / 2.0;
                assert!(
                    (fd - model_fd).abs() <= 1e-6 * fd.abs().max(1e-6),
                    "q {q:?} axis {k}: finite difference {fd}, SCA {model_fd}"
                );
            }
        }
    }

    #[test]
    fn with_the_los_term_frozen_the_sca_term_lies_below_the_rate() {
        // Directly above the GU P_LoS is flat (γ = 0): the term is then a global lower bound
        // along the vertical, where only the distance changes.
        let m = model();
        let w = Vector3::new(300.0, 200.0, 1.5);
        let q = Vector3::new(300.0, 200.0, 500.0);
        let t = m.sca(&q, &w);
        assert!(t.gamma.norm() < 1e-3, "{:?}", t.gamma);
        for z in [250.0, 300.0, 450.0, 600.0, 750.0] {
            let p = Vector3::new(300.0, 200.0, z);
            let lb = t.value(&(p / M_PER_KM), &(q / M_PER_KM), &(w / M_PER_KM));
            assert!(lb <= unassociated_rate(&m, &p, &w) + 1e-9, "z {z}");
        }
    }

    #[test]
    fn association_follows_the_threshold() {
        let m = model();
        let w = Vector3::new(0.0, 0.0, 1.5);
        assert!(m.associates(&Vector3::new(0.0, 0.0, 250.0), &w));
        assert!(m.rate_mbps(&Vector3::new(0.0, 0.0, 250.0), &w) > 10.0);
        let far = Vector3::new(1000.0, 1000.0, 250.0);
        assert!(!m.associates(&far, &w));
        assert_eq!(m.rate_mbps(&far, &w), 0.0);
    }
}
