//! How a learned policy's actions become planner actions, in one place for training, evaluation
//! and flight: [`PolicyActions`] (what the policy card records: relative heading, fence
//! braking, the stall guard, the automatic and early return) and the fence braking rule; run by
//! [`crate::policy_driver::PolicyDriver`].

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
#[cfg(test)]
use std::f64::consts::FRAC_PI_4;
use std::f64::consts::PI;

use crate::homeward::way_home_finishes;
pub use crate::kinematics::FenceKeepOut;
use crate::kinematics::{UavState, heading_pitch_of, max_approach_speed_mps, velocity_of, wrap_pi};
use crate::mission::{
    ACTION_DIM, MissionParams, PlannerInput, action_from_physical, all_gus_finished, map_action,
};

/// How a learned policy's action is read and what is left to a fixed rule; recorded in the
/// policy card, applied by the training environment ([`crate::env::MissionEnv::with_policy_actions`]) and
/// by [`crate::policy_driver::PolicyDriver`] wherever the policy flies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyActions {
    /// `Some(Δ)`: a1 turns the heading by `a1·Δ` from the current one per step (a bounded turn
    /// rate, and no ±π seam in what the network must output); `None`: a1 is the absolute heading.
    pub max_turn_rad: Option<f64>,
    /// Once every payload is in, the return is flown by [`crate::manoeuvre::fly_towards`], not by
    /// the policy; training episodes end there, charged the shortest return time.
    pub auto_return: bool,
    /// Cap the commanded velocity per axis so the UAV can still brake within a_max before each
    /// wall of the flight box, and slide along a wall it is at (a stop at the wall would change
    /// the flown speed faster than a_max, which the evaluation counts as a violation).
    #[serde(default)]
    pub fence_braking: bool,
    /// With `fence_braking`: brake by the onboard supervisor's rule, keeping its margin from the
    /// walls and allowing for the autopilot's lag ([`FenceKeepOut`]), so the supervisor passes
    /// the policy's velocities unchanged; `None` (cards written before it): stop at the walls
    /// themselves in discrete steps ([`max_approach_speed_mps`]).
    #[serde(default)]
    pub fence_keep_out: Option<FenceKeepOut>,
    /// Move the commanded velocity (speed and direction together) from the current one by at
    /// most a_max·dt per step ([`limit_velocity_change`]), so the step can be flown by an
    /// autopilot whose acceleration is limited as a vector (the supervisor's rule), not only
    /// along the path as in the DCM kinematics, where the heading may jump.
    #[serde(default)]
    pub feasible_accel: bool,
    /// A deadlock breaker ([`crate::policy_driver::StallGuard`]): after this long slower than
    /// V_max/5 without data to the target GU, fly to the point above it at H_min (a vertical path
    /// from a street is never blocked) until it receives data again. A deterministic policy can
    /// otherwise wait for ever where its channel model promised a link the real one does not give.
    #[serde(default)]
    pub stall_rescue_s: Option<f64>,
    /// With the stall guard: it also flies after this long without data to the target GU and
    /// without coming nearer to it than ever before ([`crate::policy_driver::StallGuard`]), at
    /// any speed, so that fast wandering is broken as hovering in vain is; that rescue holds
    /// until the GU is finished. `None` (off) in cards written before it, and left out of cards
    /// when off, so that builds from before it still read them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stall_wander_s: Option<f64>,
    /// `Some(margin_db)`, with `auto_return`: hand the mission to the return leg as soon as the
    /// planning channel, its loss raised by `margin_db`, predicts that the flight home without
    /// hovering delivers the rest of every payload ([`way_home_finishes`]), not only once every
    /// payload is in. Asked again each step, so the policy gets the mission back if the data
    /// falls short (and, in flight, not again until more data is delivered:
    /// [`crate::policy_driver::PolicyDriver::returns_home`]). Training episodes end there, charged the shortest return time and credited
    /// the predicted rest. `None` (off) in cards written before it.
    #[serde(default)]
    pub early_return_margin_db: Option<f64>,
}

impl Default for PolicyActions {
    fn default() -> Self {
        PolicyActions {
            max_turn_rad: Some(std::f64::consts::FRAC_PI_4),
            auto_return: true,
            fence_braking: true,
            fence_keep_out: Some(FenceKeepOut::ONBOARD),
            feasible_accel: true,
            stall_rescue_s: Some(5.0),
            stall_wander_s: None,
            early_return_margin_db: None,
        }
    }
}

impl FenceKeepOut {
    /// [`FenceKeepOut::wall_speed_mps`] for a planner step of the mission `p` at its a_max, at
    /// most V_max.
    pub fn max_speed_mps(&self, d_m: f64, u_mps: f64, p: &MissionParams) -> f64 {
        self.wall_speed_mps(d_m, u_mps, p.dt_s, p.limits.a_max_mps2)
            .min(p.limits.v_max_mps)
    }
}

/// Which braking rule keeps the UAV inside the fence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FenceRule {
    /// Stop at the walls in discrete steps at a_max ([`max_approach_speed_mps`]).
    Discrete,
    /// Stop a margin inside them, the supervisor's way ([`FenceKeepOut`]).
    KeepOut(FenceKeepOut),
}

impl PolicyActions {
    /// The planner trait's own reading: absolute heading, the policy flies home.
    pub const PLANNER: PolicyActions = PolicyActions {
        max_turn_rad: None,
        auto_return: false,
        fence_braking: false,
        fence_keep_out: None,
        feasible_accel: false,
        stall_rescue_s: None,
        stall_wander_s: None,
        early_return_margin_db: None,
    };

    /// Whether the return leg flies this step instead of the policy: with `auto_return`, once
    /// every payload is in, or with `early_return_margin_db` once the way home delivers the rest
    /// (asked of `input.way_home`'s channel; never without one).
    pub fn returns_home(&self, input: &PlannerInput<'_>) -> bool {
        if !self.auto_return {
            return false;
        }
        if all_gus_finished(input.delivered_bits, input.params.payload_bits) {
            return true;
        }
        let (Some(margin_db), Some((channel, return_radius_m))) =
            (self.early_return_margin_db, input.way_home)
        else {
            return false;
        };
        way_home_finishes(
            input.params,
            input.state,
            input.gus_enu_m,
            input.delivered_bits,
            channel,
            margin_db,
            return_radius_m,
        )
    }

    /// The fence braking in use, if any.
    pub fn fence_rule(&self) -> Option<FenceRule> {
        self.fence_braking.then(|| {
            self.fence_keep_out
                .map_or(FenceRule::Discrete, FenceRule::KeepOut)
        })
    }

    /// The policy action `a` as a planner action (absolute heading) from `state`.
    pub fn to_planner_action(
        &self,
        a: &[f64; ACTION_DIM],
        state: &UavState,
        p: &MissionParams,
    ) -> [f64; ACTION_DIM] {
        self.to_planner_action_from(a, state, None, p)
    }

    /// [`PolicyActions::to_planner_action`], with the feasible velocity change measured from
    /// `commanded` (the supervisor's last setpoint) where given, else from the state's velocity.
    pub fn to_planner_action_from(
        &self,
        a: &[f64; ACTION_DIM],
        state: &UavState,
        commanded: Option<Vector3<f64>>,
        p: &MissionParams,
    ) -> [f64; ACTION_DIM] {
        let mut out = *a;
        if let Some(turn) = self.max_turn_rad {
            let a1 = if a[1].is_finite() {
                a[1].clamp(-1.0, 1.0)
            } else {
                0.0
            };
            out[1] = wrap_pi(state.yaw_rad + a1 * turn) / PI;
        }
        if self.feasible_accel {
            out = limit_velocity_change(&out, state, commanded, p, self.fence_rule());
        } else if let Some(rule) = self.fence_rule() {
            out = brake_for_fence(&out, state, p, rule);
        }
        out
    }
}

impl PolicyActions {
    /// The raw policy action that [`PolicyActions::to_planner_action`] reads as the planner
    /// action `a` from `state` (fence braking aside), and whether it is exact: a heading change
    /// beyond one step's turn is cut to the turn. The inverse demonstrations are built with.
    pub fn raw_for_planner_action(
        &self,
        a: &[f64; ACTION_DIM],
        state: &UavState,
    ) -> ([f64; ACTION_DIM], bool) {
        let mut raw = *a;
        let Some(turn) = self.max_turn_rad else {
            return (raw, true);
        };
        let want = wrap_pi(a[1] * PI - state.yaw_rad) / turn;
        raw[1] = want.clamp(-1.0, 1.0);
        (raw, want.abs() <= 1.0)
    }
}

/// The velocities (per axis, ENU m/s) from which the UAV at `state` can still stop before each
/// wall of the flight box by `rule`: `(lowest, highest)` per axis.
pub fn fence_velocity_box(
    state: &UavState,
    p: &MissionParams,
    rule: FenceRule,
) -> (Vector3<f64>, Vector3<f64>) {
    let (v_max, a_max) = (p.limits.v_max_mps, p.limits.a_max_mps2);
    let q = state.pos_enu_m;
    let u = state.vel_enu_mps();
    let f = &p.fence;
    // `room` to the wall, `towards` the current velocity towards it.
    let cap = |room: f64, towards: f64| match rule {
        FenceRule::Discrete => max_approach_speed_mps(room, a_max, p.dt_s, v_max),
        FenceRule::KeepOut(k) => k.max_speed_mps(room, towards, p),
    };
    (
        Vector3::from_fn(|k, _| -cap(q[k] - f.min_enu_m[k], -u[k])),
        Vector3::from_fn(|k, _| cap(f.max_enu_m[k] - q[k], u[k])),
    )
}

/// `a` with its velocity `V·(cos ψ cos θ, sin ψ cos θ, −sin θ)` capped per axis at the speed
/// from which the UAV can still stop before that axis's wall by `rule` ([`fence_velocity_box`]).
/// The speed cannot drop by more than `a_max·dt` in one step, so when the capped velocity is
/// slower than that, the missing speed goes to the axes still free (the UAV turns along the
/// wall rather than into it).
fn brake_for_fence(
    a: &[f64; ACTION_DIM],
    state: &UavState,
    p: &MissionParams,
    rule: FenceRule,
) -> [f64; ACTION_DIM] {
    let (v_max, a_max) = (p.limits.v_max_mps, p.limits.a_max_mps2);
    let act = map_action(a, v_max, p.p_max_dbm, 0.0);
    // The speed the kinematics will reach this step, not the one asked for.
    let dv = a_max * p.dt_s;
    let slowest = (state.speed_mps - dv).max(0.0);
    let speed = act
        .speed_mps
        .clamp(slowest, (state.speed_mps + dv).min(v_max));
    let v = velocity_of(speed, act.heading_rad, act.pitch_rad);
    let (lo_box, hi_box) = fence_velocity_box(state, p, rule);
    let cap = |k: usize, toward_max: bool| if toward_max { hi_box[k] } else { -lo_box[k] };
    let clamp = |x: f64, k: usize| x.clamp(-cap(k, false), cap(k, true));
    let mut w = Vector3::from_fn(|k, _| clamp(v[k], k));
    if w == v {
        return *a;
    }
    // Too slow for what the UAV can brake to this step: lengthen w one axis at a time, where
    // its box [−cap(min wall), cap(max wall)] still has room, preferring the way the UAV already
    // moves along that axis, so it turns along the wall rather than into it.
    let current = state.vel_enu_mps();
    for _ in 0..3 {
        let short = slowest * slowest - w.norm_squared();
        if short <= 1e-9 {
            break;
        }
        let (lo, hi) = (
            Vector3::from_fn(|k, _| -cap(k, false)),
            Vector3::from_fn(|k, _| cap(k, true)),
        );
        // Per axis: the sign to grow in and the room left that way. An axis at (about) zero
        // may grow either way: the way the UAV moves along it if that has room, else the
        // roomier one.
        let grow = |k: usize| {
            let up = (1.0, (hi[k] - w[k]).max(0.0));
            let down = (-1.0, (w[k] - lo[k]).max(0.0));
            if w[k].abs() > 1e-9 {
                return if w[k] > 0.0 { up } else { down };
            }
            let along = if current[k] >= 0.0 { up } else { down };
            if along.1 > 1e-9 {
                along
            } else if up.1 >= down.1 {
                up
            } else {
                down
            }
        };
        let Some(k) = (0..3)
            .filter(|&k| grow(k).1 > 1e-9)
            .max_by(|&a, &b| grow(a).1.total_cmp(&grow(b).1))
        else {
            break;
        };
        let (sign, room) = grow(k);
        let delta = ((w[k] * w[k] + short).sqrt() - w[k].abs()).min(room);
        w[k] += sign * delta;
    }
    // Still too slow: every axis is against its wall in the direction it moves (heading into a
    // corner). The direction may change at once (the DCM model), so turn away from the wall
    // along the axis with the most room behind it.
    for _ in 0..3 {
        let short = slowest * slowest - w.norm_squared();
        if short <= 1e-9 {
            break;
        }
        let away = |k: usize| {
            if w[k] <= 0.0 {
                cap(k, true)
            } else {
                cap(k, false)
            }
        };
        let Some(k) = (0..3).max_by(|&a, &b| away(a).total_cmp(&away(b))) else {
            break;
        };
        let mag = (w[k] * w[k] + short).sqrt().min(away(k));
        if mag <= 1e-9 {
            break;
        }
        w[k] = if w[k] <= 0.0 { mag } else { -mag };
    }
    action_of_velocity(&w, act.heading_rad, a[3], v_max)
}

/// The planner action flying velocity `v` (ENU m/s) with power action `a3`; `heading_rad` where
/// `v` has no horizontal part.
fn action_of_velocity(
    v: &Vector3<f64>,
    heading_rad: f64,
    a3: f64,
    v_max: f64,
) -> [f64; ACTION_DIM] {
    let speed = v.norm().min(v_max);
    let (v_heading, v_pitch) = heading_pitch_of(v);
    let heading = if v.xy().norm() > 1e-9 {
        v_heading
    } else {
        heading_rad
    };
    let pitch = if speed > 1e-9 { v_pitch } else { 0.0 };
    action_from_physical(speed, heading, pitch, a3, v_max)
}

/// `a` (a planner action) with its velocity `V·(cos ψ cos θ, sin ψ cos θ, −sin θ)` moved from
/// the current one (`commanded`, the supervisor's last setpoint, where given; else the state's)
/// towards it by at most a_max·dt (inside that reach, `a` unchanged): speed and
/// direction change together within the acceleration limit. With a `fence` rule, the velocity
/// also stays where the UAV can still stop before every wall ([`fence_velocity_box`]): from the
/// fence-safe velocity nearest the current one as far towards the (fence-capped) wanted one as
/// the reach allows; if even that nearest safe velocity is beyond the reach (heading fast into a
/// wall or corner), the fence wins: [`brake_for_fence`].
pub fn limit_velocity_change(
    a: &[f64; ACTION_DIM],
    state: &UavState,
    commanded: Option<Vector3<f64>>,
    p: &MissionParams,
    fence: Option<FenceRule>,
) -> [f64; ACTION_DIM] {
    let v_max = p.limits.v_max_mps;
    let act = map_action(a, v_max, p.p_max_dbm, 0.0);
    let asked = velocity_of(act.speed_mps, act.heading_rad, act.pitch_rad);
    let mut want = asked;
    let now = commanded
        .filter(|v| v.iter().all(|x| x.is_finite()))
        .unwrap_or_else(|| state.vel_enu_mps());
    let mut from = now;
    if let Some(rule) = fence {
        let (lo, hi) = fence_velocity_box(state, p, rule);
        let inside = |v: Vector3<f64>| Vector3::from_fn(|k, _| v[k].clamp(lo[k], hi[k]));
        want = inside(want);
        from = inside(now);
    }
    let reach = p.limits.a_max_mps2 * p.dt_s;
    let v = if (want - now).norm() <= reach {
        if want == asked {
            return *a;
        }
        want
    } else if (from - now).norm() >= reach {
        // Beyond the reach even to stay safe: the fence wins, and the speed may not drop by
        // more than a_max·dt in one step (the kinematics), so brake the way the fence braking
        // does (turning along the walls).
        return fence.map_or(*a, |rule| brake_for_fence(a, state, p, rule));
    } else {
        // The largest λ ∈ [0, 1] with |from + λ·d − now| = reach, d = want − from (`from` is
        // within reach, `want` beyond it; both are fence-safe, so is the segment between).
        let (d, e) = (want - from, from - now);
        let (dd, ed) = (d.norm_squared(), e.dot(&d));
        let lambda = ((-ed
            + (ed * ed - dd * (e.norm_squared() - reach * reach))
                .max(0.0)
                .sqrt())
            / dd.max(1e-300))
        .clamp(0.0, 1.0);
        from + d * lambda
    };
    action_of_velocity(&v, act.heading_rad, a[3], v_max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    fn params() -> &'static MissionParams {
        static P: std::sync::OnceLock<MissionParams> = std::sync::OnceLock::new();
        P.get_or_init(|| {
            MissionParams::from_world(&crate::scenario::Scenario::paper().build().expect("paper"))
        })
    }

    /// New policies brake the supervisor's way; a card written before the keep-out reads as
    /// the discrete rule it was trained with.
    #[test]
    fn cards_without_a_keep_out_keep_the_discrete_fence_rule() {
        let d = PolicyActions::default();
        assert_eq!(
            d.fence_rule(),
            Some(FenceRule::KeepOut(FenceKeepOut::ONBOARD))
        );
        let old: PolicyActions = serde_json::from_str(
            r#"{"max_turn_rad": 0.785, "auto_return": true, "fence_braking": true,
                "feasible_accel": false, "stall_rescue_s": 5.0}"#,
        )
        .expect("old card");
        assert_eq!(old.fence_rule(), Some(FenceRule::Discrete));
        assert_eq!(PolicyActions::PLANNER.fence_rule(), None);
    }

    /// The keep-out is the supervisor's inequality `v·T + v²/(2a) = d − margin − u·lag` at its
    /// cap, `T = dt + lag`.
    #[test]
    fn the_keep_out_cap_solves_the_supervisors_inequality() {
        let p = params();
        let k = FenceKeepOut::ONBOARD;
        let (a, t) = (p.limits.a_max_mps2, p.dt_s + k.lag_s);
        for (d, u) in [(40.0, 10.0), (100.0, -5.0), (25.0, 30.0)] {
            let v = k.max_speed_mps(d, u, p);
            let room = d - k.margin_m - f64::max(u, 0.0) * k.lag_s;
            assert!(
                (v * t + v * v / (2.0 * a) - room).abs() < 1e-9,
                "d {d} u {u}: {v}"
            );
        }
        assert_eq!(k.max_speed_mps(1.5, 0.0, p), 0.0, "inside the margin");
        assert_eq!(k.max_speed_mps(1e6, 0.0, p), p.limits.v_max_mps);
    }

    proptest! {
        /// Within one step's turn, the raw action demonstrations use reads back as the planner
        /// action; beyond it, the turn is cut at the limit, towards the wanted heading.
        #[test]
        fn raw_for_planner_action_inverts_the_reading(
            a0 in -1.0f64..1.0, a1 in -1.0f64..1.0, a2 in -1.0f64..1.0, a3 in -1.0f64..1.0,
            yaw in -PI..PI,
        ) {
            let pa = PolicyActions { fence_braking: false, feasible_accel: false, ..PolicyActions::default() };
            let state = UavState { yaw_rad: yaw, ..UavState::at_rest(Vector3::new(500.0, 500.0, 300.0)) };
            let a = [a0, a1, a2, a3];
            let (raw, exact) = pa.raw_for_planner_action(&a, &state);
            prop_assert!(raw.iter().all(|x| (-1.0..=1.0).contains(x)));
            let back = pa.to_planner_action(&raw, &state, params());
            let turn = wrap_pi(a1 * PI - yaw);
            if exact {
                prop_assert!(wrap_pi((back[1] - a1) * PI).abs() < 1e-9);
            } else {
                let got = wrap_pi(back[1] * PI - yaw);
                prop_assert!((got.abs() - FRAC_PI_4).abs() < 1e-9 && got.signum() == turn.signum());
            }
            prop_assert_eq!((back[0], back[2], back[3]), (a0, a2, a3));
        }

        /// With `feasible_accel`, the commanded velocity never moves from the current one by
        /// more than a_max·dt, whatever the policy asks (NaN and out-of-range values included),
        /// and an action already within reach is left as it is.
        #[test]
        fn feasible_actions_never_exceed_a_max(
            a0 in -1.5f64..1.5, a1 in -1.5f64..1.5, a2 in -1.5f64..1.5, a3 in -1.0f64..1.0,
            nan in 0usize..6,
            speed in 0.0f64..50.0, yaw in -PI..PI, pitch in -FRAC_PI_2..FRAC_PI_2,
        ) {
            let p = params();
            let pa = PolicyActions {
                feasible_accel: true,
                fence_braking: false,
                ..PolicyActions::default()
            };
            let state = UavState {
                speed_mps: speed,
                yaw_rad: yaw,
                pitch_rad: pitch,
                ..UavState::at_rest(Vector3::new(500.0, 500.0, 300.0))
            };
            let mut raw = [a0, a1, a2, a3];
            if nan < 4 {
                raw[nan] = f64::NAN;
            }
            let velocity = |a: &[f64; ACTION_DIM]| {
                let m = map_action(a, p.limits.v_max_mps, p.p_max_dbm, 0.0);
                velocity_of(m.speed_mps, m.heading_rad, m.pitch_rad)
            };
            let reach = p.limits.a_max_mps2 * p.dt_s;
            let out = pa.to_planner_action(&raw, &state, p);
            let dv = (velocity(&out) - state.vel_enu_mps()).norm();
            prop_assert!(dv <= reach * (1.0 + 1e-9) + 1e-9, "Δv {dv} > {reach}");
            let unlimited = PolicyActions { feasible_accel: false, ..pa };
            let free = unlimited.to_planner_action(&raw, &state, p);
            if (velocity(&free) - state.vel_enu_mps()).norm() <= reach {
                prop_assert!(out.iter().zip(free).all(|(x, y)| *x == y || (x.is_nan() && y.is_nan())));
            }
        }

        /// In flight the reach is measured from the setpoint the supervisor last passed, which a
        /// lagging vehicle has not quite reached: the change from it stays within a_max·dt.
        #[test]
        fn feasible_actions_are_limited_from_the_commanded_velocity(
            raw in prop::array::uniform4(-1.0f64..1.0),
            speed in 0.0f64..50.0, yaw in -PI..PI, pitch in -FRAC_PI_2..FRAC_PI_2,
            lag in prop::array::uniform3(-3.0f64..3.0),
        ) {
            let p = params();
            let pa = PolicyActions { fence_braking: false, ..PolicyActions::default() };
            let state = UavState {
                speed_mps: speed,
                yaw_rad: yaw,
                pitch_rad: pitch,
                ..UavState::at_rest(Vector3::new(500.0, 500.0, 300.0))
            };
            let commanded = state.vel_enu_mps() + Vector3::from(lag);
            let out = pa.to_planner_action_from(&raw, &state, Some(commanded), p);
            let m = map_action(&out, p.limits.v_max_mps, p.p_max_dbm, 0.0);
            let dv = (velocity_of(m.speed_mps, m.heading_rad, m.pitch_rad) - commanded).norm();
            let reach = p.limits.a_max_mps2 * p.dt_s;
            prop_assert!(dv <= reach * (1.0 + 1e-9) + 1e-9, "Δv {dv} > {reach}");
        }
    }
}
