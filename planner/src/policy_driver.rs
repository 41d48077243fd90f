//! The runner of a learned policy's actions ([`PolicyDriver`]): what [`PolicyActions`] records,
//! applied step by step, with the two rules that remember the mission: the stall guard
//! ([`StallGuard`]) and the early return's wait for new data after a hand-back
//! ([`PolicyDriver::returns_home`]).

use nalgebra::Vector3;

use crate::kinematics::FenceKeepOut;
use crate::manoeuvre::fly_towards;
use crate::mission::{ACTION_DIM, PlannerInput, all_gus_finished, gu_finished, target_gu};
use crate::policy_actions::PolicyActions;

/// Runs a learned policy's raw actions under its [`PolicyActions`]: relative heading made
/// absolute, fence braking, the stall guard and, in flight, the return rule's memory. The one
/// place this happens, for the training
/// environment, tract onboard and in evaluation, and burn in validation; one driver per mission
/// (it resets itself when the mission clock goes back). The way home (with `auto_return`) is
/// the runner's: see [`PolicyDriver::act`].
#[derive(Debug, Clone)]
pub struct PolicyDriver {
    actions: PolicyActions,
    guard: StallGuard,
    ret: ReturnLatch,
    /// The mission clock at the last call: when it goes back, a new mission has begun.
    last_t_s: f64,
}

/// The return rule's memory over a mission ([`PolicyDriver::returns_home`]).
#[derive(Debug, Clone, Copy, Default)]
struct ReturnLatch {
    /// Whether the return leg flew the last step.
    returning: bool,
    /// The bits delivered in all when the early return last handed the mission back.
    handed_back_at_bits: Option<f64>,
}

impl PolicyDriver {
    pub fn new(actions: PolicyActions) -> Self {
        PolicyDriver {
            actions,
            guard: StallGuard::default(),
            ret: ReturnLatch::default(),
            last_t_s: 0.0,
        }
    }

    /// Forgets the last mission's memory (the stall guard's and the return rule's) when the
    /// mission clock at `t_s` has gone back: the one place a driver notices a new mission.
    fn follow_clock(&mut self, t_s: f64) {
        if t_s < self.last_t_s {
            self.guard = StallGuard::default();
            self.ret = ReturnLatch::default();
        }
        self.last_t_s = t_s;
    }

    pub fn actions(&self) -> &PolicyActions {
        &self.actions
    }

    /// How many steps the stall guard has flown in this mission.
    pub fn rescue_steps(&self) -> u64 {
        self.guard.rescue_steps
    }

    /// The planner action for the policy's raw action `raw` at `input`, while the policy flies.
    /// Whether it does is not asked here: the return rule ([`PolicyDriver::returns_home`]; the
    /// card's own in training) is asked at most once per step by whoever runs the policy (the environment ends the episode there,
    /// [`crate::rollout::planned_action`] and the onboard controller fly the way home), so the
    /// way home is not rehearsed twice at one input.
    pub fn act(&mut self, raw: &[f64; ACTION_DIM], input: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
        self.follow_clock(input.t_s);
        if let Some(stall_s) = self.actions.stall_rescue_s
            && let Some(a) = self.guard.step(stall_s, self.actions.stall_wander_s, input)
        {
            return a;
        }
        self.actions.to_planner_action_from(
            raw,
            input.state,
            input.commanded_vel_enu_mps,
            input.params,
        )
    }

    /// Whether the return leg flies this step ([`PolicyActions::returns_home`]), as a mission
    /// flies it: asked once per step by whoever runs the policy in flight and in evaluation.
    /// Once the early return has handed the mission back (the way home fell short of what the
    /// planning channel promised), it is not asked again until some GU receives more data:
    /// otherwise a channel that promises on the way home what the real one does not give sends
    /// the UAV home and back every other step, and the mission never ends. Once every payload
    /// is in, the way home always flies. (Training episodes end at the first hand-over, so the
    /// environment asks the card's rule itself.)
    pub fn returns_home(&mut self, input: &PlannerInput<'_>) -> bool {
        self.follow_clock(input.t_s);
        let asked = self.actions.returns_home(input);
        if all_gus_finished(input.delivered_bits, input.params.payload_bits) {
            self.ret.returning = asked;
            return asked;
        }
        let delivered: f64 = input.delivered_bits.iter().sum();
        if let Some(at) = self.ret.handed_back_at_bits {
            if delivered <= at {
                self.ret.returning = false;
                return false;
            }
            self.ret.handed_back_at_bits = None;
        }
        if self.ret.returning && !asked {
            self.ret.handed_back_at_bits = Some(delivered);
        }
        self.ret.returning = asked;
        asked
    }

    /// Brakes for the fence by the supervisor's margin and lag from now on, if the card's rule
    /// is the keep-out (a policy trained with the discrete rule keeps it).
    pub fn supervised_by(&mut self, keep_out: FenceKeepOut) {
        if self.actions.fence_keep_out.is_some() {
            self.actions.fence_keep_out = Some(keep_out);
        }
    }
}

/// The stall guard of [`PolicyActions::stall_rescue_s`]. Its target is the GU the observation
/// points at ([`target_gu`] under the observation's rule). It flies after `stall_rescue_s`
/// slower than V_max/5 without data to the target (flying at speed counts as getting there),
/// or, with [`PolicyActions::stall_wander_s`], after that long without data to the target and
/// without coming nearer to it than ever since it was picked or its data last flowed (by at
/// least [`WANDER_PROGRESS_M`] in a step), at any speed.
///
/// A rescue slow time started ends at the target's first data (the policy was waiting, and now
/// it has the link it waited for). A rescue the wander clock started holds until its GU is
/// finished (or leaves the mission): the policy that flew away from that GU once flies away
/// again at its first data, and the UAV goes back and forth between the GU and wherever the
/// policy was heading (found on the record's layout 2, session 21: 156 s against 92 s without
/// the clock).
#[derive(Debug, Clone, Default)]
pub struct StallGuard {
    target: Option<usize>,
    /// The GU a rescue for wandering holds on to until it is finished.
    held: Option<usize>,
    /// The target's acknowledged bits at the last step.
    last_bits: f64,
    /// The nearest the UAV has come to the target since it was picked or its data last
    /// flowed, m.
    nearest_m: f64,
    /// Time slower than V_max/5 without data (reset by flight at speed until engaged).
    idle_s: f64,
    /// Time without data and without a new nearest point.
    wander_s: f64,
    engaged: bool,
    rescue_steps: u64,
}

/// How much nearer to its target, m, than ever before a step must bring the UAV for the stall
/// guard's wandering clock to count it as getting there. Any flight toward the
/// target gains far more (a step at the guard's "slow" V_max/5 covers 10 m in the paper's
/// mission); it leaves out the centimetres that circling past the nearest point again gains.
pub const WANDER_PROGRESS_M: f64 = 1.0;

impl StallGuard {
    /// The rescue action, if the guard flies this step.
    fn step(
        &mut self,
        stall_s: f64,
        wander_after_s: Option<f64>,
        input: &PlannerInput<'_>,
    ) -> Option<[f64; ACTION_DIM]> {
        let dt = input.params.dt_s;
        let p = input.params;
        if let Some(h) = self.held {
            let unfinished = h < input.gus_enu_m.len()
                && input
                    .delivered_bits
                    .get(h)
                    .is_some_and(|b| !gu_finished(*b, p.payload_bits));
            if unfinished {
                return Some(self.rescue(h, input));
            }
            // Finished (or no longer in the mission): the policy has the mission back, with a
            // fresh clock for its next target.
            self.held = None;
            self.target = None;
        }
        let target = target_gu(
            &input.state.pos_enu_m,
            input.gus_enu_m,
            input.delivered_bits,
            p.payload_bits,
            input.visits,
        );
        let Some(i) = target.map(|t| t.gu) else {
            self.target = None;
            return None;
        };
        let bits = input.delivered_bits[i];
        let dist_m = (input.state.pos_enu_m - input.gus_enu_m[i]).norm();
        if self.target != Some(i) || bits > self.last_bits {
            // A new target, or data flowing: the policy has it in hand.
            self.target = Some(i);
            self.nearest_m = dist_m;
            self.idle_s = 0.0;
            self.wander_s = 0.0;
            self.engaged = false;
        } else {
            if input.state.speed_mps < p.limits.v_max_mps / 5.0 {
                self.idle_s += dt;
            } else if !self.engaged {
                self.idle_s = 0.0;
            }
            if dist_m < self.nearest_m - WANDER_PROGRESS_M {
                self.wander_s = 0.0;
            } else {
                self.wander_s += dt;
            }
            self.nearest_m = self.nearest_m.min(dist_m);
        }
        self.last_bits = bits;
        let wandered = wander_after_s.is_some_and(|w| self.wander_s >= w - 1e-9);
        if wandered && !self.engaged {
            // Wandering, not slow time, started this rescue.
            self.held = Some(i);
        }
        if self.idle_s >= stall_s - 1e-9 || wandered {
            self.engaged = true;
        }
        if !self.engaged {
            return None;
        }
        Some(self.rescue(i, input))
    }

    /// The rescue's step: toward the point above GU `i` at H_min.
    fn rescue(&mut self, i: usize, input: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
        self.rescue_steps += 1;
        let p = input.params;
        let g = input.gus_enu_m[i];
        let above = Vector3::new(g.x, g.y, p.fence.min_enu_m[2]);
        fly_towards(input.state, &above, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::UavState;
    use crate::mission::{MissionParams, Visits};
    use crate::scenario::Scenario;

    /// The stall guard on its own, stepped by hand: slow time without data engages it after the
    /// delay, toward the point above the GU at H_min, and the first data releases it; wandering at
    /// speed without coming nearer engages it after its own delay and holds through data until
    /// the GU is finished; a held GU the next mission no longer has is let go.
    #[test]
    fn the_stall_guard_releases_slow_time_at_data_and_holds_wandering_until_the_gu_is_finished() {
        let world = Scenario::paper().build().expect("world");
        let p = MissionParams::from_world(&world);
        let gu = Vector3::new(300.0, 300.0, 1.5);
        let dt = p.dt_s;
        let (stall_s, wander_s) = (4.0, 20.0);
        let step = |guard: &mut StallGuard,
                    state: &UavState,
                    k: usize,
                    bits: f64,
                    wander: Option<f64>,
                    gus: &[Vector3<f64>]| {
            let delivered = vec![bits; gus.len()];
            let input = PlannerInput {
                obs: &[],
                state,
                t_s: k as f64 * dt,
                gus_enu_m: gus,
                delivered_bits: &delivered,
                params: &p,
                commanded_vel_enu_mps: None,
                visits: &Visits::Nearest,
                way_home: None,
            };
            guard.step(stall_s, wander, &input)
        };
        let above = Vector3::new(gu.x, gu.y, p.fence.min_enu_m[2]);

        // Slow: hovering 400 m from the GU without data.
        let hover = UavState::at_rest(Vector3::new(700.0, 300.0, 200.0));
        let mut guard = StallGuard::default();
        let n = (stall_s / dt).round() as usize;
        for k in 0..=n {
            let a = step(&mut guard, &hover, k, 0.0, Some(wander_s), &[gu]);
            assert_eq!(a.is_some(), k >= n, "slow for {} s", k as f64 * dt);
        }
        let a = step(&mut guard, &hover, n + 1, 0.0, Some(wander_s), &[gu]);
        assert_eq!(
            a,
            Some(fly_towards(&hover, &above, &p)),
            "toward above the GU"
        );
        assert_eq!(
            step(&mut guard, &hover, n + 2, 1e3, Some(wander_s), &[gu]),
            None,
            "the first data hands the mission back"
        );

        // Wandering: circling the GU at V_max, never nearer than 400 m.
        let circling = |k: usize| {
            let a = 0.1 * k as f64;
            UavState {
                speed_mps: p.limits.v_max_mps,
                ..UavState::at_rest(gu + Vector3::new(400.0 * a.cos(), 400.0 * a.sin(), 198.5))
            }
        };
        let mut guard = StallGuard::default();
        let m = (wander_s / dt).round() as usize;
        for k in 0..=m {
            let a = step(&mut guard, &circling(k), k, 0.0, Some(wander_s), &[gu]);
            assert_eq!(a.is_some(), k >= m, "wandering for {} s", k as f64 * dt);
        }
        let mut delivered = 0.0;
        for k in m + 1..m + 5 {
            delivered += 1e3;
            let a = step(
                &mut guard,
                &circling(k),
                k,
                delivered,
                Some(wander_s),
                &[gu],
            );
            assert_eq!(
                a,
                Some(fly_towards(&circling(k), &above, &p)),
                "data flows but the GU is not finished: the rescue holds"
            );
        }
        assert_eq!(
            step(
                &mut guard,
                &circling(m + 5),
                m + 5,
                p.payload_bits,
                Some(wander_s),
                &[gu]
            ),
            None,
            "finished: the policy has the mission back"
        );
        // The same wandering without the wander clock: never engaged (at speed, not slow).
        let mut guard = StallGuard::default();
        for k in 0..=m + 5 {
            assert_eq!(step(&mut guard, &circling(k), k, 0.0, None, &[gu]), None);
        }
        // Flying straight at the GU at V_max without data: progress every step, never engaged.
        let towards = |k: usize| UavState {
            speed_mps: p.limits.v_max_mps,
            ..UavState::at_rest(gu + Vector3::new(800.0 - 2.0 * k as f64, 0.0, 198.5))
        };
        let mut guard = StallGuard::default();
        for k in 0..=2 * m {
            assert_eq!(
                step(&mut guard, &towards(k), k, 0.0, Some(wander_s), &[gu]),
                None,
                "getting nearer is not wandering"
            );
        }
        // Slow time engages first and the wander clock runs on meanwhile: still released at
        // the first data (only a rescue the wander clock started holds).
        let mut guard = StallGuard::default();
        for k in 0..=m + 2 {
            step(&mut guard, &hover, k, 0.0, Some(wander_s), &[gu]);
        }
        assert_eq!(guard.held, None, "slow time started this rescue");
        assert_eq!(
            step(&mut guard, &hover, m + 3, 1e3, Some(wander_s), &[gu]),
            None
        );
        // A hold on GU 0, then a mission without GUs: let go, no index out of range.
        let mut guard = StallGuard::default();
        for k in 0..=m {
            step(&mut guard, &circling(k), k, 0.0, Some(wander_s), &[gu]);
        }
        assert_eq!(guard.held, Some(0));
        assert_eq!(
            step(&mut guard, &hover, m + 1, 0.0, Some(wander_s), &[]),
            None
        );
        assert_eq!(guard.held, None);
    }
}
