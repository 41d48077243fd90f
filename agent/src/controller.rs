//! The mission controller: a plain `step(view) -> output` with no I/O, run once per planner step
//! by the control loop (and by tests and the benchmark directly).
//!
//! Each step it rebuilds the UAV state from telemetry, asks the planning channel (the CKM, in one
//! batched call for every GU) for the loss at the current position, builds the same observation
//! the training environment builds ([`planner::obs::build_observation`]), asks the planner for an
//! action in [−1, 1]^4 and turns speed + heading + pitch into a velocity through the DCM
//! (`v = C_BN·(V, 0, 0)`). Once every GU has its payload (or, for a policy with the early
//! return, once the way home is predicted to deliver the rest) it flies back to the start
//! ([`MissionController::home_target`], [`planner::manoeuvre::fly_towards`], braked the
//! supervisor's way) and reports `Arrived` once back at the start
//! ([`planner::mission::is_home`]) and slower than [`ARRIVED_MAX_SPEED_MPS`].

use std::sync::Arc;

use nalgebra::Vector3;
use serde::Serialize;

use planner::channel::ChannelModel;
use planner::env::EnvConfig;
use planner::kinematics::{UavState, heading_pitch_of};
use planner::manoeuvre::{fly_towards, hover};
use planner::mission::{
    ACTION_DIM, MissionParams, Planner, PlannerInput, Visits, gu_finished, is_home, map_action,
};
use planner::obs::{ObsInput, ObsSpec, build_observation};
use planner::planners::closed_tour::visits_for;
use planner::policy_actions::{FenceKeepOut, FenceRule, limit_velocity_change};

use crate::supervisor::Setpoint;

/// Where the mission is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Delivering payloads: the planner flies.
    Serving,
    /// Every payload delivered (or T_max reached, or a learned policy's early return: the way
    /// home is predicted to deliver the rest): flying back to the start.
    Returning,
    /// Back within the return radius.
    Arrived,
}

/// What telemetry says about the UAV, in the scenario's ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleView {
    /// Mission time: seconds since the mission (not the flight) started.
    pub t_s: f64,
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_mps: Vector3<f64>,
}

/// What the radio delivered in the last interval.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DeliveryReport {
    pub delivered_bits: Vec<f64>,
    pub associated: Vec<bool>,
}

/// One step's result.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    pub phase: Phase,
    /// The planner's raw action (what the supervisor validates).
    pub action: [f64; ACTION_DIM],
    pub setpoint: Setpoint,
}

/// Below this speed the heading and pitch of the velocity are noise: keep the last pitch and
/// the last commanded heading.
const MIN_SPEED_FOR_ATTITUDE_MPS: f64 = 0.5;

/// Back at the start ([`planner::mission::is_home`]) and slower than this counts as arrived:
/// the vehicle can be handed to the finish (land or RTL) without overshooting the start.
pub const ARRIVED_MAX_SPEED_MPS: f64 = 1.0;

pub struct MissionController {
    planner: Box<dyn Planner>,
    channel: Arc<dyn ChannelModel>,
    params: MissionParams,
    env: EnvConfig,
    spec: ObsSpec,
    /// What the planner's target rule picks the target by, planned at the start.
    visits: Visits,
    gus: Vec<Vector3<f64>>,
    delivered: Vec<f64>,
    /// Mission time each GU last acknowledged data (the observation's `target_idle`), s.
    last_progress_s: Vec<f64>,
    /// GUs that acknowledged data since the last step.
    progressed: Vec<bool>,
    associated: Vec<bool>,
    loss_db: Vec<f64>,
    obs: Vec<f32>,
    last_tx_dbm: f64,
    heading_rad: f64,
    pitch_rad: f64,
    phase: Phase,
    steps: u64,
    /// The supervisor's fence margin and lag, which the way home brakes by.
    keep_out: FenceKeepOut,
    /// The velocity of the last setpoint the supervisor passed ([`MissionController::ruled`]).
    commanded_vel_enu_mps: Option<Vector3<f64>>,
}

impl std::fmt::Debug for MissionController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MissionController")
            .field("planner", &self.planner.name())
            .field("channel", &self.channel.name())
            .field("phase", &self.phase)
            .field("delivered", &self.delivered)
            .finish_non_exhaustive()
    }
}

impl MissionController {
    pub fn new(
        planner: Box<dyn Planner>,
        channel: Arc<dyn ChannelModel>,
        params: MissionParams,
        env: EnvConfig,
        gus_enu_m: Vec<Vector3<f64>>,
    ) -> Self {
        let n = gus_enu_m.len();
        // The observation the planner was trained on: its target rule, and what that rule
        // picks the target by, planned now (as the environment does at reset).
        // The stops target's plan asks the planning channel about every candidate stop.
        let visits = match planner.planned_visits() {
            Some(v) => v.clone(),
            None => {
                let rule = planner.target_rule().unwrap_or_default();
                visits_for(rule, &params, &gus_enu_m, channel.as_ref())
            }
        };
        let spec = ObsSpec::with_target(env.max_gus, visits.rule());
        MissionController {
            planner,
            channel,
            last_tx_dbm: params.p_max_dbm,
            params,
            env,
            obs: vec![0.0; spec.dim()],
            spec,
            visits,
            gus: gus_enu_m,
            delivered: vec![0.0; n],
            last_progress_s: vec![0.0; n],
            progressed: vec![false; n],
            associated: vec![false; n],
            loss_db: vec![0.0; n],
            heading_rad: 0.0,
            pitch_rad: 0.0,
            phase: Phase::Serving,
            steps: 0,
            keep_out: FenceKeepOut::ONBOARD,
            commanded_vel_enu_mps: None,
        }
    }

    /// The supervisor's fence margin and response lag (default [`FenceKeepOut::ONBOARD`]), which
    /// the way home brakes by, and the planner too if it brakes the supervisor's way
    /// ([`Planner::supervised_by`]), so that the supervisor has nothing to clamp.
    pub fn with_keep_out(mut self, keep_out: FenceKeepOut) -> Self {
        self.keep_out = keep_out;
        self.planner.supervised_by(keep_out);
        self
    }

    /// The setpoint the supervisor passed for the last step: the next step's velocity change
    /// is limited from it, as the supervisor limits it.
    pub fn ruled(&mut self, setpoint: &Setpoint) {
        self.commanded_vel_enu_mps = Some(setpoint.vel_enu_mps);
    }

    /// Where the way home ends: the start moved into the fence less the supervisor's margin.
    /// A start on a wall (the paper's is on a corner of the box, at H_min) cannot be reached:
    /// the supervisor lets the UAV near that wall ever slower and the approach never ends.
    /// The point is within `√3·margin` of the start (3.5 m for the default 2 m margin, inside
    /// the scenarios' return radius; a test pins that it counts as home).
    pub fn home_target(&self) -> Vector3<f64> {
        self.params
            .fence
            .inset(self.keep_out.margin_m)
            .clamp(&self.params.start_enu_m)
    }

    /// The way home: [`fly_towards`] the [`home_target`](Self::home_target), its velocity moved
    /// by at most a_max·dt as a vector and braked for the fence by the supervisor's rule
    /// ([`limit_velocity_change`] with the keep-out), so the supervisor passes it unclamped.
    fn return_action(&self, state: &UavState) -> [f64; ACTION_DIM] {
        let p = &self.params;
        let rule = FenceRule::KeepOut(self.keep_out);
        let home = fly_towards(state, &self.home_target(), p);
        limit_velocity_change(&home, state, self.commanded_vel_enu_mps, p, Some(rule))
    }

    /// Goes on from a journaled mission: `delivered_bits` already acknowledged (clamped to the
    /// payload; a finished GU stays finished and is never served again), `t_s` into the mission.
    pub fn resume(&mut self, delivered_bits: &[f64], t_s: f64) {
        for (d, j) in self.delivered.iter_mut().zip(delivered_bits) {
            if j.is_finite() {
                *d = j.clamp(0.0, self.params.payload_bits);
            }
        }
        self.last_progress_s.fill(t_s.max(0.0));
        // The stops the journal does not record: the leading ones with nothing pending.
        self.visits
            .resume(&self.delivered, self.params.payload_bits);
    }

    /// The planner's name.
    pub fn planner_name(&self) -> &str {
        self.planner.name()
    }

    pub fn gus(&self) -> &[Vector3<f64>] {
        &self.gus
    }

    pub fn delivered_bits(&self) -> &[f64] {
        &self.delivered
    }

    pub fn associated(&self) -> &[bool] {
        &self.associated
    }

    /// The planning channel's loss to each GU at the last step, dB.
    pub fn loss_db(&self) -> &[f64] {
        &self.loss_db
    }

    /// GUs whose payload is complete.
    pub fn gus_done(&self) -> usize {
        self.delivered
            .iter()
            .filter(|d| gu_finished(**d, self.params.payload_bits))
            .count()
    }

    /// Adds what the radio delivered (acknowledged bits) in the interval that just ended.
    pub fn record_delivery(&mut self, report: &DeliveryReport) {
        for ((d, b), p) in self
            .delivered
            .iter_mut()
            .zip(&report.delivered_bits)
            .zip(&mut self.progressed)
        {
            if b.is_finite() && *b > 0.0 {
                *d = (*d + b).min(self.params.payload_bits);
                *p = true;
            }
        }
        if report.associated.len() == self.associated.len() {
            self.associated.clone_from(&report.associated);
        }
    }

    /// The UAV state the planner sees, from telemetry: speed and the velocity's direction as
    /// heading and pitch (pitch is nose-down positive, so a climb is negative).
    fn uav_state(&mut self, view: &VehicleView) -> UavState {
        let v = view.vel_enu_mps;
        let speed = v.norm();
        if speed >= MIN_SPEED_FOR_ATTITUDE_MPS {
            let (heading, pitch) = heading_pitch_of(&v);
            if v.xy().norm() >= MIN_SPEED_FOR_ATTITUDE_MPS {
                self.heading_rad = heading;
            }
            self.pitch_rad = pitch;
        }
        UavState {
            pos_enu_m: view.pos_enu_m,
            speed_mps: speed.min(self.params.limits.v_max_mps),
            roll_rad: 0.0,
            pitch_rad: self.pitch_rad,
            yaw_rad: self.heading_rad,
        }
    }

    /// One planner step at `view`.
    pub fn step(&mut self, view: &VehicleView) -> StepOutput {
        self.steps += 1;
        let state = self.uav_state(view);
        // Deliveries of the interval that just ended count at its end, as in the environment.
        for (last, p) in self.last_progress_s.iter_mut().zip(&mut self.progressed) {
            if std::mem::take(p) {
                *last = view.t_s;
            }
        }
        self.channel
            .loss_db_batch(&view.pos_enu_m, &self.gus, &mut self.loss_db);
        // The stops target passes the stops it is done with, as the environment does.
        self.visits
            .advance(&view.pos_enu_m, &self.delivered, self.params.payload_bits);
        let all_done = self.gus_done() == self.gus.len();
        let home = is_home(
            &view.pos_enu_m,
            &self.params.start_enu_m,
            self.env.return_radius_m,
        );
        let timed_out = view.t_s >= self.params.t_max_s;
        // What the planner is given this step; the observation is filled in only if it flies.
        let input = PlannerInput {
            obs: &[],
            state: &state,
            t_s: view.t_s,
            gus_enu_m: &self.gus,
            delivered_bits: &self.delivered,
            params: &self.params,
            commanded_vel_enu_mps: self.commanded_vel_enu_mps,
            visits: &self.visits,
            way_home: Some((self.channel.as_ref(), self.env.return_radius_m)),
        };
        // A learned policy's early return: the way home is predicted to deliver the rest. Asked
        // again on the way, so the policy gets the mission back where the data falls short
        // (and at the start, where there is no way home left to deliver on), and after such a
        // hand-back not again until more data is delivered (the planner remembers). The one
        // place onboard this is asked, at most once per step: the planner's own `act` does not
        // ask again.
        let early = !all_done && !timed_out && self.planner.returns_home(&input);
        if self.phase == Phase::Serving && (all_done || timed_out || early) {
            self.phase = Phase::Returning;
        } else if self.phase == Phase::Returning && !(all_done || timed_out || early) {
            self.phase = Phase::Serving;
        }
        if self.phase == Phase::Returning && home && view.vel_enu_mps.norm() < ARRIVED_MAX_SPEED_MPS
        {
            self.phase = Phase::Arrived;
        }
        let action = match self.phase {
            Phase::Serving => {
                build_observation(
                    &ObsInput {
                        spec: self.spec,
                        params: &self.params,
                        state: &state,
                        t_s: view.t_s,
                        gus_enu_m: &self.gus,
                        delivered_bits: &self.delivered,
                        last_progress_s: &self.last_progress_s,
                        loss_db: &self.loss_db,
                        associated: &self.associated,
                        last_tx_dbm: self.last_tx_dbm,
                        visits: &self.visits,
                    },
                    &mut self.obs,
                );
                self.planner.act(&PlannerInput {
                    obs: &self.obs,
                    ..input
                })
            }
            Phase::Returning => self.return_action(&state),
            Phase::Arrived => hover(&state),
        };
        let act = map_action(
            &action,
            self.params.limits.v_max_mps,
            self.params.p_max_dbm,
            self.env.power_range_db,
        );
        let dir = UavState {
            speed_mps: act.speed_mps,
            pitch_rad: act.pitch_rad,
            yaw_rad: act.heading_rad,
            ..state
        };
        // The raw action may be NaN; map_action zeroes that, but the supervisor must see it.
        let setpoint = if action.iter().all(|a| a.is_finite()) {
            Setpoint {
                vel_enu_mps: dir.vel_enu_mps(),
                heading_enu_rad: act.heading_rad,
                tx_power_dbm: act.tx_power_dbm,
            }
        } else {
            Setpoint {
                vel_enu_mps: Vector3::repeat(f64::NAN),
                heading_enu_rad: f64::NAN,
                tx_power_dbm: f64::NAN,
            }
        };
        if setpoint.tx_power_dbm.is_finite() {
            self.last_tx_dbm = setpoint.tx_power_dbm;
        }
        // Too slow for the velocity to show a direction, the heading is the last one commanded,
        // as in the planner's kinematics (a relative-heading policy turns from it).
        if setpoint.heading_enu_rad.is_finite() {
            self.heading_rad = setpoint.heading_enu_rad;
        }
        StepOutput {
            phase: self.phase,
            action,
            setpoint,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::channel::A2gChannel;
    use planner::mission::TargetRule;
    use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
    use planner::scenario::Scenario;

    fn controller() -> (MissionController, MissionParams) {
        let world = Scenario::paper().build().expect("world");
        let ch: Arc<dyn ChannelModel> = Arc::new(A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        });
        let params = MissionParams::from_world(&world);
        let planner = HeuristicPlanner::plan(
            &params,
            &world.gus_enu_m,
            ch.as_ref(),
            HeuristicConfig::default(),
        );
        (
            MissionController::new(
                Box::new(planner),
                ch,
                params.clone(),
                world.scenario.env,
                world.gus_enu_m.clone(),
            ),
            params,
        )
    }

    /// A planner that always asks for the same action.
    struct Fixed([f64; ACTION_DIM]);

    impl Planner for Fixed {
        fn name(&self) -> &str {
            "fixed"
        }
        fn act(&mut self, _: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
            self.0
        }
    }

    /// A planner trained with the target rule `.0` that keeps the observation it is given.
    struct Recorder(TargetRule, Arc<std::sync::Mutex<Vec<f32>>>);

    impl Planner for Recorder {
        fn name(&self) -> &str {
            "recorder"
        }
        fn target_rule(&self) -> Option<TargetRule> {
            Some(self.0)
        }
        fn act(&mut self, i: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
            if let Ok(mut seen) = self.1.lock() {
                *seen = i.obs.to_vec();
            }
            [-1.0, 0.0, 0.0, 1.0]
        }
    }

    #[test]
    fn a_stops_target_planner_is_given_the_closed_tours_stops_as_the_environment_plans_them() {
        use planner::env::{MissionEnv, PlannedLayout};
        let world = Scenario::paper().build().expect("world");
        let a2g: Arc<dyn ChannelModel> = Arc::new(world.a2g_channel());
        let params = MissionParams::from_world(&world);
        let gus = world.gus_enu_m.clone();
        let visits = planner::planners::closed_tour::visits_for(
            TargetRule::Stops,
            &params,
            &gus,
            a2g.as_ref(),
        );
        let observe = |visits: Option<planner::mission::Visits>| {
            let mut env = MissionEnv::new(&world, a2g.clone(), world.scenario.env).expect("env");
            env.reset_planned(PlannedLayout {
                gus_enu_m: gus.clone(),
                visits,
            })
            .expect("reset");
            let mut obs = vec![0.0; env.spec().dim()];
            env.observe(&mut obs);
            obs
        };
        let seen = Arc::new(std::sync::Mutex::new(vec![]));
        let mut c = MissionController::new(
            Box::new(Recorder(TargetRule::Stops, seen.clone())),
            a2g.clone(),
            params.clone(),
            world.scenario.env,
            gus.clone(),
        );
        assert_eq!(
            c.visits, visits,
            "planned at the start with the planning channel"
        );
        c.step(&VehicleView {
            t_s: 0.0,
            pos_enu_m: params.start_enu_m,
            vel_enu_mps: Vector3::zeros(),
        });
        let got = seen.lock().expect("lock").clone();
        assert_eq!(got, observe(Some(visits)));
        assert_ne!(got, observe(None), "the stop is not the nearest GU");
    }

    #[test]
    fn a_tour_target_planner_sees_the_training_environments_observation() {
        use planner::env::MissionEnv;
        let world = Scenario::paper().build().expect("world");
        let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
        let params = MissionParams::from_world(&world);
        let observe = |gus: &[Vector3<f64>], rule| {
            let mut env = MissionEnv::new(&world, truth.clone(), world.scenario.env)
                .expect("env")
                .with_target_rule(rule);
            env.reset(gus.to_vec()).expect("reset");
            let mut obs = vec![0.0; env.spec().dim()];
            env.observe(&mut obs);
            obs
        };
        // A layout whose tour does not start at the nearest GU, so the rules differ at once.
        let gus = planner::layouts::held_out(&world, 50, 1)
            .expect("layouts")
            .into_iter()
            .find(|g| observe(g, TargetRule::Tour) != observe(g, TargetRule::Nearest))
            .expect("a layout that tells the rules apart");
        let seen = Arc::new(std::sync::Mutex::new(vec![]));
        let mut c = MissionController::new(
            Box::new(Recorder(TargetRule::Tour, seen.clone())),
            truth.clone(),
            params.clone(),
            world.scenario.env,
            gus.clone(),
        );
        c.step(&VehicleView {
            t_s: 0.0,
            pos_enu_m: params.start_enu_m,
            vel_enu_mps: Vector3::zeros(),
        });
        let got = seen.lock().expect("lock").clone();
        assert_eq!(got, observe(&gus, TargetRule::Tour));
    }

    /// A planner that keeps what it was given to rehearse the way home with.
    struct WayHomeRecorder(Arc<std::sync::Mutex<Option<(String, f64)>>>);

    impl Planner for WayHomeRecorder {
        fn name(&self) -> &str {
            "way-home-recorder"
        }
        fn act(&mut self, i: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
            if let Ok(mut seen) = self.0.lock() {
                *seen = i.way_home.map(|(c, r)| (c.name().to_owned(), r));
            }
            [-1.0, 0.0, 0.0, 1.0]
        }
    }

    /// The early return asks the onboard CKM with the mission's return radius, as in training.
    #[test]
    fn the_planner_may_rehearse_the_way_home_with_the_onboard_channel() {
        let (c, p) = controller();
        let seen = Arc::new(std::sync::Mutex::new(None));
        let mut c = MissionController {
            planner: Box::new(WayHomeRecorder(seen.clone())),
            ..c
        };
        c.step(&VehicleView {
            t_s: 0.0,
            pos_enu_m: p.start_enu_m,
            vel_enu_mps: Vector3::zeros(),
        });
        let radius_m = c.env.return_radius_m;
        assert_eq!(*seen.lock().expect("lock"), Some(("a2g".into(), radius_m)));
    }

    /// A planner whose early return is switched from outside.
    struct Early(Arc<std::sync::atomic::AtomicBool>);

    impl Planner for Early {
        fn name(&self) -> &str {
            "early"
        }
        fn act(&mut self, _: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
            [0.0, 0.0, 0.0, 1.0]
        }
        fn returns_home(&mut self, _: &PlannerInput<'_>) -> bool {
            self.0.load(std::sync::atomic::Ordering::Relaxed)
        }
    }

    /// The early return flies the controller's own way home, and gives the mission back to the
    /// planner when the prediction no longer holds (never at the start with data missing).
    #[test]
    fn the_early_return_flies_home_and_gives_the_mission_back_when_it_falls_short() {
        let (c, p) = controller();
        let flag = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut c = MissionController {
            planner: Box::new(Early(flag.clone())),
            ..c
        };
        let away = Vector3::new(600.0, 400.0, 200.0);
        let mut step = |early: bool, t_s: f64| {
            flag.store(early, std::sync::atomic::Ordering::Relaxed);
            c.step(&VehicleView {
                t_s,
                pos_enu_m: away,
                vel_enu_mps: Vector3::zeros(),
            })
        };
        assert_eq!(step(false, 0.0).phase, Phase::Serving);
        let out = step(true, 1.0);
        assert_eq!(out.phase, Phase::Returning);
        assert_ne!(
            out.action,
            [0.0, 0.0, 0.0, 1.0],
            "the way home, not the planner"
        );
        assert!(out.setpoint.vel_enu_mps.dot(&(p.start_enu_m - away)) > 0.0);
        assert_eq!(step(true, 2.0).phase, Phase::Returning);
        assert_eq!(step(false, 3.0).phase, Phase::Serving);
    }

    #[test]
    fn the_setpoint_is_the_dcm_velocity_of_the_action() {
        let (c, p) = controller();
        let mut c = MissionController {
            // Half speed, heading north (ENU π/2), pitch −30° (nose up: a climb).
            planner: Box::new(Fixed([0.0, 0.5, -1.0 / 3.0, 1.0])),
            ..c
        };
        let out = c.step(&VehicleView {
            t_s: 0.0,
            pos_enu_m: p.start_enu_m,
            vel_enu_mps: Vector3::zeros(),
        });
        assert_eq!(out.phase, Phase::Serving);
        let v_half = p.limits.v_max_mps / 2.0;
        let want = Vector3::new(0.0, v_half * 30f64.to_radians().cos(), v_half * 0.5);
        let v = out.setpoint.vel_enu_mps;
        assert!((v - want).norm() < 1e-9, "{v:?} vs {want:?}");
        assert!((out.setpoint.heading_enu_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(c.loss_db().iter().all(|l| l.is_finite() && *l > 0.0));
    }

    #[test]
    fn delivered_payloads_send_it_home() {
        let (mut c, p) = controller();
        let n = c.gus().len();
        c.record_delivery(&DeliveryReport {
            delivered_bits: vec![p.payload_bits * 2.0; n],
            associated: vec![false; n],
        });
        assert_eq!(c.gus_done(), n);
        let away = p.start_enu_m + Vector3::new(300.0, 400.0, 0.0);
        let out = c.step(&VehicleView {
            t_s: 10.0,
            pos_enu_m: away,
            vel_enu_mps: Vector3::zeros(),
        });
        assert_eq!(out.phase, Phase::Returning);
        let dir = out.setpoint.vel_enu_mps.normalize();
        let want = (c.home_target() - away).normalize();
        assert!((dir - want).norm() < 1e-6, "{dir:?} vs {want:?}");
        let home = c.step(&VehicleView {
            t_s: 30.0,
            pos_enu_m: p.start_enu_m,
            vel_enu_mps: Vector3::zeros(),
        });
        assert_eq!(home.phase, Phase::Arrived);
        assert_eq!(home.setpoint.vel_enu_mps.norm(), 0.0);
    }

    /// The way home, flown by a vehicle that tracks its setpoints exactly, passes the flight's
    /// supervisor without a clamp (before, aiming at the paper's start on a corner of the fence
    /// was clamped for the fence on every one of its last seven steps) and ends at home, slow.
    #[test]
    fn the_way_home_passes_the_supervisor_unclamped_and_arrives() {
        use crate::fly::FlyConfig;
        use crate::supervisor::{Clamps, Supervisor, Verdict, keep_out_of};
        let (c, p) = controller();
        let env = c.env;
        let mut sup = Supervisor::new(FlyConfig::default().supervisor(&p, &env));
        let mut c = c.with_keep_out(keep_out_of(sup.config()));
        let target = c.home_target();
        assert!(is_home(&target, &p.start_enu_m, env.return_radius_m));
        assert!(p.fence.inset(sup.config().margin_m).contains(&target));
        let n = c.gus().len();
        c.record_delivery(&DeliveryReport {
            delivered_bits: vec![p.payload_bits; n],
            associated: vec![false; n],
        });
        // Far out and flying away from home.
        let (mut pos, mut vel) = (
            Vector3::new(700.0, 650.0, 700.0),
            Vector3::new(20.0, 35.0, 8.0),
        );
        sup.reset_to(vel);
        let mut t_s = 0.0;
        let arrived = loop {
            let out = c.step(&VehicleView {
                t_s,
                pos_enu_m: pos,
                vel_enu_mps: vel,
            });
            if out.phase == Phase::Arrived {
                break t_s;
            }
            assert_eq!(out.phase, Phase::Returning);
            let Verdict::Fly(sp, clamps) =
                sup.check(&out.action, &out.setpoint, &pos, &vel, p.dt_s)
            else {
                panic!("held at {t_s} s");
            };
            assert_eq!(
                clamps,
                Clamps::default(),
                "at {t_s} s, {pos:?} {vel:?} → {sp:?}"
            );
            pos += sp.vel_enu_mps * p.dt_s;
            vel = sp.vel_enu_mps;
            t_s += p.dt_s;
            assert!(t_s < 120.0, "still flying at {pos:?}");
        };
        assert!(is_home(&pos, &p.start_enu_m, env.return_radius_m));
        // The straight line is 1,140 m: 23 s at V_max, plus turning round and braking.
        assert!(arrived <= 40.0, "arrived after {arrived} s");
    }
}
