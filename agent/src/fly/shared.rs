//! The state the flight's tasks share (a std mutex, never held across an await), and what each
//! task does to it: the receiver files every message, the streamer decides each tick whether
//! (and what) to send, the planner publishes setpoints.

use std::collections::VecDeque;
use std::sync::{Mutex, MutexGuard};

use mavlink::dialects::ardupilotmega::MavResult;
use tokio::time::Instant;

use planner::geodesy::GeoPoint;

use crate::controller::VehicleView;
use crate::flavour::{BASE_MODE_ARMED, Flavour, Mode};
use crate::frame::{LocalNed, vec_enu, vec_ned, yaw_ned_rad};
use crate::link::{Identity, Msg};
use crate::mavmsg;
use crate::supervisor::Setpoint;

use super::authority::AuthorityWatch;
use super::config::autopilot_of;
use super::event::FlightEvent;
use super::plausibility::{TelemetryGate, TelemetryLimits};
use super::report::MissionRecord;

/// The autopilot's address before its heartbeat names it.
const DEFAULT_AUTOPILOT: Identity = Identity {
    system_id: 1,
    component_id: 1,
};
/// COMMAND_ACKs kept for the command sender.
const MAX_ACKS: usize = 64;
/// STATUSTEXTs kept to explain a refusal.
const MAX_TEXTS: usize = 32;
/// PARAM_VALUEs kept.
const MAX_PARAMS: usize = 16;
/// Command round trips kept for the link's delay.
const MAX_ROUND_TRIPS: usize = 32;

#[derive(Debug)]
pub(super) struct Shared {
    pub start: Instant,
    pub ap: Option<Identity>,
    pub flavour: Option<Flavour>,
    pub last_hb: Option<Instant>,
    /// The autopilot's latest message of any kind.
    pub last_rx: Option<Instant>,
    /// Every system id whose heartbeat passed for an autopilot we could fly with.
    pub autopilots_seen: Vec<u8>,
    /// PARAM_VALUEs the autopilot sent (the few the flight asks for), by name.
    pub params: Vec<(String, f32)>,
    /// The airframe's horizontal acceleration limit from its parameters, m/s².
    pub airframe_a_max_mps2: Option<f64>,
    pub custom_mode: u32,
    pub armed: bool,
    /// We asked the autopilot to arm (it may be armed before its heartbeat shows it).
    pub arm_sent: bool,
    /// Latest LOCAL_POSITION_NED: (received, NED position, NED velocity).
    pub local: Option<(Instant, [f32; 3], [f32; 3])>,
    /// Latest GPS_RAW_INT fix type (0 no GPS, 1 no fix, 2 2-D, ≥ 3 3-D), if reported.
    pub gps_fix: Option<u8>,
    /// Whether SYS_STATUS says the pre-arm checks pass, if it reports them.
    pub prearm_ok: Option<bool>,
    /// A SYS_STATUS has come (so `prearm_ok == None` means "not reported", not "not yet").
    pub status_seen: bool,
    pub yaw_ned_rad: f64,
    pub origin: Option<GeoPoint>,
    pub acks: VecDeque<(u32, MavResult)>,
    pub texts: VecDeque<String>,
    pub authority: AuthorityWatch,
    /// The mode we are in or asked for; anything else is someone else's.
    pub expected: Option<Mode>,
    pub fresh: Option<(Setpoint, Instant)>,
    /// `fresh` is a standing hold (zero velocity, published during PX4's setup): safe to
    /// replay for as long as it takes, so it never goes stale.
    pub standing: bool,
    pub stalled_at: Option<Instant>,
    /// The planner is holding because telemetry is stale (not a planner stall).
    pub telemetry_gap: bool,
    pub gap_logged: bool,
    pub setpoints_sent: u64,
    pub last_send: Option<Instant>,
    pub intervals: Vec<f64>,
    pub events: Vec<(f64, FlightEvent)>,
    pub suspensions: u32,
    pub yielded: Option<(String, f64)>,
    pub frame: LocalNed,
    /// Every LOCAL_POSITION_NED passes it before it is filed.
    pub gate: TelemetryGate,
    /// The mission as flown so far.
    pub record: MissionRecord,
    /// Command → COMMAND_ACK round trips, s (the latest [`MAX_ROUND_TRIPS`]).
    pub round_trips_s: VecDeque<f64>,
}

pub(super) fn lock(s: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    pub fn new(start: Instant, limits: TelemetryLimits, gus: usize) -> Self {
        Shared {
            start,
            ap: None,
            flavour: None,
            last_hb: None,
            last_rx: None,
            autopilots_seen: vec![],
            params: vec![],
            airframe_a_max_mps2: None,
            custom_mode: 0,
            armed: false,
            arm_sent: false,
            local: None,
            gps_fix: None,
            prearm_ok: None,
            status_seen: false,
            yaw_ned_rad: 0.0,
            origin: None,
            acks: VecDeque::new(),
            texts: VecDeque::new(),
            authority: AuthorityWatch::default(),
            expected: None,
            fresh: None,
            standing: false,
            stalled_at: None,
            telemetry_gap: false,
            gap_logged: false,
            setpoints_sent: 0,
            last_send: None,
            intervals: vec![],
            events: vec![],
            suspensions: 0,
            yielded: None,
            frame: LocalNed::at_scenario_origin(),
            gate: TelemetryGate::new(limits),
            record: MissionRecord::new(gus),
            round_trips_s: VecDeque::new(),
        }
    }

    /// Logs `what` and keeps it, stamped with the seconds since connect.
    pub fn event(&mut self, what: FlightEvent) {
        let t = (Instant::now() - self.start).as_secs_f64();
        tracing::info!("{what}");
        self.events.push((t, what));
    }

    /// Files one command → ACK round trip, s.
    pub fn round_trip(&mut self, s: f64) {
        self.round_trips_s.push_back(s);
        if self.round_trips_s.len() > MAX_ROUND_TRIPS {
            self.round_trips_s.pop_front();
        }
    }

    /// The link's round trip as measured by the commands so far: their median, s (0 before any).
    /// Telemetry is at least half of it old when it arrives, and a setpoint takes the other half
    /// to act: the supervisor looks that much further ahead.
    pub fn round_trip_s(&self) -> f64 {
        let mut v: Vec<f64> = self.round_trips_s.iter().copied().collect();
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    /// The mode the heartbeat shows.
    pub fn mode(&self) -> Mode {
        self.flavour
            .map(|f| f.decode_mode(self.custom_mode))
            .unwrap_or(Mode::Other(self.custom_mode))
    }

    /// The autopilot's (system, component), or (1, 1) before its heartbeat.
    pub fn target(&self) -> (u8, u8) {
        let ap = self.ap.unwrap_or(DEFAULT_AUTOPILOT);
        (ap.system_id, ap.component_id)
    }

    /// The receiver's filing of one message `from` on the link: the first heartbeat of an
    /// autopilot we fly with (of the flavour `want` and the system id `want_system`, if given)
    /// fixes who the autopilot is; after that only its messages count, and its position reports
    /// only if plausible ([`TelemetryGate`]).
    pub fn on_message(
        &mut self,
        from: Identity,
        msg: Msg,
        want: Option<Flavour>,
        want_system: Option<u8>,
    ) {
        let candidate = autopilot_of(from.system_id, &msg, want, want_system);
        if candidate.is_some() && !self.autopilots_seen.contains(&from.system_id) {
            self.autopilots_seen.push(from.system_id);
        }
        if self.ap.is_none() {
            if let Some(fl) = candidate {
                self.ap = Some(from);
                self.flavour = Some(fl);
                self.event(FlightEvent::Autopilot {
                    flavour: fl,
                    system_id: from.system_id,
                    component_id: from.component_id,
                });
            } else {
                return;
            }
        }
        if self.ap != Some(from) {
            return;
        }
        self.last_rx = Some(Instant::now());
        match msg {
            Msg::HEARTBEAT(hb) => {
                self.last_hb = Some(Instant::now());
                self.custom_mode = hb.custom_mode;
                self.armed = hb.base_mode.bits() & BASE_MODE_ARMED != 0;
            }
            Msg::LOCAL_POSITION_NED(p) => {
                let (now, pos, vel) = (Instant::now(), [p.x, p.y, p.z], [p.vx, p.vy, p.vz]);
                match self.gate.check(now, pos, vel) {
                    Ok(()) => self.local = Some((now, pos, vel)),
                    Err(why) if self.gate.streak == 1 => {
                        self.event(FlightEvent::ImplausiblePosition {
                            why: why.to_string(),
                        });
                    }
                    Err(_) => {}
                }
            }
            Msg::GLOBAL_POSITION_INT(g) => {
                if let Some(origin) = self.origin {
                    let here = GeoPoint {
                        lat_deg: f64::from(g.lat) * 1e-7,
                        lon_deg: f64::from(g.lon) * 1e-7,
                        alt_m: f64::from(g.alt) * 1e-3,
                    };
                    let ne = super::plausibility::global_ne_m(&here, &origin);
                    if let Err(why) = self.gate.check_global(Instant::now(), ne)
                        && self.gate.streak == 1
                    {
                        self.event(FlightEvent::ImplausiblePosition {
                            why: why.to_string(),
                        });
                    }
                }
            }
            Msg::ATTITUDE(a) => self.yaw_ned_rad = f64::from(a.yaw),
            Msg::GPS_RAW_INT(g) => self.gps_fix = Some(g.fix_type as u8),
            Msg::SYS_STATUS(st) => {
                self.prearm_ok = mavmsg::prearm_of(&st);
                self.status_seen = true;
            }
            Msg::PARAM_VALUE(p) => {
                let name = mavmsg::param_name(p.param_id.as_ref());
                self.params.retain(|(n, _)| *n != name);
                if self.params.len() < MAX_PARAMS {
                    self.params.push((name, p.param_value));
                }
            }
            Msg::GPS_GLOBAL_ORIGIN(o) => self.origin = Some(mavmsg::origin_of(&o)),
            Msg::COMMAND_ACK(a) => {
                self.acks.push_back((a.command as u32, a.result));
                if self.acks.len() > MAX_ACKS {
                    self.acks.pop_front();
                }
            }
            Msg::STATUSTEXT(t) => {
                let text = mavmsg::statustext_str(&t);
                tracing::info!("autopilot says: {text}");
                self.texts.push_back(text);
                if self.texts.len() > MAX_TEXTS {
                    self.texts.pop_front();
                }
            }
            _ => {}
        }
    }

    /// The streamer's tick at `now`: the setpoint message to send, if we command and the latest
    /// setpoint is at most `stall_timeout_s` old (a stale velocity is never replayed: the
    /// stream stops and the autopilot's own failsafe takes over).
    pub fn stream_tick(&mut self, now: Instant, stall_timeout_s: f64) -> Option<Msg> {
        use super::authority::Authority;
        if self.authority.authority() != Authority::Commanding {
            self.last_send = None;
            return None;
        }
        let (sp, at) = self.fresh?;
        if !self.standing && (now - at).as_secs_f64() > stall_timeout_s {
            if self.telemetry_gap {
                if !self.gap_logged {
                    self.gap_logged = true;
                    self.event(FlightEvent::TelemetryGap);
                }
            } else if self.stalled_at.is_none() {
                self.stalled_at = Some(now);
                self.event(FlightEvent::PlannerStalled {
                    for_s: (now - at).as_secs_f64(),
                });
            }
            self.last_send = None;
            return None;
        }
        if let Some(prev) = self.last_send {
            self.intervals.push((now - prev).as_secs_f64());
        }
        self.last_send = Some(now);
        self.setpoints_sent += 1;
        let ms = (now - self.start).as_millis() as u32;
        Some(mavmsg::velocity_setpoint(
            self.target(),
            ms,
            vec_ned(&sp.vel_enu_mps),
            yaw_ned_rad(sp.heading_enu_rad) as f32,
        ))
    }

    /// Publishes a zero-velocity hold that the streamer replays until the next [`publish`]
    /// (PX4 needs an unbroken stream before and while OFFBOARD is entered and the vehicle armed,
    /// however long lost ACKs make that take).
    ///
    /// [`publish`]: Shared::publish
    pub fn publish_standing_hold(&mut self, heading_enu_rad: f64, tx_power_dbm: f64) {
        self.publish(Setpoint::hold(heading_enu_rad, tx_power_dbm));
        self.standing = true;
    }

    /// Publishes a setpoint for the streamer (a planner that recovers from a stall resumes the
    /// stream, unless the mode is no longer ours).
    pub fn publish(&mut self, sp: Setpoint) {
        self.fresh = Some((sp, Instant::now()));
        self.standing = false;
        if self.stalled_at.take().is_some() {
            self.event(FlightEvent::PlannerRecovered);
        }
        self.gap_logged = false;
    }

    /// The vehicle in scenario ENU at mission time since `mission_start`, if telemetry is at
    /// most `stale_s` old.
    pub fn view(&self, mission_start: Instant, stale_s: f64) -> Option<VehicleView> {
        let (at, p, v) = self.local?;
        if (Instant::now() - at).as_secs_f64() > stale_s {
            return None;
        }
        Some(VehicleView {
            t_s: (Instant::now() - mission_start).as_secs_f64(),
            pos_enu_m: self.frame.pos_enu_m(p),
            vel_enu_mps: vec_enu(v),
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    const LIMITS: TelemetryLimits = TelemetryLimits {
        max_range_m: 5_000.0,
        max_disagreement_m: 30.0,
        max_speed_mps: 150.0,
        jump_slack_m: 10.0,
    };
    const AP: Identity = Identity {
        system_id: 1,
        component_id: 1,
    };

    fn heartbeat() -> Msg {
        // MAV_AUTOPILOT_ARDUPILOTMEGA (3), custom mode GUIDED (4).
        mavmsg::heartbeat_autopilot(3, 1 | 128, 4, true)
    }

    /// Issue 14, defect 4: whatever claims to be an autopilot is not trusted.
    #[tokio::test(start_paused = true)]
    async fn only_the_expected_autopilot_is_followed() {
        let mut s = Shared::new(Instant::now(), LIMITS, 0);
        let fake = Identity {
            system_id: 79,
            component_id: 1,
        };
        s.on_message(fake, heartbeat(), None, Some(1));
        assert_eq!(
            s.ap, None,
            "a heartbeat from system 79 is not the autopilot"
        );
        s.on_message(AP, heartbeat(), None, Some(1));
        assert_eq!(s.ap, Some(AP));
        // Pinned: the fake's position reports are ignored.
        let far = mavmsg::local_position_ned(0, Vector3::new(620.0, 0.0, -250.0), Vector3::zeros());
        s.on_message(fake, far, None, Some(1));
        assert!(s.local.is_none());
    }

    /// Issue 14, defect 4: forged positions under the autopilot's identity are not filed.
    #[tokio::test(start_paused = true)]
    async fn implausible_positions_are_not_filed_and_are_counted() {
        let mut s = Shared::new(Instant::now(), LIMITS, 0);
        s.on_message(AP, heartbeat(), None, None);
        let at =
            |x: f64| mavmsg::local_position_ned(0, Vector3::new(x, 0.0, -250.0), Vector3::zeros());
        s.on_message(AP, at(0.0), None, None);
        tokio::time::advance(std::time::Duration::from_millis(100)).await;
        s.on_message(AP, at(620.0), None, None);
        s.on_message(AP, at(f64::NAN), None, None);
        let filed = s.local.map(|(_, p, _)| p[0]);
        assert_eq!(filed, Some(0.0), "the forged reports were not believed");
        assert_eq!((s.gate.rejected, s.gate.streak), (2, 2));
        assert_eq!(
            s.events
                .iter()
                .filter(|e| matches!(e.1, FlightEvent::ImplausiblePosition { .. }))
                .count(),
            1,
            "one event per streak"
        );
        s.on_message(AP, at(3.0), None, None);
        assert_eq!(s.local.map(|(_, p, _)| p[0]), Some(3.0));
        assert_eq!(s.gate.streak, 0);
    }
}
