//! Evaluation that cannot flatter a planner: any trajectory, whatever produced it, is replayed
//! under a scoring channel (the site-specific ground truth) with the mission's own
//! association and delivery rule ([`crate::mission::deliver_step`]), and every constraint is measured.

use nalgebra::Vector3;
use serde::Serialize;

use crate::channel::ChannelModel;
use crate::mission::{MissionParams, all_gus_finished, deliver_step, mission_complete};
use crate::trajectory::Trajectory;

/// Smallest margin to each constraint over the trajectory (negative: violated).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ConstraintMargins {
    /// `V_max − |v|`, m/s.
    pub speed_mps: f64,
    /// `a_max − |Δ|v||/dt`, m/s².
    pub accel_mps2: f64,
    /// Distance inside the nearest wall of the flight box, m.
    pub fence_m: f64,
    /// `P_max − P_T`, dB.
    pub power_db: f64,
    /// `T_max − mission time` (or − the trajectory's length if it never completes), s.
    pub time_s: f64,
}

impl ConstraintMargins {
    /// Flown trajectories come from MAVLink telemetry in f32 (about 4e-6 m/s resolution at
    /// 50 m/s): a tenth of a millimetre (per second) is noise, not a violation.
    pub const TOLERANCE: f64 = 1e-4;

    /// Each violated constraint with its margin, e.g. `a_max by 5.1 m/s²`.
    pub fn violations(&self) -> Vec<String> {
        [
            ("V_max", self.speed_mps, "m/s"),
            ("a_max", self.accel_mps2, "m/s²"),
            ("geofence", self.fence_m, "m"),
            ("P_max", self.power_db, "dB"),
            ("T_max", self.time_s, "s"),
        ]
        .into_iter()
        .filter(|(_, m, _)| *m < -Self::TOLERANCE)
        .map(|(name, m, unit)| format!("{name} by {:.2} {unit}", -m))
        .collect()
    }
}

/// The score of a trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    pub planner: String,
    pub channel: String,
    /// Every payload delivered, back within the return radius, within T_max, no constraint violated.
    pub success: bool,
    /// Time at which the last payload was complete, s.
    pub payload_complete_s: Option<f64>,
    /// Time at which the UAV was back at the start with every payload complete, s.
    pub mission_time_s: Option<f64>,
    pub delivered_bits: Vec<f64>,
    /// Total bits delivered over the mission time (or the whole trajectory), bit/s.
    pub mean_throughput_bps: f64,
    pub margins: ConstraintMargins,
}

/// Replays `traj` for the GUs `gus` under `channel` and measures it against `params`.
pub fn evaluate(
    traj: &Trajectory,
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
    return_radius_m: f64,
) -> Evaluation {
    let n = gus.len();
    let mut delivered = vec![0.0; n];
    let mut loss = vec![0.0; n];
    let mut payload_complete_s = None;
    let mut mission_time_s = None;
    let f = &params.fence;
    let mut m = ConstraintMargins {
        speed_mps: f64::INFINITY,
        accel_mps2: f64::INFINITY,
        fence_m: f64::INFINITY,
        power_db: f64::INFINITY,
        time_s: 0.0,
    };
    let step_params = MissionParams {
        dt_s: traj.dt_s,
        ..params.clone()
    };
    let mut prev_speed = 0.0;
    for pt in &traj.points {
        let speed = pt.vel_enu_mps.norm();
        m.speed_mps = m.speed_mps.min(params.limits.v_max_mps - speed);
        m.accel_mps2 = m
            .accel_mps2
            .min(params.limits.a_max_mps2 - (speed - prev_speed).abs() / traj.dt_s);
        prev_speed = speed;
        for k in 0..3 {
            m.fence_m = m
                .fence_m
                .min(pt.pos_enu_m[k] - f.min_enu_m[k])
                .min(f.max_enu_m[k] - pt.pos_enu_m[k]);
        }
        m.power_db = m.power_db.min(params.p_max_dbm - pt.tx_power_dbm);
        if mission_time_s.is_some() {
            continue;
        }
        channel.loss_db_batch(&pt.pos_enu_m, gus, &mut loss);
        let (_, bits) = deliver_step(&step_params, pt.tx_power_dbm, &loss, &delivered);
        for (d, b) in delivered.iter_mut().zip(&bits) {
            *d += b;
        }
        if payload_complete_s.is_none() && all_gus_finished(&delivered, params.payload_bits) {
            payload_complete_s = Some(pt.t_s);
        }
        if mission_complete(
            &delivered,
            params.payload_bits,
            &pt.pos_enu_m,
            &params.start_enu_m,
            return_radius_m,
        ) {
            mission_time_s = Some(pt.t_s);
        }
    }
    let span_s = mission_time_s
        .or_else(|| traj.points.last().map(|p| p.t_s))
        .unwrap_or(0.0);
    m.time_s = match mission_time_s {
        Some(t) => params.t_max_s - t,
        None => -span_s,
    };
    let success = mission_time_s.is_some() && m.violations().is_empty();
    Evaluation {
        planner: traj.planner.clone(),
        channel: channel.name().to_owned(),
        success,
        payload_complete_s,
        mission_time_s,
        mean_throughput_bps: if span_s > 0.0 {
            delivered.iter().sum::<f64>() / span_s
        } else {
            0.0
        },
        delivered_bits: delivered,
        margins: m,
    }
}

impl Evaluation {
    /// Why the mission failed, in words (`None` on success): which constraints it broke, or
    /// how far it got before the trajectory ended.
    pub fn failure(&self, payload_bits: f64) -> Option<String> {
        if self.success {
            return None;
        }
        let mut why = self.margins.violations();
        // A missing mission time also shows as a T_max violation; say what was missing instead.
        if self.mission_time_s.is_none() {
            why.retain(|w| !w.starts_with("T_max"));
            let n = self.delivered_bits.len().max(1) as f64;
            let share = self
                .delivered_bits
                .iter()
                .map(|b| (b / payload_bits).min(1.0))
                .sum::<f64>()
                / n;
            why.insert(
                0,
                match self.payload_complete_s {
                    Some(t) => format!("payload complete at {t:.0} s but never back at the start"),
                    None => format!("{:.1} % of the payload delivered", 100.0 * share),
                },
            );
        }
        Some(why.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::A2gChannel;
    use crate::env::{EnvConfig, MissionEnv};
    use crate::scenario::Scenario;
    use crate::trajectory::TrajectoryPoint;

    /// Flies out to `target`, hovers until the environment says done (or T_max), records the path.
    fn fly<C: ChannelModel>(env: &mut MissionEnv<C>, name: &str) -> Trajectory {
        let mut points = vec![];
        let (x, y) = (350.0, 350.0);
        loop {
            let s = *env.state();
            let to_target = nalgebra::Vector2::new(x - s.pos_enu_m.x, y - s.pos_enu_m.y);
            let all_done = all_gus_finished(env.delivered_bits(), env.params().payload_bits);
            let goal = if all_done {
                -s.pos_enu_m.xy()
            } else {
                to_target
            };
            let dist = goal.norm();
            let heading = goal.y.atan2(goal.x) / std::f64::consts::PI;
            // Slow down on arrival: V ≤ √(2·a·d) keeps the stop within the acceleration limit.
            let v = (2.0 * 20.0 * dist).sqrt().min(50.0) / 50.0 * 2.0 - 1.0;
            let tr = env.step(&[v, heading, 0.0, 1.0]).expect("step");
            let st = env.state();
            points.push(TrajectoryPoint {
                t_s: env.time_s(),
                pos_enu_m: st.pos_enu_m,
                vel_enu_mps: tr.info.flown_vel_enu_mps,
                heading_rad: st.yaw_rad,
                pitch_rad: st.pitch_rad,
                tx_power_dbm: tr.info.action.tx_power_dbm,
            });
            if tr.terminated || tr.truncated {
                return Trajectory {
                    planner: name.into(),
                    dt_s: env.params().dt_s,
                    points,
                };
            }
        }
    }

    #[test]
    fn replay_under_the_planning_channel_reproduces_the_environment() {
        let mut s = Scenario::paper();
        s.gus.count = Some(4);
        let world = s.build().expect("world");
        let truth = world.truth.clone();
        let mut env = MissionEnv::new(&world, &truth, EnvConfig::default()).expect("env");
        let traj = fly(&mut env, "scripted");
        let params = env.params().clone();
        let ev = evaluate(&traj, &params, &world.gus_enu_m, &truth, 25.0);
        assert_eq!(ev.channel, "truth");
        assert_eq!(ev.delivered_bits, env.delivered_bits());
        if all_gus_finished(env.delivered_bits(), params.payload_bits) {
            assert!(ev.payload_complete_s.is_some());
        }
        assert!(ev.margins.fence_m >= 0.0 && ev.margins.power_db >= 0.0);
        assert!(ev.margins.speed_mps >= -1e-9, "{:?}", ev.margins);
    }

    #[test]
    fn a_planner_is_scored_by_the_truth_not_by_its_own_model() {
        let mut s = Scenario::paper();
        s.gus.count = Some(4);
        let world = s.build().expect("world");
        let a2g = A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        };
        let mut env = MissionEnv::new(&world, a2g, EnvConfig::default()).expect("env");
        let traj = fly(&mut env, "a2g-scripted");
        let params = env.params().clone();
        let own = evaluate(&traj, &params, &world.gus_enu_m, &a2g, 25.0);
        let truth = evaluate(&traj, &params, &world.gus_enu_m, &world.truth, 25.0);
        assert_eq!(own.delivered_bits, env.delivered_bits());
        assert_ne!(truth.delivered_bits, own.delivered_bits);
        assert_eq!(truth.channel, "truth");
    }

    #[test]
    fn violations_are_measured_and_fail_the_mission() {
        let s = Scenario::paper();
        let world = s.build().expect("world");
        let env = MissionEnv::new(
            &world,
            A2gChannel {
                params: world.a2g,
                carrier_hz: 2e9,
            },
            EnvConfig::default(),
        )
        .expect("env");
        let params = env.params().clone();
        // Teleport: 200 m/s, outside the box, over-power.
        let traj = Trajectory {
            planner: "bad".into(),
            dt_s: 1.0,
            points: vec![TrajectoryPoint {
                t_s: 1.0,
                pos_enu_m: Vector3::new(-10.0, 0.0, 250.0),
                vel_enu_mps: Vector3::new(200.0, 0.0, 0.0),
                heading_rad: 0.0,
                pitch_rad: 0.0,
                tx_power_dbm: 40.0,
            }],
        };
        let ev = evaluate(&traj, &params, &world.gus_enu_m, &world.truth, 25.0);
        assert!(!ev.success);
        assert!((ev.margins.speed_mps + 150.0).abs() < 1e-9);
        assert!((ev.margins.accel_mps2 + 180.0).abs() < 1e-9);
        assert!((ev.margins.fence_m + 10.0).abs() < 1e-9);
        assert!((ev.margins.power_db + 7.0).abs() < 1e-9);
        assert_eq!(ev.mission_time_s, None);
        let why = ev.failure(params.payload_bits).expect("failed");
        assert!(why.contains("% of the payload delivered"), "{why}");
        assert!(why.contains("V_max by 150.00 m/s"), "{why}");
        assert!(
            why.contains("a_max by 180.00") && why.contains("geofence by 10.00 m"),
            "{why}"
        );
        assert!(
            why.contains("P_max by 7.00 dB") && !why.contains("T_max"),
            "{why}"
        );
    }
}
