//! UAV point-mass kinematics with a DCM, paper eqs. (8)–(13g).
//!
//! `C_BN = Rz(ψ)·Ry(θ)·Rx(φ)` maps body axes to ENU; the velocity is `v = C_BN·v_B` with
//! `v_B = (V, 0, 0)` (the UAV flies along its body x axis), so
//! `v = V·(cos ψ cos θ, sin ψ cos θ, −sin θ)`. With ENU and a forward-left-up body frame a positive
//! rotation about body y pitches the nose **down**: the climb angle is `−θ`. Heading ψ is measured
//! from east, counter-clockwise (towards north); roll φ does not change the direction of `v_B`.
//! Speed follows `V[t] = V[t−1] + a[t]·dt` with `|a| ≤ a_max` and `0 ≤ V ≤ V_max`; position
//! follows `q[t] = q[t−1] + v[t]·dt` and never leaves the flight box (the geofence).

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// `C_BN = Rz(yaw)·Ry(pitch)·Rx(roll)`, angles in radians.
pub fn dcm(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Matrix3<f64> {
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad);
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), pitch_rad);
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), roll_rad);
    (rz * ry * rx).into_inner()
}

/// Wraps an angle to `[−π, π)`.
pub fn wrap_pi(angle_rad: f64) -> f64 {
    (angle_rad + PI).rem_euclid(TAU) - PI
}

/// Shortest time to fly `distance_m` from rest to rest with speed ≤ `v_max_mps` and
/// |acceleration| ≤ `a_max_mps2`: a trapezoidal speed profile, triangular when too short to
/// reach V_max (`L < V²/a`).
pub fn min_travel_time_s(distance_m: f64, v_max_mps: f64, a_max_mps2: f64) -> f64 {
    let d = distance_m.max(0.0);
    if d >= v_max_mps * v_max_mps / a_max_mps2 {
        d / v_max_mps + v_max_mps / a_max_mps2
    } else {
        2.0 * (d / a_max_mps2).sqrt()
    }
}

/// The velocity `V·(cos ψ cos θ, sin ψ cos θ, −sin θ)` (ENU m/s) of speed `speed_mps` along
/// heading ψ at pitch θ, the DCM convention above with roll 0 ([`UavState::vel_enu_mps`]); the
/// inverse of [`heading_pitch_of`].
pub fn velocity_of(speed_mps: f64, heading_rad: f64, pitch_rad: f64) -> Vector3<f64> {
    let (ps, pc) = pitch_rad.sin_cos();
    let (hs, hc) = heading_rad.sin_cos();
    speed_mps * Vector3::new(hc * pc, hs * pc, -ps)
}

/// Heading and pitch of a velocity in the DCM convention above: `v = V·(cos ψ cos θ, sin ψ cos θ,
/// −sin θ)` gives `ψ = atan2(v_y, v_x)` and `θ = −atan2(v_z, |v_xy|)` (a climb is a negative
/// pitch). The one inverse of the velocity every caller uses; below some speed the angles are
/// noise, and each caller decides that threshold for its own data (exact kinematics or telemetry).
pub fn heading_pitch_of(v_enu_mps: &Vector3<f64>) -> (f64, f64) {
    (
        v_enu_mps.y.atan2(v_enu_mps.x),
        -v_enu_mps.z.atan2(v_enu_mps.xy().norm()),
    )
}

// Braking: the two stopping rules, both here. The planner's actions are discrete steps of dt at
// a_max (`max_approach_speed_mps`, used to approach a target and to brake before the fence in
// the environment); the onboard supervisor rules over a continuous autopilot with a look-ahead
// (`max_speed_towards_wall`).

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

/// The largest speed towards a wall `d_m` away from which a UAV that keeps that speed for
/// `horizon_s` and then brakes continuously at `a_max_mps2` still stops before it:
/// `v·T + v²/(2a) ≤ d`, i.e. `v = a·(√(T² + 2d/a) − T)`; 0 at or beyond the wall.
pub fn max_speed_towards_wall(d_m: f64, horizon_s: f64, a_max_mps2: f64) -> f64 {
    if d_m <= 0.0 {
        return 0.0;
    }
    let (t, a) = (horizon_s.max(0.0), a_max_mps2);
    a * ((t * t + 2.0 * d_m / a).sqrt() - t)
}

/// How far from the walls the fence braking stops: the onboard supervisor's rule
/// (`agent::supervisor`; the policies' fence braking in
/// [`crate::policy_actions`]). Per axis, the velocity `v` towards a wall `d` away, with the current
/// velocity `u` towards it, must satisfy `v·T + v²/(2a) ≤ d − margin − u·lag` with the
/// look-ahead `T = dt + lag` ([`max_speed_towards_wall`]): flown for a step plus the lag and
/// then braked at a_max, the UAV stops `margin_m` inside the box. It is a continuous-braking
/// rule, stricter than the discrete one, and a velocity that meets it at one step can still
/// be braked within a_max·dt at the next (`T ≥ dt/2` and a change of at most a_max·dt).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FenceKeepOut {
    /// Distance kept from each wall, m.
    pub margin_m: f64,
    /// The autopilot's velocity response lag allowed for, s.
    pub lag_s: f64,
}

impl FenceKeepOut {
    /// The onboard supervisor's defaults (the agent's flight configuration takes its fence
    /// margin and response lag from here).
    pub const ONBOARD: FenceKeepOut = FenceKeepOut {
        margin_m: 2.0,
        lag_s: 0.5,
    };

    /// The rule itself, for the supervisor and the planners alike: the fastest velocity
    /// towards a wall `d_m` away, for a UAV moving `u_mps` towards it now, held for `horizon_s`
    /// plus the lag and then braked at `a_mps2` ([`max_speed_towards_wall`]).
    pub fn wall_speed_mps(&self, d_m: f64, u_mps: f64, horizon_s: f64, a_mps2: f64) -> f64 {
        let room = d_m - self.margin_m - u_mps.max(0.0) * self.lag_s;
        max_speed_towards_wall(room, horizon_s + self.lag_s, a_mps2)
    }
}

/// Speed and acceleration limits (13f, 13g).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KinematicLimits {
    pub v_max_mps: f64,
    pub a_max_mps2: f64,
}

/// The flight box `[0, X] × [0, Y] × [H_min, H_max]` in ENU metres: a geofence no state leaves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlightBox {
    pub min_enu_m: [f64; 3],
    pub max_enu_m: [f64; 3],
}

impl FlightBox {
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|k| p[k] >= self.min_enu_m[k] && p[k] <= self.max_enu_m[k])
    }

    pub fn clamp(&self, p: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|k, _| p[k].clamp(self.min_enu_m[k], self.max_enu_m[k]))
    }

    /// The box `margin_m` inside this one on every side; an axis thinner than twice the margin
    /// shrinks to its middle.
    pub fn inset(&self, margin_m: f64) -> FlightBox {
        let (mut min_enu_m, mut max_enu_m) = (self.min_enu_m, self.max_enu_m);
        for k in 0..3 {
            let (lo, hi) = (min_enu_m[k] + margin_m, max_enu_m[k] - margin_m);
            let mid = 0.5 * (min_enu_m[k] + max_enu_m[k]);
            (min_enu_m[k], max_enu_m[k]) = if lo <= hi { (lo, hi) } else { (mid, mid) };
        }
        FlightBox {
            min_enu_m,
            max_enu_m,
        }
    }
}

/// The UAV's kinematic state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UavState {
    pub pos_enu_m: Vector3<f64>,
    pub speed_mps: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
}

impl UavState {
    /// At rest at `pos_enu_m`, level, heading east.
    pub fn at_rest(pos_enu_m: Vector3<f64>) -> Self {
        UavState {
            pos_enu_m,
            speed_mps: 0.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: 0.0,
        }
    }

    /// Inertial velocity `C_BN·(V, 0, 0)`, ENU m/s.
    pub fn vel_enu_mps(&self) -> Vector3<f64> {
        dcm(self.roll_rad, self.pitch_rad, self.yaw_rad) * Vector3::new(self.speed_mps, 0.0, 0.0)
    }
}

/// One step's command: a speed change rate and the orientation to fly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KinematicCommand {
    pub accel_mps2: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    pub state: UavState,
    /// Velocity actually flown this step (differs from `state.vel_enu_mps()` at the fence), ENU m/s.
    pub flown_vel_enu_mps: Vector3<f64>,
    /// Acceleration applied after clamping, m/s².
    pub accel_mps2: f64,
    /// The step would have left the flight box and was stopped at its wall.
    pub fence_contact: bool,
}

/// Advances the state by `dt_s` under `cmd`, within `limits` and `fence`.
///
/// The command is clamped first: |a| ≤ a_max, pitch to [−π/2, π/2] (13c), roll and yaw wrapped to
/// [−π, π) (13d, 13e), the new speed to [0, V_max] (13f). At the fence the motion normal to the
/// wall stops, as a geofencing autopilot would; the speed state stays the commanded airspeed and
/// the contact is reported so the environment can penalise it.
pub fn step(
    state: &UavState,
    cmd: &KinematicCommand,
    limits: &KinematicLimits,
    fence: &FlightBox,
    dt_s: f64,
) -> StepOutcome {
    let finite_or_zero = |x: f64| if x.is_finite() { x } else { 0.0 };
    let accel = finite_or_zero(cmd.accel_mps2).clamp(-limits.a_max_mps2, limits.a_max_mps2);
    let speed = (state.speed_mps + accel * dt_s).clamp(0.0, limits.v_max_mps);
    let next = UavState {
        pos_enu_m: state.pos_enu_m,
        speed_mps: speed,
        roll_rad: wrap_pi(finite_or_zero(cmd.roll_rad)),
        pitch_rad: finite_or_zero(cmd.pitch_rad).clamp(-FRAC_PI_2, FRAC_PI_2),
        yaw_rad: wrap_pi(finite_or_zero(cmd.yaw_rad)),
    };
    let wanted = state.pos_enu_m + next.vel_enu_mps() * dt_s;
    let pos = fence.clamp(&wanted);
    // Rounding (cos(π/2) ≈ 6e-17) can put a wall-parallel step a femtometre outside.
    let fence_contact = (pos - wanted).norm() > 1e-9;
    let flown = if dt_s > 0.0 {
        (pos - state.pos_enu_m) / dt_s
    } else {
        Vector3::zeros()
    };
    StepOutcome {
        state: UavState {
            pos_enu_m: pos,
            ..next
        },
        flown_vel_enu_mps: flown,
        accel_mps2: accel,
        fence_contact,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LIMITS: KinematicLimits = KinematicLimits {
        v_max_mps: 50.0,
        a_max_mps2: 20.0,
    };
    const FENCE: FlightBox = FlightBox {
        min_enu_m: [0.0, 0.0, 250.0],
        max_enu_m: [1000.0, 1000.0, 750.0],
    };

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
    fn wall_speed_solves_the_braking_quadratic() {
        let v = max_speed_towards_wall(100.0, 1.0, 20.0);
        assert!((v * 1.0 + v * v / 40.0 - 100.0).abs() < 1e-9, "{v}");
        assert_eq!(max_speed_towards_wall(-3.0, 1.0, 20.0), 0.0);
    }

    #[test]
    fn inset_shrinks_every_side_and_a_thin_axis_to_its_middle() {
        let b = FlightBox {
            min_enu_m: [0.0, 0.0, 250.0],
            max_enu_m: [1000.0, 3.0, 750.0],
        };
        let i = b.inset(2.0);
        assert_eq!(i.min_enu_m, [2.0, 1.5, 252.0]);
        assert_eq!(i.max_enu_m, [998.0, 1.5, 748.0]);
        let start = Vector3::new(0.0, 0.0, 250.0);
        assert_eq!(i.clamp(&start), Vector3::new(2.0, 1.5, 252.0));
    }

    #[test]
    fn heading_and_pitch_invert_the_dcm_velocity() {
        for (yaw, pitch) in [(0.3, -0.4), (-2.9, 0.2), (1.5, 1.2), (3.0, -1.5)] {
            let s = UavState {
                pos_enu_m: Vector3::zeros(),
                speed_mps: 12.0,
                roll_rad: 0.0,
                pitch_rad: pitch,
                yaw_rad: yaw,
            };
            let (h, p) = heading_pitch_of(&s.vel_enu_mps());
            assert!(
                (wrap_pi(h - yaw)).abs() < 1e-12 && (p - pitch).abs() < 1e-12,
                "{h} {p}"
            );
        }
        // Climbing is a negative pitch.
        assert!(heading_pitch_of(&Vector3::new(1.0, 0.0, 1.0)).1 < 0.0);
    }

    #[test]
    fn heading_pitch_and_speed_give_the_expected_velocity() {
        // Heading north (ψ = π/2), climbing 30° (θ = −π/6), 40 m/s.
        let s = UavState {
            pos_enu_m: Vector3::zeros(),
            speed_mps: 40.0,
            roll_rad: 0.3,
            pitch_rad: -PI / 6.0,
            yaw_rad: FRAC_PI_2,
        };
        let v = s.vel_enu_mps();
        assert!(
            (v - Vector3::new(0.0, 40.0 * 0.866_025_4, 20.0)).norm() < 1e-5,
            "{v:?}"
        );
        // The velocity of a heading and pitch is the state's, and heading_pitch_of inverts it.
        let w = velocity_of(40.0, FRAC_PI_2, -PI / 6.0);
        assert!((w - v).norm() < 1e-9, "{w:?} vs {v:?}");
        let (h, p) = heading_pitch_of(&velocity_of(12.0, -2.5, 0.4));
        assert!(
            (h + 2.5).abs() < 1e-12 && (p - 0.4).abs() < 1e-12,
            "{h} {p}"
        );
    }

    #[test]
    fn speed_ramps_at_a_max_and_saturates() {
        let mut s = UavState::at_rest(Vector3::new(0.0, 0.0, 250.0));
        let cmd = KinematicCommand {
            accel_mps2: 100.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: PI / 4.0,
        };
        let mut speeds = vec![];
        for _ in 0..4 {
            let o = step(&s, &cmd, &LIMITS, &FENCE, 1.0);
            assert_eq!(o.accel_mps2, 20.0);
            s = o.state;
            speeds.push(s.speed_mps);
        }
        assert_eq!(speeds, vec![20.0, 40.0, 50.0, 50.0]);
        // Distance flown: 20 + 40 + 50 + 50 = 160 m along the diagonal.
        assert!((s.pos_enu_m.xy().norm() - 160.0).abs() < 1e-9);
    }

    #[test]
    fn rest_to_rest_travel_time() {
        // L/50 + 2.5 s for L ≥ 125 m at 50 m/s and 20 m/s².
        assert!((min_travel_time_s(1000.0, 50.0, 20.0) - 22.5).abs() < 1e-12);
        assert!((min_travel_time_s(125.0, 50.0, 20.0) - 5.0).abs() < 1e-12);
        // Triangular: 2·√(L/a); continuous at 125 m.
        assert!((min_travel_time_s(20.0, 50.0, 20.0) - 2.0).abs() < 1e-12);
        assert_eq!(min_travel_time_s(0.0, 50.0, 20.0), 0.0);
    }

    #[test]
    fn the_fence_stops_normal_motion() {
        let s = UavState {
            pos_enu_m: Vector3::new(990.0, 500.0, 250.0),
            speed_mps: 50.0,
            ..UavState::at_rest(Vector3::zeros())
        };
        let cmd = KinematicCommand {
            accel_mps2: 0.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: 0.0,
        };
        let o = step(&s, &cmd, &LIMITS, &FENCE, 1.0);
        assert!(o.fence_contact);
        assert_eq!(o.state.pos_enu_m, Vector3::new(1000.0, 500.0, 250.0));
        assert!((o.flown_vel_enu_mps.x - 10.0).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn dcm_is_a_rotation(r in -PI..PI, p in -FRAC_PI_2..FRAC_PI_2, y in -PI..PI) {
            let c = dcm(r, p, y);
            let err = (c.transpose() * c - Matrix3::identity()).abs().max();
            prop_assert!(err < 1e-12, "CᵀC − I = {}", err);
            prop_assert!((c.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn limits_hold_after_any_action_sequence(
            actions in prop::collection::vec(
                (-1e3f64..1e3, -10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0), 1..60),
            dt in 0.05f64..2.0,
        ) {
            let mut s = UavState::at_rest(Vector3::new(0.0, 0.0, 250.0));
            for (a, r, p, y) in actions {
                let before = s.speed_mps;
                let o = step(&s, &KinematicCommand { accel_mps2: a, roll_rad: r, pitch_rad: p, yaw_rad: y },
                             &LIMITS, &FENCE, dt);
                s = o.state;
                prop_assert!(FENCE.contains(&s.pos_enu_m), "left the box: {:?}", s.pos_enu_m);
                prop_assert!((0.0..=LIMITS.v_max_mps).contains(&s.speed_mps));
                prop_assert!((s.speed_mps - before).abs() <= LIMITS.a_max_mps2 * dt + 1e-9);
                prop_assert!(o.flown_vel_enu_mps.norm() <= LIMITS.v_max_mps + 1e-9);
                prop_assert!((-FRAC_PI_2..=FRAC_PI_2).contains(&s.pitch_rad));
                prop_assert!((-PI..PI).contains(&s.roll_rad) && (-PI..PI).contains(&s.yaw_rad));
            }
        }
    }
}
