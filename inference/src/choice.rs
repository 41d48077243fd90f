//! The planners and planning channels chosen by name, and how each is built for a world: the
//! classical planners from `planner`, the policy and the CKM from their ONNX files (tract). One
//! wiring for the onboard agent (`ckmpilot fly`, `plan`, `bench`), the offline tools and the
//! Python package.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use planner::channel::ChannelModel;
use planner::mission::{MissionParams, Planner, TargetRule};
use planner::named::Named;
use planner::planners::bcd::{BcdConfig, BcdVariant};
use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
use planner::scenario::World;

use crate::channel::{ChannelChoice, ChannelError};
use crate::policy::DEFAULT_POLICY;

/// Why a planner or a planning channel could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ChoiceError {
    #[error("loading the policy {}", path.display())]
    Policy {
        path: PathBuf,
        #[source]
        source: Box<crate::policy::PolicyError>,
    },
    #[error(transparent)]
    Channel(Box<ChannelError>),
    #[error(
        "--policy {} flies a policy, but --planner {planner} asks for another planner: give one of the two",
        policy.display()
    )]
    PolicyWithPlanner { policy: PathBuf, planner: String },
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
    /// A trained PPO policy (ONNX, or an ensemble of them; run by tract; see `--policy`).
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
            PlannerKind::Policy => {
                "A trained PPO policy (ONNX, or an ensemble of them; run by tract; see `--policy`)"
            }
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

    /// The planner asked for by a planner name and a policy file, either of them optional:
    /// a policy file alone means the policy planner, neither means `default`; a policy file
    /// with another planner is refused (the same rule for the command line and Python).
    pub fn from_args(
        kind: Option<PlannerKind>,
        policy: Option<&Path>,
        default: PlannerKind,
    ) -> Result<Self, ChoiceError> {
        if let (Some(k), Some(p)) = (kind, policy)
            && k != PlannerKind::Policy
        {
            return Err(ChoiceError::PolicyWithPlanner {
                policy: p.to_path_buf(),
                planner: k.name().into(),
            });
        }
        Ok(PlannerChoice::new(kind.unwrap_or(default), policy))
    }

    /// [`PlannerChoice::build`], timed: the planner and the wall time it took to plan, s.
    pub fn build_timed(
        &self,
        world: &World,
        planning: &dyn ChannelModel,
    ) -> Result<(Box<dyn Planner>, f64), ChoiceError> {
        let started = std::time::Instant::now();
        let planner = self.build(world, planning)?;
        Ok((planner, started.elapsed().as_secs_f64()))
    }

    /// The planner for `world`'s mission; the heuristic plans its tour with `planning`.
    pub fn build(
        &self,
        world: &World,
        planning: &dyn ChannelModel,
    ) -> Result<Box<dyn Planner>, ChoiceError> {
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
                    return Err(ChoiceError::BcdChannel {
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
                .map_err(|source| ChoiceError::Bcd {
                    planner: variant.name().into(),
                    source: Box::new(source),
                })?;
                Box::new(follower)
            }
            PlannerChoice::Policy(path) => {
                let env = world.scenario.env;
                let spec = planner::obs::ObsSpec::new(env.max_gus);
                let mission = planner::policy_card::TrainedFor::of(&params, env.power_range_db);
                let model =
                    crate::policy::PolicyModel::load(path, spec, &mission).map_err(|source| {
                        ChoiceError::Policy {
                            path: path.clone(),
                            source: Box::new(source),
                        }
                    })?;
                // The stops target's plan: the closed tour's stops, planned with `planning`.
                match model.target_rule() {
                    Some(rule @ TargetRule::Stops) => {
                        let visits = planner::planners::closed_tour::visits_for(
                            rule,
                            &params,
                            &world.gus_enu_m,
                            planning,
                        );
                        Box::new(model.with_visits(visits))
                    }
                    _ => Box::new(model),
                }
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

impl PlanningChannel {
    /// The channel to build; `ckm` is the ONNX file used when it is `Ckm`.
    pub fn choice(self, ckm: &Path) -> ChannelChoice {
        match self {
            PlanningChannel::A2g => ChannelChoice::A2g,
            PlanningChannel::Truth => ChannelChoice::Truth,
            PlanningChannel::Ckm => ChannelChoice::Ckm(ckm.to_path_buf()),
        }
    }
}

/// The planning channel for `channel`; `ckm` is the ONNX file used when it is `Ckm`. Built by
/// the one wiring the offline tools use too ([`crate::channel::planning_channel`]).
pub fn planning_channel(
    world: &World,
    channel: PlanningChannel,
    ckm: &Path,
) -> Result<Arc<dyn ChannelModel>, ChoiceError> {
    crate::channel::planning_channel(world, &channel.choice(ckm), world.gus_enu_m.len().max(1))
        .map_err(|e| ChoiceError::Channel(Box::new(e)))
}
