//! The mission loop: every planner step `dt`, radio → controller → supervisor on the blocking
//! pool, the setpoint published for the streamer and the radio's state sent to the ground
//! station, until the vehicle is back at the start, the supervisor aborts, the planner stalls
//! for good or someone else takes over.

use nalgebra::Vector3;
use tokio::time::{Duration, Instant};

use planner::mission::{Planner, PlannerInput};

use crate::controller::{DeliveryReport, MissionController, Phase, VehicleView};
use crate::link::VehicleLink;
use crate::mavmsg;
use crate::radio::Radio;
use crate::supervisor::{Clamps, Supervisor, Verdict, keep_out_of};

use super::authority::Authority;
use super::config::Mission;
use super::error::FlyError;
use super::event::FlightEvent;
use super::flight::{Flight, JournalLine, POLL_S};
use super::journal::JournalStep;
use super::report::{FlownStep, Outcome};

/// How the mission loop ended, if not by arriving (what was flown is in the shared
/// [`MissionRecord`](super::report::MissionRecord)).
pub(super) struct Flown {
    pub outcome: Option<Outcome>,
}

impl<L: VehicleLink> Flight<L> {
    /// Flies the mission from H_min. `last_check`: the supervisor's last ruling (the PX4 climb),
    /// `None` if the autopilot climbed by itself. The planner and the radio are taken from
    /// `mission` for the loop; the radio is put back.
    /// `resumed`: the journaled delivery and the mission time to go on from.
    pub async fn mission_loop(
        &self,
        mission: &mut Mission,
        mut sup: Supervisor,
        mut last_check: Option<Instant>,
        resumed: Option<(Vec<f64>, f64)>,
    ) -> Result<Flown, FlyError> {
        let cfg = self.cfg;
        // A resumed mission's clock goes on from its journal (T_max counts from the first start).
        let mission_start =
            Instant::now() - Duration::from_secs_f64(resumed.as_ref().map_or(0.0, |r| r.1));
        self.s().authority.take_control();
        let mut ctl = MissionController::new(
            std::mem::replace(&mut mission.planner, Box::new(NoPlanner)),
            mission.channel.clone(),
            mission.params.clone(),
            mission.env,
            mission.gus_enu_m.clone(),
        )
        .with_keep_out(keep_out_of(sup.config()));
        if let Some((delivered, t_s)) = &resumed {
            ctl.resume(delivered, *t_s);
            let gus_done = ctl.gus_done();
            let mut s = self.s();
            s.record.delivered_bits = ctl.delivered_bits().to_vec();
            s.record.gus_done = gus_done;
            s.event(FlightEvent::ResumedFromJournal {
                t_s: *t_s,
                gus_done,
            });
        }
        if last_check.is_none()
            && let Some(v) = self.view(mission_start)
        {
            // Nothing streamed yet (ArduPilot's own takeoff): start from the measured velocity.
            sup.reset_to(v.vel_enu_mps);
        }
        let radio = std::mem::replace(&mut mission.radio, Box::new(NoRadio));
        let mut brain = Some(Brain { ctl, sup, radio });
        let dt = mission.params.dt_s;
        let mut next_step = Instant::now();
        let mut last_step: Option<Instant> = None;
        let mut outcome = None;
        let mut hung = false;
        // The braking last told in an event: the scenario's a_max until the vehicle shows less.
        let a_max = mission.params.limits.a_max_mps2;
        let mut braking_told = (a_max, a_max);
        let started = Instant::now();
        let deadline = mission.params.t_max_s + cfg.mission_overrun_s;
        loop {
            let auth = self.watch_authority();
            if auth == Authority::Yielded {
                break;
            }
            let implausible = {
                let s = self.s();
                (s.gate.streak >= cfg.max_implausible_positions)
                    .then(|| (s.gate.streak, s.gate.last_refusal))
            };
            if let Some((streak, why)) = implausible {
                // Never navigate on telemetry that cannot be true: the autopilot's own RTL has
                // the vehicle.
                let why = why.map(|w| w.to_string()).unwrap_or_default();
                outcome = Some(Outcome::Aborted {
                    reason: format!("{streak} implausible position reports in a row ({why})"),
                });
                break;
            }
            if let Some(at) = self.s().stalled_at
                && (Instant::now() - at).as_secs_f64() > cfg.stall_give_up_s()
            {
                // The planner has not come back: the autopilot's failsafe has the vehicle.
                outcome = Some(Outcome::Stalled {
                    at_s: (at - mission_start).as_secs_f64(),
                });
                break;
            }
            if Instant::now() >= next_step {
                next_step += Duration::from_secs_f64(dt);
                let t_mission = (Instant::now() - mission_start).as_secs_f64();
                if let Some(stall) = cfg.stall_planner_after_s
                    && t_mission >= stall
                {
                    // Injected fault: from now on the planner produces nothing; only the
                    // streamer's watchdog acts.
                    if !hung {
                        hung = true;
                        self.event(FlightEvent::PlannerHangs);
                    }
                    continue;
                }
                let Some(view) = self.view(mission_start) else {
                    // No fresh telemetry: no new setpoint (the stream pauses once the last one
                    // is stale); the heartbeat watch decides about authority.
                    self.s().telemetry_gap = true;
                    self.sleep(POLL_S).await;
                    continue;
                };
                self.s().telemetry_gap = false;
                // Delivery counts from the mission start: the first step has had no interval
                // yet (the evaluation's replay starts at t = dt the same way).
                let since = last_step
                    .map(|t| (Instant::now() - t).as_secs_f64())
                    .unwrap_or(0.0);
                last_step = Some(Instant::now());
                let since_check = last_check.map_or(dt, |t| (Instant::now() - t).as_secs_f64());
                last_check = Some(Instant::now());
                // The step's computing (CKM inference, planner, supervisor) runs on the blocking
                // pool so it never holds up the streamer or the link on the async workers.
                let Some(mut b) = brain.take() else { break };
                let joined = tokio::task::spawn_blocking(move || {
                    let t = b.think(&view, since, since_check);
                    (b, t)
                })
                .await;
                let (b, thought) = joined.map_err(FlyError::PlannerStep)?;
                self.s().record.supervisor = b.sup.stats();
                let braking = b.sup.braking_mps2();
                if braking.0 < 0.9 * braking_told.0 || braking.1 < 0.9 * braking_told.1 {
                    braking_told = braking;
                    self.event(FlightEvent::Braking {
                        horizontal_mps2: braking.0,
                        vertical_mps2: braking.1,
                    });
                }
                brain = Some(b);
                let step = match thought {
                    Thought::Abort { reason } => {
                        self.event(FlightEvent::SupervisorAbort {
                            reason: reason.clone(),
                        });
                        outcome = Some(Outcome::Aborted { reason });
                        break;
                    }
                    Thought::Fly {
                        step,
                        hold,
                        payload_done,
                    } => {
                        if let Some(reason) = hold {
                            self.event(FlightEvent::SupervisorHold { reason });
                        }
                        let mut s = self.s();
                        if payload_done && s.record.payload_at.is_none() {
                            s.record.payload_at = Some(view.t_s);
                        }
                        step
                    }
                };
                let sp = step.setpoint;
                self.publish(sp);
                let (gus_done_now, phase_now) = (step.gus_done, step.phase);
                let ms = (Instant::now() - started).as_millis() as u32;
                let values = radio_values(&step, mission.params.payload_bits);
                let journaled = JournalStep {
                    t_s: step.t_s,
                    delivered_bits: step.delivered_bits.clone(),
                    phase: format!("{:?}", step.phase).to_lowercase(),
                    pos_enu_m: [step.pos_enu_m.x, step.pos_enu_m.y, step.pos_enu_m.z],
                    unix_s: super::journal::unix_now_s(),
                };
                self.s().record.push(step);
                self.journal(JournalLine::Step(journaled)).await;
                // The radio's values are for the ground station: a failed send is logged, not the
                // end of the flight.
                for (name, value) in values {
                    if let Err(e) = self
                        .link
                        .send(&mavmsg::named_value_float(ms, &name, value))
                        .await
                    {
                        tracing::warn!("NAMED_VALUE_FLOAT {name}: {e}");
                        break;
                    }
                }
                self.show(
                    "mission",
                    view.t_s,
                    gus_done_now,
                    view.pos_enu_m,
                    sp.tx_power_dbm,
                );
                if phase_now == Phase::Arrived {
                    self.s().record.arrived_at = Some(view.t_s);
                    break;
                }
                if view.t_s > deadline {
                    outcome = Some(Outcome::Aborted {
                        reason: format!("mission not finished {deadline:.0} s after it started"),
                    });
                    break;
                }
            }
            self.sleep(POLL_S).await;
        }
        let Some(Brain { radio, .. }) = brain else {
            return Err(FlyError::PlannerLost);
        };
        mission.radio = radio;
        Ok(Flown { outcome })
    }
}

/// The radio's state for the ground station (NAMED_VALUE_FLOAT): power, GUs done, the
/// association bitmask (bit i = GU i; exact in an f32 up to 24 GUs) and each GU's progress.
fn radio_values(step: &FlownStep, payload_bits: f64) -> Vec<(String, f32)> {
    let mask = step
        .associated
        .iter()
        .enumerate()
        .filter(|(_, a)| **a)
        .fold(0u32, |m, (i, _)| m | (1 << i.min(31)));
    let mut values = vec![
        ("tx_dbm".to_owned(), step.setpoint.tx_power_dbm as f32),
        ("gus_done".to_owned(), step.gus_done as f32),
        ("assoc_mask".to_owned(), mask as f32),
    ];
    for (i, d) in step.delivered_bits.iter().enumerate() {
        values.push((format!("gu{i:02}_pct"), (100.0 * d / payload_bits) as f32));
    }
    values
}

/// The planner step's state, moved onto the blocking pool and back each step.
struct Brain {
    ctl: MissionController,
    sup: Supervisor,
    radio: Box<dyn Radio>,
}

/// What one planner step decided.
enum Thought {
    Fly {
        step: FlownStep,
        hold: Option<String>,
        payload_done: bool,
    },
    Abort {
        reason: String,
    },
}

impl Brain {
    /// Radio → controller → supervisor for `view`; `since_s` since the last step (delivery),
    /// `since_check_s` since the last supervisor ruling.
    fn think(&mut self, view: &VehicleView, since_s: f64, since_check_s: f64) -> Thought {
        let report: DeliveryReport =
            self.radio
                .deliver(&view.pos_enu_m, since_s, self.ctl.delivered_bits());
        self.ctl.record_delivery(&report);
        let payload_done = self.ctl.gus_done() == self.ctl.gus().len();
        let out = self.ctl.step(view);
        let (sp, clamps, hold) = match self.sup.check(
            &out.action,
            &out.setpoint,
            &view.pos_enu_m,
            &view.vel_enu_mps,
            since_check_s,
        ) {
            Verdict::Fly(sp, c) => (sp, c, None),
            Verdict::Hold { setpoint, reason } => (setpoint, Clamps::default(), Some(reason)),
            Verdict::Abort { reason } => return Thought::Abort { reason },
        };
        self.ctl.ruled(&sp);
        self.radio.set_tx_power(sp.tx_power_dbm);
        Thought::Fly {
            step: FlownStep {
                t_s: view.t_s,
                pos_enu_m: view.pos_enu_m,
                vel_enu_mps: view.vel_enu_mps,
                setpoint: sp,
                clamps,
                phase: out.phase,
                gus_done: self.ctl.gus_done(),
                delivered_bits: self.ctl.delivered_bits().to_vec(),
                associated: self.ctl.associated().to_vec(),
            },
            hold,
            payload_done,
        }
    }
}

/// Stands in for the radio while the planner step owns it.
struct NoRadio;

impl Radio for NoRadio {
    fn name(&self) -> &str {
        "none"
    }
    fn set_tx_power(&mut self, _: f64) {}
    fn deliver(&mut self, _: &Vector3<f64>, _: f64, d: &[f64]) -> DeliveryReport {
        DeliveryReport {
            delivered_bits: vec![0.0; d.len()],
            associated: vec![false; d.len()],
        }
    }
}

/// Stands in for the planner once the controller owns it.
struct NoPlanner;

impl Planner for NoPlanner {
    fn name(&self) -> &str {
        "none"
    }
    fn act(&mut self, i: &PlannerInput<'_>) -> [f64; planner::mission::ACTION_DIM] {
        planner::manoeuvre::hover(i.state)
    }
}
