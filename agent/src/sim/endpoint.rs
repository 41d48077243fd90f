//! The simulator's MAVLink endpoint: one vehicle, its streams, parameters and mission, served to
//! every peer of the link. Telemetry, heartbeats and STATUSTEXT go to all peers; the answer to a
//! message (COMMAND_ACK addressed to the sender, PARAM_VALUE for a read, mission replies, PING,
//! TIMESYNC) goes back to the peer it came from, so ground stations do not take each other's.

use std::collections::{BTreeSet, VecDeque};
use std::sync::{Arc, Mutex};

use mavlink::dialects::ardupilotmega as mav;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use tokio::time::Instant;

use planner::geodesy::GeoPoint;

use super::auto::{AutoEvent, AutoRunner};
use super::mission::{self, Change, Missions, Partner};
use super::params::{Effect, ParamTable};
use super::record::{SimConfig, SimRecord, TrackPoint};
use super::telemetry::{Streams, TELEMETRY_IDS, TelemetryView};
use super::vehicle::{self, CommandOutcome, VehicleSim};
use crate::flavour::{BASE_MODE_ARMED, BASE_MODE_CUSTOM, Flavour, Mode};
use crate::link::{LinkError, Msg, Origin, VehicleLink};
use crate::mavmsg;

/// MAV_CMD_MISSION_START.
pub const CMD_MISSION_START: u32 = 300;
/// MAV_CMD_DO_REPOSITION.
pub const CMD_DO_REPOSITION: u32 = 192;

/// Where a queued message goes: every peer, or the one a message came from.
#[derive(Debug, Clone, Copy)]
enum Dest {
    All,
    To(Origin),
}

pub(super) struct Endpoint<L> {
    link: Arc<L>,
    cfg: SimConfig,
    v: VehicleSim,
    rng: StdRng,
    start: Instant,
    outbox: VecDeque<(f64, Dest, Msg)>,
    streams: Streams,
    params: ParamTable,
    missions: Missions,
    auto: AutoRunner,
    /// Setpoint type masks already answered as unsupported (each is said once).
    refused_masks: BTreeSet<u16>,
    record: Arc<Mutex<SimRecord>>,
    pilot_done: bool,
    next_heartbeat_s: f64,
}

fn ok() -> CommandOutcome {
    CommandOutcome::ok()
}

fn no(result: u8, text: &str) -> CommandOutcome {
    CommandOutcome::no(result, text)
}

impl<L: VehicleLink> Endpoint<L> {
    pub(super) fn new(link: Arc<L>, cfg: SimConfig, record: Arc<Mutex<SimRecord>>) -> Self {
        let f = cfg.vehicle.flavour;
        Endpoint {
            link,
            v: VehicleSim::new(cfg.vehicle),
            rng: StdRng::seed_from_u64(cfg.faults.seed),
            start: Instant::now(),
            outbox: VecDeque::new(),
            streams: Streams::defaults(f, cfg.tick_s, 0.0),
            params: ParamTable::for_vehicle(&cfg.vehicle, cfg.identity.system_id),
            missions: Missions::default(),
            auto: AutoRunner::new(f),
            refused_masks: BTreeSet::new(),
            record,
            pilot_done: false,
            next_heartbeat_s: 0.0,
            cfg,
        }
    }

    /// Simulated seconds since the start (wall time × the speed-up).
    fn now_s(&self) -> f64 {
        (Instant::now() - self.start).as_secs_f64() * self.cfg.speedup
    }

    fn log(&self) -> std::sync::MutexGuard<'_, SimRecord> {
        self.record.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(super) async fn tick(&mut self, dt: f64) -> Result<(), LinkError> {
        self.v.step(dt * self.cfg.speedup);
        let t = self.now_s();
        if let Some((at, mode)) = self.cfg.faults.pilot_mode
            && !self.pilot_done
            && t >= at
        {
            self.pilot_done = true;
            tracing::info!("sim: the pilot switches to {mode}");
            self.v.force_mode(mode);
        }
        let origin = self.geo_origin();
        let events = self.auto.step(
            &mut self.v,
            self.missions.items(),
            self.missions.version,
            origin,
            t,
        );
        for e in events {
            self.auto_event(e);
        }
        for (p, m) in self.missions.tick(t) {
            self.queue(Dest::To(p.origin), m);
        }
        self.record_tick(t);
        for text in self.v.take_texts() {
            self.queue(Dest::All, mavmsg::statustext(4, &text));
        }
        if t >= self.next_heartbeat_s {
            self.next_heartbeat_s = t + 1.0;
            self.queue(Dest::All, self.heartbeat());
            self.log().heartbeats_sent += 1;
        }
        for id in self.streams.due(t) {
            if let Some(m) = self.telemetry(id) {
                self.queue(Dest::All, m);
            }
        }
        self.flush(t).await
    }

    fn record_tick(&self, t: f64) {
        let (p, vel) = (self.v.pos_ned_m(), self.v.vel_ned_mps());
        let (armed, mode, events) = (self.v.armed(), self.v.custom_mode(), self.v.events());
        let mut r = self.log();
        r.track.push(TrackPoint {
            t_s: t,
            pos_ned_m: [p.x, p.y, p.z],
            vel_ned_mps: [vel.x, vel.y, vel.z],
            armed,
            custom_mode: mode,
        });
        if r.modes.last().is_none_or(|(_, m)| *m != mode) {
            r.modes.push((t, mode));
        }
        r.events = events;
    }

    fn auto_event(&mut self, e: AutoEvent) {
        let m = match e {
            AutoEvent::Current(seq) => Msg::MISSION_CURRENT(mav::MISSION_CURRENT_DATA {
                seq,
                ..Default::default()
            }),
            AutoEvent::Reached(seq) => {
                self.log().mission_reached.push(seq);
                Msg::MISSION_ITEM_REACHED(mav::MISSION_ITEM_REACHED_DATA { seq })
            }
            AutoEvent::Text(t) => mavmsg::statustext(6, &t),
        };
        self.queue(Dest::All, m);
    }

    /// Queues a message, applying loss; `flush` sends what is due (latency, silence).
    fn queue(&mut self, dest: Dest, msg: Msg) {
        if self.cfg.faults.loss > 0.0 && self.rng.random::<f64>() < self.cfg.faults.loss {
            self.log().dropped_out += 1;
            return;
        }
        let due = self.now_s() + self.cfg.faults.latency_s;
        self.outbox.push_back((due, dest, msg));
    }

    async fn flush(&mut self, t: f64) -> Result<(), LinkError> {
        let silent = self
            .cfg
            .faults
            .silence_s
            .is_some_and(|(a, b)| t >= a && t < b);
        while self.outbox.front().is_some_and(|(due, _, _)| *due <= t) {
            let Some((_, dest, msg)) = self.outbox.pop_front() else {
                break;
            };
            if silent {
                self.log().dropped_out += 1;
                continue;
            }
            let sent = match dest {
                Dest::All => self.link.send(&msg).await,
                Dest::To(o) => self.link.reply(o, &msg).await,
            };
            // A closed link ends the simulator; a peer that cannot be reached (gone, or a
            // reply to a station that vanished) must not end it for everyone else.
            match sent {
                Err(LinkError::Closed) => return Err(LinkError::Closed),
                Err(e) => {
                    tracing::debug!("sim: {e}");
                    self.log().send_errors += 1;
                }
                Ok(()) => {}
            }
        }
        Ok(())
    }

    fn heartbeat(&self) -> Msg {
        let f = self.cfg.vehicle.flavour;
        let mut base = BASE_MODE_CUSTOM;
        if self.v.armed() {
            base |= BASE_MODE_ARMED;
        }
        mavmsg::heartbeat_autopilot(
            f.mav_autopilot(),
            base,
            self.v.custom_mode(),
            self.v.armed(),
        )
    }

    fn geo_origin(&self) -> GeoPoint {
        self.v.origin().unwrap_or(self.cfg.geo_fallback)
    }

    fn ready(&self) -> bool {
        self.now_s() >= self.cfg.ready_after_s
    }

    fn telemetry(&self, id: u32) -> Option<Msg> {
        TelemetryView {
            v: &self.v,
            origin: self.geo_origin(),
            time_boot_ms: (self.now_s() * 1000.0) as u32,
            ready: self.ready(),
            has_gps: self.cfg.vehicle.origin.is_some(),
            mission_seq: self.auto.current(),
        }
        .message(id)
    }

    // SET_MODE, SET_GPS_GLOBAL_ORIGIN, MISSION_ITEM and MISSION_REQUEST are deprecated in
    // MAVLink but still sent by ground stations and honoured by both autopilots, so the
    // simulator honours them too.
    #[allow(deprecated)]
    pub(super) async fn handle(
        &mut self,
        origin: Origin,
        h: mavlink::MavHeader,
        msg: Msg,
    ) -> Result<(), LinkError> {
        if self.cfg.faults.loss > 0.0 && self.rng.random::<f64>() < self.cfg.faults.loss {
            self.log().dropped_in += 1;
            return Ok(());
        }
        let me = self.cfg.identity;
        let for_me = |sys: u8, comp: u8| {
            (sys == 0 || sys == me.system_id) && (comp == 0 || comp == me.component_id)
        };
        let from = Partner {
            origin,
            system: h.system_id as u8,
            component: h.component_id,
        };
        let back = Dest::To(origin);
        let t = self.now_s();
        match msg {
            Msg::HEARTBEAT(_) => self.log().peer_heartbeats += 1,
            Msg::COMMAND_LONG(c) if for_me(c.target_system, c.target_component) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                self.command_and_ack(from, c.command, p, None);
            }
            Msg::COMMAND_INT(c) if for_me(c.target_system, c.target_component) => {
                // The integer x/y are the 5th and 6th parameters; DO_REPOSITION reads them as
                // a position.
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                self.command_and_ack(from, c.command, p, Some(&c));
            }
            Msg::COMMAND_LONG(_) | Msg::COMMAND_INT(_) => self.log().not_for_us += 1,
            // A ping request (target 0) and a timesync request (tc1 0) are answered, as both
            // autopilots do; answers to our own requests are not.
            Msg::PING(p) if p.target_system == 0 => {
                self.queue(back, mavmsg::ping_reply(&p, from.system, from.component));
            }
            Msg::TIMESYNC(ts) if ts.tc1 == 0 => {
                let now_ns = (t * 1e9) as i64;
                self.queue(back, mavmsg::timesync_reply(&ts, now_ns));
            }
            Msg::SET_MODE(m) if m.target_system == me.system_id => {
                let out = self.v.set_mode(m.custom_mode);
                if let Some(text) = out.text {
                    self.queue(back, mavmsg::statustext(3, &text));
                }
            }
            Msg::SET_GPS_GLOBAL_ORIGIN(o)
                if o.target_system == me.system_id || o.target_system == 0 =>
            {
                let g = GeoPoint {
                    lat_deg: f64::from(o.latitude) * 1e-7,
                    lon_deg: f64::from(o.longitude) * 1e-7,
                    alt_m: f64::from(o.altitude) * 1e-3,
                };
                let used = self.v.set_origin(g);
                // ArduPilot answers with the origin it now uses.
                self.queue(Dest::All, mavmsg::gps_global_origin(&used));
            }
            Msg::REQUEST_DATA_STREAM(r) if for_me(r.target_system, r.target_component) => {
                // ArduPilot only; PX4 does not implement it.
                if self.cfg.vehicle.flavour == Flavour::Ardupilot {
                    let hz = if r.start_stop == 0 {
                        0.0
                    } else {
                        f64::from(r.req_message_rate)
                    };
                    self.streams.set_group(r.req_stream_id as u8, hz, t);
                }
            }
            Msg::PARAM_REQUEST_LIST(r) if for_me(r.target_system, r.target_component) => {
                for m in self.params.list() {
                    self.queue(back, m);
                }
            }
            Msg::PARAM_REQUEST_READ(r) if for_me(r.target_system, r.target_component) => {
                if let Some(m) = self
                    .params
                    .read(r.param_index, &mavmsg::param_name(r.param_id.as_ref()))
                {
                    self.queue(back, m);
                }
            }
            Msg::PARAM_SET(s) if for_me(s.target_system, s.target_component) => {
                let name = mavmsg::param_name(s.param_id.as_ref());
                let mut cfg = self.v.config();
                if let Some((m, effect)) = self.params.set(&name, s.param_value, &mut cfg) {
                    match effect {
                        Effect::Vehicle => self.v.set_config(cfg),
                        Effect::StreamGroup(g, hz) => {
                            self.streams.set_group(g, hz, t);
                        }
                        Effect::None | Effect::Refused => {}
                    }
                    // Every peer learns the new value, as from the autopilots.
                    self.queue(Dest::All, m);
                }
            }
            Msg::SET_POSITION_TARGET_LOCAL_NED(s) => {
                if !for_me(s.target_system, s.target_component) {
                    self.log().not_for_us += 1;
                    return Ok(());
                }
                let rec = self.v.setpoint(
                    [s.x, s.y, s.z],
                    [s.vx, s.vy, s.vz],
                    s.yaw,
                    s.type_mask.bits(),
                    s.coordinate_frame as u8,
                );
                if !rec.supported && self.refused_masks.insert(rec.type_mask) {
                    let text = format!(
                        "Setpoint type mask 0x{:04X} not supported: velocity or position only",
                        rec.type_mask
                    );
                    self.queue(back, mavmsg::statustext(4, &text));
                }
                self.log().setpoints.push(vehicle::SetpointRecord {
                    received_s: t,
                    ..rec
                });
            }
            other => self.mission_message(from, other, t),
        }
        Ok(())
    }

    /// The mission protocol's messages.
    #[allow(deprecated)]
    fn mission_message(&mut self, from: Partner, msg: Msg, t: f64) {
        let me = self.cfg.identity;
        let for_me = |sys: u8, comp: u8| {
            (sys == 0 || sys == me.system_id) && (comp == 0 || comp == me.component_id)
        };
        let (replies, change) = match msg {
            Msg::MISSION_COUNT(c) if for_me(c.target_system, c.target_component) => {
                self.missions.count(from, c.count, c.mission_type, t)
            }
            Msg::MISSION_ITEM_INT(i) if for_me(i.target_system, i.target_component) => {
                self.missions.item(from, i, t)
            }
            Msg::MISSION_ITEM(i) if for_me(i.target_system, i.target_component) => {
                self.missions.item(from, mission::item_of_float(&i), t)
            }
            Msg::MISSION_REQUEST_LIST(r) if for_me(r.target_system, r.target_component) => (
                self.missions.request_list(from, r.mission_type),
                Change::None,
            ),
            Msg::MISSION_REQUEST_INT(r) if for_me(r.target_system, r.target_component) => (
                self.missions
                    .request_item(from, r.seq, r.mission_type, true),
                Change::None,
            ),
            Msg::MISSION_REQUEST(r) if for_me(r.target_system, r.target_component) => (
                self.missions
                    .request_item(from, r.seq, r.mission_type, false),
                Change::None,
            ),
            Msg::MISSION_CLEAR_ALL(c) if for_me(c.target_system, c.target_component) => {
                self.missions.clear(from, c.mission_type)
            }
            Msg::MISSION_SET_CURRENT(s) if for_me(s.target_system, s.target_component) => {
                (vec![], self.missions.set_current(s.seq))
            }
            _ => (vec![], Change::None),
        };
        for m in replies {
            self.queue(Dest::To(from.origin), m);
        }
        match change {
            Change::Replaced => {
                let n = self.missions.items().len();
                self.log().missions_stored += 1;
                self.queue(
                    Dest::All,
                    mavmsg::statustext(6, &format!("Flight plan received: {n} items")),
                );
            }
            Change::SetCurrent(seq) => {
                for e in self.auto.set_current(seq) {
                    self.auto_event(e);
                }
            }
            Change::None => {}
        }
    }

    /// Runs a command and answers the sender with COMMAND_ACK (and its STATUSTEXT reason).
    fn command_and_ack(
        &mut self,
        from: Partner,
        command: mav::MavCmd,
        p: [f32; 7],
        int: Option<&mav::COMMAND_INT_DATA>,
    ) {
        let id = command as u32;
        let out = match int {
            Some(c) if id == CMD_DO_REPOSITION => self.reposition(c),
            _ => self.command(id, p),
        };
        self.log().commands.push((self.now_s(), id, out.result));
        let back = Dest::To(from.origin);
        if let Some(text) = &out.text {
            self.queue(back, mavmsg::statustext(3, text));
        }
        self.queue(
            back,
            mavmsg::command_ack(command, out.result, (from.system, from.component)),
        );
        if out.result == 0 {
            self.after_command(back, id, p[0]);
        }
    }

    /// MAV_CMD_DO_REPOSITION (COMMAND_INT, global frame): fly to the point and hold there
    /// (ArduPilot in GUIDED; PX4 switches to its hold mode).
    fn reposition(&mut self, c: &mav::COMMAND_INT_DATA) -> CommandOutcome {
        if !self.v.armed() || self.v.landed() {
            return no(4, "Reposition: not flying");
        }
        match self.cfg.vehicle.flavour {
            Flavour::Ardupilot if self.v.mode() != Mode::Guided => {
                return no(4, "Reposition: not in GUIDED");
            }
            Flavour::Px4 => self.v.force_mode(Mode::Loiter),
            Flavour::Ardupilot => {}
        }
        let item = mission::Item {
            x: c.x,
            y: c.y,
            z: c.z,
            frame: c.frame,
            ..Default::default()
        };
        let target = super::auto::target_ned(&item, &self.v, self.geo_origin());
        let speed = if c.param1 > 0.0 {
            f64::from(c.param1)
        } else {
            f64::INFINITY
        };
        self.v.goto(target, speed);
        ok()
    }

    fn command(&mut self, id: u32, p: [f32; 7]) -> CommandOutcome {
        let f = self.cfg.vehicle.flavour;
        match id {
            mavmsg::CMD_DO_SET_MODE => match f.custom_mode_from_params(p[0], p[1], p[2]) {
                Some(custom) => self.v.set_mode(custom),
                None => no(2, "Mode change failed: not a custom mode"),
            },
            mavmsg::CMD_COMPONENT_ARM_DISARM if p[0] > 0.5 && self.cfg.faults.refuse_arm => {
                no(2, "PreArm: Battery below minimum arming voltage")
            }
            mavmsg::CMD_COMPONENT_ARM_DISARM if p[0] > 0.5 && !self.ready() => {
                no(1, "PreArm: EKF not ready, waiting for GPS")
            }
            mavmsg::CMD_COMPONENT_ARM_DISARM => {
                self.v.arm(p[0] > 0.5, (p[1] - 21196.0).abs() < 0.5)
            }
            mavmsg::CMD_NAV_TAKEOFF => self.v.takeoff(f64::from(p[6])),
            mavmsg::CMD_NAV_LAND => self.v.set_mode(f.custom_mode(Mode::Land)),
            mavmsg::CMD_NAV_RETURN_TO_LAUNCH => self.v.set_mode(f.custom_mode(Mode::Rtl)),
            CMD_MISSION_START => {
                if !self.v.armed() {
                    return no(4, "Mission start: not armed");
                }
                if self.missions.items().is_empty() {
                    return no(4, "Mission start: no mission");
                }
                let out = self.v.set_mode(f.custom_mode(Mode::Auto));
                if out.result == 0 {
                    self.auto.start();
                }
                out
            }
            mavmsg::CMD_SET_MESSAGE_INTERVAL => {
                let id = p[0] as u32;
                if f == Flavour::Ardupilot && p[2] != 0.0 {
                    return no(4, "SET_MESSAGE_INTERVAL: param3 must be 0");
                }
                if !TELEMETRY_IDS.contains(&id) {
                    return no(3, "SET_MESSAGE_INTERVAL: message not supported");
                }
                let now = self.now_s();
                self.streams.set_interval_us(id, p[1], now);
                ok()
            }
            mavmsg::CMD_REQUEST_AUTOPILOT_CAPABILITIES => ok(),
            mavmsg::CMD_REQUEST_MESSAGE if p[0] as u32 == mavmsg::ID_AUTOPILOT_VERSION => ok(),
            mavmsg::CMD_REQUEST_MESSAGE => {
                let id = p[0] as u32;
                if id == mavmsg::ID_GPS_GLOBAL_ORIGIN && self.v.origin().is_none() {
                    return no(4, "GPS_GLOBAL_ORIGIN: EKF origin not set");
                }
                if !TELEMETRY_IDS.contains(&id) {
                    return no(3, "REQUEST_MESSAGE: message not supported");
                }
                if self.telemetry(id).is_none() {
                    return no(4, "REQUEST_MESSAGE: nothing to report yet");
                }
                ok()
            }
            _ => CommandOutcome {
                result: 3,
                text: None,
            },
        }
    }

    /// Work a command does after its ACK (REQUEST_MESSAGE's reply follows the ACK, to the
    /// sender).
    fn after_command(&mut self, back: Dest, id: u32, p1: f32) {
        let version = (id == mavmsg::CMD_REQUEST_MESSAGE
            && p1 as u32 == mavmsg::ID_AUTOPILOT_VERSION)
            || id == mavmsg::CMD_REQUEST_AUTOPILOT_CAPABILITIES;
        if version {
            // "4.5.0 official" (ArduPilot numbering), uid from our system id.
            let sw = (4 << 24) | (5 << 16) | 255;
            let m = mavmsg::autopilot_version(sw, u64::from(self.cfg.identity.system_id));
            self.queue(back, m);
            return;
        }
        if id == mavmsg::CMD_REQUEST_MESSAGE
            && let Some(m) = self.telemetry(p1 as u32)
        {
            self.queue(back, m);
        }
    }
}
