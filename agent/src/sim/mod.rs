//! The simulated autopilot (`ckmpilot sim`): a MAVLink endpoint that stands in for the aircraft.
//!
//! It speaks over any [`VehicleLink`] — UDP for `ckmpilot sim`, `demo` and the end-to-end tests,
//! an in-process [`crate::link::ChannelLink`] for dry runs — and answers as ArduPilot Copter or
//! PX4 would: a 1 Hz HEARTBEAT with the flavour's mode numbers, DO_SET_MODE / SET_MODE,
//! arm/disarm, takeoff, land, RTL, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, SET_GPS_GLOBAL_ORIGIN,
//! COMMAND_ACK with STATUSTEXT reasons, and velocity setpoints under the flavour's rules
//! ([`vehicle`]). Telemetry is only what was requested.
//!
//! Fault injection ([`Faults`]): random packet loss both ways, added latency on everything it
//! sends, a silence window (it sends nothing: heartbeat and telemetry stop), and a mode change
//! "by the pilot" at a given time.

mod faults;
pub mod proxy;
pub mod vehicle;

pub use faults::{
    FaultParseError, Faults, LatencyMs, LossProbability, PilotModeChange, SilenceWindow,
};

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use tokio::time::{Duration, Instant, MissedTickBehavior};

use planner::geodesy::{GeoPoint, LocalFrame};

use crate::flavour::{BASE_MODE_ARMED, BASE_MODE_CUSTOM, Flavour, Mode};
use crate::link::{Identity, LinkError, Msg, VehicleLink, spawn_receiver};
use crate::mavmsg;
use vehicle::{SetpointRecord, VehicleConfig, VehicleEvents, VehicleSim};

/// The simulator's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SimConfig {
    pub vehicle: VehicleConfig,
    pub identity: Identity,
    pub faults: Faults,
    /// Physics and scheduling tick, s.
    pub tick_s: f64,
    /// The geodetic frame the LOCAL_NED origin is placed in (for GLOBAL_POSITION_INT).
    pub geo_fallback: GeoPoint,
    /// Seconds after boot before the vehicle is ready, as a real autopilot aligning its EKF and
    /// acquiring GPS is not: until then no LOCAL_POSITION_NED, GPS without a fix (if it has
    /// one) and SYS_STATUS with the pre-arm check failing. 0: ready at once.
    pub ready_after_s: f64,
}

impl SimConfig {
    pub fn new(vehicle: VehicleConfig, geo_fallback: GeoPoint) -> Self {
        SimConfig {
            vehicle,
            identity: Identity {
                system_id: 1,
                component_id: 1,
            },
            faults: Faults::default(),
            tick_s: 0.02,
            geo_fallback,
            ready_after_s: 0.0,
        }
    }
}

/// Where the vehicle was.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub t_s: f64,
    pub pos_ned_m: [f64; 3],
    pub vel_ned_mps: [f64; 3],
    pub armed: bool,
    pub custom_mode: u32,
}

/// What the simulator saw and did, for tests and reports.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SimRecord {
    pub setpoints: Vec<SetpointRecord>,
    /// The vehicle at every tick.
    pub track: Vec<TrackPoint>,
    /// (time, custom mode) at every mode change.
    pub modes: Vec<(f64, u32)>,
    /// (time, command id, MAV_RESULT) of every COMMAND_LONG.
    pub commands: Vec<(f64, u32, u8)>,
    pub events: VehicleEvents,
    pub heartbeats_sent: u64,
    pub peer_heartbeats: u64,
    pub dropped_in: u64,
    pub dropped_out: u64,
    /// Messages the simulator ignored because they were addressed to another system.
    pub not_for_us: u64,
}

impl SimRecord {
    /// The tracked position that lay farthest outside `fence` (ENU box; the NED track converted
    /// with its origin at the ENU origin) between `from_s` and `to_s`: (distance outside in m,
    /// negative while inside; time; ENU position). `None` without a tracked point in the window.
    pub fn worst_fence_point(
        &self,
        fence: &planner::kinematics::FlightBox,
        from_s: f64,
        to_s: f64,
    ) -> Option<(f64, f64, nalgebra::Vector3<f64>)> {
        self.track
            .iter()
            .filter(|p| p.t_s >= from_s && p.t_s < to_s)
            .map(|p| {
                let e = crate::frame::vec_enu([
                    p.pos_ned_m[0] as f32,
                    p.pos_ned_m[1] as f32,
                    p.pos_ned_m[2] as f32,
                ]);
                let out = (0..3)
                    .map(|k| (fence.min_enu_m[k] - e[k]).max(e[k] - fence.max_enu_m[k]))
                    .fold(f64::NEG_INFINITY, f64::max);
                (out, p.t_s, e)
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))
    }
}

struct Endpoint<L> {
    link: Arc<L>,
    cfg: SimConfig,
    v: VehicleSim,
    rng: StdRng,
    start: Instant,
    outbox: VecDeque<(f64, Msg)>,
    streams: HashMap<u32, (f64, f64)>,
    record: Arc<Mutex<SimRecord>>,
    pilot_done: bool,
    next_heartbeat_s: f64,
    peer: Option<Identity>,
}

/// Runs the simulated autopilot on `link` until the link closes. Everything it observes is
/// appended to `record`.
pub async fn run<L: VehicleLink>(
    link: Arc<L>,
    cfg: SimConfig,
    record: Arc<Mutex<SimRecord>>,
) -> Result<(), LinkError> {
    let mut rx = spawn_receiver(link.clone());
    let mut ep = Endpoint {
        link,
        cfg,
        v: VehicleSim::new(cfg.vehicle),
        rng: StdRng::seed_from_u64(cfg.faults.seed),
        start: Instant::now(),
        outbox: VecDeque::new(),
        streams: HashMap::new(),
        record,
        pilot_done: false,
        next_heartbeat_s: 0.0,
        peer: None,
    };
    let mut tick = tokio::time::interval(Duration::from_secs_f64(cfg.tick_s));
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut last = Instant::now();
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let now = Instant::now();
                let dt = (now - last).as_secs_f64();
                last = now;
                ep.tick(dt).await?;
            }
            m = rx.recv() => match m {
                Some((h, msg)) => ep.handle(h, msg).await?,
                None => return Ok(()),
            },
        }
    }
}

/// The messages [`Endpoint::telemetry`] can stream (some only once there is something to say:
/// no LOCAL_POSITION_NED before the vehicle is ready, no GPS_GLOBAL_ORIGIN without an origin).
const TELEMETRY_IDS: [u32; 7] = [
    mavmsg::ID_LOCAL_POSITION_NED,
    mavmsg::ID_ATTITUDE,
    mavmsg::ID_GLOBAL_POSITION_INT,
    mavmsg::ID_HOME_POSITION,
    mavmsg::ID_GPS_GLOBAL_ORIGIN,
    mavmsg::ID_SYS_STATUS,
    mavmsg::ID_GPS_RAW_INT,
];

impl<L: VehicleLink> Endpoint<L> {
    fn now_s(&self) -> f64 {
        (Instant::now() - self.start).as_secs_f64()
    }

    fn log(&self) -> std::sync::MutexGuard<'_, SimRecord> {
        self.record.lock().unwrap_or_else(|e| e.into_inner())
    }

    async fn tick(&mut self, dt: f64) -> Result<(), LinkError> {
        self.v.step(dt);
        let t = self.now_s();
        if let Some((at, mode)) = self.cfg.faults.pilot_mode
            && !self.pilot_done
            && t >= at
        {
            self.pilot_done = true;
            tracing::info!("sim: the pilot switches to {mode}");
            self.v.force_mode(mode);
        }
        {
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
        for text in self.v.take_texts() {
            self.queue(mavmsg::statustext(4, &text));
        }
        if t >= self.next_heartbeat_s {
            self.next_heartbeat_s = t + 1.0;
            self.queue(self.heartbeat());
            self.log().heartbeats_sent += 1;
        }
        let due: Vec<u32> = self
            .streams
            .iter()
            .filter(|(_, (_, next))| *next <= t)
            .map(|(id, _)| *id)
            .collect();
        for id in due {
            if let Some((interval, next)) = self.streams.get_mut(&id) {
                *next += *interval;
                if *next < t {
                    *next = t + *interval;
                }
            }
            if let Some(m) = self.telemetry(id) {
                self.queue(m);
            }
        }
        self.flush(t).await
    }

    /// Queues a message, applying loss; `flush` sends what is due (latency, silence).
    fn queue(&mut self, msg: Msg) {
        if self.cfg.faults.loss > 0.0 && self.rng.random::<f64>() < self.cfg.faults.loss {
            self.log().dropped_out += 1;
            return;
        }
        let due = self.now_s() + self.cfg.faults.latency_s;
        self.outbox.push_back((due, msg));
    }

    async fn flush(&mut self, t: f64) -> Result<(), LinkError> {
        let silent = self
            .cfg
            .faults
            .silence_s
            .is_some_and(|(a, b)| t >= a && t < b);
        while self.outbox.front().is_some_and(|(due, _)| *due <= t) {
            let Some((_, msg)) = self.outbox.pop_front() else {
                break;
            };
            if silent {
                self.log().dropped_out += 1;
                continue;
            }
            self.link.send(&msg).await?;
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

    fn time_boot_ms(&self) -> u32 {
        (self.now_s() * 1000.0) as u32
    }

    fn ready(&self) -> bool {
        self.now_s() >= self.cfg.ready_after_s
    }

    fn telemetry(&self, id: u32) -> Option<Msg> {
        let p = self.v.pos_ned_m();
        let vel = self.v.vel_ned_mps();
        let ms = self.time_boot_ms();
        let ready = self.ready();
        match id {
            mavmsg::ID_LOCAL_POSITION_NED => ready.then(|| mavmsg::local_position_ned(ms, p, vel)),
            mavmsg::ID_GPS_RAW_INT => {
                let fix = match (self.cfg.vehicle.origin.is_some(), ready) {
                    (false, _) => 0,
                    (true, false) => 1,
                    (true, true) => 3,
                };
                Some(mavmsg::gps_raw_int(
                    u64::from(ms) * 1000,
                    fix,
                    &self.geo_origin(),
                ))
            }
            mavmsg::ID_ATTITUDE => Some(mavmsg::attitude(ms, self.v.yaw_rad())),
            mavmsg::ID_GLOBAL_POSITION_INT => {
                let frame = LocalFrame::new(self.geo_origin());
                let enu = crate::frame::vec_enu([p.x as f32, p.y as f32, p.z as f32]);
                let g = frame.to_geodetic(&enu);
                let home_alt = -self.v.home_ned_m().z;
                Some(mavmsg::global_position_int(
                    ms,
                    &g,
                    enu.z - home_alt,
                    vel,
                    self.v.yaw_rad(),
                ))
            }
            mavmsg::ID_HOME_POSITION => {
                let frame = LocalFrame::new(self.geo_origin());
                let h = self.v.home_ned_m();
                let g =
                    frame.to_geodetic(&crate::frame::vec_enu([h.x as f32, h.y as f32, h.z as f32]));
                Some(mavmsg::home_position(&g, h))
            }
            mavmsg::ID_GPS_GLOBAL_ORIGIN => self.v.origin().map(|o| mavmsg::gps_global_origin(&o)),
            mavmsg::ID_SYS_STATUS => Some(mavmsg::sys_status(ready)),
            _ => None,
        }
    }

    // SET_MODE and SET_GPS_GLOBAL_ORIGIN are deprecated in MAVLink but still sent by ground
    // stations and honoured by both autopilots, so the simulator honours them too.
    #[allow(deprecated)]
    async fn handle(&mut self, h: mavlink::MavHeader, msg: Msg) -> Result<(), LinkError> {
        if self.cfg.faults.loss > 0.0 && self.rng.random::<f64>() < self.cfg.faults.loss {
            self.log().dropped_in += 1;
            return Ok(());
        }
        let me = self.cfg.identity;
        let for_me = |sys: u8, comp: u8| {
            (sys == 0 || sys == me.system_id) && (comp == 0 || comp == me.component_id)
        };
        let t = self.now_s();
        match msg {
            Msg::HEARTBEAT(_) => {
                self.log().peer_heartbeats += 1;
                self.peer = Some(Identity {
                    system_id: h.system_id as u8,
                    component_id: h.component_id,
                });
            }
            Msg::COMMAND_LONG(c) => {
                if !for_me(c.target_system, c.target_component) {
                    self.log().not_for_us += 1;
                    return Ok(());
                }
                let id = c.command as u32;
                let out = self.command(
                    id,
                    [
                        c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                    ],
                );
                self.log().commands.push((t, id, out.result));
                if let Some(text) = &out.text {
                    self.queue(mavmsg::statustext(3, text));
                }
                self.queue(mavmsg::command_ack(c.command, out.result));
                if out.result == 0 {
                    self.after_command(id, c.param1);
                }
            }
            // A ping request (target 0) and a timesync request (tc1 0) are answered, as both
            // autopilots do; answers to our own requests are not.
            Msg::PING(p) if p.target_system == 0 => {
                self.queue(mavmsg::ping_reply(&p, h.system_id as u8, h.component_id));
            }
            Msg::TIMESYNC(ts) if ts.tc1 == 0 => {
                let now_ns = (self.now_s() * 1e9) as i64;
                self.queue(mavmsg::timesync_reply(&ts, now_ns));
            }
            Msg::SET_MODE(m) if m.target_system == me.system_id => {
                let out = self.v.set_mode(m.custom_mode);
                if let Some(text) = out.text {
                    self.queue(mavmsg::statustext(3, &text));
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
                self.queue(mavmsg::gps_global_origin(&used));
            }
            Msg::PARAM_REQUEST_READ(r) if for_me(r.target_system, r.target_component) => {
                // The airframe's own speed and acceleration limits, as its autopilot names them.
                let name = mavmsg::param_name(r.param_id.as_ref());
                let l = self.cfg.vehicle.limits;
                let params = self.cfg.vehicle.flavour.limit_params();
                let values = [l.v_max_mps, l.a_max_mps2];
                if let Some(k) = params.iter().position(|(n, _)| *n == name) {
                    let (n, factor) = params[k];
                    let value = (values[k] / factor) as f32;
                    self.queue(mavmsg::param_value(n, value, k as u16, params.len() as u16));
                }
            }
            Msg::SET_POSITION_TARGET_LOCAL_NED(s) => {
                if !for_me(s.target_system, s.target_component) {
                    self.log().not_for_us += 1;
                    return Ok(());
                }
                let rec = self.v.velocity_setpoint(
                    [s.vx, s.vy, s.vz],
                    s.yaw,
                    s.type_mask.bits(),
                    s.coordinate_frame as u8,
                );
                let received_s = self.now_s();
                self.log()
                    .setpoints
                    .push(vehicle::SetpointRecord { received_s, ..rec });
            }
            _ => {}
        }
        Ok(())
    }

    fn command(&mut self, id: u32, p: [f32; 7]) -> vehicle::CommandOutcome {
        let f = self.cfg.vehicle.flavour;
        let no = |result: u8, text: &str| vehicle::CommandOutcome {
            result,
            text: Some(text.to_owned()),
        };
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
            mavmsg::CMD_SET_MESSAGE_INTERVAL => {
                let id = p[0] as u32;
                if f == Flavour::Ardupilot && p[2] != 0.0 {
                    return no(4, "SET_MESSAGE_INTERVAL: param3 must be 0");
                }
                if !TELEMETRY_IDS.contains(&id) {
                    return no(3, "SET_MESSAGE_INTERVAL: message not supported");
                }
                let us = p[1];
                if us < 0.0 {
                    self.streams.remove(&id);
                } else {
                    let interval = if us == 0.0 { 1.0 } else { f64::from(us) * 1e-6 };
                    self.streams
                        .insert(id, (interval.max(self.cfg.tick_s), self.now_s()));
                }
                vehicle::CommandOutcome {
                    result: 0,
                    text: None,
                }
            }
            mavmsg::CMD_REQUEST_AUTOPILOT_CAPABILITIES => vehicle::CommandOutcome {
                result: 0,
                text: None,
            },
            mavmsg::CMD_REQUEST_MESSAGE if p[0] as u32 == mavmsg::ID_AUTOPILOT_VERSION => {
                vehicle::CommandOutcome {
                    result: 0,
                    text: None,
                }
            }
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
                vehicle::CommandOutcome {
                    result: 0,
                    text: None,
                }
            }
            _ => vehicle::CommandOutcome {
                result: 3,
                text: None,
            },
        }
    }

    /// Work a command does after its ACK (REQUEST_MESSAGE's reply follows the ACK).
    fn after_command(&mut self, id: u32, p1: f32) {
        let version = (id == mavmsg::CMD_REQUEST_MESSAGE
            && p1 as u32 == mavmsg::ID_AUTOPILOT_VERSION)
            || id == mavmsg::CMD_REQUEST_AUTOPILOT_CAPABILITIES;
        if version {
            // "4.5.0 official" (ArduPilot numbering), uid from our system id.
            let sw = (4 << 24) | (5 << 16) | 255;
            self.queue(mavmsg::autopilot_version(
                sw,
                u64::from(self.cfg.identity.system_id),
            ));
            return;
        }
        if id == mavmsg::CMD_REQUEST_MESSAGE
            && let Some(m) = self.telemetry(p1 as u32)
        {
            self.queue(m);
        }
    }
}

#[cfg(test)]
mod tests;
