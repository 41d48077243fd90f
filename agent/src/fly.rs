//! The flight: connect to the autopilot, take control, take off, run the mission loop, fly back
//! and land. Generic over [`VehicleLink`], so the same loop flies a real autopilot over UDP, the
//! simulated one over UDP loopback, and the simulated one in process (dry runs).
//!
//! # Tasks
//! - receiver: every frame from the link into [`Shared`] (only the autopilot's system/component
//!   once it is known);
//! - heartbeat: our HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID);
//! - planner: every planner step `dt`, radio → controller → supervisor, publishing a fresh
//!   setpoint with its time;
//! - streamer: at `stream_hz` (≥ 10 Hz) re-sends the latest setpoint — unless it is older than
//!   `stall_timeout_s` (the planner stalled: streaming stops so the autopilot's own failsafe takes
//!   over; a stale velocity is never replayed) or we do not hold authority;
//! - main: the sequence below, and the authority watch: autopilot heartbeat lost for
//!   `heartbeat_timeout_s` → stop commanding; back with our mode → resume; any mode we did not ask
//!   for → yield for good (never fight the pilot or a failsafe).
//!
//! # Sequence
//! heartbeat → flavour → telemetry intervals → EKF origin (read it, or set it to the scenario's
//! `[geo]` with SET_GPS_GLOBAL_ORIGIN) → ArduPilot: GUIDED, arm, NAV_TAKEOFF to H_min;
//! PX4: stream a hold for 1.5 s, OFFBOARD, arm, climb by velocity → mission → back at the start →
//! LAND or RTL → disarmed. A mode counts as entered only once the autopilot's HEARTBEAT shows it.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use nalgebra::Vector3;
use serde::Serialize;
use tokio::time::{Duration, Instant, MissedTickBehavior};

use planner::channel::ChannelModel;
use planner::env::EnvConfig;
use planner::geodesy::{GeoPoint, LocalFrame};
use planner::kinematics::max_approach_speed_mps;
use planner::mission::MissionParams;
use planner::mission::Planner;

use crate::controller::{DeliveryReport, MissionController, Phase, VehicleView};
use crate::flavour::{BASE_MODE_ARMED, Flavour, Mode};
use crate::frame::{LocalNed, heading_enu_rad, vec_enu, vec_ned, yaw_ned_rad};
use crate::link::{Identity, LinkError, LinkStats, Msg, VehicleLink, spawn_receiver};
use crate::mavmsg;
use crate::radio::Radio;
use crate::supervisor::{Setpoint, Supervisor, SupervisorConfig, SupervisorStats, Verdict};

/// What to do once back at the start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Finish {
    Land,
    Rtl,
}

/// The flight's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlyConfig {
    pub identity: Identity,
    /// Expected autopilot; `None` detects it from the heartbeat.
    pub flavour: Option<Flavour>,
    /// Setpoint stream rate, Hz (≥ 10: PX4 drops OFFBOARD below 2 Hz).
    pub stream_hz: f64,
    pub heartbeat_timeout_s: f64,
    /// No fresh setpoint for this long → stop streaming.
    pub stall_timeout_s: f64,
    pub command_timeout_s: f64,
    /// Attempts per command (the first plus retries).
    pub command_attempts: u32,
    pub connect_timeout_s: f64,
    /// Time for a mode change to show in the heartbeat.
    pub mode_timeout_s: f64,
    /// LOCAL_POSITION_NED rate requested, Hz.
    pub telemetry_hz: f64,
    pub finish: Finish,
    /// The vehicle must start within this horizontal distance of the scenario's start, m.
    pub start_tolerance_m: f64,
    /// PX4 climb rate to H_min, m/s.
    pub climb_mps: f64,
    pub takeoff_timeout_s: f64,
    pub land_timeout_s: f64,
    /// Autopilot velocity response lag, added to the supervisor's look-ahead, s.
    pub response_lag_s: f64,
    /// Keep this far inside the geofence, m.
    pub fence_margin_m: f64,
    /// Fault injection for drills and tests: the planner task hangs this many mission seconds
    /// in.
    pub stall_planner_after_s: Option<f64>,
}

impl Default for FlyConfig {
    fn default() -> Self {
        FlyConfig {
            identity: Identity {
                system_id: 1,
                component_id: 191,
            },
            flavour: None,
            stream_hz: 10.0,
            heartbeat_timeout_s: 3.0,
            stall_timeout_s: 1.5,
            command_timeout_s: 1.0,
            command_attempts: 5,
            connect_timeout_s: 30.0,
            mode_timeout_s: 3.0,
            telemetry_hz: 20.0,
            finish: Finish::Land,
            start_tolerance_m: 25.0,
            climb_mps: 10.0,
            takeoff_timeout_s: 180.0,
            land_timeout_s: 240.0,
            response_lag_s: 0.5,
            fence_margin_m: 2.0,
            stall_planner_after_s: None,
        }
    }
}

/// Why a flight could not go on.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error(
        "no autopilot heartbeat within {0:.0} s (is the autopilot on the link, and is it ArduPilot or PX4?)"
    )]
    NoHeartbeat(f64),
    #[error("the autopilot is {found}, but --autopilot says {expected}")]
    FlavourMismatch { expected: Flavour, found: Flavour },
    #[error("command {command} was refused: {result}{}", text.as_ref().map(|t| format!(" ({t})")).unwrap_or_default())]
    CommandFailed {
        command: String,
        result: String,
        text: Option<String>,
    },
    #[error("command {command}: no COMMAND_ACK after {attempts} attempts of {timeout_s:.1} s")]
    CommandTimeout {
        command: String,
        attempts: u32,
        timeout_s: f64,
    },
    #[error(
        "the autopilot did not enter {wanted} within {timeout_s:.1} s (heartbeat shows {shown})"
    )]
    ModeNotEntered {
        wanted: String,
        shown: String,
        timeout_s: f64,
    },
    #[error("EKF origin: {0}")]
    Origin(String),
    #[error("no LOCAL_POSITION_NED from the autopilot within {0:.0} s")]
    NoPosition(f64),
    #[error(
        "the vehicle is {distance_m:.0} m from the scenario's start (at most {tolerance_m:.0} m allowed)"
    )]
    StartTooFar { distance_m: f64, tolerance_m: f64 },
    #[error("takeoff did not reach {target_m:.0} m within {timeout_s:.0} s (at {reached_m:.1} m)")]
    Takeoff {
        target_m: f64,
        reached_m: f64,
        timeout_s: f64,
    },
    #[error("supervisor: {0}")]
    Supervisor(String),
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// How a flight ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Outcome {
    /// Every payload delivered, back at the start, landed (or RTL done).
    Completed,
    /// The pilot (or an autopilot failsafe) changed the mode: we stopped commanding.
    Yielded { mode: String, at_s: f64 },
    /// The supervisor aborted the mission to RTL.
    Aborted { reason: String },
    /// The planner stalled and the stream was stopped; the autopilot's failsafe took over.
    Stalled { at_s: f64 },
    /// Timed out waiting for the vehicle to land.
    LandTimeout,
}

/// One planner step as flown.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlownStep {
    pub t_s: f64,
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_mps: Vector3<f64>,
    pub setpoint: Setpoint,
    /// Which supervisor limits shaped the setpoint.
    pub clamps: crate::supervisor::Clamps,
    pub phase: Phase,
    pub gus_done: usize,
    /// Cumulative bits each GU has acknowledged, as of this step.
    pub delivered_bits: Vec<f64>,
    /// Which GUs were associated over the interval that ended at this step.
    pub associated: Vec<bool>,
}

/// What happened in a flight.
#[derive(Debug, Clone, Serialize)]
pub struct FlightReport {
    pub flavour: Option<Flavour>,
    pub outcome: Outcome,
    /// Mission start (after takeoff) to back at the start, s.
    pub mission_time_s: Option<f64>,
    /// Mission start to the last payload delivered, s.
    pub payload_complete_s: Option<f64>,
    pub delivered_bits: Vec<f64>,
    pub gus_done: usize,
    pub steps: Vec<FlownStep>,
    pub setpoints_sent: u64,
    /// Intervals between consecutive setpoint sends, s.
    pub stream_intervals_s: Vec<f64>,
    pub supervisor: SupervisorStats,
    pub link: LinkStats,
    /// (seconds since connect, what happened).
    pub events: Vec<(f64, String)>,
    pub suspensions: u32,
    pub planner: String,
    pub planning_channel: String,
    pub radio: String,
}

/// Who commands the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Authority {
    /// Not yet streaming (before takeoff control).
    Idle,
    Commanding,
    /// Autopilot heartbeat lost: silent until it returns.
    Suspended,
    /// Someone else changed the mode: silent for good.
    Yielded,
}

/// The progress a caller can show.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Progress {
    pub stage: String,
    pub mission_t_s: f64,
    pub gus_done: usize,
    pub gus: usize,
    pub pos_enu_m: Vector3<f64>,
    pub tx_power_dbm: f64,
}

/// A progress callback.
pub type ProgressFn = Arc<dyn Fn(&Progress) + Send + Sync>;

/// State shared between the tasks (a std mutex, never held across an await).
#[derive(Debug)]
struct Shared {
    start: Instant,
    ap: Option<Identity>,
    flavour: Option<Flavour>,
    last_hb: Option<Instant>,
    custom_mode: u32,
    armed: bool,
    /// Latest LOCAL_POSITION_NED: (received, NED position, NED velocity).
    local: Option<(Instant, [f32; 3], [f32; 3])>,
    yaw_ned_rad: f64,
    origin: Option<GeoPoint>,
    acks: VecDeque<(u32, u8)>,
    texts: VecDeque<String>,
    authority: Authority,
    /// The authority to return to when a lost heartbeat comes back.
    before_suspend: Authority,
    /// The mode we are in or asked for; anything else is someone else's.
    expected: Option<Mode>,
    fresh: Option<(Setpoint, Instant)>,
    stalled_at: Option<Instant>,
    /// The planner is holding because telemetry is stale (not a planner stall).
    telemetry_gap: bool,
    gap_logged: bool,
    setpoints_sent: u64,
    last_send: Option<Instant>,
    intervals: Vec<f64>,
    events: Vec<(f64, String)>,
    suspensions: u32,
    yielded: Option<(String, f64)>,
    frame: LocalNed,
}

impl Shared {
    fn event(&mut self, what: String) {
        let t = (Instant::now() - self.start).as_secs_f64();
        tracing::info!("{what}");
        self.events.push((t, what));
    }

    fn mode(&self) -> Mode {
        self.flavour
            .map(|f| f.decode_mode(self.custom_mode))
            .unwrap_or(Mode::Other(self.custom_mode))
    }
}

/// Everything a flight needs besides the link.
pub struct Mission {
    pub params: MissionParams,
    pub env: EnvConfig,
    pub gus_enu_m: Vec<Vector3<f64>>,
    /// The scenario's geodetic origin (`[geo]`).
    pub geo: GeoPoint,
    pub planner: Box<dyn Planner>,
    pub channel: Arc<dyn ChannelModel>,
    pub radio: Box<dyn Radio>,
}

impl std::fmt::Debug for Mission {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mission")
            .field("planner", &self.planner.name())
            .field("channel", &self.channel.name())
            .finish_non_exhaustive()
    }
}

struct Flight<L> {
    link: Arc<L>,
    cfg: FlyConfig,
    shared: Arc<Mutex<Shared>>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

fn lock(s: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|e| e.into_inner())
}

/// Flies `mission` over `link`. Errors are failures to start or to command; a pilot taking over
/// is an [`Outcome`], not an error.
pub async fn fly<L: VehicleLink>(
    link: Arc<L>,
    mission: Mission,
    cfg: FlyConfig,
    progress: Option<ProgressFn>,
) -> Result<FlightReport, FlyError> {
    let shared = Arc::new(Mutex::new(Shared {
        start: Instant::now(),
        ap: None,
        flavour: None,
        last_hb: None,
        custom_mode: 0,
        armed: false,
        local: None,
        yaw_ned_rad: 0.0,
        origin: None,
        acks: VecDeque::new(),
        texts: VecDeque::new(),
        authority: Authority::Idle,
        before_suspend: Authority::Idle,
        expected: None,
        fresh: None,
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
    }));
    let mut f = Flight {
        link,
        cfg,
        shared,
        tasks: vec![],
    };
    let out = f.run(mission, progress).await;
    for t in &f.tasks {
        t.abort();
    }
    out
}

impl<L: VehicleLink> Flight<L> {
    fn s(&self) -> MutexGuard<'_, Shared> {
        lock(&self.shared)
    }

    fn target(&self) -> (u8, u8) {
        let ap = self.s().ap.unwrap_or(Identity {
            system_id: 1,
            component_id: 1,
        });
        (ap.system_id, ap.component_id)
    }

    fn spawn_io(&mut self) {
        // Receiver.
        let mut rx = spawn_receiver(self.link.clone());
        let shared = self.shared.clone();
        let want = self.cfg.flavour;
        self.tasks.push(tokio::spawn(async move {
            while let Some((h, msg)) = rx.recv().await {
                let mut s = lock(&shared);
                let from = Identity {
                    system_id: h.system_id as u8,
                    component_id: h.component_id,
                };
                if s.ap.is_none() {
                    if let Msg::HEARTBEAT(hb) = &msg
                        && let Some(fl) = Flavour::from_mav_autopilot(hb.autopilot as u8)
                        && want.is_none_or(|w| w == fl)
                    {
                        s.ap = Some(from);
                        s.flavour = Some(fl);
                        s.event(format!(
                            "autopilot: {fl} (system {}, component {})",
                            from.system_id, from.component_id
                        ));
                    } else {
                        continue;
                    }
                }
                if s.ap != Some(from) {
                    continue;
                }
                match msg {
                    Msg::HEARTBEAT(hb) => {
                        s.last_hb = Some(Instant::now());
                        s.custom_mode = hb.custom_mode;
                        s.armed = hb.base_mode.bits() & BASE_MODE_ARMED != 0;
                    }
                    Msg::LOCAL_POSITION_NED(p) => {
                        s.local = Some((Instant::now(), [p.x, p.y, p.z], [p.vx, p.vy, p.vz]));
                    }
                    Msg::ATTITUDE(a) => s.yaw_ned_rad = f64::from(a.yaw),
                    Msg::GPS_GLOBAL_ORIGIN(o) => s.origin = Some(mavmsg::origin_of(&o)),
                    Msg::COMMAND_ACK(a) => {
                        s.acks
                            .push_back((a.command as u32, mavmsg::result_code(a.result)));
                        if s.acks.len() > 64 {
                            s.acks.pop_front();
                        }
                    }
                    Msg::STATUSTEXT(t) => {
                        let text = mavmsg::statustext_str(&t);
                        tracing::info!("autopilot says: {text}");
                        s.texts.push_back(text);
                        if s.texts.len() > 32 {
                            s.texts.pop_front();
                        }
                    }
                    _ => {}
                }
            }
        }));
        // Heartbeat.
        let link = self.link.clone();
        self.tasks.push(tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs(1));
            loop {
                tick.tick().await;
                if let Err(e) = link.send(&mavmsg::heartbeat_onboard()).await {
                    tracing::warn!("heartbeat: {e}");
                }
            }
        }));
        // Streamer.
        let link = self.link.clone();
        let shared = self.shared.clone();
        let cfg = self.cfg;
        self.tasks.push(tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.stream_hz));
            tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
            loop {
                tick.tick().await;
                let now = Instant::now();
                let msg = {
                    let mut s = lock(&shared);
                    if s.authority != Authority::Commanding {
                        s.last_send = None;
                        continue;
                    }
                    let Some((sp, at)) = s.fresh else { continue };
                    if (now - at).as_secs_f64() > cfg.stall_timeout_s {
                        if s.telemetry_gap {
                            if !s.gap_logged {
                                s.gap_logged = true;
                                s.event("no telemetry: setpoint stream paused".into());
                            }
                        } else if s.stalled_at.is_none() {
                            s.stalled_at = Some(now);
                            s.event(format!(
                                "planner stalled: no fresh setpoint for {:.1} s, stream stopped (the autopilot's failsafe takes over)",
                                (now - at).as_secs_f64()
                            ));
                        }
                        s.last_send = None;
                        continue;
                    }
                    let ap = s.ap.unwrap_or(Identity {
                        system_id: 1,
                        component_id: 1,
                    });
                    if let Some(prev) = s.last_send {
                        let dt = (now - prev).as_secs_f64();
                        s.intervals.push(dt);
                    }
                    s.last_send = Some(now);
                    s.setpoints_sent += 1;
                    let ms = (now - s.start).as_millis() as u32;
                    mavmsg::velocity_setpoint(
                        (ap.system_id, ap.component_id),
                        ms,
                        vec_ned(&sp.vel_enu_mps),
                        yaw_ned_rad(sp.heading_enu_rad) as f32,
                    )
                };
                if let Err(e) = link.send(&msg).await {
                    tracing::warn!("setpoint: {e}");
                }
            }
        }));
    }

    /// Publishes a setpoint for the streamer (a planner that recovers from a stall resumes the
    /// stream, unless the mode is no longer ours).
    fn publish(&self, sp: Setpoint) {
        let mut s = self.s();
        s.fresh = Some((sp, Instant::now()));
        if s.stalled_at.take().is_some() {
            s.event("planner recovered: streaming again".into());
        }
        s.gap_logged = false;
    }

    async fn sleep(&self, secs: f64) {
        tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    }

    /// Polls until `pred` holds or `timeout_s` passes; watches authority meanwhile.
    async fn wait_until(&self, timeout_s: f64, mut pred: impl FnMut(&Shared) -> bool) -> bool {
        let end = Instant::now() + Duration::from_secs_f64(timeout_s);
        loop {
            if pred(&self.s()) {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            self.sleep(0.01).await;
        }
    }

    /// Sends a COMMAND_LONG and waits for its ACK, retrying; a refusal carries the STATUSTEXT
    /// the autopilot sent with it.
    async fn command(&self, command: u32, params: [f32; 7]) -> Result<(), FlyError> {
        let name = mavmsg::mav_cmd(command)
            .map(|c| format!("{c:?}"))
            .unwrap_or_else(|| command.to_string());
        let Some(cmd) = mavmsg::mav_cmd(command) else {
            return Err(FlyError::CommandFailed {
                command: name,
                result: "unknown to the dialect".into(),
                text: None,
            });
        };
        for attempt in 0..self.cfg.command_attempts {
            {
                let mut s = self.s();
                s.acks.retain(|(c, _)| *c != command);
                s.texts.clear();
            }
            let confirmation = attempt.min(255) as u8;
            self.link
                .send(&mavmsg::command_long(
                    self.target(),
                    cmd,
                    params,
                    confirmation,
                ))
                .await?;
            let mut result = None;
            self.wait_until(self.cfg.command_timeout_s, |s| {
                result = s
                    .acks
                    .iter()
                    .find(|(c, r)| *c == command && *r != 5)
                    .map(|(_, r)| *r);
                result.is_some()
            })
            .await;
            match result {
                Some(0) => return Ok(()),
                Some(1) => {
                    // TEMPORARILY_REJECTED: worth another try.
                    self.sleep(0.5).await;
                }
                Some(r) => {
                    // Give the STATUSTEXT that explains it a moment to arrive.
                    self.sleep(0.2).await;
                    let text = self.s().texts.iter().last().cloned();
                    return Err(FlyError::CommandFailed {
                        command: name,
                        result: result_name(r),
                        text,
                    });
                }
                None => tracing::warn!(
                    "{name}: no ACK (attempt {} of {})",
                    attempt + 1,
                    self.cfg.command_attempts
                ),
            }
        }
        Err(FlyError::CommandTimeout {
            command: name,
            attempts: self.cfg.command_attempts,
            timeout_s: self.cfg.command_timeout_s,
        })
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM (arm, not forced).
    async fn arm(&self) -> Result<(), FlyError> {
        self.command(
            mavmsg::CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await?;
        self.s().event("armed".into());
        Ok(())
    }

    /// DO_SET_MODE, then waits until the heartbeat shows the mode.
    async fn set_mode(&self, mode: Mode) -> Result<(), FlyError> {
        let fl = self.s().flavour.unwrap_or(Flavour::Ardupilot);
        self.s().expected = Some(mode);
        let [p1, p2, p3] = fl.set_mode_params(mode);
        self.command(mavmsg::CMD_DO_SET_MODE, [p1, p2, p3, 0.0, 0.0, 0.0, 0.0])
            .await?;
        let want = fl.custom_mode(mode);
        if !self
            .wait_until(self.cfg.mode_timeout_s, |s| s.custom_mode == want)
            .await
        {
            let shown = self.s().mode().to_string();
            return Err(FlyError::ModeNotEntered {
                wanted: mode.to_string(),
                shown,
                timeout_s: self.cfg.mode_timeout_s,
            });
        }
        self.s().event(format!("mode {mode} entered"));
        Ok(())
    }

    /// The vehicle in scenario ENU, if telemetry is fresh (< 1 s).
    fn view(&self, mission_start: Instant) -> Option<VehicleView> {
        let s = self.s();
        let (at, p, v) = s.local?;
        if (Instant::now() - at).as_secs_f64() > 1.0 {
            return None;
        }
        Some(VehicleView {
            t_s: (Instant::now() - mission_start).as_secs_f64(),
            pos_enu_m: s.frame.pos_enu_m(p),
            vel_enu_mps: vec_enu(v),
        })
    }

    /// Authority watch; returns the new authority.
    fn watch_authority(&self) -> Authority {
        let mut s = self.s();
        let hb_age = s
            .last_hb
            .map(|t| (Instant::now() - t).as_secs_f64())
            .unwrap_or(f64::INFINITY);
        let ours = s.expected.is_none_or(|m| s.mode() == m);
        let t = (Instant::now() - s.start).as_secs_f64();
        match s.authority {
            Authority::Commanding | Authority::Idle if hb_age > self.cfg.heartbeat_timeout_s => {
                if s.authority == Authority::Commanding {
                    s.suspensions += 1;
                }
                s.before_suspend = s.authority;
                s.authority = Authority::Suspended;
                // Whatever was planned before the loss is stale by the time the link returns.
                s.fresh = None;
                s.event(format!(
                    "autopilot heartbeat lost for {hb_age:.1} s: stopped commanding"
                ));
            }
            Authority::Commanding | Authority::Idle if !ours => {
                let mode = s.mode().to_string();
                s.authority = Authority::Yielded;
                s.yielded = Some((mode.clone(), t));
                s.event(format!(
                    "mode changed to {mode} by someone else: yielding control"
                ));
            }
            Authority::Suspended if hb_age <= 1.5 => {
                if ours {
                    s.authority = s.before_suspend;
                    s.event("autopilot heartbeat back, mode still ours: resuming".into());
                } else {
                    let mode = s.mode().to_string();
                    s.authority = Authority::Yielded;
                    s.yielded = Some((mode.clone(), t));
                    s.event(format!(
                        "autopilot back in {mode}, not ours: yielding control"
                    ));
                }
            }
            _ => {}
        }
        s.authority
    }

    async fn run(
        &mut self,
        mut mission: Mission,
        progress: Option<ProgressFn>,
    ) -> Result<FlightReport, FlyError> {
        self.spawn_io();
        let cfg = self.cfg;
        let show = |stage: &str, t: f64, done: usize, pos: Vector3<f64>, tx: f64| {
            if let Some(p) = &progress {
                p(&Progress {
                    stage: stage.to_owned(),
                    mission_t_s: t,
                    gus_done: done,
                    gus: mission.gus_enu_m.len(),
                    pos_enu_m: pos,
                    tx_power_dbm: tx,
                });
            }
        };
        show("connecting", 0.0, 0, Vector3::zeros(), 0.0);

        // 1. The autopilot's heartbeat.
        if !self
            .wait_until(cfg.connect_timeout_s, |s| s.last_hb.is_some())
            .await
        {
            return Err(FlyError::NoHeartbeat(cfg.connect_timeout_s));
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

        // 2. Telemetry.
        let interval = |hz: f64| (1e6 / hz) as f32;
        for (id, hz) in [
            (mavmsg::ID_LOCAL_POSITION_NED, cfg.telemetry_hz),
            (mavmsg::ID_ATTITUDE, 10.0),
            (mavmsg::ID_GLOBAL_POSITION_INT, 5.0),
            (mavmsg::ID_HOME_POSITION, 0.5),
            (mavmsg::ID_SYS_STATUS, 1.0),
        ] {
            self.command(
                mavmsg::CMD_SET_MESSAGE_INTERVAL,
                [id as f32, interval(hz), 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .await?;
        }

        // 3. The local frame.
        let scenario_frame = LocalFrame::new(mission.geo);
        // The reply can be lost like any message: ask again until it comes or is refused.
        let mut have_origin = false;
        for _ in 0..cfg.command_attempts {
            match self
                .command(
                    mavmsg::CMD_REQUEST_MESSAGE,
                    [
                        mavmsg::ID_GPS_GLOBAL_ORIGIN as f32,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                    ],
                )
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
            self.s().event(
                "the autopilot has no EKF origin: setting it to the scenario's [geo]".into(),
            );
            let target = self.target().0;
            let mut ok = false;
            for _ in 0..cfg.command_attempts {
                self.link
                    .send(&mavmsg::set_gps_global_origin(target, &mission.geo))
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
        {
            let mut s = self.s();
            let origin = s.origin.unwrap_or(mission.geo);
            s.frame = LocalNed::from_ekf_origin(&scenario_frame, &origin);
            let o = s.frame.origin_enu_m();
            s.event(format!(
                "EKF origin at ENU ({:.1}, {:.1}, {:.1}) m of the scenario origin",
                o.x, o.y, o.z
            ));
        }
        if !self.wait_until(5.0, |s| s.local.is_some()).await {
            return Err(FlyError::NoPosition(5.0));
        }
        let t0 = Instant::now();
        let here = self.view(t0).ok_or(FlyError::NoPosition(1.0))?.pos_enu_m;
        let start = mission.params.start_enu_m;
        let off = (here - start).xy().norm();
        if off > cfg.start_tolerance_m {
            return Err(FlyError::StartTooFar {
                distance_m: off,
                tolerance_m: cfg.start_tolerance_m,
            });
        }

        // 4. Take control and take off to H_min.
        let mut sup = Supervisor::new(SupervisorConfig {
            limits: mission.params.limits,
            fence: mission.params.fence,
            margin_m: cfg.fence_margin_m,
            horizon_s: mission.params.dt_s,
            lag_s: cfg.response_lag_s,
            tx_power_min_dbm: mission.params.p_max_dbm - mission.env.power_range_db,
            tx_power_max_dbm: mission.params.p_max_dbm,
            max_bad_outputs: 3,
        });
        // H_min plus the fence margin: the supervisor keeps the mission that far above H_min.
        let target_z = start.z + cfg.fence_margin_m;
        // Time of the last supervisor ruling: its acceleration limit spans the real interval.
        let mut last_check: Option<Instant> = None;
        show("taking off", 0.0, 0, here, mission.params.p_max_dbm);
        match fl {
            Flavour::Ardupilot => {
                self.set_mode(Mode::Guided).await?;
                self.arm().await?;
                let climb = (target_z - here.z) as f32;
                self.command(
                    mavmsg::CMD_NAV_TAKEOFF,
                    [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, climb],
                )
                .await?;
                self.s().event(format!("takeoff to {target_z:.0} m"));
            }
            Flavour::Px4 => {
                // Stream a hold for 1.5 s so OFFBOARD is accepted, then switch and arm.
                self.publish(Setpoint::hold(0.0, mission.params.p_max_dbm));
                self.s().authority = Authority::Commanding;
                for _ in 0..15 {
                    self.publish(Setpoint::hold(0.0, mission.params.p_max_dbm));
                    self.sleep(0.1).await;
                }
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
            let auth = self.watch_authority();
            if auth == Authority::Yielded {
                let mut r = self.report(fl, &mission, None, None, vec![], &sup);
                r.planner = mission.planner.name().to_owned();
                return Ok(r);
            }
            if let Some(v) = self.view(t0) {
                reached = v.pos_enu_m.z;
                if reached >= target_z - 0.5 {
                    break;
                }
                if fl == Flavour::Px4 {
                    let up = max_approach_speed_mps(
                        target_z - reached,
                        mission.params.limits.a_max_mps2,
                        0.1,
                        cfg.climb_mps,
                    );
                    let climb = Setpoint {
                        vel_enu_mps: Vector3::new(0.0, 0.0, up),
                        heading_enu_rad: heading_enu_rad(self.s().yaw_ned_rad),
                        tx_power_dbm: mission.params.p_max_dbm,
                    };
                    // The climb goes through the supervisor like every setpoint.
                    let since = last_check.map_or(0.1, |t| (Instant::now() - t).as_secs_f64());
                    last_check = Some(Instant::now());
                    match sup.check(&[0.0; 4], &climb, &v.pos_enu_m, &v.vel_enu_mps, since) {
                        Verdict::Fly(sp, _) | Verdict::Hold { setpoint: sp, .. } => {
                            self.publish(sp)
                        }
                        Verdict::Abort { reason } => {
                            return Err(FlyError::Supervisor(format!("climb rejected: {reason}")));
                        }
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
            self.sleep(0.1).await;
        }
        self.s().event(format!("at {reached:.1} m: mission starts"));

        // 5. The mission.
        let mission_start = Instant::now();
        {
            let mut s = self.s();
            if s.authority == Authority::Idle {
                s.authority = Authority::Commanding;
            }
        }
        let planner_name = mission.planner.name().to_owned();
        let ctl = MissionController::new(
            std::mem::replace(&mut mission.planner, Box::new(NoPlanner)),
            mission.channel.clone(),
            mission.params.clone(),
            mission.env,
            mission.gus_enu_m.clone(),
        );
        if last_check.is_none()
            && let Some(v) = self.view(mission_start)
        {
            // Nothing streamed yet (ArduPilot's own takeoff): start from the measured velocity.
            sup.reset_to(v.vel_enu_mps);
        }
        let radio = std::mem::replace(&mut mission.radio, Box::new(NoRadio));
        let mut brain = Some(Brain { ctl, sup, radio });
        let dt = mission.params.dt_s;
        let mut steps = vec![];
        let mut next_step = Instant::now();
        let mut last_step: Option<Instant> = None;
        let mut arrived_at = None;
        let mut payload_at = None;
        let mut outcome = None;
        let mut hung = false;
        let started = Instant::now();
        let deadline = mission.params.t_max_s + 120.0;
        loop {
            let auth = self.watch_authority();
            if auth == Authority::Yielded {
                break;
            }
            if let Some(at) = self.s().stalled_at
                && (Instant::now() - at).as_secs_f64() > 3.0 * cfg.stall_timeout_s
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
                        self.s().event("fault injection: the planner hangs".into());
                    }
                    continue;
                }
                let Some(view) = self.view(mission_start) else {
                    // No fresh telemetry: no new setpoint (the stream pauses once the last one
                    // is stale); the heartbeat watch decides about authority.
                    self.s().telemetry_gap = true;
                    self.sleep(0.01).await;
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
                let view_c = view;
                let joined = tokio::task::spawn_blocking(move || {
                    let t = b.think(&view_c, since, since_check);
                    (b, t)
                })
                .await;
                let (b, thought) = match joined {
                    Ok(x) => x,
                    Err(e) => {
                        return Err(FlyError::Supervisor(format!("planner step failed: {e}")));
                    }
                };
                brain = Some(b);
                let step = match thought {
                    Thought::Abort { reason } => {
                        self.s().event(format!("supervisor abort: {reason}"));
                        outcome = Some(Outcome::Aborted { reason });
                        break;
                    }
                    Thought::Fly {
                        step,
                        hold,
                        payload_done,
                    } => {
                        if let Some(reason) = hold {
                            self.s().event(format!("supervisor hold: {reason}"));
                        }
                        if payload_done && payload_at.is_none() {
                            payload_at = Some(view.t_s);
                        }
                        step
                    }
                };
                let sp = step.setpoint;
                self.publish(sp);
                let (gus_done_now, phase_now) = (step.gus_done, step.phase);
                let delivered_now = step.delivered_bits.clone();
                let associated_now = step.associated.clone();
                steps.push(step);
                // The radio's state for the ground station: power, GUs done, the association
                // bitmask (bit i = GU i; exact in an f32 up to 24 GUs) and each GU's progress.
                let ms = (Instant::now() - started).as_millis() as u32;
                let mask = associated_now
                    .iter()
                    .enumerate()
                    .filter(|(_, a)| **a)
                    .fold(0u32, |m, (i, _)| m | (1 << i.min(31)));
                let mut values = vec![
                    ("tx_dbm".to_owned(), sp.tx_power_dbm as f32),
                    ("gus_done".to_owned(), gus_done_now as f32),
                    ("assoc_mask".to_owned(), mask as f32),
                ];
                for (i, d) in delivered_now.iter().enumerate() {
                    values.push((
                        format!("gu{i:02}_pct"),
                        (100.0 * d / mission.params.payload_bits) as f32,
                    ));
                }
                for (name, value) in values {
                    self.link
                        .send(&mavmsg::named_value_float(ms, &name, value))
                        .await?;
                }
                show(
                    "mission",
                    view.t_s,
                    gus_done_now,
                    view.pos_enu_m,
                    sp.tx_power_dbm,
                );
                if phase_now == Phase::Arrived {
                    arrived_at = Some(view.t_s);
                    break;
                }
                if view.t_s > deadline {
                    outcome = Some(Outcome::Aborted {
                        reason: format!("mission not finished {deadline:.0} s after it started"),
                    });
                    break;
                }
            }
            self.sleep(0.01).await;
        }
        let Some(brain) = brain else {
            return Err(FlyError::Supervisor("the planner state was lost".into()));
        };
        let Brain { ctl, sup, radio } = brain;
        mission.radio = radio;
        let delivered = ctl.delivered_bits().to_vec();
        let done = ctl.gus_done();

        // 6. Finish: LAND or RTL (or RTL on abort), unless we yielded or stalled.
        if self.s().authority != Authority::Yielded
            && !matches!(outcome, Some(Outcome::Stalled { .. }))
        {
            let mode = match (&outcome, cfg.finish) {
                (Some(Outcome::Aborted { .. }), _) | (_, Finish::Rtl) => Mode::Rtl,
                _ => Mode::Land,
            };
            self.s().fresh = None;
            self.s().authority = Authority::Idle;
            self.set_mode(mode).await?;
            show("landing", 0.0, done, Vector3::zeros(), 0.0);
            let landed = self
                .wait_until(cfg.land_timeout_s, |s| !s.armed && s.last_hb.is_some())
                .await;
            if landed {
                self.s().event("landed and disarmed".into());
                if outcome.is_none() && arrived_at.is_some() {
                    outcome = Some(Outcome::Completed);
                }
            } else if outcome.is_none() {
                outcome = Some(Outcome::LandTimeout);
            }
        }
        let mut report = self.report(fl, &mission, arrived_at, payload_at, steps, &sup);
        report.delivered_bits = delivered;
        report.planner = planner_name;
        report.gus_done = done;
        if let Some(o) = outcome {
            report.outcome = o;
        }
        Ok(report)
    }

    fn report(
        &self,
        fl: Flavour,
        mission: &Mission,
        arrived_at: Option<f64>,
        payload_at: Option<f64>,
        steps: Vec<FlownStep>,
        sup: &Supervisor,
    ) -> FlightReport {
        let s = self.s();
        let outcome = match &s.yielded {
            Some((mode, at_s)) => Outcome::Yielded {
                mode: mode.clone(),
                at_s: *at_s,
            },
            None => Outcome::LandTimeout,
        };
        FlightReport {
            flavour: Some(fl),
            outcome,
            mission_time_s: arrived_at,
            payload_complete_s: payload_at,
            delivered_bits: vec![0.0; mission.gus_enu_m.len()],
            gus_done: 0,
            steps,
            setpoints_sent: s.setpoints_sent,
            stream_intervals_s: s.intervals.clone(),
            supervisor: sup.stats(),
            link: self.link.stats(),
            events: s.events.clone(),
            suspensions: s.suspensions,
            planner: String::new(),
            planning_channel: mission.channel.name().to_owned(),
            radio: mission.radio.name().to_owned(),
        }
    }
}

fn result_name(r: u8) -> String {
    match r {
        0 => "ACCEPTED",
        1 => "TEMPORARILY_REJECTED",
        2 => "DENIED",
        3 => "UNSUPPORTED",
        4 => "FAILED",
        5 => "IN_PROGRESS",
        _ => "unknown result",
    }
    .to_owned()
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
            Verdict::Hold { setpoint, reason } => {
                (setpoint, crate::supervisor::Clamps::default(), Some(reason))
            }
            Verdict::Abort { reason } => return Thought::Abort { reason },
        };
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
    fn act(
        &mut self,
        i: &planner::mission::PlannerInput<'_>,
    ) -> [f64; planner::mission::ACTION_DIM] {
        planner::manoeuvre::hover(i.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::ChannelLink;
    use crate::plan::PlannerChoice;
    use crate::sim::SimRecord;
    use planner::channel::A2gChannel;
    use planner::scenario::Scenario;

    /// The dry-run path: the same loop over the in-process link, no sockets.
    #[tokio::test(start_paused = true)]
    async fn the_loop_flies_the_simulator_in_process() -> anyhow::Result<()> {
        let world = Scenario::paper().build()?;
        let a2g: Arc<dyn ChannelModel> = Arc::new(A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        });
        let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
        let mission = crate::setup::mission(&world, &PlannerChoice::Heuristic, a2g, truth)
            .expect("heuristic mission");
        let cfg = FlyConfig::default();
        let sc = crate::setup::sim_config(&world, Flavour::Px4, true);
        let (a, s) = ChannelLink::pair(cfg.identity, sc.identity);
        let rec = Arc::new(Mutex::new(SimRecord::default()));
        let sim = tokio::spawn(crate::sim::run(Arc::new(s), sc, rec.clone()));
        let r = fly(Arc::new(a), mission, cfg, None).await?;
        sim.abort();
        assert_eq!(r.outcome, Outcome::Completed, "{:#?}", r.events);
        assert_eq!(r.gus_done, world.gus_enu_m.len());
        assert_eq!(r.flavour, Some(Flavour::Px4), "detected from the heartbeat");
        // Streamed at 10 Hz: on the paused clock every interval is exactly the period.
        let p50 = {
            let mut v = r.stream_intervals_s.clone();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        assert!((p50 - 0.1).abs() < 1e-6, "median interval {p50}");
        let received = rec
            .lock()
            .map_err(|_| anyhow::anyhow!("poisoned"))?
            .setpoints
            .len() as u64;
        assert_eq!(
            received, r.setpoints_sent,
            "the in-process link loses nothing"
        );
        Ok(())
    }
}
