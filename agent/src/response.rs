//! What the vehicle's acceleration really is: a plain estimator stepped with each supervisor
//! ruling's interval, the measured velocities at both ends and the setpoint in effect between
//! them (no clock, no I/O).
//!
//! A scenario's a_max is what the planner may ask; an airframe may do less (ArduPilot's
//! WPNAV_ACCEL, PX4's MPC_ACC_HOR, or simply its weight). The supervisor brakes for the geofence
//! by the acceleration this estimator has seen the vehicle achieve, never by more than a_max.
//!
//! A sample counts only when the vehicle was acceleration-limited over the whole interval: it
//! started more than [`MIN_ERROR_MPS`] from the setpoint and closed less than
//! [`MAX_PROGRESS`] of that gap. Then the velocity change over the interval is at most what the
//! airframe can do, so the largest sample is a lower bound of its capability — braking by it is
//! safe. (A vehicle at its own speed limit also closes little of its gap, but its velocity
//! hardly changes: such samples are small and the largest one is kept.) A vehicle that is merely slow to respond (a first-order lag closes 86 % of any
//! gap in two time constants) gives no samples and keeps a_max; its lag is the supervisor's
//! `lag_s`.

use nalgebra::Vector3;

/// A gap smaller than this between setpoint and measured velocity says nothing, m/s.
pub const MIN_ERROR_MPS: f64 = 1.0;
/// A vehicle that closed more than this share of its gap was not acceleration-limited.
pub const MAX_PROGRESS: f64 = 0.7;

/// The estimator: horizontal and vertical apart, as autopilots limit them apart.
#[derive(Debug, Clone, PartialEq)]
pub struct AchievedAccel {
    ceiling_mps2: f64,
    /// The largest acceleration-limited sample so far: (horizontal, vertical), m/s².
    best: [Option<f64>; 2],
}

impl AchievedAccel {
    /// Starts at the scenario's `a_max_mps2`, which it never exceeds.
    pub fn new(a_max_mps2: f64) -> Self {
        AchievedAccel {
            ceiling_mps2: a_max_mps2,
            best: [None, None],
        }
    }

    /// The acceleration to brake by horizontally (`vertical` false) or vertically, m/s²: the
    /// largest the vehicle showed while acceleration-limited (a lower bound of what it can do:
    /// the airframe does not change in flight), else a_max.
    pub fn estimate_mps2(&self, vertical: bool) -> f64 {
        self.best[usize::from(vertical)].map_or(self.ceiling_mps2, |b| b.min(self.ceiling_mps2))
    }

    /// One interval of `dt_s`: measured velocity `from` at its start and `to` at its end, with
    /// `setpoint` in effect throughout.
    pub fn observe(
        &mut self,
        dt_s: f64,
        from: &Vector3<f64>,
        to: &Vector3<f64>,
        setpoint: &Vector3<f64>,
    ) {
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if !(dt_s > 0.0 && finite(from) && finite(to) && finite(setpoint)) {
            return;
        }
        let xy = |v: &Vector3<f64>| Vector3::new(v.x, v.y, 0.0);
        let z = |v: &Vector3<f64>| Vector3::new(0.0, 0.0, v.z);
        for (k, part) in [xy, z].iter().enumerate() {
            let (f, t, s) = (part(from), part(to), part(setpoint));
            let gap = (s - f).norm();
            let left = (s - t).norm();
            // Moving towards the setpoint the whole interval without getting near it.
            if gap > MIN_ERROR_MPS && left < gap && (gap - left) < MAX_PROGRESS * gap {
                let a = (t - f).norm() / dt_s;
                self.best[k] = Some(self.best[k].map_or(a, |b: f64| b.max(a)));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vehicle limited to `a` m/s² chasing `setpoint` from `v` for `dt` s.
    fn limited(v: Vector3<f64>, setpoint: Vector3<f64>, a: f64, dt: f64) -> Vector3<f64> {
        let d = setpoint - v;
        if d.norm() <= a * dt {
            setpoint
        } else {
            v + d * (a * dt / d.norm())
        }
    }

    #[test]
    fn an_acceleration_limited_airframe_is_measured() {
        let mut e = AchievedAccel::new(20.0);
        assert_eq!(e.estimate_mps2(false), 20.0);
        let target = Vector3::new(18.0, 0.0, -12.0);
        let mut v = Vector3::zeros();
        for _ in 0..3 {
            let mut next = limited(v, Vector3::new(target.x, target.y, 0.0), 5.0, 1.0);
            next.z = limited(
                Vector3::new(0.0, 0.0, v.z),
                Vector3::new(0.0, 0.0, target.z),
                2.5,
                1.0,
            )
            .z;
            e.observe(1.0, &v, &next, &target);
            v = next;
        }
        assert!(
            (e.estimate_mps2(false) - 5.0).abs() < 1e-9,
            "{}",
            e.estimate_mps2(false)
        );
        assert!(
            (e.estimate_mps2(true) - 2.5).abs() < 1e-9,
            "{}",
            e.estimate_mps2(true)
        );
        // Cruising at its own speed limit (commanded faster) changes nothing.
        let capped = Vector3::new(18.0, 0.0, 0.0);
        e.observe(1.0, &capped, &capped, &Vector3::new(50.0, 0.0, 0.0));
        assert!((e.estimate_mps2(false) - 5.0).abs() < 1e-9);
    }

    #[test]
    fn a_capable_but_laggy_vehicle_keeps_a_max() {
        // First-order response, time constant 0.5 s: 86 % of the gap closed in 1 s.
        let mut e = AchievedAccel::new(20.0);
        let target = Vector3::new(15.0, 0.0, 0.0);
        let mut v = Vector3::zeros();
        for _ in 0..5 {
            let next = v + (target - v) * (1.0 - (-2.0f64).exp());
            e.observe(1.0, &v, &next, &target);
            v = next;
        }
        assert_eq!(e.estimate_mps2(false), 20.0);
    }

    #[test]
    fn it_never_exceeds_a_max_and_ignores_nonsense() {
        let mut e = AchievedAccel::new(4.0);
        let target = Vector3::new(50.0, 0.0, 0.0);
        e.observe(
            1.0,
            &Vector3::zeros(),
            &Vector3::new(10.0, 0.0, 0.0),
            &target,
        );
        assert_eq!(e.estimate_mps2(false), 4.0);
        let mut f = AchievedAccel::new(20.0);
        f.observe(
            0.0,
            &Vector3::zeros(),
            &Vector3::new(1.0, 0.0, 0.0),
            &target,
        );
        f.observe(1.0, &Vector3::repeat(f64::NAN), &Vector3::zeros(), &target);
        assert_eq!(f.estimate_mps2(false), 20.0);
        assert_eq!(f.estimate_mps2(true), 20.0);
    }
}
