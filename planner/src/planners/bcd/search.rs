//! The completion-time problem of the BCD baselines (Zeng, Xu and Zhang 2018): the shortest
//! number of slots `N` for which BCD reaches every GU's payload (the max-min objective `t ≥ η`),
//! by bisection on `N`. The upper end starts at the heuristic's flown tour (stretched by 25 %
//! until feasible, up to `T_max`); the lower end is `⌈Kη/(δ·R_max)⌉ − 1` slots, infeasible
//! because TDMA delivers at most `δ·R_max` per slot, `R_max` the best rate of any GU anywhere (at
//! H_min straight above it). Each probe is warm-started from the best feasible trajectory,
//! rescaled in time. BCD is local, so "infeasible" at some `N` means "BCD did not get there".

use nalgebra::Vector3;
use serde::Serialize;

use super::conic::ConicError;
use super::descent::{BcdConfig, BcdRun, BcdVariant, SolverStats, optimise};
use super::kinematic::{Discretised, Violations};
use super::rate::{BITS_PER_MBIT, RateModel};
use crate::channel::A2gChannel;
use crate::mission::MissionParams;
use crate::tour::overhead;

/// One mission time the search tried.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlotTrial {
    pub slots: usize,
    pub mission_s: f64,
    pub feasible: bool,
    /// `None` when `N` slots cannot even fly out and back (the projection is infeasible).
    pub min_payload_mbit: Option<f64>,
    pub iterations: usize,
    pub converged: bool,
}

/// What the optimiser did, for reports (`summary.json` of `plan --planner bcd`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BcdReport {
    pub variant: BcdVariant,
    pub trials: Vec<SlotTrial>,
    /// The shortest feasible mission found, slots and seconds (`None` if none).
    pub slots: Option<usize>,
    /// The optimiser's own mission time under the planning model, s (not the flown one).
    pub planned_mission_s: Option<f64>,
    pub iterations: usize,
    /// BCD runs that hit the iteration limit before converging.
    pub runs_not_converged: usize,
    pub stats: SolverStats,
    /// The plan's worst constraint violation of the discretised problem.
    pub violations: Option<Violations>,
    pub config: BcdConfig,
}

/// An optimised mission.
#[derive(Debug, Clone, PartialEq)]
pub struct BcdPlan {
    /// `q[0..=N]`, metres: `q[0]` is the start (`bcd`) or the chosen first point (`bcd-loose`).
    pub positions: Vec<Vector3<f64>>,
    pub report: BcdReport,
}

/// Why there is no plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BcdError {
    #[error(
        "{variant} found no feasible mission within T_max = {t_max_s} s: its best schedule leaves a GU \
         with {best_mbit:.2} of the {payload_mbit:.2} Mbit payload (under the A2G planning model)",
        variant = report.variant.name()
    )]
    Infeasible {
        t_max_s: f64,
        best_mbit: f64,
        payload_mbit: f64,
        report: Box<BcdReport>,
    },
    #[error("the initial tour is empty")]
    EmptyInit,
    #[error("flying the heuristic's initial tour: {0}")]
    Init(String),
    #[error("a convex step failed to set up: {0}")]
    Solver(ConicError),
}

/// Plans the shortest mission BCD finds, starting from `init` (the heuristic's positions, the
/// start first).
pub fn plan(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: A2gChannel,
    init: &[Vector3<f64>],
    variant: BcdVariant,
    cfg: &BcdConfig,
) -> Result<BcdPlan, BcdError> {
    if init.is_empty() {
        return Err(BcdError::EmptyInit);
    }
    let model = RateModel::new(params, channel);
    let dt = params.dt_s;
    let n_max = ((params.t_max_s / dt).floor() as usize).max(1);
    let payload = params.payload_bits / BITS_PER_MBIT;
    let problem = |slots: usize| Discretised {
        slots,
        dt_s: dt,
        start_m: params.start_enu_m,
        fixed_start: variant == BcdVariant::Fixed,
        end_radius_m: cfg.end_radius_m,
        v_max_mps: params.limits.v_max_mps,
        a_max_mps2: params.limits.a_max_mps2,
        fence: params.fence,
    };
    let mut report = BcdReport {
        variant,
        trials: vec![],
        slots: None,
        planned_mission_s: None,
        iterations: 0,
        runs_not_converged: 0,
        stats: SolverStats::default(),
        violations: None,
        config: *cfg,
    };
    let attempt = |slots: usize, warm: &[Vector3<f64>], report: &mut BcdReport| {
        let run = optimise(&problem(slots), &model, gus, warm, Some(payload), cfg);
        let trial = |run: Option<&BcdRun>| SlotTrial {
            slots,
            mission_s: slots as f64 * dt,
            feasible: run.is_some_and(|r| r.min_payload_mbit() >= payload),
            min_payload_mbit: run.map(BcdRun::min_payload_mbit),
            iterations: run.map_or(0, |r| r.iterations),
            converged: run.is_some_and(|r| r.converged),
        };
        match run {
            Ok(run) => {
                report.stats.merge(&run.stats);
                report.iterations += run.iterations;
                report.runs_not_converged += usize::from(!run.converged);
                report.trials.push(trial(Some(&run)));
                Ok(Some(run).filter(|r| r.min_payload_mbit() >= payload))
            }
            Err(ConicError::Infeasible(_)) => {
                report.trials.push(trial(None));
                Ok(None)
            }
            Err(ConicError::Failed(_)) => {
                report.stats.solver_failures += 1;
                report.trials.push(trial(None));
                Ok(None)
            }
            Err(e @ ConicError::Setup(_)) => Err(BcdError::Solver(e)),
        }
    };
    // The upper end: the heuristic's length, stretched until BCD reaches the payload.
    let mut hi = (init.len() - 1).clamp(1, n_max);
    let mut warm = init.to_vec();
    let mut best = loop {
        if let Some(run) = attempt(hi, &warm, &mut report)? {
            break run;
        }
        if hi >= n_max {
            let best_mbit = report
                .trials
                .iter()
                .filter_map(|t| t.min_payload_mbit)
                .fold(f64::NEG_INFINITY, f64::max);
            return Err(BcdError::Infeasible {
                t_max_s: params.t_max_s,
                best_mbit,
                payload_mbit: payload,
                report: Box::new(report),
            });
        }
        hi = ((hi as f64 * 1.25).ceil() as usize).min(n_max);
    };
    // The lower end, infeasible by the sum-rate argument.
    let r_max = gus
        .iter()
        .map(|w| {
            let above = overhead(w, params.fence.min_enu_m[2], &params.fence);
            model.rate_mbps(&above, w)
        })
        .fold(0.0, f64::max);
    let mut lo = if r_max > 0.0 {
        ((gus.len() as f64 * payload / (r_max * dt)).ceil() as usize).saturating_sub(1)
    } else {
        0
    }
    .min(hi - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        warm.clone_from(&best.positions);
        match attempt(mid, &warm, &mut report)? {
            Some(run) => {
                hi = mid;
                best = run;
            }
            None => lo = mid,
        }
    }
    report.slots = Some(hi);
    report.planned_mission_s = Some(hi as f64 * dt);
    report.violations = Some(problem(hi).violations(&best.positions));
    Ok(BcdPlan {
        positions: best.positions,
        report,
    })
}
