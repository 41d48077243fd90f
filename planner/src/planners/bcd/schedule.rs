//! The scheduling block of the BCD (Wu, Zeng and Zhang's sub-problem (i)): with the trajectory
//! fixed and each GU's rate `r_k[n]` known, the max-min LP
//! `max t s.t. Σ_n δ·r_k[n]·α_k[n] ≥ t ∀k, Σ_k α_k[n] ≤ 1 ∀n, 0 ≤ α ≤ 1`, with `α_k[n] = 0`
//! wherever GU `k` does not associate (its rate is then 0 by [`RateModel::rate_mbps`]). The LP is
//! solved exactly, so this block never lowers the objective. The relaxed `α` is kept: within a
//! slot it is TDMA time sharing.

use nalgebra::Vector3;

use super::conic::{Affine, ConicError, ConicProgram, ConicSolution};
use super::rate::RateModel;

/// `α_k[n]` for GU `k` and slot `n` (slot 0 is the start: never scheduled).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    pub alpha: Vec<Vec<f64>>,
}

impl Schedule {
    /// Mbit delivered to each GU by `rates[k][n]` (Mbit/s) under this schedule.
    pub fn payloads_mbit(&self, rates: &[Vec<f64>], dt_s: f64) -> Vec<f64> {
        self.alpha
            .iter()
            .zip(rates)
            .map(|(a, r)| a.iter().zip(r).map(|(a, r)| dt_s * a * r).sum())
            .collect()
    }
}

/// `rates[k][n]`, Mbit/s, for positions `q` (metres).
pub fn rates_mbps(model: &RateModel, q: &[Vector3<f64>], gus: &[Vector3<f64>]) -> Vec<Vec<f64>> {
    gus.iter()
        .map(|w| {
            q.iter()
                .enumerate()
                .map(|(n, p)| if n == 0 { 0.0 } else { model.rate_mbps(p, w) })
                .collect()
        })
        .collect()
}

/// The smallest payload over GUs, Mbit.
pub fn min_payload_mbit(schedule: &Schedule, rates: &[Vec<f64>], dt_s: f64) -> f64 {
    schedule
        .payloads_mbit(rates, dt_s)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

/// Solves the scheduling LP for `rates[k][n]` (Mbit/s); returns the schedule, the LP's `t` and
/// the solver's statistics.
pub fn schedule(
    rates: &[Vec<f64>],
    dt_s: f64,
) -> Result<(Schedule, f64, ConicSolution), ConicError> {
    let k_gus = rates.len();
    let slots = rates.first().map_or(0, Vec::len);
    // Variables: α for every (k, n) with a positive rate, then t.
    let mut index = vec![vec![None; slots]; k_gus];
    let mut n_vars = 0;
    for (k, row) in rates.iter().enumerate() {
        for (n, r) in row.iter().enumerate() {
            if *r > 0.0 {
                index[k][n] = Some(n_vars);
                n_vars += 1;
            }
        }
    }
    let t = n_vars;
    let mut p = ConicProgram::new(n_vars + 1);
    p.linear_cost(t, -1.0);
    for (k, row) in rates.iter().enumerate() {
        let mut e = Affine::var(t, -1.0);
        for (n, r) in row.iter().enumerate() {
            if let Some(j) = index[k][n] {
                e = e.plus(j, dt_s * r);
            }
        }
        p.nonneg(e);
    }
    for n in 0..slots {
        let mut e = Affine::constant(1.0);
        for row in &index {
            if let Some(j) = row[n] {
                e = e.plus(j, -1.0);
            }
        }
        if !e.terms.is_empty() {
            p.nonneg(e);
        }
    }
    for j in 0..n_vars {
        p.nonneg(Affine::var(j, 1.0));
    }
    let sol = p.solve(200)?;
    let alpha = index
        .iter()
        .map(|row| {
            row.iter()
                .map(|j| j.map_or(0.0, |j| sol.x[j].clamp(0.0, 1.0)))
                .collect()
        })
        .collect();
    let t_val = sol.x[t];
    Ok((Schedule { alpha }, t_val, sol))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_gus_share_the_slots_to_equalise_their_payloads() {
        // GU 0 has rate 10 in both slots, GU 1 rate 30 in slot 1 only (slot 0 unused):
        // max t: 10·a01 ≥ t, 30·a11 ≥ t, a01 + a11 ≤ 1 → a01 = 3/4, a11 = 1/4, t = 7.5.
        let rates = vec![vec![0.0, 10.0], vec![0.0, 30.0]];
        let (s, t, _) = schedule(&rates, 1.0).expect("LP");
        assert!((t - 7.5).abs() < 1e-6, "{t}");
        assert!((s.alpha[0][1] - 0.75).abs() < 1e-6 && (s.alpha[1][1] - 0.25).abs() < 1e-6);
        assert!((min_payload_mbit(&s, &rates, 1.0) - 7.5).abs() < 1e-6);
    }

    #[test]
    fn kkt_of_a_random_schedule_hold() {
        // Optimality of the max-min LP: at the optimum every GU with slack would let t grow, so
        // all payloads the LP can move are equal to t; and each slot is fully used where some
        // GU can be served.
        let rates = vec![
            vec![0.0, 5.0, 0.0, 8.0, 2.0],
            vec![0.0, 1.0, 9.0, 0.0, 4.0],
            vec![0.0, 0.0, 3.0, 3.0, 7.0],
        ];
        let (s, t, _) = schedule(&rates, 0.5).expect("LP");
        for p in s.payloads_mbit(&rates, 0.5) {
            assert!((p - t).abs() < 1e-5, "payload {p} vs t {t}");
        }
        for n in 1..5 {
            let used: f64 = s.alpha.iter().map(|a| a[n]).sum();
            assert!((used - 1.0).abs() < 1e-5, "slot {n} uses {used}");
        }
    }

    #[test]
    fn a_gu_with_no_association_anywhere_caps_the_objective_at_zero() {
        let rates = vec![vec![0.0, 10.0], vec![0.0, 0.0]];
        let (_, t, _) = schedule(&rates, 1.0).expect("LP");
        assert!(t.abs() < 1e-6, "{t}");
    }
}
