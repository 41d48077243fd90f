//! Wiring shared by `ckmpilot fly`, `sim`, `demo`, `bench` and `plan` and by the end-to-end
//! tests: the planner and the planning channel chosen by name, a [`Mission`] from a scenario's
//! world, the simulator's settings for it, and UDP loopback pairs.

use std::net::UdpSocket;
use std::sync::Arc;

use planner::channel::ChannelModel;
use planner::mission::{MissionParams, Planner};
use planner::scenario::World;

pub use inference::choice::{
    ChoiceError, PlannerChoice, PlannerKind, PlanningChannel, planning_channel,
};
pub use inference::ckm::DEFAULT_CKM;
pub use inference::policy::DEFAULT_POLICY;

use crate::flavour::Flavour;
use crate::fly::Mission;
use crate::link::{Identity, LinkError, MavLink, PeerPolicy, Signing};
use crate::radio::ChannelRadio;
use crate::sim::SimConfig;
use crate::sim::vehicle::VehicleConfig;

/// The mission for `world`: the planner plans with `planning`; the simulated radio delivers by
/// `delivery` (the ground truth in simulation).
pub fn mission(
    world: &World,
    choice: &PlannerChoice,
    planning: Arc<dyn ChannelModel>,
    delivery: Arc<dyn ChannelModel>,
) -> Result<Mission, ChoiceError> {
    let planner = choice.build(world, planning.as_ref())?;
    Ok(mission_with(world, planner, planning, delivery))
}

/// [`mission`] with a planner already built.
pub fn mission_with(
    world: &World,
    planner: Box<dyn Planner>,
    planning: Arc<dyn ChannelModel>,
    delivery: Arc<dyn ChannelModel>,
) -> Mission {
    let params = MissionParams::from_world(world);
    Mission {
        radio: Box::new(ChannelRadio::new(
            delivery,
            params.clone(),
            world.gus_enu_m.clone(),
        )),
        params,
        env: world.scenario.env,
        gus_enu_m: world.gus_enu_m.clone(),
        geo: world.scenario.origin(),
        planner,
        channel: planning,
        journal: None,
        resume: None,
    }
}

/// The simulated aircraft for `world`: the scenario's V_max and a_max; it boots on the ground
/// below the start point. `gps`: it has an EKF origin (the scenario's `[geo]`) at boot; without,
/// the agent must set one.
pub fn sim_config(world: &World, flavour: Flavour, gps: bool) -> SimConfig {
    let geo = world.scenario.origin();
    let mut v = VehicleConfig::new(flavour, world.limits, gps.then_some(geo));
    let s = world.start_enu_m;
    v.boot_pos_ned_m = [s.y, s.x, 0.0];
    SimConfig::new(v, geo)
}

/// A runtime on tokio's paused clock (time jumps to the next timer whenever every task waits):
/// dry runs fly minutes in seconds, deterministically. Needs the `virtual-clock` feature (on by
/// default).
pub fn virtual_clock_runtime() -> std::io::Result<tokio::runtime::Runtime> {
    #[cfg(feature = "virtual-clock")]
    {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()
    }
    #[cfg(not(feature = "virtual-clock"))]
    {
        Err(std::io::Error::new(
            std::io::ErrorKind::Unsupported,
            "built without the `virtual-clock` feature (tokio's paused clock)",
        ))
    }
}

/// Which end listens on loopback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topology {
    /// The simulator listens (`ckmpilot sim --listen`), the agent sends to it (`udpout`).
    SimListens,
    /// The agent listens (`udpin`, as with a SITL that sends to 14550), the simulator sends.
    AgentListens,
}

/// The simulated autopilot running over UDP loopback (it listens, the agent sends to it).
#[derive(Debug)]
pub struct LoopbackSim {
    /// The agent's end of the link.
    pub agent: MavLink,
    pub task: tokio::task::JoinHandle<Result<(), LinkError>>,
    pub record: std::sync::Arc<std::sync::Mutex<crate::sim::SimRecord>>,
    pub port: u16,
}

/// Starts the simulator `sim` on loopback for an agent speaking as `agent_id` (no signing).
pub async fn start_loopback_sim(
    agent_id: Identity,
    sim: SimConfig,
) -> Result<LoopbackSim, LinkError> {
    let (agent, s, port) =
        loopback(Topology::SimListens, agent_id, sim.identity, None, None).await?;
    let record = Arc::new(std::sync::Mutex::new(crate::sim::SimRecord::default()));
    let task = tokio::spawn(crate::sim::run(Arc::new(s), sim, record.clone()));
    Ok(LoopbackSim {
        agent,
        task,
        record,
        port,
    })
}

/// Two linked MAVLink endpoints on 127.0.0.1 with kernel-chosen ports: (agent, simulator, the
/// listening end's port). A listening agent pins the first autopilot it hears (the default
/// [`FlyConfig::peer_policy`](crate::fly::FlyConfig::peer_policy)); a listening simulator answers
/// the latest sender.
pub async fn loopback(
    topology: Topology,
    agent_id: Identity,
    sim_id: Identity,
    agent_signing: Option<Signing>,
    sim_signing: Option<Signing>,
) -> Result<(MavLink, MavLink, u16), LinkError> {
    let io = |e: std::io::Error| LinkError::Open {
        address: "127.0.0.1:0".into(),
        source: e,
    };
    let listener = UdpSocket::bind("127.0.0.1:0").map_err(io)?;
    let port = listener.local_addr().map_err(io)?.port();
    let sender = UdpSocket::bind("127.0.0.1:0").map_err(io)?;
    sender.connect(("127.0.0.1", port)).map_err(io)?;
    Ok(match topology {
        Topology::SimListens => (
            MavLink::from_socket(sender, None, agent_id, agent_signing).await?,
            MavLink::from_socket(listener, Some(PeerPolicy::serve_all()), sim_id, sim_signing)
                .await?,
            port,
        ),
        Topology::AgentListens => (
            MavLink::from_socket(
                listener,
                Some(crate::fly::FlyConfig::default().peer_policy()),
                agent_id,
                agent_signing,
            )
            .await?,
            MavLink::from_socket(sender, None, sim_id, sim_signing).await?,
            port,
        ),
    })
}
