//! Fixed manoeuvres in the action space, shared by every planner, the policy driver and the
//! onboard controller: fly to a point as fast as the limits allow and stop there
//! ([`fly_towards`]), fly onto the next point of a planned trajectory in one step ([`step_to`]),
//! and hover ([`hover`]).

use nalgebra::Vector3;
use std::f64::consts::PI;

use crate::kinematics::{UavState, heading_pitch_of, max_approach_speed_mps};
use crate::mission::{ACTION_DIM, MissionParams, action_from_physical};

/// The full-power action along the direction from `state` to `target_enu_m` at the speed
/// `speed_of(distance)`: the one aiming rule of the manoeuvres below (on the target itself the
/// heading is kept and the pitch level).
fn aim(
    state: &UavState,
    target_enu_m: &Vector3<f64>,
    v_max_mps: f64,
    speed_of: impl FnOnce(f64) -> f64,
) -> [f64; ACTION_DIM] {
    let d = target_enu_m - state.pos_enu_m;
    let dist = d.norm();
    let (heading, pitch) = if dist > 1e-9 {
        heading_pitch_of(&d)
    } else {
        (state.yaw_rad, 0.0)
    };
    action_from_physical(speed_of(dist), heading, pitch, 1.0, v_max_mps)
}

/// The action that flies from `state` towards `target_enu_m` as fast as the limits allow while
/// still being able to stop exactly there ([`max_approach_speed_mps`]). Full power.
pub fn fly_towards(
    state: &UavState,
    target_enu_m: &Vector3<f64>,
    p: &MissionParams,
) -> [f64; ACTION_DIM] {
    let (a, dt, v_max) = (p.limits.a_max_mps2, p.dt_s, p.limits.v_max_mps);
    aim(state, target_enu_m, v_max, |dist| {
        max_approach_speed_mps(dist, a, dt, v_max)
    })
}

/// The action that moves the UAV from `state` onto `target_enu_m` in one step of `dt`: speed
/// `‖target − pos‖/dt` (at most V_max) along the direction to it, full power; on the target,
/// [`hover`]. A trajectory that meets the speed and acceleration limits step by step is flown
/// exactly by it; the environment clamps the rest, and aiming from the actual position each step
/// corrects any deviation.
pub fn step_to(
    state: &UavState,
    target_enu_m: &Vector3<f64>,
    p: &MissionParams,
) -> [f64; ACTION_DIM] {
    let (dt, v_max) = (p.dt_s, p.limits.v_max_mps);
    aim(state, target_enu_m, v_max, |dist| {
        if dist > 1e-9 {
            (dist / dt).min(v_max)
        } else {
            0.0
        }
    })
}

/// The hover action: stop, keep heading, full power (the inverse mapping of speed 0 and pitch 0:
/// `action_from_physical(0, ψ, 0, 1, V_max)`, without needing V_max).
pub fn hover(state: &UavState) -> [f64; ACTION_DIM] {
    [-1.0, state.yaw_rad / PI, 0.0, 1.0]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::map_action;

    #[test]
    fn step_to_lands_on_a_reachable_point_in_one_step() {
        let world = crate::scenario::Scenario::paper().build().expect("world");
        let p = MissionParams::from_world(&world);
        let state = UavState {
            speed_mps: 30.0,
            ..UavState::at_rest(Vector3::new(100.0, 100.0, 300.0))
        };
        let target = Vector3::new(120.0, 130.0, 310.0);
        let m = map_action(&step_to(&state, &target, &p), 50.0, 33.0, 30.0);
        let d = target - state.pos_enu_m;
        assert!((m.speed_mps - d.norm()).abs() < 1e-9);
        let v = UavState {
            speed_mps: m.speed_mps,
            pitch_rad: m.pitch_rad,
            yaw_rad: m.heading_rad,
            ..state
        }
        .vel_enu_mps();
        assert!((state.pos_enu_m + v * p.dt_s - target).norm() < 1e-9);
        // On the target: the hover action, exactly.
        assert_eq!(step_to(&state, &state.pos_enu_m, &p), hover(&state));
        // Out of reach in one step: V_max towards it.
        let far = Vector3::new(900.0, 100.0, 300.0);
        assert_eq!(
            map_action(&step_to(&state, &far, &p), 50.0, 33.0, 30.0).speed_mps,
            50.0
        );
    }

    #[test]
    fn hover_asks_for_a_stop_on_the_current_heading_at_full_power() {
        let state = UavState {
            yaw_rad: -2.5,
            speed_mps: 30.0,
            ..UavState::at_rest(Vector3::new(10.0, 20.0, 300.0))
        };
        let m = map_action(&hover(&state), 50.0, 30.0, 30.0);
        assert_eq!(m.speed_mps, 0.0);
        assert!((m.heading_rad - state.yaw_rad).abs() < 1e-12);
        assert_eq!((m.pitch_rad, m.tx_power_dbm), (0.0, 30.0));
        assert_eq!(
            hover(&state),
            action_from_physical(0.0, state.yaw_rad, 0.0, 1.0, 50.0)
        );
    }
}
