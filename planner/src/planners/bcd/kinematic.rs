//! The discretised trajectory of the BCD baselines and its constraints, written once for the
//! projection, the trajectory step and the checks: `N` slots of `δ = dt` (one slot per mission
//! step, so the plan maps onto the environment's steps one to one), positions `q[0..=N]` with
//! - speed `‖q[n] − q[n−1]‖ ≤ V_max·δ` (SOC),
//! - acceleration `‖q[n+1] − 2q[n] + q[n−1]‖ ≤ a_max·δ²` (SOC), and from rest at a fixed start
//!   (`q[−1] = q[0]`, so `‖q[1] − q[0]‖ ≤ a_max·δ²`),
//! - the flight box (linear),
//! - the ends: `q[0]` = the start (`bcd`) or free (`bcd-loose`, the paper's "start point not
//!   fixed"), and `‖q[N] − start‖ ≤ r_end`, inside the mission's return radius.
//!
//! The environment's own limit is on the change of speed only (`|ΔV| ≤ a_max·dt`, heading free);
//! `‖Δv‖ ≤ a_max·δ` implies it, so a plan that meets these constraints can be flown exactly.

use nalgebra::Vector3;
use serde::Serialize;

use super::conic::{Affine, ConicError, ConicProgram};
use super::rate::M_PER_KM;
use crate::kinematics::FlightBox;

/// The discretised mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretised {
    pub slots: usize,
    pub dt_s: f64,
    pub start_m: Vector3<f64>,
    /// `q[0]` is the start (and the UAV is at rest there); otherwise `q[0]` is free.
    pub fixed_start: bool,
    pub end_radius_m: f64,
    pub v_max_mps: f64,
    pub a_max_mps2: f64,
    pub fence: FlightBox,
}

/// The largest violation of each constraint (0 when met), metres or m/s, m/s².
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Violations {
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub fence_m: f64,
    pub start_m: f64,
    pub end_m: f64,
}

impl Violations {
    pub fn max(&self) -> f64 {
        [
            self.speed_mps,
            self.accel_mps2,
            self.fence_m,
            self.start_m,
            self.end_m,
        ]
        .into_iter()
        .fold(0.0, f64::max)
    }
}

impl Discretised {
    /// First slot whose position is a variable.
    pub fn first_free(&self) -> usize {
        if self.fixed_start { 1 } else { 0 }
    }

    /// Number of position variables (3 per free slot); they come first in every program.
    pub fn num_position_vars(&self) -> usize {
        3 * (self.slots + 1 - self.first_free())
    }

    /// Column of coordinate `axis` of `q[n]`, or `None` where `q[n]` is the fixed start.
    pub fn col(&self, n: usize, axis: usize) -> Option<usize> {
        (n >= self.first_free()).then(|| 3 * (n - self.first_free()) + axis)
    }

    /// Coordinate `axis` of `q[n]` in km as an affine expression (a constant at a fixed start).
    pub fn coord(&self, n: usize, axis: usize) -> Affine {
        match self.col(n, axis) {
            Some(c) => Affine::var(c, 1.0),
            None => Affine::constant(self.start_m[axis] / M_PER_KM),
        }
    }

    /// `Σ_j w_j·q[n_j][axis]` in km.
    fn combo(&self, parts: &[(usize, f64)], axis: usize) -> Affine {
        parts.iter().fold(Affine::default(), |e, &(n, w)| {
            e.plus_affine(self.coord(n, axis).scaled(w))
        })
    }

    /// Adds the speed, acceleration, end and box constraints (the box tightened to
    /// `[q_r − ρ, q_r + ρ]` per axis when a trust region is given).
    pub fn add_constraints(&self, p: &mut ConicProgram, trust: Option<(&[Vector3<f64>], f64)>) {
        let km = |x: f64| x / M_PER_KM;
        let n_max = self.slots;
        for n in 1..=n_max {
            p.soc(
                Affine::constant(km(self.v_max_mps * self.dt_s)),
                (0..3)
                    .map(|k| self.combo(&[(n, 1.0), (n - 1, -1.0)], k))
                    .collect(),
            );
        }
        let acc = km(self.a_max_mps2 * self.dt_s * self.dt_s);
        if self.fixed_start && n_max >= 1 {
            p.soc(
                Affine::constant(acc),
                (0..3)
                    .map(|k| self.combo(&[(1, 1.0), (0, -1.0)], k))
                    .collect(),
            );
        }
        for n in 1..n_max {
            p.soc(
                Affine::constant(acc),
                (0..3)
                    .map(|k| self.combo(&[(n + 1, 1.0), (n, -2.0), (n - 1, 1.0)], k))
                    .collect(),
            );
        }
        p.soc(
            Affine::constant(km(self.end_radius_m)),
            (0..3)
                .map(|k| self.coord(n_max, k).plus_constant(-km(self.start_m[k])))
                .collect(),
        );
        for n in self.first_free()..=n_max {
            for k in 0..3 {
                let (mut lo, mut hi) = (self.fence.min_enu_m[k], self.fence.max_enu_m[k]);
                if let Some((q_r, rho)) = trust {
                    lo = lo.max(q_r[n][k] - rho);
                    hi = hi.min(q_r[n][k] + rho);
                }
                let x = self.coord(n, k);
                p.nonneg(x.clone().plus_constant(-km(lo)));
                p.nonneg(x.scaled(-1.0).plus_constant(km(hi)));
            }
        }
    }

    /// The positions in metres from a solution vector.
    pub fn positions(&self, x: &[f64]) -> Vec<Vector3<f64>> {
        (0..=self.slots)
            .map(|n| {
                Vector3::from_fn(|k, _| match self.col(n, k) {
                    Some(c) => x[c] * M_PER_KM,
                    None => self.start_m[k],
                })
            })
            .collect()
    }

    /// How far `q` (metres, `N + 1` points) is from meeting every constraint.
    pub fn violations(&self, q: &[Vector3<f64>]) -> Violations {
        let mut v = Violations::default();
        let dt = self.dt_s;
        for n in 1..q.len() {
            let s = (q[n] - q[n - 1]).norm() / dt;
            v.speed_mps = v.speed_mps.max(s - self.v_max_mps);
        }
        let acc = |d: Vector3<f64>| d.norm() / (dt * dt) - self.a_max_mps2;
        if self.fixed_start && q.len() > 1 {
            v.accel_mps2 = v.accel_mps2.max(acc(q[1] - q[0]));
        }
        for n in 1..q.len().saturating_sub(1) {
            v.accel_mps2 = v.accel_mps2.max(acc(q[n + 1] - 2.0 * q[n] + q[n - 1]));
        }
        for p in q {
            v.fence_m = v.fence_m.max((self.fence.clamp(p) - p).norm());
        }
        if self.fixed_start {
            v.start_m = q.first().map_or(0.0, |p| (p - self.start_m).norm());
        }
        v.end_m = q
            .last()
            .map_or(0.0, |p| (p - self.start_m).norm() - self.end_radius_m)
            .max(0.0);
        v
    }

    /// The feasible trajectory nearest `q` in least squares (an SOCP with a quadratic
    /// objective); infeasible only when `N` slots cannot even leave and come back.
    pub fn project(&self, q: &[Vector3<f64>]) -> Result<Vec<Vector3<f64>>, ConicError> {
        let mut p = ConicProgram::new(self.num_position_vars());
        for n in self.first_free()..=self.slots {
            let wanted = q[n.min(q.len() - 1)];
            for (k, x) in wanted.iter().enumerate() {
                if let Some(c) = self.col(n, k) {
                    p.quadratic_cost(c, 2.0);
                    p.linear_cost(c, -2.0 * x / M_PER_KM);
                }
            }
        }
        self.add_constraints(&mut p, None);
        Ok(self.positions(&p.solve(200)?.x))
    }
}

/// `q` (any length ≥ 1) resampled to `slots + 1` points by linear interpolation in time, the
/// warm start of a shorter or longer mission (the notes' "time rescaling").
pub fn rescale(q: &[Vector3<f64>], slots: usize) -> Vec<Vector3<f64>> {
    let last = q.len().saturating_sub(1);
    (0..=slots)
        .map(|n| {
            if last == 0 || slots == 0 {
                return q[0];
            }
            let u = n as f64 * last as f64 / slots as f64;
            let i = (u.floor() as usize).min(last - 1);
            let f = u - i as f64;
            q[i] * (1.0 - f) + q[i + 1] * f
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn paper_problem(slots: usize, fixed_start: bool) -> Discretised {
        Discretised {
            slots,
            dt_s: 1.0,
            start_m: Vector3::new(0.0, 0.0, 250.0),
            fixed_start,
            end_radius_m: 20.0,
            v_max_mps: 50.0,
            a_max_mps2: 20.0,
            fence: FlightBox {
                min_enu_m: [0.0, 0.0, 250.0],
                max_enu_m: [1000.0, 1000.0, 750.0],
            },
        }
    }

    #[test]
    fn projection_of_a_feasible_trajectory_is_itself() {
        // Out along x at 20 m/s² then back: 0, 20, 40, 40, 20, 0 (rest to rest).
        let pb = paper_problem(5, true);
        let q: Vec<Vector3<f64>> = [0.0, 20.0, 40.0, 40.0, 20.0, 0.0]
            .iter()
            .map(|x| Vector3::new(*x, 0.0, 250.0))
            .collect();
        assert!(pb.violations(&q).max() < 1e-12, "{:?}", pb.violations(&q));
        let p = pb.project(&q).expect("projected");
        // To the interior-point solver's accuracy: every plan point within 1 cm.
        for (a, b) in p.iter().zip(&q) {
            assert!((a - b).norm() < 0.01, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn projection_makes_an_infeasible_trajectory_feasible_and_no_closer_point_exists() {
        // A jump of 400 m in one slot: the projection must spread it.
        let pb = paper_problem(20, true);
        let mut q = vec![Vector3::new(0.0, 0.0, 250.0); 21];
        for p in q.iter_mut().take(15).skip(5) {
            *p = Vector3::new(400.0, 300.0, 500.0);
        }
        let p = pb.project(&q).expect("projected");
        let v = pb.violations(&p);
        assert!(v.max() < 1e-4, "{v:?}");
        // Optimality (KKT in effect): moving towards q by a small feasible blend never helps —
        // any convex combination with another feasible point is no closer.
        let dist = |a: &[Vector3<f64>]| -> f64 {
            a.iter().zip(&q).map(|(x, y)| (x - y).norm_squared()).sum()
        };
        let other = vec![Vector3::new(0.0, 0.0, 250.0); 21];
        for lam in [0.01, 0.1, 0.5] {
            let mix: Vec<Vector3<f64>> = p
                .iter()
                .zip(&other)
                .map(|(a, b)| a * (1.0 - lam) + b * lam)
                .collect();
            assert!(dist(&mix) >= dist(&p) - 1e-3, "λ {lam}");
        }
    }

    #[test]
    fn too_few_slots_to_come_back_is_infeasible_and_rescaling_keeps_the_ends() {
        let mut pb = paper_problem(3, true);
        pb.end_radius_m = 5.0;
        pb.start_m = Vector3::new(0.0, 0.0, 250.0);
        // The end ball must be reached: feasible (it is the start). Move the box so the start is
        // outside it: then no trajectory can exist.
        pb.fence.min_enu_m[0] = 500.0;
        assert!(matches!(
            pb.project(&[pb.start_m]),
            Err(ConicError::Infeasible(_))
        ));
        let q = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(10.0, 0.0, 0.0)];
        let r = rescale(&q, 4);
        assert_eq!(r.len(), 5);
        assert_eq!((r[0].x, r[2].x, r[4].x), (0.0, 5.0, 10.0));
    }
}
