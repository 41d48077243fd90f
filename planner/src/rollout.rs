//! Running a planner through the environment: [`run_mission`] and what it records
//! ([`MissionLog`]).

use serde::Serialize;

use crate::channel::ChannelModel;
use crate::env::{EnvError, MissionEnv};
use crate::mission::Planner;
use crate::scenario::World;
use crate::trajectory::{Trajectory, TrajectoryPoint};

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

/// The ideal dry run (`ckmpilot plan --engine mdp`): `planner` flies `world`'s mission in the
/// environment over its planning channel, the ground truth deciding what is delivered.
pub fn dry_run(
    world: &World,
    planning: std::sync::Arc<dyn ChannelModel>,
    planner: &mut dyn Planner,
) -> Result<MissionLog, EnvError> {
    let mut env = MissionEnv::new(world, planning, world.scenario.env)?
        .with_delivery_channel(std::sync::Arc::new(world.truth.clone()));
    run_mission(&mut env, planner)
}

/// Runs `planner` through `env` from its current state until the episode ends, with the
/// target rule the planner asks for, if it asks ([`Planner::target_rule`]).
pub fn run_mission<C: ChannelModel>(
    env: &mut MissionEnv<C>,
    planner: &mut dyn Planner,
) -> Result<MissionLog, EnvError> {
    if let Some(rule) = planner.target_rule()
        && rule != env.target_rule()
    {
        env.set_target_rule(rule);
    }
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
        let action = planner.act(&env.planner_input(&obs));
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
    use crate::manoeuvre::fly_towards;
    use crate::mission::{ACTION_DIM, PlannerInput};
    use crate::scenario::Scenario;
    use nalgebra::Vector3;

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
