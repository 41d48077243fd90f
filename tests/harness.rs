//! The flight harness of the end-to-end tests: the agent (`agent::fly`) against the simulated
//! autopilot (`agent::sim`) over UDP loopback (ports from 127.0.0.1:0), on the paper scenario,
//! with tokio's paused clock, plus injected and flooding senders. [`check_limits`] and
//! [`completed`] judge a run from the simulator's own record.

use std::net::UdpSocket;
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use nalgebra::Vector3;

use agent::flavour::{Flavour, Mode};
use agent::fly::{FlightReport, FlyConfig, Mission, Outcome, fly};
use agent::link::{Identity, MavLink, PeerPolicy, Signing, VehicleLink};
use agent::mavmsg;
use agent::setup::{PlannerChoice, Topology, mission, sim_config};
use agent::sim::{Faults, SimRecord};
use planner::channel::{A2gChannel, ChannelModel};
use planner::mission::Planner;
use planner::scenario::{Scenario, World};

pub const AGENT: Identity = Identity {
    system_id: 1,
    component_id: 191,
};
pub const SIM: Identity = Identity {
    system_id: 1,
    component_id: 1,
};

/// The signing key of the signed runs.
pub fn test_key() -> agent::link::SigningKey {
    agent::link::SigningKey([0x5a; 32])
}

pub fn world() -> Result<World> {
    Scenario::paper().build().context("paper world")
}

#[derive(Debug)]
pub struct Run {
    pub report: FlightReport,
    pub sim: SimRecord,
    pub world: World,
    /// What the flooder sent and got back, when there was one.
    pub flood: Option<FloodRecord>,
}

/// Who sends injected traffic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectFrom {
    /// Another host on the network (its own address and port).
    ThirdAddress,
    /// The autopilot's own address and port: a man in the middle, or a host that forges its
    /// source address. Only signing tells these frames apart. Needs `Topology::AgentListens`.
    AutopilotAddress,
}

/// Frames injected once, at `at_s`, into the agent's listening end.
#[derive(Debug)]
pub struct Injection {
    pub at_s: f64,
    pub msgs: Vec<agent::link::Msg>,
    /// Raw datagrams sent after `msgs`.
    pub datagrams: Vec<Vec<u8>>,
    pub from: InjectFrom,
}

/// Datagrams sent to the agent's listening end from a third address at `rate_hz`, cycling
/// through `datagrams`, from `from_s` until `fly` returns.
#[derive(Debug)]
pub struct Flood {
    pub rate_hz: f64,
    pub from_s: f64,
    pub datagrams: Vec<Vec<u8>>,
}

/// What a flooder did.
#[derive(Debug, Clone, Copy, Default)]
pub struct FloodRecord {
    pub sent: u64,
    /// Datagrams the agent sent to the flooder (a hijacked reply address).
    pub received_back: u64,
}

/// What a run changes from a plain flight. (No `Debug`: it may hold a planner.)
#[allow(missing_debug_implementations)]
#[derive(Default)]
pub struct Opts {
    pub faults: Faults,
    pub cfg: Option<FlyConfig>,
    pub gps: bool,
    pub topology: Option<Topology>,
    pub signing: Option<(Signing, Signing)>,
    pub inject: Option<Injection>,
    pub flood: Option<Flood>,
    /// Capture the agent's link to this telemetry log.
    pub tlog: Option<std::path::PathBuf>,
    /// Replace the heuristic planner.
    pub planner: Option<Box<dyn Planner>>,
    /// The flight's shutdown future fires this long after it starts, s (Ctrl-C, SIGTERM).
    pub interrupt_at_s: Option<f64>,
    /// The simulated airframe's own limits: speed, horizontal and vertical acceleration (m/s,
    /// m/s², m/s²), below the scenario's.
    pub airframe: Option<(f64, f64, f64)>,
}

/// The heuristic mission of `world`: planned with the A2G model, delivered by the ground truth.
pub fn heuristic_mission(world: &World) -> Result<Mission> {
    let planning: Arc<dyn ChannelModel> = Arc::new(A2gChannel {
        params: world.a2g,
        carrier_hz: world.scenario.radio.carrier_hz,
    });
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    Ok(mission(world, &PlannerChoice::Heuristic, planning, truth)?)
}

/// An agent's link from a fresh loopback socket sending to `to` (udpout).
pub async fn agent_link_to(to: std::net::SocketAddr) -> Result<MavLink> {
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(to)?;
    Ok(MavLink::from_socket(s, None, AGENT, None).await?)
}

/// Flies the paper mission against the simulated autopilot over UDP loopback.
pub async fn run(flavour: Flavour, o: Opts) -> Result<Run> {
    let world = world()?;
    let mut m = heuristic_mission(&world)?;
    if let Some(p) = o.planner {
        m.planner = p;
    }
    let mut cfg = o.cfg.unwrap_or_default();
    cfg.flavour = Some(flavour);
    let topology = o.topology.unwrap_or(Topology::SimListens);
    let (sa, ss) = o
        .signing
        .clone()
        .map_or((None, None), |(a, s)| (Some(a), Some(s)));
    // The two ends on loopback; the sending end is connected to the listening one.
    let listener = UdpSocket::bind("127.0.0.1:0")?;
    let port = listener.local_addr()?.port();
    let sender = UdpSocket::bind("127.0.0.1:0")?;
    sender.connect(("127.0.0.1", port))?;
    let sim_socket = (topology == Topology::AgentListens)
        .then(|| sender.try_clone())
        .transpose()?;
    let (mut agent_link, sim_link) = match topology {
        Topology::SimListens => (
            MavLink::from_socket(sender, None, AGENT, sa).await?,
            MavLink::from_socket(listener, Some(PeerPolicy::serve_all()), SIM, ss).await?,
        ),
        Topology::AgentListens => (
            MavLink::from_socket(listener, Some(cfg.peer_policy()), AGENT, sa).await?,
            MavLink::from_socket(sender, None, SIM, ss).await?,
        ),
    };
    if let Some(p) = &o.tlog {
        agent_link = agent_link.with_capture(p)?;
    }
    let mut sc = sim_config(&world, flavour, o.gps);
    sc.faults = o.faults;
    if let Some((v, a, az)) = o.airframe {
        sc.vehicle.limits.v_max_mps = v;
        sc.vehicle.limits.a_max_mps2 = a;
        sc.vehicle.a_max_z_mps2 = az;
    }
    let record = Arc::new(Mutex::new(SimRecord::default()));
    let sim = tokio::spawn(agent::sim::run(Arc::new(sim_link), sc, record.clone()));
    let injector = o.inject.map(|i| tokio::spawn(inject(i, port, sim_socket)));
    let flood_record = Arc::new(Mutex::new(FloodRecord::default()));
    let flooder = o
        .flood
        .map(|f| tokio::spawn(flood(f, port, flood_record.clone())));
    let interrupt_at = o.interrupt_at_s;
    let shutdown = async move {
        match interrupt_at {
            Some(t) => tokio::time::sleep(std::time::Duration::from_secs_f64(t)).await,
            None => std::future::pending().await,
        }
    };
    let report = match fly(Arc::new(agent_link), m, cfg, shutdown).await {
        Ok(r) => r,
        Err(e) => {
            sim.abort();
            return Err(e.into());
        }
    };
    if let Some(f) = &flooder {
        f.abort();
    }
    // Watch what the autopilot does for a while after the agent let go.
    tokio::time::sleep(std::time::Duration::from_secs(6)).await;
    sim.abort();
    if let Some(i) = injector {
        // It ran long before the flight ended; its errors are the test's.
        i.await??;
    }
    let flood = match flooder {
        Some(_) => Some(
            *flood_record
                .lock()
                .map_err(|_| anyhow::anyhow!("poisoned"))?,
        ),
        None => None,
    };
    let sim = record
        .lock()
        .map_err(|_| anyhow::anyhow!("poisoned"))?
        .clone();
    Ok(Run {
        report,
        sim,
        world,
        flood,
    })
}

/// Sends `i`'s frames (unsigned, claiming the autopilot's identity) at its time.
async fn inject(i: Injection, port: u16, sim_socket: Option<UdpSocket>) -> Result<()> {
    tokio::time::sleep(std::time::Duration::from_secs_f64(i.at_s)).await;
    let sock = match i.from {
        InjectFrom::ThirdAddress => {
            let s = UdpSocket::bind("127.0.0.1:0")?;
            s.connect(("127.0.0.1", port))?;
            s
        }
        InjectFrom::AutopilotAddress => {
            sim_socket.context("injecting from the autopilot's address needs AgentListens")?
        }
    };
    let raw = sock.try_clone()?;
    let spoof = MavLink::from_socket(sock, None, SIM, None).await?;
    for m in &i.msgs {
        spoof.send(m).await?;
    }
    for d in &i.datagrams {
        raw.send(d)?;
    }
    Ok(())
}

/// Sends `f`'s datagrams until aborted, counting what comes back.
async fn flood(f: Flood, port: u16, record: Arc<Mutex<FloodRecord>>) -> Result<()> {
    let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
    sock.connect(("127.0.0.1", port)).await?;
    tokio::time::sleep(std::time::Duration::from_secs_f64(f.from_s)).await;
    let mut tick = tokio::time::interval(std::time::Duration::from_secs_f64(1.0 / f.rate_hz));
    let mut buf = vec![0u8; 65_536];
    for d in f.datagrams.iter().cycle() {
        tick.tick().await;
        sock.send(d).await?;
        let mut back = 0;
        while sock.try_recv(&mut buf).is_ok() {
            back += 1;
        }
        let mut r = record.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
        r.sent += 1;
        r.received_back += back;
    }
    Ok(())
}

/// Every setpoint the autopilot received is within V_max, velocity + yaw in LOCAL_NED; every
/// planner-step setpoint the agent published changed by at most a_max·Δt (unless the fence
/// overrode it: the fence has priority); during the mission (from reaching H_min to landing) the
/// vehicle never left the geofence and never went below H_min.
pub fn check_limits(r: &Run) {
    let lim = r.world.limits;
    for s in r.sim.setpoints.iter().filter(|s| s.accepted) {
        let v = Vector3::from(s.vel_ned_mps);
        assert!(
            v.norm() <= lim.v_max_mps + 1e-3,
            "setpoint {v:?} over V_max"
        );
        assert_eq!(s.type_mask, mavmsg::TYPE_MASK_VELOCITY_YAW);
        assert_eq!(s.frame, mavmsg::FRAME_LOCAL_NED);
    }
    for w in r.report.steps.windows(2) {
        let dv = (w[1].setpoint.vel_enu_mps - w[0].setpoint.vel_enu_mps).norm();
        let dt = w[1].t_s - w[0].t_s;
        // Where the fence overrode the acceleration limit, by a few per cent at most.
        let allowed = if w[1].clamps.fence { 1.05 } else { 1.0 } * lim.a_max_mps2 * dt + 1e-6;
        assert!(
            dv <= allowed,
            "setpoint changed by {dv:.2} m/s in {dt:.2} s at t = {:.1} s ({:?})",
            w[1].t_s,
            w[1].clamps
        );
    }
    let h_min = r.world.fence.min_enu_m[2];
    let mission_from = r
        .sim
        .track
        .iter()
        .find(|p| -p.pos_ned_m[2] >= h_min)
        .map(|p| p.t_s)
        .expect("reached H_min");
    let land_at = r
        .sim
        .modes
        .iter()
        .filter(|(_, m)| {
            let f = r.report.flavour.expect("flavour");
            matches!(f.decode_mode(*m), Mode::Land | Mode::Rtl)
        })
        .map(|(t, _)| *t)
        .next()
        .unwrap_or(f64::INFINITY);
    let worst = r
        .sim
        .worst_fence_point(&r.world.fence, mission_from, land_at)
        .expect("track during the mission");
    // f32 telemetry: a millimetre of slack.
    assert!(
        worst.0 <= 1e-3,
        "left the geofence by {:.3} m during the mission, at t = {:.2} s at {:?} (mission from {mission_from:.2} s, landing at {land_at:.2} s)",
        worst.0,
        worst.1,
        worst.2
    );
}

pub fn completed(r: &Run) {
    assert_eq!(
        r.report.outcome,
        Outcome::Completed,
        "events: {:#?}",
        r.report.events
    );
    assert_eq!(r.report.gus_done, r.world.gus_enu_m.len());
    assert!(r.report.mission_time_s.is_some());
    let last = r.sim.track.last().expect("track");
    assert!(
        !last.armed && last.pos_ned_m[2] >= -0.05,
        "landed and disarmed"
    );
}
