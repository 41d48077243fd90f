//! Service time of a hovering UAV that shares its bandwidth among the GUs it serves.
//!
//! The sharing rule: the bandwidth B is split equally among the associated GUs that still need
//! data, `B_n = B/k`; each GU's noise is taken over its own share,
//! `σ²_n = −174 dBm/Hz + 10·log10(B_n) + NF`, and its rate is `B_n·log2(1 + P_r,n/σ²_n)`. When a
//! GU completes, its share is handed to the others.

use crate::a2g::{noise_power_dbm, rate_bps};

/// Rate in bit/s of one GU receiving `rx_power_dbm` on an equal `1/k` share of `bandwidth_hz`,
/// with the noise taken over that share.
pub fn equal_share_rate_bps(
    rx_power_dbm: f64,
    k: usize,
    bandwidth_hz: f64,
    noise_figure_db: f64,
) -> f64 {
    let share = bandwidth_hz / k.max(1) as f64;
    rate_bps(share, rx_power_dbm, noise_power_dbm(share, noise_figure_db))
}

/// Time in seconds for every GU to receive `payload_bits` from a fixed UAV position, given each
/// GU's received power in dBm. `None` if some GU is below the association threshold `p_min_dbm`
/// (it would never be served from here).
pub fn shared_service_time_s(
    rx_power_dbm: &[f64],
    p_min_dbm: f64,
    bandwidth_hz: f64,
    noise_figure_db: f64,
    payload_bits: f64,
) -> Option<f64> {
    if rx_power_dbm.iter().any(|p| p.is_nan() || *p < p_min_dbm) {
        return None;
    }
    let mut remaining: Vec<(f64, f64)> = rx_power_dbm.iter().map(|&p| (p, payload_bits)).collect();
    let mut t = 0.0;
    while !remaining.is_empty() {
        let k = remaining.len();
        let rates: Vec<f64> = remaining
            .iter()
            .map(|(p, _)| equal_share_rate_bps(*p, k, bandwidth_hz, noise_figure_db))
            .collect();
        // Event-driven: advance to the next GU's completion.
        let dt = remaining
            .iter()
            .zip(&rates)
            .map(|((_, bits), r)| bits / r)
            .fold(f64::INFINITY, f64::min);
        t += dt;
        let mut next = Vec::with_capacity(remaining.len());
        for ((p, bits), r) in remaining.iter().zip(&rates) {
            let left = bits - r * dt;
            if left > payload_bits * 1e-12 {
                next.push((*p, left));
            }
        }
        remaining = next;
    }
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_gu_at_known_snr() {
        // −77 dBm over 1 MHz with NF 7 dB: noise −107 dBm, SNR 30 dB → 9.967 Mbit/s.
        let t = shared_service_time_s(&[-77.0], -90.0, 1e6, 7.0, 9.967_226e6).expect("served");
        assert!((t - 1.0).abs() < 1e-6, "{t}");
    }

    #[test]
    fn equal_gus_share_the_band() {
        // Two identical GUs: each has B/2 with 3 dB less noise.
        let one = rate_bps(0.5e6, -77.0, noise_power_dbm(0.5e6, 7.0));
        let t = shared_service_time_s(&[-77.0, -77.0], -90.0, 1e6, 7.0, 10e6).expect("served");
        assert!((t - 10e6 / one).abs() < 1e-9);
        // A GU under the threshold is never served.
        assert_eq!(
            shared_service_time_s(&[-77.0, -95.0], -90.0, 1e6, 7.0, 1e6),
            None
        );
        assert_eq!(
            shared_service_time_s(&[f64::NAN], -90.0, 1e6, 7.0, 1e6),
            None
        );
    }

    #[test]
    fn a_finished_gu_hands_its_share_over() {
        let strong_weak =
            shared_service_time_s(&[-50.0, -85.0], -90.0, 1e6, 7.0, 10e6).expect("ok");
        let weak_alone = shared_service_time_s(&[-85.0], -90.0, 1e6, 7.0, 10e6).expect("ok");
        let weak_half = 10e6 / rate_bps(0.5e6, -85.0, noise_power_dbm(0.5e6, 7.0));
        assert!(strong_weak > weak_alone && strong_weak < weak_half);
    }
}
