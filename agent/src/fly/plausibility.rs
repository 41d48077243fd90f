//! Telemetry plausibility: a position report is believed only if it is finite and could have
//! been flown from the last believed one (no I/O; the receiver feeds it every
//! LOCAL_POSITION_NED with its time of receipt).
//!
//! A report is implausible when a coordinate or velocity is NaN/∞, it lies farther from the EKF
//! origin than [`TelemetryLimits::max_range_m`], the velocity exceeds
//! [`TelemetryLimits::max_speed_mps`], or the position moved further from the last believed
//! one than that speed allows over the time between their receipts, plus
//! [`TelemetryLimits::jump_slack_m`] for estimator noise and the batching of delayed messages.
//! Receipt times are ours, so a forged `time_boot_ms` buys nothing. Implausible reports are
//! not filed (the planner then holds on stale telemetry) and counted; a streak of them aborts
//! the mission (see `FlyConfig::max_implausible_positions`).

use tokio::time::Instant;

use planner::geodesy::{GeoPoint, LocalFrame};

/// How far telemetry may move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetryLimits {
    /// The fastest the vehicle can really fly, m/s (a margin over the scenario's V_max: the
    /// airframe's own limits are not the scenario's).
    pub max_speed_mps: f64,
    /// Extra distance any report may move, m.
    pub jump_slack_m: f64,
    /// No report may lie farther than this from the EKF origin, m (the mission's geofence and
    /// a margin): the first report has no predecessor to be compared with, and a forged one
    /// must not become the reference.
    pub max_range_m: f64,
    /// GLOBAL_POSITION_INT may lie this far (horizontally) from the believed LOCAL_POSITION_NED,
    /// plus what the speed allows over the time between them, m.
    pub max_disagreement_m: f64,
}

/// Where a GLOBAL_POSITION_INT puts the vehicle, north and east of the EKF origin, m.
pub fn global_ne_m(global: &GeoPoint, ekf_origin: &GeoPoint) -> [f64; 2] {
    let enu = LocalFrame::new(*ekf_origin).to_enu(global);
    [enu.y, enu.x]
}

/// Why a report was not believed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Implausible {
    NotFinite,
    OutOfRange { range_m: f64 },
    TooFast { speed_mps: f64 },
    Jump { moved_m: f64, allowed_m: f64 },
    Disagree { apart_m: f64, allowed_m: f64 },
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Implausible::NotFinite => write!(f, "a NaN or infinite position or velocity"),
            Implausible::OutOfRange { range_m } => {
                write!(f, "a position {range_m:.0} m from the EKF origin")
            }
            Implausible::TooFast { speed_mps } => {
                write!(f, "a velocity of {speed_mps:.0} m/s")
            }
            Implausible::Disagree { apart_m, allowed_m } => write!(
                f,
                "GLOBAL_POSITION_INT {apart_m:.0} m from LOCAL_POSITION_NED (at most {allowed_m:.0} m)"
            ),
            Implausible::Jump { moved_m, allowed_m } => write!(
                f,
                "a jump of {moved_m:.0} m where at most {allowed_m:.0} m could be flown"
            ),
        }
    }
}

/// The gate every position report passes.
#[derive(Debug, Clone, PartialEq)]
pub struct TelemetryGate {
    limits: TelemetryLimits,
    last: Option<(Instant, [f32; 3])>,
    /// Reports refused in a row, and in all, and why the latest refused one was.
    pub streak: u32,
    pub rejected: u64,
    pub last_refusal: Option<Implausible>,
}

impl TelemetryGate {
    pub fn new(limits: TelemetryLimits) -> Self {
        TelemetryGate {
            limits,
            last: None,
            streak: 0,
            rejected: 0,
            last_refusal: None,
        }
    }

    /// Cross-checks a GLOBAL_POSITION_INT (as north/east of the EKF origin, [`global_ne_m`])
    /// received at `at` against the last believed local position: two estimates of one vehicle
    /// must agree. Disagreements count like implausible reports (a forger who moved the local
    /// position consistently is caught by the global one, and the other way round).
    pub fn check_global(&mut self, at: Instant, global_ne_m: [f64; 2]) -> Result<(), Implausible> {
        let Some((t0, p0)) = self.last else {
            return Ok(());
        };
        if global_ne_m.iter().any(|v| !v.is_finite()) {
            self.refuse(Implausible::NotFinite);
            return Err(Implausible::NotFinite);
        }
        let dt = (at - t0).as_secs_f64();
        let apart_m = (global_ne_m[0] - f64::from(p0[0])).hypot(global_ne_m[1] - f64::from(p0[1]));
        let allowed_m = self.limits.max_disagreement_m + self.limits.max_speed_mps * dt;
        if apart_m > allowed_m {
            let why = Implausible::Disagree { apart_m, allowed_m };
            self.refuse(why);
            return Err(why);
        }
        Ok(())
    }

    fn refuse(&mut self, why: Implausible) {
        self.streak += 1;
        self.rejected += 1;
        self.last_refusal = Some(why);
    }

    /// Checks the report `pos_ned_m`/`vel_ned_mps` received at `at`; a believed one becomes
    /// the reference for the next.
    pub fn check(
        &mut self,
        at: Instant,
        pos_ned_m: [f32; 3],
        vel_ned_mps: [f32; 3],
    ) -> Result<(), Implausible> {
        let verdict = self.verdict(at, pos_ned_m, vel_ned_mps);
        match verdict {
            Ok(()) => {
                self.last = Some((at, pos_ned_m));
                self.streak = 0;
            }
            Err(why) => self.refuse(why),
        }
        verdict
    }

    fn verdict(&self, at: Instant, pos: [f32; 3], vel: [f32; 3]) -> Result<(), Implausible> {
        if pos.iter().chain(&vel).any(|v| !v.is_finite()) {
            return Err(Implausible::NotFinite);
        }
        let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let range_m = norm(pos.map(f64::from));
        if range_m > self.limits.max_range_m {
            return Err(Implausible::OutOfRange { range_m });
        }
        let speed_mps = norm(vel.map(f64::from));
        if speed_mps > self.limits.max_speed_mps {
            return Err(Implausible::TooFast { speed_mps });
        }
        if let Some((t0, p0)) = self.last {
            let dt = (at - t0).as_secs_f64();
            let moved_m = norm([0, 1, 2].map(|k| f64::from(pos[k]) - f64::from(p0[k])));
            let allowed_m = self.limits.max_speed_mps * dt + self.limits.jump_slack_m;
            if moved_m > allowed_m {
                return Err(Implausible::Jump { moved_m, allowed_m });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::time::Duration;

    const LIMITS: TelemetryLimits = TelemetryLimits {
        max_speed_mps: 100.0,
        jump_slack_m: 10.0,
        max_range_m: 5_000.0,
        max_disagreement_m: 30.0,
    };

    #[test]
    fn the_global_position_must_agree_with_the_local_one() {
        let t0 = Instant::now();
        let mut g = TelemetryGate::new(LIMITS);
        // Nothing to compare with yet.
        assert_eq!(g.check_global(t0, [500.0, 0.0]), Ok(()));
        g.check(t0, [100.0, 50.0, -250.0], [0.0; 3]).expect("local");
        assert_eq!(g.check_global(t0, [110.0, 45.0]), Ok(()));
        assert!(matches!(
            g.check_global(t0, [720.0, 50.0]),
            Err(Implausible::Disagree { .. })
        ));
        assert_eq!(g.streak, 1);
        // The conversion: 0.001° of latitude north of the origin is ~111 m north.
        let o = GeoPoint {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_m: 400.0,
        };
        let n = global_ne_m(
            &GeoPoint {
                lat_deg: 47.001,
                ..o
            },
            &o,
        );
        assert!((n[0] - 111.2).abs() < 1.0 && n[1].abs() < 0.1, "{n:?}");
    }

    #[test]
    fn a_forged_first_report_far_away_does_not_become_the_reference() {
        let t0 = Instant::now();
        let mut g = TelemetryGate::new(LIMITS);
        assert!(matches!(
            g.check(t0, [1e30, 1e30, 0.0], [0.0; 3]),
            Err(Implausible::OutOfRange { .. })
        ));
        assert!(matches!(
            g.check(t0, [11_600.0, 0.0, -250.0], [0.0; 3]),
            Err(Implausible::OutOfRange { .. })
        ));
        assert_eq!(g.check(t0, [0.0, 0.0, 0.0], [0.0; 3]), Ok(()));
    }

    #[test]
    fn flyable_reports_pass_and_forged_ones_do_not() {
        let t0 = Instant::now();
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        let mut g = TelemetryGate::new(LIMITS);
        assert_eq!(g.check(at(0.0), [0.0, 0.0, -250.0], [0.0; 3]), Ok(()));
        // 50 m/s for 0.1 s, and a burst of delayed reports arriving together.
        assert_eq!(
            g.check(at(0.1), [5.0, 0.0, -250.0], [50.0, 0.0, 0.0]),
            Ok(())
        );
        assert_eq!(
            g.check(at(0.1), [10.0, 0.0, -250.0], [50.0, 0.0, 0.0]),
            Ok(())
        );
        // A forged position 620 m away, a NaN and an absurd velocity.
        assert!(matches!(
            g.check(at(0.2), [630.0, 0.0, -250.0], [0.0; 3]),
            Err(Implausible::Jump { .. })
        ));
        assert_eq!(
            g.check(at(0.2), [f32::NAN, 0.0, -250.0], [0.0; 3]),
            Err(Implausible::NotFinite)
        );
        assert!(matches!(
            g.check(at(0.2), [10.0, 0.0, -250.0], [1e30, 0.0, 0.0]),
            Err(Implausible::TooFast { .. })
        ));
        assert_eq!((g.streak, g.rejected), (3, 3));
        // The real vehicle's next report is still believed: the reference stayed the last
        // believed one.
        assert_eq!(
            g.check(at(0.3), [20.0, 0.0, -250.0], [50.0, 0.0, 0.0]),
            Ok(())
        );
        assert_eq!((g.streak, g.rejected), (0, 3));
    }
}
