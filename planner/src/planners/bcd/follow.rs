//! Flying an optimised trajectory as a [`Planner`]: one plan point per step
//! ([`crate::manoeuvre::step_to`], aimed from the actual position, at full power), so the plan
//! goes through the same environment or onboard control loop as every other planner and is scored
//! under the ground truth. The mission's rules decide what happens around the plan:
//! - every GU finished ([`all_gus_finished`]) → fly home ([`fly_towards`] the start) at once;
//! - a loose plan's first point is not the start → fly there first (that time counts), until
//!   within [`TRANSIT_ARRIVE_M`] (the next step's aim corrects the rest);
//! - the plan ran out with GUs unfinished (the ground truth is not the planning model) → the
//!   heuristic's fallback pass ([`HeuristicPlanner::fallback_only`]) serves them from above.

use nalgebra::Vector3;

use crate::manoeuvre::{fly_towards, step_to};
use crate::mission::{ACTION_DIM, Planner, PlannerInput, all_gus_finished};
use crate::planners::heuristic::{HeuristicConfig, HeuristicPlanner};

/// A loose plan's first point counts as reached this close, m. Not tighter: an autopilot that
/// holds its altitude a metre or two above the floor of the box would never get within 1 m of a
/// point on it.
pub const TRANSIT_ARRIVE_M: f64 = 5.0;

/// Which rule is flying.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Transit,
    Follow,
    Fallback,
}

/// The planner that flies a BCD trajectory.
#[derive(Debug, Clone)]
pub struct TrajectoryFollower {
    name: String,
    positions: Vec<Vector3<f64>>,
    next: usize,
    phase: Phase,
    fallback: HeuristicPlanner,
    /// Steps flown by the fallback pass.
    fallback_steps: u64,
    report: Option<serde_json::Value>,
}

impl TrajectoryFollower {
    /// Follows `positions` (`q[0..=N]`). With `from_start`, `q[0]` is the start and the UAV is
    /// there: following begins at once; otherwise it first flies to `q[0]`.
    pub fn new(name: String, positions: Vec<Vector3<f64>>, n_gus: usize, from_start: bool) -> Self {
        let cfg = HeuristicConfig::default();
        TrajectoryFollower {
            fallback: HeuristicPlanner::fallback_only(n_gus, name.clone(), cfg),
            name,
            positions,
            next: 1,
            phase: if from_start {
                Phase::Follow
            } else {
                Phase::Transit
            },
            fallback_steps: 0,
            report: None,
        }
    }

    /// Attaches the optimiser's report (returned by [`Planner::planning_report`]).
    pub fn with_report(mut self, report: serde_json::Value) -> Self {
        self.report = Some(report);
        self
    }

    /// The plan, `q[0..=N]`.
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.positions
    }

    /// Steps the fallback pass flew after the plan ran out.
    pub fn fallback_steps(&self) -> u64 {
        self.fallback_steps
    }
}

impl Planner for TrajectoryFollower {
    fn name(&self) -> &str {
        &self.name
    }

    fn planning_report(&self) -> Option<serde_json::Value> {
        let mut r = self.report.clone()?;
        if let Some(m) = r.as_object_mut() {
            m.insert("fallback_steps".into(), self.fallback_steps.into());
        }
        Some(r)
    }

    fn act(&mut self, i: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
        if all_gus_finished(i.delivered_bits, i.params.payload_bits) {
            return fly_towards(i.state, &i.params.start_enu_m, i.params);
        }
        if self.phase == Phase::Transit {
            match self.positions.first() {
                Some(first) if (first - i.state.pos_enu_m).norm() > TRANSIT_ARRIVE_M => {
                    return fly_towards(i.state, first, i.params);
                }
                _ => {
                    self.phase = Phase::Follow;
                    self.next = 1;
                }
            }
        }
        if self.phase == Phase::Follow {
            if let Some(target) = self.positions.get(self.next) {
                self.next += 1;
                return step_to(i.state, target, i.params);
            }
            self.phase = Phase::Fallback;
        }
        self.fallback_steps += 1;
        self.fallback.act(i)
    }
}
