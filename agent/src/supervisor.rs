//! The safety supervisor: every setpoint passes through it between the planner and the link, and
//! none of its checks can be switched off.
//!
//! - A planner output with NaN/Inf, or an action outside [−1, 1], is replaced by a hold (zero
//!   velocity); `max_bad_outputs` such outputs in a row abort the mission (RTL).
//! - Speed is clamped to V_max, the change from the last setpoint to `a_max·dt`.
//! - The geofence: on each axis the velocity towards a wall is limited so that flying it for the
//!   look-ahead `T = horizon_s + lag_s` (the planner step plus the autopilot's response lag) and
//!   then braking at `a` stops inside the box less `margin_m` (`a`: the acceleration the vehicle
//!   has been seen to achieve, [`crate::response::AchievedAccel`], at most a_max), after the distance the vehicle
//!   still covers while its measured velocity `u` towards the wall settles (`u·lag_s`):
//!   `v·T + v²/(2a) ≤ d − u·lag`, i.e. `v ≤ a·(√(T² + 2d'/a) − T)`
//!   ([`planner::policy_actions::FenceKeepOut::wall_speed_mps`], which the policies' fence
//!   braking uses too; [`planner::kinematics::max_speed_towards_wall`] solves it). The
//!   box's floor is H_min, so the mission never descends below it; outside the box only motion
//!   back inwards is allowed.
//! - Transmit power is clamped to the radio's range.

use nalgebra::Vector3;
use serde::Serialize;

use planner::kinematics::{FlightBox, KinematicLimits, wrap_pi};
use planner::policy_actions::FenceKeepOut;

use crate::response::AchievedAccel;

/// What the controller wants flown until the next planner step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Setpoint {
    pub vel_enu_mps: Vector3<f64>,
    /// ENU heading (rad, from east, counter-clockwise) the nose should point.
    pub heading_enu_rad: f64,
    pub tx_power_dbm: f64,
}

impl Setpoint {
    pub fn hold(heading_enu_rad: f64, tx_power_dbm: f64) -> Self {
        Setpoint {
            vel_enu_mps: Vector3::zeros(),
            heading_enu_rad,
            tx_power_dbm,
        }
    }

    fn is_finite(&self) -> bool {
        self.vel_enu_mps.iter().all(|v| v.is_finite())
            && self.heading_enu_rad.is_finite()
            && self.tx_power_dbm.is_finite()
    }
}

/// The supervisor's limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SupervisorConfig {
    pub limits: KinematicLimits,
    pub fence: FlightBox,
    /// Keep this far inside the fence, m.
    pub margin_m: f64,
    /// Look-ahead: the planner step, s.
    pub horizon_s: f64,
    /// The autopilot's velocity response lag, s.
    pub lag_s: f64,
    /// Transmit power range, dBm.
    pub tx_power_min_dbm: f64,
    pub tx_power_max_dbm: f64,
    /// Consecutive bad planner outputs that abort the mission.
    pub max_bad_outputs: u32,
    /// The airframe's own acceleration limit (its autopilot's parameters), if known and lower
    /// than a_max: the fence never brakes by more, m/s².
    pub airframe_a_max_mps2: Option<f64>,
}

/// A fence clamp that moves a velocity component by less than this is not counted, m/s.
pub const CLAMP_TOLERANCE_MPS: f64 = 1e-9;

/// The fence margin and response lag `cfg` rules by, for the planners' fence braking
/// ([`planner::policy_actions::FenceKeepOut`]).
pub fn keep_out_of(cfg: &SupervisorConfig) -> FenceKeepOut {
    FenceKeepOut {
        margin_m: cfg.margin_m,
        lag_s: cfg.lag_s,
    }
}

/// Which limits changed a setpoint.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Clamps {
    pub speed: bool,
    pub accel: bool,
    pub fence: bool,
    pub power: bool,
}

/// The supervisor's ruling on one planner output.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Fly this (possibly clamped) setpoint.
    Fly(Setpoint, Clamps),
    /// The output was unusable: hold still this step.
    Hold { setpoint: Setpoint, reason: String },
    /// Too many unusable outputs in a row: abort (RTL).
    Abort { reason: String },
}

/// Counters for the log and the mission report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SupervisorStats {
    pub checked: u64,
    pub clamped_speed: u64,
    pub clamped_accel: u64,
    pub clamped_fence: u64,
    pub clamped_power: u64,
    pub holds: u64,
}

impl std::fmt::Display for SupervisorStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} setpoints checked; clamped for speed {}, acceleration {}, fence {}, power {}; {} held",
            self.checked,
            self.clamped_speed,
            self.clamped_accel,
            self.clamped_fence,
            self.clamped_power,
            self.holds
        )
    }
}

#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: SupervisorConfig,
    last_vel_enu_mps: Vector3<f64>,
    bad_in_a_row: u32,
    stats: SupervisorStats,
    /// What the vehicle has been seen to achieve: the fence brakes by it.
    response: AchievedAccel,
    /// The measured velocity at the last ruling.
    last_measured_enu_mps: Option<Vector3<f64>>,
}

impl Supervisor {
    pub fn new(cfg: SupervisorConfig) -> Self {
        Supervisor {
            cfg,
            last_vel_enu_mps: Vector3::zeros(),
            bad_in_a_row: 0,
            stats: SupervisorStats::default(),
            response: AchievedAccel::new(
                cfg.airframe_a_max_mps2
                    .filter(|a| a.is_finite() && *a > 0.0)
                    .map_or(cfg.limits.a_max_mps2, |a| a.min(cfg.limits.a_max_mps2)),
            ),
            last_measured_enu_mps: None,
        }
    }

    pub fn config(&self) -> &SupervisorConfig {
        &self.cfg
    }

    pub fn stats(&self) -> SupervisorStats {
        self.stats
    }

    /// The decelerations the geofence brakes by, horizontal and vertical: the vehicle's achieved
    /// acceleration ([`AchievedAccel`]), at most a_max, m/s².
    pub fn braking_mps2(&self) -> (f64, f64) {
        (
            self.response.estimate_mps2(false),
            self.response.estimate_mps2(true),
        )
    }

    /// Forgets the last setpoint (after a hold by someone else, e.g. the autopilot's takeoff):
    /// the acceleration limit then starts from the vehicle's measured velocity.
    pub fn reset_to(&mut self, vel_enu_mps: Vector3<f64>) {
        self.last_vel_enu_mps = if vel_enu_mps.iter().all(|v| v.is_finite()) {
            vel_enu_mps
        } else {
            Vector3::zeros()
        };
        self.last_measured_enu_mps = None;
    }

    /// Rules on the planner's `action` (its raw output in [−1, 1]) and the `proposed` setpoint
    /// made from it, for a UAV at `pos_enu_m` flying `vel_enu_mps` (measured); `dt_s` is the time
    /// since the last ruling.
    pub fn check(
        &mut self,
        action: &[f64],
        proposed: &Setpoint,
        pos_enu_m: &Vector3<f64>,
        vel_enu_mps: &Vector3<f64>,
        dt_s: f64,
    ) -> Verdict {
        self.stats.checked += 1;
        let bad = if !action.iter().all(|a| a.is_finite()) || !proposed.is_finite() {
            Some(format!(
                "non-finite planner output {action:?} → {proposed:?}"
            ))
        } else if let Some(a) = action.iter().find(|a| a.abs() > 1.0 + 1e-6) {
            Some(format!("planner action {a} outside [−1, 1] in {action:?}"))
        } else if !pos_enu_m.iter().all(|p| p.is_finite()) {
            Some(format!("no valid position ({pos_enu_m:?})"))
        } else {
            None
        };
        if let Some(reason) = bad {
            self.bad_in_a_row += 1;
            self.stats.holds += 1;
            if self.bad_in_a_row >= self.cfg.max_bad_outputs {
                return Verdict::Abort {
                    reason: format!(
                        "{} bad planner outputs in a row; last: {reason}",
                        self.bad_in_a_row
                    ),
                };
            }
            let heading = if proposed.heading_enu_rad.is_finite() {
                proposed.heading_enu_rad
            } else {
                0.0
            };
            let setpoint = Setpoint::hold(heading, self.cfg.tx_power_max_dbm);
            self.last_vel_enu_mps = Vector3::zeros();
            return Verdict::Hold { setpoint, reason };
        }
        self.bad_in_a_row = 0;
        let vel = if vel_enu_mps.iter().all(|v| v.is_finite()) {
            *vel_enu_mps
        } else {
            Vector3::zeros()
        };
        if let Some(from) = self.last_measured_enu_mps {
            self.response
                .observe(dt_s, &from, &vel, &self.last_vel_enu_mps);
        }
        self.last_measured_enu_mps = Some(vel);
        let (sp, clamps) = self.clamp(proposed, pos_enu_m, &vel, dt_s);
        self.last_vel_enu_mps = sp.vel_enu_mps;
        Verdict::Fly(sp, clamps)
    }

    fn clamp(
        &mut self,
        p: &Setpoint,
        pos: &Vector3<f64>,
        vel: &Vector3<f64>,
        dt_s: f64,
    ) -> (Setpoint, Clamps) {
        let c = &self.cfg;
        let mut clamps = Clamps::default();
        let mut v = p.vel_enu_mps;
        let v_max = c.limits.v_max_mps;
        // A velocity built at exactly V_max (speed × a unit direction) can have a norm a few ulps
        // above it: that is not a clamp.
        if v.norm() > v_max * (1.0 + 1e-12) {
            v *= v_max / v.norm();
            clamps.speed = true;
        }
        // The fence-feasible box of velocities at this position.
        let (mut lo, mut hi) = ([0.0; 3], [0.0; 3]);
        let keep = keep_out_of(c);
        for k in 0..3 {
            let brake = self.response.estimate_mps2(k == 2);
            let f = &c.fence;
            hi[k] = keep.wall_speed_mps(f.max_enu_m[k] - pos[k], vel[k], c.horizon_s, brake);
            lo[k] = -keep.wall_speed_mps(pos[k] - f.min_enu_m[k], -vel[k], c.horizon_s, brake);
        }
        // A velocity built at a wall's cap (by a planner braking the same way) can lie a few
        // ulps beyond it once turned into an action and back: moving it by less than
        // `CLAMP_TOLERANCE_MPS` is not a clamp.
        let into_box = |v: &mut Vector3<f64>| {
            let mut changed = false;
            for k in 0..3 {
                let x = v[k].clamp(lo[k], hi[k]);
                changed |= (x - v[k]).abs() > CLAMP_TOLERANCE_MPS;
                v[k] = x;
            }
            changed
        };
        clamps.fence = into_box(&mut v);
        // Move from the last setpoint towards the feasible target by at most a_max·dt: the
        // result lies between two points of the (convex) box and the V_max ball, so it stays in
        // both whenever the last setpoint does.
        let dv_max = c.limits.a_max_mps2 * dt_s.max(0.0);
        let dv = v - self.last_vel_enu_mps;
        if dv.norm() > dv_max + 1e-9 {
            v = self.last_vel_enu_mps + dv * (dv_max / dv.norm());
            clamps.accel = true;
            if v.norm() > v_max {
                v *= v_max / v.norm();
            }
            // The last setpoint may lie outside the box the UAV has moved into: the fence wins.
            clamps.fence |= into_box(&mut v);
        }
        let tx = p.tx_power_dbm.clamp(c.tx_power_min_dbm, c.tx_power_max_dbm);
        clamps.power = tx != p.tx_power_dbm;
        let s = &mut self.stats;
        s.clamped_speed += u64::from(clamps.speed);
        s.clamped_accel += u64::from(clamps.accel);
        s.clamped_fence += u64::from(clamps.fence);
        s.clamped_power += u64::from(clamps.power);
        (
            Setpoint {
                vel_enu_mps: v,
                heading_enu_rad: wrap_pi(p.heading_enu_rad),
                tx_power_dbm: tx,
            },
            clamps,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cfg() -> SupervisorConfig {
        SupervisorConfig {
            limits: KinematicLimits {
                v_max_mps: 50.0,
                a_max_mps2: 20.0,
            },
            fence: FlightBox {
                min_enu_m: [0.0, 0.0, 250.0],
                max_enu_m: [1000.0, 1000.0, 750.0],
            },
            margin_m: 2.0,
            horizon_s: 1.0,
            lag_s: 0.5,
            tx_power_min_dbm: 3.0,
            tx_power_max_dbm: 33.0,
            airframe_a_max_mps2: None,
            max_bad_outputs: 3,
        }
    }

    fn sp(v: [f64; 3]) -> Setpoint {
        Setpoint {
            vel_enu_mps: Vector3::from(v),
            heading_enu_rad: 0.0,
            tx_power_dbm: 33.0,
        }
    }

    #[test]
    fn nan_holds_and_repeats_abort() {
        let mut s = Supervisor::new(cfg());
        let pos = Vector3::new(500.0, 500.0, 400.0);
        let nan = [f64::NAN, 0.0, 0.0, 0.0];
        assert!(matches!(
            s.check(&nan, &sp([1.0, 0.0, 0.0]), &pos, &Vector3::zeros(), 1.0),
            Verdict::Hold { .. }
        ));
        // A good output in between resets the count.
        assert!(matches!(
            s.check(
                &[0.0; 4],
                &sp([1.0, 0.0, 0.0]),
                &pos,
                &Vector3::zeros(),
                1.0
            ),
            Verdict::Fly(..)
        ));
        let wild = [0.0, 3.0, 0.0, 0.0];
        for _ in 0..2 {
            match s.check(&wild, &sp([1.0, 0.0, 0.0]), &pos, &Vector3::zeros(), 1.0) {
                Verdict::Hold { setpoint, .. } => {
                    assert_eq!(setpoint.vel_enu_mps, Vector3::zeros())
                }
                v => panic!("{v:?}"),
            }
        }
        assert!(matches!(
            s.check(&wild, &sp([1.0, 0.0, 0.0]), &pos, &Vector3::zeros(), 1.0),
            Verdict::Abort { .. }
        ));
        assert_eq!(s.stats().holds, 4);
    }

    #[test]
    fn a_velocity_at_exactly_v_max_in_any_direction_is_not_a_speed_clamp() {
        let mut s = Supervisor::new(cfg());
        let pos = Vector3::new(500.0, 500.0, 500.0);
        let mut clamped = 0;
        for k in 0..200 {
            let (yaw, pitch) = (k as f64 * 0.37, (k as f64 * 0.11).sin() * 0.6);
            let v = 50.0
                * Vector3::new(
                    pitch.cos() * yaw.cos(),
                    pitch.cos() * yaw.sin(),
                    pitch.sin(),
                );
            s.reset_to(v);
            let Verdict::Fly(_, c) = s.check(&[0.0; 4], &sp(v.into()), &pos, &v, 1.0) else {
                panic!("held");
            };
            clamped += usize::from(c.speed);
        }
        assert_eq!(clamped, 0);
        // Above V_max by more than rounding is one.
        s.reset_to(Vector3::new(50.5, 0.0, 0.0));
        let Verdict::Fly(p, c) = s.check(
            &[0.0; 4],
            &sp([50.5, 0.0, 0.0]),
            &pos,
            &Vector3::zeros(),
            1.0,
        ) else {
            panic!("held");
        };
        assert!(c.speed && (p.vel_enu_mps.norm() - 50.0).abs() < 1e-9);
    }

    #[test]
    fn never_descends_below_h_min() {
        let mut s = Supervisor::new(cfg());
        s.reset_to(Vector3::new(0.0, 0.0, -10.0));
        let at_floor = Vector3::new(500.0, 500.0, 252.0);
        match s.check(
            &[0.0; 4],
            &sp([0.0, 0.0, -10.0]),
            &at_floor,
            &Vector3::zeros(),
            1.0,
        ) {
            Verdict::Fly(p, c) => {
                assert_eq!(p.vel_enu_mps.z, 0.0);
                assert!(c.fence);
            }
            v => panic!("{v:?}"),
        }
    }

    proptest! {
        /// Whatever the planner asks, flying the ruling for the look-ahead and then braking at
        /// a_max stays inside the fence, and speed and acceleration stay within their limits.
        #[test]
        fn setpoints_stay_within_limits_and_fence(
            x in 0.0f64..1000.0, y in 0.0f64..1000.0, z in 250.0f64..750.0,
            asks in prop::collection::vec((-200.0f64..200.0, -200.0f64..200.0, -200.0f64..200.0), 1..20),
        ) {
            let c = cfg();
            let mut s = Supervisor::new(c);
            let pos = Vector3::new(x, y, z);
            let mut last = Vector3::zeros();
            for (vx, vy, vz) in asks {
                let Verdict::Fly(p, _) = s.check(&[0.0; 4], &sp([vx, vy, vz]), &pos, &Vector3::zeros(), 1.0) else {
                    panic!("finite output held");
                };
                let v = p.vel_enu_mps;
                prop_assert!(v.norm() <= 50.0 + 1e-9);
                prop_assert!((v - last).norm() <= 20.0 + 1e-6);
                for k in 0..3 {
                    let stop = pos[k] + v[k] * (c.horizon_s + c.lag_s) + v[k] * v[k].abs() / (2.0 * 20.0);
                    prop_assert!(stop >= c.fence.min_enu_m[k] - 1e-6 && stop <= c.fence.max_enu_m[k] + 1e-6,
                        "axis {k}: stops at {stop}");
                }
                last = v;
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        /// A policy's velocity, braked by the default keep-out (the margin and lag the flight's
        /// supervisor defaults to) and moved within a_max·dt (`feasible_accel`), passes the
        /// supervisor unclamped, wherever the UAV is in the box and however it moves, unless
        /// even the nearest fence-safe velocity is beyond that reach (flying fast at a wall it is
        /// already too near, which the keep-out itself never lets happen).
        #[test]
        fn the_keep_out_policy_velocity_is_never_clamped(
            frac in prop::array::uniform3(0.0f64..1.0),
            speed_frac in 0.0f64..1.0, yaw in -3.2f64..3.2, pitch in -1.5f64..1.5,
            raw in prop::array::uniform4(-1.0f64..1.0),
        ) {
            use planner::kinematics::UavState;
            use planner::mission::{MissionParams, map_action};
            use planner::policy_actions::{PolicyActions, fence_velocity_box};
            let world = planner::scenario::Scenario::paper().build().expect("world");
            let p = MissionParams::from_world(&world);
            let pa = PolicyActions { feasible_accel: true, ..PolicyActions::default() };
            let f = p.fence;
            let pos = Vector3::from_fn(|k, _| f.min_enu_m[k] + frac[k] * (f.max_enu_m[k] - f.min_enu_m[k]));
            let state = UavState {
                pos_enu_m: pos,
                speed_mps: speed_frac * p.limits.v_max_mps,
                roll_rad: 0.0,
                pitch_rad: pitch,
                yaw_rad: yaw,
            };
            let now = state.vel_enu_mps();
            let (lo, hi) = fence_velocity_box(&state, &p, pa.fence_rule().expect("fence"));
            let safe = Vector3::from_fn(|k, _| now[k].clamp(lo[k], hi[k]));
            prop_assume!((safe - now).norm() < p.limits.a_max_mps2 * p.dt_s);
            let a = pa.to_planner_action(&raw, &state, &p);
            let act = map_action(&a, p.limits.v_max_mps, p.p_max_dbm, world.scenario.env.power_range_db);
            let proposed = Setpoint {
                vel_enu_mps: planner::kinematics::velocity_of(act.speed_mps, act.heading_rad, act.pitch_rad),
                heading_enu_rad: act.heading_rad,
                tx_power_dbm: act.tx_power_dbm,
            };
            let mut sup = Supervisor::new(crate::fly::FlyConfig::default().supervisor(&p, &world.scenario.env));
            sup.reset_to(now);
            let Verdict::Fly(_, clamps) = sup.check(&raw, &proposed, &pos, &now, p.dt_s) else {
                panic!("not flown");
            };
            prop_assert_eq!(clamps, Clamps::default());
        }
    }
}
