//! The BCD loop for a fixed number of slots ([`optimise`]) and its settings: block (i), the
//! exact scheduling LP, and block (ii), the trajectory SOCP with an acceptance test, alternate
//! until the min-payload stops growing. The recorded min-payload (under the planning model)
//! never decreases: the LP's schedule is taken only if it is no worse than the current one, and a
//! trajectory step only if the true min-payload under the fixed schedule has not fallen (else its
//! trust region halves). Block (iii), power, has the closed form `P_max` and is not iterated.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::conic::{self, ConicError};
use super::kinematic::{self, Discretised};
use super::rate::RateModel;
use super::schedule::{self, Schedule, min_payload_mbit, rates_mbps};
use super::socp;

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BcdVariant {
    /// los-BCD: the trajectory starts and ends at the start point.
    #[serde(rename = "bcd")]
    Fixed,
    /// los-BCD-loose: the trajectory's first point is free ("start point not fixed"); it still
    /// ends at the start. Flown from the real start, the way to its first point is charged.
    #[serde(rename = "bcd-loose")]
    Loose,
}

impl BcdVariant {
    pub fn name(self) -> &'static str {
        match self {
            BcdVariant::Fixed => "bcd",
            BcdVariant::Loose => "bcd-loose",
        }
    }
}

/// Settings of the optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcdConfig {
    /// BCD iterations (schedule + trajectory) per mission time at most.
    pub max_iterations: usize,
    /// Converged when the min-payload grows by less than this fraction in one iteration.
    pub tolerance: f64,
    /// Initial trust region of a trajectory step, per axis, m.
    pub trust_radius_m: f64,
    /// The trajectory block gives up below this trust region, m.
    pub min_trust_radius_m: f64,
    /// The plan ends this close to the start (inside the mission's return radius), m.
    pub end_radius_m: f64,
    /// Interior-point iterations per conic solve at most.
    pub solver_max_iter: u32,
}

impl Default for BcdConfig {
    fn default() -> Self {
        BcdConfig {
            max_iterations: 40,
            tolerance: 1e-4,
            trust_radius_m: 100.0,
            min_trust_radius_m: 0.5,
            end_radius_m: 20.0,
            solver_max_iter: 200,
        }
    }
}

/// Solver effort, summed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SolverStats {
    pub solves: usize,
    /// Conic solves that ended without a solution (numerical trouble or an iteration limit).
    pub solver_failures: usize,
    pub interior_point_iterations: u64,
    /// Time inside the conic solver, as clarabel measures it, s.
    pub solve_time_s: f64,
}

impl SolverStats {
    fn add(&mut self, sol: &conic::ConicSolution) {
        self.solves += 1;
        self.interior_point_iterations += u64::from(sol.iterations);
        self.solve_time_s += sol.solve_time_s;
    }

    pub fn merge(&mut self, o: &SolverStats) {
        self.solves += o.solves;
        self.solver_failures += o.solver_failures;
        self.interior_point_iterations += o.interior_point_iterations;
        self.solve_time_s += o.solve_time_s;
    }
}

/// One BCD run at a fixed number of slots.
#[derive(Debug, Clone, PartialEq)]
pub struct BcdRun {
    pub positions: Vec<Vector3<f64>>,
    pub schedule: Schedule,
    /// The true (planning-model) min-payload after each iteration, the start first, Mbit.
    pub history_mbit: Vec<f64>,
    pub iterations: usize,
    /// The min-payload stopped growing by more than the tolerance (or reached the target).
    pub converged: bool,
    pub stats: SolverStats,
}

impl BcdRun {
    pub fn min_payload_mbit(&self) -> f64 {
        self.history_mbit
            .last()
            .copied()
            .unwrap_or(f64::NEG_INFINITY)
    }
}

/// BCD for `pb.slots` slots from `init` (rescaled to the slots and projected onto the
/// constraints first). Stops early once the min-payload reaches `target_mbit`.
pub fn optimise(
    pb: &Discretised,
    model: &RateModel,
    gus: &[Vector3<f64>],
    init: &[Vector3<f64>],
    target_mbit: Option<f64>,
    cfg: &BcdConfig,
) -> Result<BcdRun, ConicError> {
    let mut stats = SolverStats::default();
    let dt = pb.dt_s;
    let mut q = pb.project(&kinematic::rescale(init, pb.slots))?;
    let mut rates = rates_mbps(model, &q, gus);
    let (mut sched, _, sol) = schedule::schedule(&rates, dt)?;
    stats.add(&sol);
    let mut t = min_payload_mbit(&sched, &rates, dt);
    let mut history = vec![t];
    let mut rho = cfg.trust_radius_m;
    let mut converged = false;
    let mut iterations = 0;
    let reached = |t: f64| target_mbit.is_some_and(|g| t >= g);
    while iterations < cfg.max_iterations && !reached(t) {
        iterations += 1;
        // Block (ii) with the acceptance test.
        let mut moved = false;
        while rho >= cfg.min_trust_radius_m {
            match socp::trajectory_step(pb, model, gus, &q, &sched, rho) {
                Ok((q_new, _, sol)) => {
                    stats.add(&sol);
                    let r_new = rates_mbps(model, &q_new, gus);
                    if min_payload_mbit(&sched, &r_new, dt) >= t {
                        q = q_new;
                        rates = r_new;
                        moved = true;
                        break;
                    }
                }
                Err(ConicError::Failed(_)) => stats.solver_failures += 1,
                Err(e) => return Err(e),
            }
            rho /= 2.0;
        }
        rho = if moved {
            (rho * 1.5).min(4.0 * cfg.trust_radius_m)
        } else {
            cfg.trust_radius_m
        };
        // Block (i), exact: the LP's schedule is taken unless (by solver tolerance) it is worse
        // than the current one, so the recorded min-payload never decreases.
        let kept = min_payload_mbit(&sched, &rates, dt);
        let (s, _, sol) = schedule::schedule(&rates, dt)?;
        stats.add(&sol);
        let lp = min_payload_mbit(&s, &rates, dt);
        if lp >= kept {
            sched = s;
        }
        let t_new = lp.max(kept);
        let gain = t_new - t;
        t = t_new;
        history.push(t);
        if gain <= cfg.tolerance * t.abs().max(1e-9) {
            converged = true;
            break;
        }
    }
    if reached(t) {
        converged = true;
    }
    Ok(BcdRun {
        positions: q,
        schedule: sched,
        history_mbit: history,
        iterations,
        converged,
        stats,
    })
}
