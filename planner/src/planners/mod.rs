//! Planners: anything that turns the mission's current situation into the next action, and the
//! loop that runs one through a [`MissionEnv`] and records what happened.
//!
//! A planner sees what the UAV knows onboard: its own state, the GU positions, the payload each
//! GU has acknowledged so far, the time, the mission constants, and the observation vector built
//! from its planning channel (what a learned policy consumes).

pub mod heuristic;

use nalgebra::Vector3;
use serde::Serialize;
use std::f64::consts::{FRAC_PI_2, PI};

use crate::channel::ChannelModel;
use crate::env::{
    ACTION_DIM, EnvError, MissionEnv, MissionParams, PolicyActions, nearest_unfinished_gu,
};
use crate::evaluate::{Trajectory, TrajectoryPoint};
use crate::kinematics::UavState;

/// What a planner sees at one step.
#[derive(Debug, Clone, Copy)]
pub struct PlannerInput<'a> {
    /// The normalised observation ([`crate::env::ObsSpec`]).
    pub obs: &'a [f32],
    pub state: &'a UavState,
    pub t_s: f64,
    pub gus_enu_m: &'a [Vector3<f64>],
    pub delivered_bits: &'a [f64],
    pub params: &'a MissionParams,
}

/// A planner: one action in [−1, 1]^4 per step ([`crate::env::map_action`]).
pub trait Planner: Send {
    fn name(&self) -> &str;
    fn act(&mut self, input: &PlannerInput<'_>) -> [f64; ACTION_DIM];

    /// Steps of this mission that a fixed rule flew instead of the planner's own decision (a
    /// learned policy's stall guard); 0 for planners without one.
    fn rescue_steps(&self) -> u64 {
        0
    }
}

/// The fastest speed at distance `d_m` from a target from which the UAV can still stop exactly
/// on it in discrete steps of `dt_s`: flying `v·dt` now and then braking by `a·dt` per step
/// (`v − a·dt`, `v − 2a·dt`, ...) must not pass the target,
/// `v·dt + dt·Σ_{k=1..m} (v − k·a·dt) ≤ d` with `m = ⌊v/(a·dt)⌋`, solved per `m` in closed form.
/// If the UAV flew at this speed on the previous step, `v − a·dt` still satisfies it, so a
/// braking approach never needs more than `a_max`.
pub fn max_approach_speed_mps(d_m: f64, a_max_mps2: f64, dt_s: f64, v_max_mps: f64) -> f64 {
    let d = d_m.max(0.0);
    let step = a_max_mps2 * dt_s;
    let mut m = 0usize;
    loop {
        let mf = m as f64;
        // v·dt·(1 + m) − a·dt²·m(m+1)/2 ≤ d  ⇒  v ≤ (d/dt + step·m(m+1)/2) / (1 + m).
        let v = (d / dt_s + step * mf * (mf + 1.0) / 2.0) / (1.0 + mf);
        if v < (mf + 1.0) * step {
            return v.min(v_max_mps).max(0.0);
        }
        // The answer is at least (m + 1)·a·dt; past V_max it no longer matters.
        if (mf + 1.0) * step >= v_max_mps {
            return v_max_mps;
        }
        m += 1;
    }
}

/// The action that flies from `state` towards `target_enu_m` as fast as the limits allow while
/// still being able to stop exactly there ([`max_approach_speed_mps`]). Full power.
pub fn fly_towards(
    state: &UavState,
    target_enu_m: &Vector3<f64>,
    p: &MissionParams,
) -> [f64; ACTION_DIM] {
    let d = target_enu_m - state.pos_enu_m;
    let dist = d.norm();
    let (a, dt, v_max) = (p.limits.a_max_mps2, p.dt_s, p.limits.v_max_mps);
    let speed = max_approach_speed_mps(dist, a, dt, v_max);
    let (heading, pitch) = if dist > 1e-9 {
        let horiz = d.xy().norm();
        // Pitch is nose-down positive, so climbing means negative pitch.
        (d.y.atan2(d.x), -d.z.atan2(horiz))
    } else {
        (state.yaw_rad, 0.0)
    };
    [
        speed / v_max * 2.0 - 1.0,
        heading / PI,
        pitch / FRAC_PI_2,
        1.0,
    ]
}

/// Runs a learned policy's raw actions under its [`PolicyActions`]: relative heading made
/// absolute, fence braking, the stall guard, and with `auto_return` the return leg flown by
/// [`fly_towards`] once every payload is acknowledged (as the onboard controller does). The one
/// place this happens, for the training environment, tract onboard and in evaluation, and burn in
/// validation; one driver per mission (it resets itself when the mission clock goes back).
#[derive(Debug, Clone)]
pub struct PolicyDriver {
    actions: PolicyActions,
    guard: StallGuard,
}

impl PolicyDriver {
    pub fn new(actions: PolicyActions) -> Self {
        PolicyDriver {
            actions,
            guard: StallGuard::default(),
        }
    }

    pub fn actions(&self) -> &PolicyActions {
        &self.actions
    }

    /// How many steps the stall guard has flown in this mission.
    pub fn rescue_steps(&self) -> u64 {
        self.guard.rescue_steps
    }

    /// The planner action for the policy's raw action `raw` at `input`.
    pub fn act(&mut self, raw: &[f64; ACTION_DIM], input: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
        let payload = input.params.payload_bits;
        if self.actions.auto_return && input.delivered_bits.iter().all(|b| *b >= payload) {
            return fly_towards(input.state, &input.params.start_enu_m, input.params);
        }
        if let Some(stall_s) = self.actions.stall_rescue_s
            && let Some(a) = self.guard.step(stall_s, input)
        {
            return a;
        }
        self.actions
            .to_planner_action(raw, input.state, input.params)
    }
}

/// The stall guard of [`PolicyActions::stall_rescue_s`]. Its target is the GU the observation
/// points at (the nearest unfinished one, horizontally).
#[derive(Debug, Clone, Default)]
pub struct StallGuard {
    target: Option<usize>,
    /// The target's acknowledged bits at the last step.
    last_bits: f64,
    slow_idle_s: f64,
    engaged: bool,
    last_t_s: f64,
    rescue_steps: u64,
}

impl StallGuard {
    /// The rescue action, if the guard flies this step.
    fn step(&mut self, stall_s: f64, input: &PlannerInput<'_>) -> Option<[f64; ACTION_DIM]> {
        if input.t_s < self.last_t_s {
            *self = StallGuard::default();
        }
        let dt = input.params.dt_s;
        self.last_t_s = input.t_s;
        let p = input.params;
        let target = nearest_unfinished_gu(
            &input.state.pos_enu_m,
            input.gus_enu_m,
            input.delivered_bits,
            p.payload_bits,
        );
        let Some((i, _)) = target else {
            self.target = None;
            return None;
        };
        let bits = input.delivered_bits[i];
        if self.target != Some(i) || bits > self.last_bits {
            // A new target, or data flowing: the policy has it in hand.
            self.target = Some(i);
            self.slow_idle_s = 0.0;
            self.engaged = false;
        } else if input.state.speed_mps < p.limits.v_max_mps / 5.0 {
            self.slow_idle_s += dt;
        } else if !self.engaged {
            self.slow_idle_s = 0.0;
        }
        self.last_bits = bits;
        if self.slow_idle_s >= stall_s - 1e-9 {
            self.engaged = true;
        }
        if !self.engaged {
            return None;
        }
        self.rescue_steps += 1;
        let g = input.gus_enu_m[i];
        let above = Vector3::new(g.x, g.y, p.fence.min_enu_m[2]);
        Some(fly_towards(input.state, &above, p))
    }
}

/// The hover action: stop, keep heading, full power.
pub fn hover(state: &UavState) -> [f64; ACTION_DIM] {
    [-1.0, state.yaw_rad / PI, 0.0, 1.0]
}

/// Everything one mission produced.
#[derive(Debug, Clone, Serialize)]
pub struct MissionLog {
    pub trajectory: Trajectory,
    /// Per step: which GUs were associated.
    pub associated: Vec<Vec<bool>>,
    /// Per step: cumulative bits delivered to each GU.
    pub delivered_bits: Vec<Vec<f64>>,
    pub terminated: bool,
    pub truncated: bool,
    pub total_reward: f64,
    /// The channel that decided delivery.
    pub delivery_channel: String,
}

/// Runs `planner` through `env` from its current state until the episode ends.
pub fn run_mission<C: ChannelModel>(
    env: &mut MissionEnv<C>,
    planner: &mut dyn Planner,
) -> Result<MissionLog, EnvError> {
    let mut obs = vec![0.0f32; env.spec().dim()];
    let mut log = MissionLog {
        trajectory: Trajectory {
            planner: planner.name().to_owned(),
            dt_s: env.params().dt_s,
            points: vec![],
        },
        associated: vec![],
        delivered_bits: vec![],
        terminated: false,
        truncated: false,
        total_reward: 0.0,
        delivery_channel: env.delivery_channel_name().to_owned(),
    };
    while !env.is_done() {
        env.observe(&mut obs);
        let action = planner.act(&PlannerInput {
            obs: &obs,
            state: env.state(),
            t_s: env.time_s(),
            gus_enu_m: env.gus(),
            delivered_bits: env.delivered_bits(),
            params: env.params(),
        });
        let tr = env.step(&action)?;
        let s = env.state();
        log.trajectory.points.push(TrajectoryPoint {
            t_s: env.time_s(),
            pos_enu_m: s.pos_enu_m,
            vel_enu_mps: tr.info.flown_vel_enu_mps,
            heading_rad: s.yaw_rad,
            pitch_rad: s.pitch_rad,
            tx_power_dbm: tr.info.action.tx_power_dbm,
        });
        log.associated.push(tr.info.associated);
        log.delivered_bits.push(env.delivered_bits().to_vec());
        log.total_reward += tr.reward;
        log.terminated = tr.terminated;
        log.truncated = tr.truncated;
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::A2gChannel;
    use crate::env::EnvConfig;
    use crate::scenario::Scenario;

    struct GoTo(Vector3<f64>);
    impl Planner for GoTo {
        fn name(&self) -> &str {
            "goto"
        }
        fn act(&mut self, i: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
            fly_towards(i.state, &self.0, i.params)
        }
    }

    #[test]
    fn approach_speed_stops_exactly_and_never_needs_more_than_a_max() {
        for d0 in [0.0, 0.4, 7.0, 13.6, 49.0, 127.8, 209.0, 333.3, 1051.0] {
            let (mut d, mut v_prev): (f64, f64) = (d0, 0.0);
            for _ in 0..200 {
                let v = max_approach_speed_mps(d, 20.0, 1.0, 50.0).min(v_prev + 20.0);
                assert!(v_prev - v <= 20.0 + 1e-9, "d0 {d0}: braked {v_prev} → {v}");
                assert!(v <= d + 1e-9, "d0 {d0}: overshoot at d = {d}, v = {v}");
                d -= v;
                v_prev = v;
            }
            assert!(
                d.abs() < 1e-9 && v_prev < 1e-9,
                "d0 {d0}: left {d} m at {v_prev} m/s"
            );
        }
        // Closed form at m = 0: d/dt; at large d: V_max.
        assert_eq!(max_approach_speed_mps(10.0, 20.0, 1.0, 50.0), 10.0);
        assert_eq!(max_approach_speed_mps(1e4, 20.0, 1.0, 50.0), 50.0);
    }

    #[test]
    fn fly_towards_arrives_and_stops_within_the_limits() {
        let mut s = Scenario::paper();
        s.mission.t_max_s = 60.0;
        let world = s.build().expect("world");
        let ch = A2gChannel {
            params: world.a2g,
            carrier_hz: 2e9,
        };
        let mut env = MissionEnv::new(&world, ch, EnvConfig::default()).expect("env");
        let target = Vector3::new(600.0, 800.0, 500.0);
        let log = run_mission(&mut env, &mut GoTo(target)).expect("run");
        let last = log.trajectory.points.last().expect("points");
        assert!(
            (last.pos_enu_m - target).norm() < 1e-6,
            "{:?}",
            last.pos_enu_m
        );
        assert!(last.vel_enu_mps.norm() < 1e-6);
        // Rest-to-rest over 1051 m takes at least 1051/50 + 2.5 = 23.5 s; the discrete braking
        // profile should cost only a few seconds more.
        let arrival = log
            .trajectory
            .points
            .iter()
            .find(|p| (p.pos_enu_m - target).norm() < 1e-6)
            .expect("arrives")
            .t_s;
        assert!((23.0..=30.0).contains(&arrival), "arrived at {arrival} s");
        let mut prev = 0.0;
        for p in &log.trajectory.points {
            let v = p.vel_enu_mps.norm();
            assert!(
                v <= 50.0 + 1e-9 && (v - prev).abs() <= 20.0 + 1e-9,
                "{v} after {prev}"
            );
            prev = v;
        }
        assert_eq!(log.delivered_bits.len(), log.trajectory.points.len());
    }
}
