//! The paper's classical baselines, los-BCD and los-BCD-loose: block coordinate descent over the
//! GU schedule and the trajectory (Wu, Zeng and Zhang 2018), the trajectory block by successive
//! convex approximation, inside a search over the mission time for the completion-time problem
//! (Zeng, Xu and Zhang 2018), with the probabilistic A2G model as the planning channel.
//!
//! - [`conic`]: the LP/SOCP builder over `clarabel` (a real interior-point conic solver).
//! - [`rate`]: the planning rate (TDMA over the A2G model at full power) and its SCA term.
//! - [`kinematic`]: the discretised trajectory, its constraints, projection and checks.
//! - [`schedule`]: block (i), the scheduling LP.
//! - [`socp`]: block (ii), the trajectory SOCP with a trust region.
//! - [`descent`]: the BCD loop for a fixed number of slots ([`optimise`]), monotone in the
//!   true min-payload: the LP is exact, and a trajectory step is accepted only if the true
//!   min-payload under the fixed schedule has not decreased (else the trust region halves).
//!   Block (iii), power, has the closed form `P_max` (peak limit only) and is not iterated.
//! - [`search`]: the outer search over the number of slots (bisection, warm-started by time
//!   rescaling), started from the heuristic's flown tour.
//! - [`follow`]: the planner that flies the optimised trajectory through the mission's
//!   control loop like any other planner, so it is scored under the ground truth, not by itself.
//!
//! The optimiser is local: a feasibility verdict at some mission time is a heuristic one, and
//! the result an upper bound on the optimum of the (planning-channel) problem.

pub mod conic;
pub mod descent;
pub mod follow;
pub mod kinematic;
pub mod rate;
pub mod schedule;
pub mod search;
pub mod socp;

use nalgebra::Vector3;

pub use descent::{BcdConfig, BcdRun, BcdVariant, SolverStats, optimise};
use follow::TrajectoryFollower;
use search::{BcdError, BcdReport};

use crate::env::{EnvError, MissionEnv};
use crate::mission::MissionParams;
use crate::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
use crate::rollout::run_mission;
use crate::scenario::World;

/// BCD's starting trajectory: the heuristic's tour planned and flown under the planning model
/// (the A2G model plans and delivers), `q[0]` the start, one point per step.
pub fn heuristic_init(world: &World, gus: &[Vector3<f64>]) -> Result<Vec<Vector3<f64>>, EnvError> {
    let a2g = world.a2g_channel();
    let mut env = MissionEnv::new(world, a2g, world.scenario.env)?;
    env.reset(gus.to_vec())?;
    let mut h = HeuristicPlanner::plan(env.params(), gus, &a2g, HeuristicConfig::default());
    let log = run_mission(&mut env, &mut h)?;
    Ok(std::iter::once(env.params().start_enu_m)
        .chain(log.trajectory.points.iter().map(|p| p.pos_enu_m))
        .collect())
}

/// Plans `variant` for `gus` on `world` (from the heuristic's tour) and returns the planner that
/// flies it, with the optimiser's report.
pub fn plan_world(
    world: &World,
    gus: &[Vector3<f64>],
    variant: BcdVariant,
    cfg: &BcdConfig,
) -> Result<(TrajectoryFollower, BcdReport), BcdError> {
    let init = heuristic_init(world, gus).map_err(|e| BcdError::Init(e.to_string()))?;
    let params = MissionParams::from_world(world);
    let plan = search::plan(&params, gus, world.a2g_channel(), &init, variant, cfg)?;
    let name = format!("{}[{}]", variant.name(), "a2g");
    let report = serde_json::to_value(&plan.report).unwrap_or_default();
    Ok((
        TrajectoryFollower::new(
            name,
            plan.positions,
            gus.len(),
            variant == BcdVariant::Fixed,
        )
        .with_report(report),
        plan.report,
    ))
}

#[cfg(test)]
mod tests;
