//! The trajectory block of the BCD (sub-problem (ii)): with the schedule `α` fixed, maximise `t`
//! subject to `Σ_n δ·α_k[n]·R̃_k[n](q[n]) ≥ t` for every GU, where `R̃` is the SCA term of
//! [`super::rate`] around the current trajectory `q_r`, plus the kinematic constraints of
//! [`super::kinematic`] and a trust region `|q − q_r| ≤ ρ` per axis. With
//! `R̃ = r − β(‖q − w‖² − z_r) + γᵀ(q − q_r)` the payload constraint reads
//! `Σ δαβ‖q[n] − w‖² ≤ Σ δα(r + βz_r + γᵀ(q[n] − q_r[n])) − t`, a squared norm below an affine
//! function: one rotated second-order cone per GU.

use nalgebra::Vector3;

use super::conic::{Affine, ConicError, ConicProgram, ConicSolution};
use super::kinematic::Discretised;
use super::rate::{M_PER_KM, RateModel};
use super::schedule::Schedule;

/// Shares below this are the LP's interior-point residue, not a schedule: they are left out of
/// the payload cone (their weight `√(δαβ)` would be ~1e-5 and only hurt the conditioning).
pub const ALPHA_MIN: f64 = 1e-6;

/// One trajectory step: the new positions (metres), the SCA model's `t` there, and the solver's
/// statistics.
pub fn trajectory_step(
    pb: &Discretised,
    model: &RateModel,
    gus: &[Vector3<f64>],
    q_r: &[Vector3<f64>],
    schedule: &Schedule,
    rho_m: f64,
) -> Result<(Vec<Vector3<f64>>, f64, ConicSolution), ConicError> {
    let n_pos = pb.num_position_vars();
    let t = n_pos;
    let mut p = ConicProgram::new(n_pos + 1);
    p.linear_cost(t, -1.0);
    pb.add_constraints(&mut p, Some((q_r, rho_m)));
    let dt = pb.dt_s;
    for (w, alpha) in gus.iter().zip(&schedule.alpha) {
        let w_km = w / M_PER_KM;
        let mut u = Affine::var(t, -1.0);
        let mut y: Vec<Affine> = vec![];
        for (n, a) in alpha.iter().enumerate() {
            if *a <= ALPHA_MIN || n == 0 {
                continue;
            }
            let term = model.sca(&q_r[n], w);
            let q_r_km = q_r[n] / M_PER_KM;
            let weight = dt * a;
            u.constant +=
                weight * (term.rate_mbps + term.beta * term.z_r_km2 - term.gamma.dot(&q_r_km));
            let root = (weight * term.beta).sqrt();
            for k in 0..3 {
                let x = pb.coord(n, k);
                u = u.plus_affine(x.clone().scaled(weight * term.gamma[k]));
                y.push(x.plus_constant(-w_km[k]).scaled(root));
            }
        }
        if y.is_empty() {
            p.nonneg(u);
        } else {
            p.squared_norm_le(y, u);
        }
    }
    let sol = p.solve(200)?;
    let q = pb.positions(&sol.x);
    Ok((q, sol.x[t], sol))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planners::bcd::kinematic::tests::paper_problem;
    use crate::planners::bcd::schedule::{min_payload_mbit, rates_mbps, schedule};

    #[test]
    fn one_gu_pulls_the_trajectory_towards_it_and_the_model_is_exact_at_the_start_point() {
        let model = crate::planners::bcd::rate::tests::model();
        let pb = paper_problem(10, true);
        let gus = [Vector3::new(150.0, 0.0, 1.5)];
        let q_r = vec![pb.start_m; 11];
        let rates = rates_mbps(&model, &q_r, &gus);
        let (s, t0, _) = schedule(&rates, 1.0).expect("LP");
        // A zero trust region leaves the point where it is; the model's t is then the true one.
        let (q0, t_model, _) = trajectory_step(&pb, &model, &gus, &q_r, &s, 1e-6).expect("SOCP");
        assert!((t_model - t0).abs() < 1e-4, "{t_model} vs {t0}");
        assert!(q0.iter().all(|p| (p - pb.start_m).norm() < 1e-5), "{q0:?}");
        // With room to move, the UAV goes towards the GU and the true payload grows.
        let (q, _, _) = trajectory_step(&pb, &model, &gus, &q_r, &s, 100.0).expect("SOCP");
        assert!(q[5].x > 20.0, "{:?}", q[5]);
        assert!(pb.violations(&q).max() < 1e-5, "{:?}", pb.violations(&q));
        let after = min_payload_mbit(&s, &rates_mbps(&model, &q, &gus), 1.0);
        assert!(after > t0, "{after} vs {t0}");
    }
}
