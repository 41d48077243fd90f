//! Wiring shared by `ckmpilot fly`, `sim`, `demo`, `bench` and `plan` and by the end-to-end
//! tests: the planner and the planning channel chosen by name, a [`Mission`] from a scenario's
//! world, the simulator's settings for it, and UDP loopback pairs.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use inference::channel::{ChannelChoice, ChannelError};
use planner::channel::ChannelModel;
use planner::mission::{MissionParams, Planner};
use planner::planners::bcd::{BcdConfig, BcdVariant};
use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
use planner::scenario::World;

pub use inference::ckm::DEFAULT_CKM;
pub use inference::policy::DEFAULT_POLICY;

use crate::flavour::Flavour;
use crate::fly::Mission;
use crate::link::{Identity, LinkError, MavLink, PeerPolicy, Signing};
use crate::named::Named;
use crate::radio::ChannelRadio;
use crate::sim::SimConfig;
use crate::sim::vehicle::VehicleConfig;

/// Why a planner or a planning channel could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error("loading the policy {}", path.display())]
    Policy {
        path: PathBuf,
        #[source]
        source: Box<inference::policy::PolicyError>,
    },
    #[error(transparent)]
    Channel(Box<ChannelError>),
    #[error(
        "--planner {planner} is the paper's los-BCD baseline: it plans with the A2G model, not with \
         the planning channel {channel}; use --channel a2g"
    )]
    BcdChannel { planner: String, channel: String },
    #[error("planning {planner}")]
    Bcd {
        planner: String,
        #[source]
        source: Box<planner::planners::bcd::search::BcdError>,
    },
}

/// Which planner to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerKind {
    /// Hover-and-fly: greedy service points, NN + 2-opt tour, hover until served.
    Heuristic,
    /// The heuristic's tour as a closed tour: hover only for what the way home will not deliver.
    ClosedTour,
    /// los-BCD: block coordinate descent (schedule LP + trajectory SOCP by SCA) with the A2G model.
    Bcd,
    /// los-BCD-loose: los-BCD with the first point of the trajectory free.
    BcdLoose,
    /// A trained PPO policy (ONNX, run by tract; see `--policy`).
    Policy,
}

impl Named for PlannerKind {
    const WHAT: &'static str = "planner";
    const ALL: &'static [PlannerKind] = &[
        PlannerKind::Heuristic,
        PlannerKind::ClosedTour,
        PlannerKind::Bcd,
        PlannerKind::BcdLoose,
        PlannerKind::Policy,
    ];
    fn name(self) -> &'static str {
        match self {
            PlannerKind::Heuristic => "heuristic",
            PlannerKind::ClosedTour => "closed-tour",
            PlannerKind::Bcd => BcdVariant::Fixed.name(),
            PlannerKind::BcdLoose => BcdVariant::Loose.name(),
            PlannerKind::Policy => "policy",
        }
    }
    fn help(self) -> &'static str {
        match self {
            PlannerKind::Heuristic => {
                "Hover-and-fly: greedy service points, NN + 2-opt tour, hover until served"
            }
            PlannerKind::ClosedTour => {
                "The heuristic's stops as a closed tour, both directions rehearsed, hovering only for what the way home will not deliver"
            }
            PlannerKind::Bcd => {
                "los-BCD: block coordinate descent (schedule LP + trajectory SOCP by SCA) with the A2G model, from and back to the start"
            }
            PlannerKind::BcdLoose => {
                "los-BCD-loose: los-BCD with the trajectory's first point free (flown from the start, the way there counts)"
            }
            PlannerKind::Policy => "A trained PPO policy (ONNX, run by tract; see `--policy`)",
        }
    }
}

/// A planner to build for a mission.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlannerChoice {
    Heuristic,
    ClosedTour,
    /// los-BCD or los-BCD-loose.
    Bcd(BcdVariant),
    /// The exported policy in this file (card beside it or embedded).
    Policy(PathBuf),
}

impl PlannerChoice {
    /// `kind` with the policy file `policy` (default [`DEFAULT_POLICY`]); giving a policy file
    /// means the policy planner.
    pub fn new(kind: PlannerKind, policy: Option<&Path>) -> Self {
        match (kind, policy) {
            (_, Some(p)) => PlannerChoice::Policy(p.to_path_buf()),
            (PlannerKind::Policy, None) => PlannerChoice::Policy(PathBuf::from(DEFAULT_POLICY)),
            (PlannerKind::Heuristic, None) => PlannerChoice::Heuristic,
            (PlannerKind::ClosedTour, None) => PlannerChoice::ClosedTour,
            (PlannerKind::Bcd, None) => PlannerChoice::Bcd(BcdVariant::Fixed),
            (PlannerKind::BcdLoose, None) => PlannerChoice::Bcd(BcdVariant::Loose),
        }
    }

    /// The planner for `world`'s mission; the heuristic plans its tour with `planning`.
    pub fn build(
        &self,
        world: &World,
        planning: &dyn ChannelModel,
    ) -> Result<Box<dyn Planner>, SetupError> {
        let params = MissionParams::from_world(world);
        Ok(match self {
            PlannerChoice::Heuristic => Box::new(HeuristicPlanner::plan(
                &params,
                &world.gus_enu_m,
                planning,
                HeuristicConfig::default(),
            )),
            PlannerChoice::ClosedTour => Box::new(planner::planners::closed_tour::plan(
                &params,
                &world.gus_enu_m,
                planning,
                planner::planners::closed_tour::ClosedTourConfig::default(),
            )),
            PlannerChoice::Bcd(variant) => {
                if planning.name() != world.a2g_channel().name() {
                    return Err(SetupError::BcdChannel {
                        planner: variant.name().into(),
                        channel: planning.name().into(),
                    });
                }
                let (follower, _) = planner::planners::bcd::plan_world(
                    world,
                    &world.gus_enu_m,
                    *variant,
                    &BcdConfig::default(),
                )
                .map_err(|source| SetupError::Bcd {
                    planner: variant.name().into(),
                    source: Box::new(source),
                })?;
                Box::new(follower)
            }
            PlannerChoice::Policy(path) => {
                let env = world.scenario.env;
                let spec = planner::obs::ObsSpec::new(env.max_gus);
                let mission = planner::policy_card::TrainedFor::of(&params, env.power_range_db);
                Box::new(
                    crate::policy::PolicyModel::load(path, spec, &mission).map_err(|source| {
                        SetupError::Policy {
                            path: path.clone(),
                            source: Box::new(source),
                        }
                    })?,
                )
            }
        })
    }
}

/// The channel a planner plans with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanningChannel {
    /// The probabilistic A2G model with the scenario's preset.
    A2g,
    /// The site-specific ground truth itself (an oracle: what perfect channel knowledge buys).
    Truth,
    /// A trained CKM (ONNX, run by tract; see `--ckm`).
    Ckm,
}

impl Named for PlanningChannel {
    const WHAT: &'static str = "channel";
    const ALL: &'static [PlanningChannel] = &[
        PlanningChannel::A2g,
        PlanningChannel::Truth,
        PlanningChannel::Ckm,
    ];
    fn name(self) -> &'static str {
        match self {
            PlanningChannel::A2g => "a2g",
            PlanningChannel::Truth => "truth",
            PlanningChannel::Ckm => "ckm",
        }
    }
    fn help(self) -> &'static str {
        match self {
            PlanningChannel::A2g => "The probabilistic A2G model with the scenario's preset",
            PlanningChannel::Truth => {
                "The site-specific ground truth itself (an oracle: what perfect channel knowledge buys)"
            }
            PlanningChannel::Ckm => "A trained CKM (ONNX, run by tract; see `--ckm`)",
        }
    }
}

/// The planning channel for `channel`; `ckm` is the ONNX file used when it is `Ckm`. Built by
/// the one wiring the offline tools use too ([`inference::channel::planning_channel`]).
pub fn planning_channel(
    world: &World,
    channel: PlanningChannel,
    ckm: &Path,
) -> Result<Arc<dyn ChannelModel>, SetupError> {
    let choice = match channel {
        PlanningChannel::A2g => ChannelChoice::A2g,
        PlanningChannel::Truth => ChannelChoice::Truth,
        PlanningChannel::Ckm => ChannelChoice::Ckm(ckm.to_path_buf()),
    };
    inference::channel::planning_channel(world, &choice, world.gus_enu_m.len().max(1))
        .map_err(|e| SetupError::Channel(Box::new(e)))
}

/// The mission for `world`: the planner plans with `planning`; the simulated radio delivers by
/// `delivery` (the ground truth in simulation).
pub fn mission(
    world: &World,
    choice: &PlannerChoice,
    planning: Arc<dyn ChannelModel>,
    delivery: Arc<dyn ChannelModel>,
) -> Result<Mission, SetupError> {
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
