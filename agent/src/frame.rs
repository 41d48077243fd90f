//! The one place where the planner's ENU frame meets MAVLink's NED frame.
//!
//! The planner works in ENU metres (x east, y north, z up) with its origin at the scenario's
//! geodetic origin (`[geo]`, on the ground below the start). The autopilot's LOCAL_NED frame has
//! its origin at the EKF origin, which may differ from the scenario's; [`LocalNed`] holds that
//! offset (the EKF origin expressed in scenario ENU), so every conversion below goes
//! `scenario ENU ⇄ NED about the EKF origin`:
//! `north = y − o_y`, `east = x − o_x`, `down = −(z − o_z)`. Headings: ENU heading ψ is measured
//! from east counter-clockwise; MAVLink yaw from north clockwise, so `yaw = π/2 − ψ`.

use nalgebra::Vector3;
use planner::geodesy::{GeoPoint, LocalFrame};
use planner::kinematics::wrap_pi;
use std::f64::consts::FRAC_PI_2;

/// A NED vector as MAVLink carries it (f32: north, east, down).
pub type Ned = [f32; 3];

/// The autopilot's LOCAL_NED frame relative to the scenario's ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalNed {
    /// The EKF origin in scenario ENU metres.
    origin_enu_m: Vector3<f64>,
}

impl LocalNed {
    /// The EKF origin is the scenario origin (the usual case: the vehicle boots at the start point
    /// and the agent set the origin, or the scenario's `[geo]` is the vehicle's home).
    pub fn at_scenario_origin() -> Self {
        LocalNed {
            origin_enu_m: Vector3::zeros(),
        }
    }

    /// The EKF origin reported by the autopilot (GPS_GLOBAL_ORIGIN), placed in the scenario frame.
    pub fn from_ekf_origin(scenario: &LocalFrame, ekf_origin: &GeoPoint) -> Self {
        LocalNed {
            origin_enu_m: scenario.to_enu(ekf_origin),
        }
    }

    /// The EKF origin in scenario ENU metres.
    pub fn origin_enu_m(&self) -> Vector3<f64> {
        self.origin_enu_m
    }

    /// A LOCAL_NED position (m) in scenario ENU metres.
    pub fn pos_enu_m(&self, ned_m: Ned) -> Vector3<f64> {
        self.origin_enu_m + vec_enu(ned_m)
    }

    /// A scenario ENU position in LOCAL_NED metres.
    pub fn pos_ned_m(&self, enu_m: &Vector3<f64>) -> Ned {
        vec_ned(&(enu_m - self.origin_enu_m))
    }
}

/// A NED free vector (velocity, acceleration) in ENU.
pub fn vec_enu(ned: Ned) -> Vector3<f64> {
    Vector3::new(f64::from(ned[1]), f64::from(ned[0]), -f64::from(ned[2]))
}

/// An ENU free vector in NED.
pub fn vec_ned(enu: &Vector3<f64>) -> Ned {
    [enu.y as f32, enu.x as f32, -enu.z as f32]
}

/// MAVLink yaw (rad, 0 = north, clockwise) of an ENU heading (rad, 0 = east, counter-clockwise),
/// wrapped to [−π, π).
pub fn yaw_ned_rad(heading_enu_rad: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - heading_enu_rad)
}

/// ENU heading of a MAVLink yaw; the inverse of [`yaw_ned_rad`].
pub fn heading_enu_rad(yaw_ned_rad: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_ned_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn axes_map_as_documented() {
        // East in ENU is +y in NED; north is +x; up is −z.
        assert_eq!(vec_ned(&Vector3::new(1.0, 0.0, 0.0)), [0.0, 1.0, 0.0]);
        assert_eq!(vec_ned(&Vector3::new(0.0, 1.0, 0.0)), [1.0, 0.0, 0.0]);
        assert_eq!(vec_ned(&Vector3::new(0.0, 0.0, 1.0)), [0.0, 0.0, -1.0]);
        // Heading north (π/2 from east) is yaw 0; heading east is yaw π/2; west is −π/2.
        assert!(yaw_ned_rad(FRAC_PI_2).abs() < 1e-12);
        assert!((yaw_ned_rad(0.0) - FRAC_PI_2).abs() < 1e-12);
        assert!((yaw_ned_rad(PI) + FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn an_offset_ekf_origin_shifts_positions_only() {
        let frame = LocalFrame::new(GeoPoint {
            lat_deg: -35.363261,
            lon_deg: 149.165230,
            alt_m: 584.0,
        });
        // EKF origin 100 m east and 10 m up of the scenario origin.
        let ekf = frame.to_geodetic(&Vector3::new(100.0, 0.0, 10.0));
        let l = LocalNed::from_ekf_origin(&frame, &ekf);
        let p = l.pos_enu_m([0.0, 0.0, 0.0]);
        assert!((p - Vector3::new(100.0, 0.0, 10.0)).norm() < 1e-3, "{p:?}");
        let q = l.pos_ned_m(&Vector3::new(100.0, 50.0, 260.0));
        assert!((q[0] - 50.0).abs() < 1e-3 && q[1].abs() < 1e-3 && (q[2] + 250.0).abs() < 1e-3);
    }

    proptest! {
        #[test]
        fn conversions_round_trip(x in -2e3f64..2e3, y in -2e3f64..2e3, z in -1e3f64..1e3,
                                  h in -PI..PI) {
            let v = Vector3::new(x, y, z);
            prop_assert!((vec_enu(vec_ned(&v)) - v).norm() < 1e-3);
            let l = LocalNed::at_scenario_origin();
            prop_assert!((l.pos_enu_m(l.pos_ned_m(&v)) - v).norm() < 1e-3);
            prop_assert!(wrap_pi(heading_enu_rad(yaw_ned_rad(h)) - h).abs() < 1e-9);
        }
    }
}
