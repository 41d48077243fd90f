//! Running a planner through the environment: [`run_mission`] and what it records
//! ([`MissionLog`]).

use serde::Serialize;

use crate::channel::ChannelModel;
use crate::env::{EnvError, MissionEnv};
use crate::manoeuvre::fly_towards;
use crate::mission::{ACTION_DIM, Planner, PlannerInput};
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

/// The action flown for `planner` at `input`: the return leg ([`fly_towards`] the start) where
/// a fixed rule flies it ([`Planner::returns_home`], a learned policy's automatic or early
/// return), else the planner's own. The onboard controller makes the same choice with its own
/// braked return phase.
pub fn planned_action(planner: &mut dyn Planner, input: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
    if planner.returns_home(input) {
        fly_towards(input.state, &input.params.start_enu_m, input.params)
    } else {
        planner.act(input)
    }
}

/// Runs `planner` through `env` from its current state until the episode ends, with the
/// target rule the planner asks for, if it asks ([`Planner::target_rule`]), and the visits it
/// planned for it, if it did ([`Planner::planned_visits`]; the stops target needs them).
pub fn run_mission<C: ChannelModel>(
    env: &mut MissionEnv<C>,
    planner: &mut dyn Planner,
) -> Result<MissionLog, EnvError> {
    if let Some(visits) = planner.planned_visits() {
        env.set_visits(visits.clone())?;
    } else if let Some(rule) = planner.target_rule()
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
        let action = planned_action(planner, &env.planner_input(&obs));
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
    use crate::homeward::way_home_finishes;
    use crate::kinematics::UavState;
    use crate::mission::{MissionParams, Visits};
    use crate::policy_actions::PolicyActions;
    use crate::policy_driver::PolicyDriver;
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

    /// A learned policy as the evaluation runs it: a fixed raw action through its driver.
    struct Fixed(PolicyDriver, [f64; ACTION_DIM]);
    impl Planner for Fixed {
        fn name(&self) -> &str {
            "fixed"
        }
        fn act(&mut self, i: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
            self.0.act(&self.1, i)
        }
        fn returns_home(&mut self, i: &PlannerInput<'_>) -> bool {
            self.0.returns_home(i)
        }
    }

    /// With the early return the runner flies home exactly where the way home delivers the
    /// rest (and only then, while GUs are unfinished); without a channel to ask, never; the
    /// driver itself never does.
    #[test]
    fn the_early_return_flies_home_where_the_way_home_delivers_the_rest() {
        let world = Scenario::paper().build().expect("world");
        let p = MissionParams::from_world(&world);
        let ch = world.a2g_channel();
        let gus = [Vector3::new(300.0, 300.0, 1.5)];
        let state = UavState::at_rest(Vector3::new(800.0, 600.0, 200.0));
        let actions = PolicyActions {
            early_return_margin_db: Some(3.0),
            stall_rescue_s: None,
            ..PolicyActions::default()
        };
        let home = fly_towards(&state, &p.start_enu_m, &p);
        let raw = [0.3, 0.5, 0.0, 0.2];
        let mut seen = [false; 2];
        for missing in [1e5, 1e7, 1e8, 1e9, 1e10] {
            let delivered = [p.payload_bits - missing];
            let input = |way_home| PlannerInput {
                obs: &[],
                state: &state,
                t_s: 10.0,
                gus_enu_m: &gus,
                delivered_bits: &delivered,
                params: &p,
                commanded_vel_enu_mps: None,
                visits: &Visits::Nearest,
                way_home,
            };
            let finishes = way_home_finishes(&p, &state, &gus, &delivered, &ch, 3.0, 25.0);
            seen[usize::from(finishes)] = true;
            let mut policy = Fixed(PolicyDriver::new(actions), raw);
            let a = planned_action(&mut policy, &input(Some((&ch, 25.0))));
            assert_eq!(a == home, finishes, "missing {missing} bits");
            assert_ne!(
                policy.act(&input(Some((&ch, 25.0)))),
                home,
                "the driver flies the policy"
            );
            let mut policy = Fixed(PolicyDriver::new(actions), raw);
            assert_ne!(
                planned_action(&mut policy, &input(None)),
                home,
                "no channel: the policy flies"
            );
            let off = PolicyActions {
                early_return_margin_db: None,
                ..actions
            };
            let mut policy = Fixed(PolicyDriver::new(off), raw);
            assert_ne!(
                planned_action(&mut policy, &input(Some((&ch, 25.0)))),
                home,
                "off: the policy flies"
            );
        }
        assert_eq!(seen, [true, true], "both answers occur");
    }

    /// Once the early return has handed the mission back, the way home is not asked again until
    /// more data is delivered: no home-and-back every other step where the channel's promise
    /// keeps falling short. A new mission (the clock going back) starts afresh.
    #[test]
    fn the_early_return_waits_for_new_data_after_handing_the_mission_back() {
        let world = Scenario::paper().build().expect("world");
        let p = MissionParams::from_world(&world);
        let ch = world.a2g_channel();
        let gus = [Vector3::new(100.0, 900.0, 1.5)];
        let near = UavState::at_rest(Vector3::new(110.0, 890.0, 200.0));
        let far = UavState::at_rest(Vector3::new(950.0, 50.0, 200.0));
        let actions = PolicyActions {
            early_return_margin_db: Some(3.0),
            stall_rescue_s: None,
            ..PolicyActions::default()
        };
        let finishes = |s: &UavState, missing: f64| {
            way_home_finishes(&p, s, &gus, &[p.payload_bits - missing], &ch, 3.0, 25.0)
        };
        let missing = (0..40)
            .map(|k| 1e5 * 1.3f64.powi(k))
            .find(|m| finishes(&near, *m) && !finishes(&far, *m))
            .expect("a rest the way home delivers from near the GU and not from afar");
        let mut driver = PolicyDriver::new(actions);
        let mut ask = |state: &UavState, t_s: f64, delivered: f64| {
            let delivered = [delivered];
            let input = PlannerInput {
                obs: &[],
                state,
                t_s,
                gus_enu_m: &gus,
                delivered_bits: &delivered,
                params: &p,
                commanded_vel_enu_mps: None,
                visits: &Visits::Nearest,
                way_home: Some((&ch, 25.0)),
            };
            (driver.returns_home(&input), actions.returns_home(&input))
        };
        let d = p.payload_bits - missing;
        assert_eq!(
            ask(&near, 10.0, d),
            (true, true),
            "the way home finishes: home"
        );
        assert_eq!(
            ask(&far, 11.0, d),
            (false, false),
            "it falls short: handed back"
        );
        assert_eq!(
            ask(&near, 12.0, d),
            (false, true),
            "not asked again without new data, where the card's rule alone would say home"
        );
        assert_eq!(
            ask(&near, 13.0, d + 1.0),
            (true, true),
            "new data: asked again"
        );
        assert_eq!(ask(&far, 14.0, d + 1.0), (false, false));
        assert_eq!(
            ask(&near, 0.0, d + 1.0),
            (true, true),
            "a new mission starts afresh"
        );
    }
}
