//! The flight's sequence: connect → telemetry → EKF origin → take off → mission → land, and the
//! report. Each stage is one method; `run` strings them together.

use nalgebra::Vector3;
use tokio::time::{Duration, Instant};

use planner::env::EnvConfig;
use planner::geodesy::{GeoPoint, LocalFrame};
use planner::kinematics::max_approach_speed_mps;
use planner::mission::{MissionParams, gu_finished};

use crate::flavour::{Flavour, Mode};
use crate::frame::{LocalNed, heading_enu_rad};
use crate::link::VehicleLink;
use crate::mavmsg;
use crate::supervisor::{Setpoint, Supervisor, Verdict};

use super::authority::Authority;
use super::config::{Finish, Mission};
use super::error::FlyError;
use super::event::FlightEvent;
use super::flight::{Flight, JournalLine};
use super::report::{FlightReport, Outcome, landed_outcome};
use super::tasks::spawn_io;

/// What the landed flight's outcome is judged by ([`landed_outcome`]).
struct LandedRule {
    delivered_bits: Vec<f64>,
    params: MissionParams,
    return_radius_m: f64,
    arrived_at: Option<f64>,
}

/// Period of the takeoff loop (and of the PX4 pre-stream), s.
const CLIMB_STEP_S: f64 = 0.1;
/// PARAM_REQUEST_READs per parameter before it counts as unanswered.
const PARAM_ATTEMPTS: u32 = 2;
/// A climb of this much shows a NAV_TAKEOFF was accepted (its ACK may be lost), m.
const TAKEOFF_SEEN_M: f32 = 1.0;
/// How long the readiness wait listens for GPS_RAW_INT and SYS_STATUS before taking their
/// absence as "not reported", s.
const STATUS_GRACE_S: f64 = 3.0;
/// H_min counts as reached this far below it, m.
const CLIMB_REACHED_M: f64 = 0.5;

/// Telemetry requested from the autopilot besides LOCAL_POSITION_NED: (message id, Hz).
const TELEMETRY: [(u32, f64); 5] = [
    (mavmsg::ID_ATTITUDE, 10.0),
    (mavmsg::ID_GLOBAL_POSITION_INT, 5.0),
    (mavmsg::ID_HOME_POSITION, 0.5),
    (mavmsg::ID_SYS_STATUS, 1.0),
    (mavmsg::ID_GPS_RAW_INT, 1.0),
];

/// Where the takeoff left the flight.
enum Climbed {
    /// At H_min; the supervisor's last ruling (PX4's climb), if any.
    Up {
        sup: Box<Supervisor>,
        last_check: Option<Instant>,
    },
    /// Someone else took over during the climb.
    Yielded,
}

impl<L: VehicleLink> Flight<L> {
    /// The whole flight.
    pub async fn run(&mut self, mut mission: Mission) -> Result<FlightReport, FlyError> {
        spawn_io(&mut self.tasks, &self.link, &self.shared, self.cfg);
        self.show("connecting", 0.0, 0, Vector3::zeros(), 0.0);
        let fl = self.connect().await?;
        self.request_telemetry().await?;
        let waiting_since = Instant::now();
        self.wait_ready(waiting_since, false).await?;
        self.airframe_limits(fl, &mission.params).await?;
        // (Only plain data of the mission is held across awaits: its planner and radio are not
        // `Sync`.)
        self.ekf_origin(mission.geo).await?;
        let resume = mission.resume.take();
        let (sup, last_check, resumed) = match &resume {
            Some(journal) => {
                let sup = self.take_over(fl, &mission.params, &mission.env).await?;
                let from = journal
                    .last
                    .as_ref()
                    .map(|s| (s.delivered_bits.clone(), s.resume_at_s()));
                (sup, None, from)
            }
            None => {
                let (here, t0) = self.start_position(mission.params.start_enu_m).await?;
                match self
                    .take_off(fl, &mission.params, &mission.env, here, t0)
                    .await?
                {
                    Climbed::Up { sup, last_check } => (*sup, last_check, None),
                    Climbed::Yielded => {
                        let r = self.report(None);
                        self.journal(JournalLine::End(r.outcome.to_string())).await;
                        return Ok(r);
                    }
                }
            }
        };
        let flown = self
            .mission_loop(&mut mission, sup, last_check, resumed)
            .await?;
        let rule = {
            let s = self.s();
            LandedRule {
                delivered_bits: s.record.delivered_bits.clone(),
                params: mission.params.clone(),
                return_radius_m: mission.env.return_radius_m,
                arrived_at: s.record.arrived_at,
            }
        };
        let outcome = self.finish(flown.outcome, rule).await?;
        let report = self.report(outcome);
        self.journal(JournalLine::End(report.outcome.to_string()))
            .await;
        Ok(report)
    }

    /// Stage 1: The autopilot's heartbeat, and its flavour checked against the one expected.
    async fn connect(&self) -> Result<Flavour, FlyError> {
        let cfg = self.cfg;
        if !self
            .wait_until(cfg.connect_timeout_s, |s| s.last_hb.is_some())
            .await
        {
            return Err(FlyError::NoHeartbeat(cfg.connect_timeout_s));
        }
        if cfg.autopilot_system_id.is_none() {
            // The first autopilot heard is taken only if it is the only one.
            self.sleep(cfg.autopilot_settle_s).await;
            let seen = self.s().autopilots_seen.clone();
            if seen.len() > 1 {
                return Err(FlyError::SeveralAutopilots(seen));
            }
        }
        let fl = self.s().flavour.unwrap_or(Flavour::Ardupilot);
        if let Some(want) = cfg.flavour
            && want != fl
        {
            return Err(FlyError::FlavourMismatch {
                expected: want,
                found: fl,
            });
        }
        Ok(fl)
    }

    /// Stage 2: Telemetry: SET_MESSAGE_INTERVAL for each message the flight reads. Each request
    /// is optional: the autopilot may stream the message already (its SRx_/default rates), and
    /// whether the position arrives is checked next ([`Self::start_position`]); a request that is
    /// refused or never acknowledged is an event, not a failure. The link's own failure is.
    async fn request_telemetry(&self) -> Result<(), FlyError> {
        let interval = |hz: f64| (1e6 / hz) as f32;
        let local = (mavmsg::ID_LOCAL_POSITION_NED, self.cfg.telemetry_hz);
        for (id, hz) in std::iter::once(local).chain(TELEMETRY) {
            let r = self
                .command(
                    mavmsg::CMD_SET_MESSAGE_INTERVAL,
                    [id as f32, interval(hz), 0.0, 0.0, 0.0, 0.0, 0.0],
                )
                .await;
            match r {
                Ok(()) => {}
                Err(FlyError::Link(e)) => return Err(FlyError::Link(e)),
                Err(e) => self.event(FlightEvent::OptionalRequestFailed {
                    what: format!("message {id} at {hz} Hz"),
                    why: e.to_string(),
                }),
            }
        }
        Ok(())
    }

    /// Stage 2b: The airframe's own limits (its autopilot's speed and acceleration parameters,
    /// [`Flavour::limit_params`]), read with PARAM_REQUEST_READ: a warning where they are below
    /// what the scenario asks, and the fence brakes by the lower acceleration from the start.
    /// An autopilot that does not answer (or another name) leaves the scenario's limits.
    async fn airframe_limits(&self, fl: Flavour, p: &MissionParams) -> Result<(), FlyError> {
        let scenario = [p.limits.v_max_mps, p.limits.a_max_mps2];
        let units = ["m/s", "m/s²"];
        for (k, (name, factor)) in fl.limit_params().into_iter().enumerate() {
            let mut value = None;
            for _ in 0..PARAM_ATTEMPTS {
                let target = self.s().target();
                self.link
                    .send(&mavmsg::param_request_read(target, name))
                    .await?;
                let mut got = None;
                self.wait_until(self.cfg.command_timeout_s, |s| {
                    got = s.params.iter().find(|(n, _)| n == name).map(|(_, v)| *v);
                    got.is_some()
                })
                .await;
                if got.is_some() {
                    value = got;
                    break;
                }
            }
            let Some(v) = value
                .map(|v| f64::from(v) * factor)
                .filter(|v| v.is_finite() && *v > 0.0)
            else {
                continue;
            };
            if k == 1 {
                self.s().airframe_a_max_mps2 = Some(v);
            }
            if v < scenario[k] {
                self.event(FlightEvent::AirframeSlower {
                    param: name.to_owned(),
                    airframe: v,
                    scenario: scenario[k],
                    unit: units[k].to_owned(),
                });
            }
        }
        Ok(())
    }

    /// Stage 3: The local frame: the autopilot's EKF origin, read or (if it has none) set to the
    /// scenario's `[geo]`.
    async fn ekf_origin(&self, geo: GeoPoint) -> Result<(), FlyError> {
        let cfg = self.cfg;
        let scenario_frame = LocalFrame::new(geo);
        // The reply can be lost like any message: ask again until it comes or is refused.
        let mut have_origin = false;
        let request = [
            mavmsg::ID_GPS_GLOBAL_ORIGIN as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        for _ in 0..cfg.command_attempts {
            match self
                .command_confirmed(mavmsg::CMD_REQUEST_MESSAGE, request, |s| s.origin.is_some())
                .await
            {
                Ok(()) => {
                    if self
                        .wait_until(cfg.command_timeout_s, |s| s.origin.is_some())
                        .await
                    {
                        have_origin = true;
                        break;
                    }
                }
                Err(FlyError::CommandFailed { .. }) => break,
                Err(e) => return Err(e),
            }
        }
        if !have_origin {
            self.event(FlightEvent::NoEkfOrigin);
            let target = self.s().target().0;
            let mut ok = false;
            for _ in 0..cfg.command_attempts {
                self.link
                    .send(&mavmsg::set_gps_global_origin(target, &geo))
                    .await?;
                if self
                    .wait_until(cfg.command_timeout_s, |s| s.origin.is_some())
                    .await
                {
                    ok = true;
                    break;
                }
            }
            if !ok {
                return Err(FlyError::Origin(
                    "SET_GPS_GLOBAL_ORIGIN was not answered with GPS_GLOBAL_ORIGIN".into(),
                ));
            }
        }
        let mut s = self.s();
        let origin = s.origin.unwrap_or(geo);
        s.frame = LocalNed::from_ekf_origin(&scenario_frame, &origin);
        let origin_enu_m = s.frame.origin_enu_m();
        s.event(FlightEvent::EkfOrigin { origin_enu_m });
        Ok(())
    }

    /// Waits (up to the ready timeout from `since`) until the autopilot is ready by
    /// [`super::ready::missing`] — a position estimate too with `position` — showing what it is
    /// waiting for; an autopilot that never says anything about GPS or pre-arm is not waited on.
    async fn wait_ready(&self, since: Instant, position: bool) -> Result<(), FlyError> {
        let end = since + Duration::from_secs_f64(self.cfg.ready_timeout_s);
        let mut shown = String::new();
        loop {
            let waited_s = (Instant::now() - since).as_secs_f64();
            let (missing, heard) = {
                let s = self.s();
                (
                    super::ready::missing(
                        s.gps_fix,
                        s.prearm_ok,
                        position.then_some(s.local.is_some()),
                    ),
                    s.gps_fix.is_some() && s.status_seen,
                )
            };
            // Until GPS_RAW_INT and SYS_STATUS have come (or a grace has passed: an autopilot
            // may not send them), silence is not readiness.
            if missing.is_empty() && (heard || waited_s >= STATUS_GRACE_S) {
                if waited_s > 0.5 {
                    self.event(FlightEvent::Ready { waited_s });
                }
                return Ok(());
            }
            let now = if missing.is_empty() {
                "its GPS and health reports".to_string()
            } else {
                missing.join(", ")
            };
            if Instant::now() >= end {
                return Err(FlyError::NotReady {
                    waited_s,
                    missing: now,
                });
            }
            if now != shown {
                tracing::info!("waiting for the autopilot: {now}");
                shown = now;
            }
            self.show("waiting", waited_s, 0, Vector3::zeros(), 0.0);
            self.sleep(0.5).await;
        }
    }

    /// The first position, which must be near the scenario's start, and when it was read.
    async fn start_position(
        &self,
        start_enu_m: Vector3<f64>,
    ) -> Result<(Vector3<f64>, Instant), FlyError> {
        self.wait_ready(Instant::now(), true).await?;
        let wait_s = self.cfg.position_timeout_s;
        if !self.wait_until(wait_s, |s| s.local.is_some()).await {
            return Err(FlyError::NoPosition(wait_s));
        }
        let t0 = Instant::now();
        let here = self
            .view(t0)
            .ok_or(FlyError::NoPosition(self.cfg.telemetry_stale_s))?
            .pos_enu_m;
        let off = (here - start_enu_m).xy().norm();
        if off > self.cfg.start_tolerance_m {
            return Err(FlyError::StartTooFar {
                distance_m: off,
                tolerance_m: self.cfg.start_tolerance_m,
            });
        }
        Ok((here, t0))
    }

    /// Stage 4: Take control and take off to H_min plus the fence margin (the supervisor keeps the
    /// mission that far above H_min): ArduPilot GUIDED, arm, NAV_TAKEOFF; PX4 a streamed hold,
    /// OFFBOARD, arm, a climb by velocity through the supervisor.
    async fn take_off(
        &self,
        fl: Flavour,
        p: &MissionParams,
        env: &EnvConfig,
        here: Vector3<f64>,
        t0: Instant,
    ) -> Result<Climbed, FlyError> {
        let cfg = self.cfg;
        let mut sup_cfg = cfg.supervisor(p, env);
        sup_cfg.airframe_a_max_mps2 = self.s().airframe_a_max_mps2;
        let round_trip_s = self.s().round_trip_s();
        sup_cfg.lag_s += round_trip_s;
        self.event(FlightEvent::LookAhead {
            lag_s: sup_cfg.lag_s,
            round_trip_s,
        });
        let mut sup = Supervisor::new(sup_cfg);
        let target_z = p.start_enu_m.z + cfg.fence_margin_m;
        // Time of the last supervisor ruling: its acceleration limit spans the real interval.
        let mut last_check: Option<Instant> = None;
        self.show("taking off", 0.0, 0, here, p.p_max_dbm);
        match fl {
            Flavour::Ardupilot => {
                self.set_mode(Mode::Guided).await?;
                self.arm().await?;
                let climb = (target_z - here.z) as f32;
                // The climb under way shows the takeoff was accepted.
                let z0_ned = self.s().local.map_or(0.0, |(_, p, _)| p[2]);
                self.command_confirmed(
                    mavmsg::CMD_NAV_TAKEOFF,
                    [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, climb],
                    |s| {
                        s.local
                            .is_some_and(|(_, p, _)| z0_ned - p[2] > TAKEOFF_SEEN_M)
                    },
                )
                .await?;
                self.event(FlightEvent::TakeoffTo { z_m: target_z });
            }
            Flavour::Px4 => {
                // Stream a hold for a while so OFFBOARD is accepted, then switch and arm; the hold
                // stands until the climb replaces it.
                let yaw = heading_enu_rad(self.s().yaw_ned_rad);
                self.s().publish_standing_hold(yaw, p.p_max_dbm);
                self.s().authority.take_control();
                self.sleep(cfg.offboard_prestream_s).await;
                self.set_mode(Mode::Guided).await?;
                self.arm().await?;
            }
        }
        if fl == Flavour::Ardupilot {
            self.s().expected = Some(Mode::Guided);
        }
        // Climb (PX4: our velocity; ArduPilot: its takeoff), watching authority.
        let climb_end = Instant::now() + Duration::from_secs_f64(cfg.takeoff_timeout_s);
        let mut reached = here.z;
        loop {
            if self.watch_authority() == Authority::Yielded {
                return Ok(Climbed::Yielded);
            }
            if let Some(v) = self.view(t0) {
                reached = v.pos_enu_m.z;
                let climbing_s = (Instant::now() - t0).as_secs_f64().max(0.0);
                self.show("taking off", climbing_s, 0, v.pos_enu_m, p.p_max_dbm);
                if reached >= target_z - CLIMB_REACHED_M {
                    break;
                }
                if fl == Flavour::Px4 {
                    let up = max_approach_speed_mps(
                        target_z - reached,
                        p.limits.a_max_mps2,
                        CLIMB_STEP_S,
                        cfg.climb_mps,
                    );
                    let climb = Setpoint {
                        vel_enu_mps: Vector3::new(0.0, 0.0, up),
                        heading_enu_rad: heading_enu_rad(self.s().yaw_ned_rad),
                        tx_power_dbm: p.p_max_dbm,
                    };
                    // The climb goes through the supervisor like every setpoint.
                    let since =
                        last_check.map_or(CLIMB_STEP_S, |t| (Instant::now() - t).as_secs_f64());
                    last_check = Some(Instant::now());
                    match sup.check(&[0.0; 4], &climb, &v.pos_enu_m, &v.vel_enu_mps, since) {
                        Verdict::Fly(sp, _) | Verdict::Hold { setpoint: sp, .. } => {
                            self.publish(sp)
                        }
                        Verdict::Abort { reason } => return Err(FlyError::ClimbRejected(reason)),
                    }
                }
            }
            if Instant::now() >= climb_end {
                return Err(FlyError::Takeoff {
                    target_m: target_z,
                    reached_m: reached,
                    timeout_s: cfg.takeoff_timeout_s,
                });
            }
            self.sleep(CLIMB_STEP_S).await;
        }
        self.event(FlightEvent::MissionStarts { z_m: reached });
        Ok(Climbed::Up {
            sup: Box::new(sup),
            last_check,
        })
    }

    /// Stage 6: LAND or RTL (RTL on an abort), unless we yielded or stalled; waits for the disarm.
    /// Returns the outcome, now that the landing is known.
    async fn finish(
        &self,
        mut outcome: Option<Outcome>,
        rule: LandedRule,
    ) -> Result<Option<Outcome>, FlyError> {
        let cfg = self.cfg;
        let gus_done = rule
            .delivered_bits
            .iter()
            .filter(|d| gu_finished(**d, rule.params.payload_bits))
            .count();
        if self.s().authority.authority() == Authority::Yielded
            || matches!(outcome, Some(Outcome::Stalled { .. }))
        {
            return Ok(outcome);
        }
        let mode = match (&outcome, cfg.finish) {
            (Some(Outcome::Aborted { .. }), _) | (_, Finish::Rtl) => Mode::Rtl,
            _ => Mode::Land,
        };
        self.s().fresh = None;
        self.s().authority.set(Authority::Idle);
        self.set_mode(mode).await?;
        let here = self
            .view(Instant::now())
            .map_or(Vector3::zeros(), |v| v.pos_enu_m);
        self.show("landing", 0.0, gus_done, here, 0.0);
        // Until disarmed, LAND or RTL are the modes we asked for; any other is someone else's
        // (the pilot took over the landing): stop waiting and yield.
        let mut taken = None;
        let landed = self
            .wait_until(cfg.land_timeout_s, |s| {
                let m = s.mode();
                if s.armed && !matches!(m, Mode::Land | Mode::Rtl) {
                    taken = Some(m);
                    return true;
                }
                !s.armed && s.last_hb.is_some()
            })
            .await;
        if let Some(m) = taken {
            let at_s = (Instant::now() - self.s().start).as_secs_f64();
            self.s().yielded = Some((m.to_string(), at_s));
            self.event(FlightEvent::ModeTaken { mode: m });
            return Ok(Some(Outcome::Yielded {
                mode: m.to_string(),
                at_s,
            }));
        }
        if landed {
            self.event(FlightEvent::LandedAndDisarmed);
            if outcome.is_none() {
                let landed = self.view(Instant::now()).map(|v| v.pos_enu_m);
                outcome = Some(landed_outcome(
                    &rule.delivered_bits,
                    &rule.params,
                    rule.return_radius_m,
                    rule.arrived_at,
                    landed,
                ));
            }
        } else if outcome.is_none() {
            outcome = Some(Outcome::LandTimeout);
        }
        Ok(outcome)
    }

    /// The report as of now, with `outcome` (`None`: yielded if someone took over, else timed
    /// out landing).
    pub(super) fn report(&self, outcome: Option<Outcome>) -> FlightReport {
        let s = self.s();
        let outcome = outcome.unwrap_or_else(|| match &s.yielded {
            Some((mode, at_s)) => Outcome::Yielded {
                mode: mode.clone(),
                at_s: *at_s,
            },
            None => Outcome::LandTimeout,
        });
        let r = &s.record;
        FlightReport {
            flavour: s.flavour,
            outcome,
            mission_time_s: r.arrived_at,
            payload_complete_s: r.payload_at,
            delivered_bits: r.delivered_bits.clone(),
            gus_done: r.gus_done,
            steps: r.steps.clone(),
            setpoints_sent: s.setpoints_sent,
            stream_intervals_s: s.intervals.clone(),
            supervisor: r.supervisor,
            link: self.link.stats(),
            events: s.events.clone(),
            suspensions: s.suspensions,
            implausible_positions: s.gate.rejected,
            planner: self.meta.planner.clone(),
            planning_channel: self.meta.planning_channel.clone(),
            radio: self.meta.radio.clone(),
        }
    }
}
