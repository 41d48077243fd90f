//! What the Python arguments name, resolved once: the world (a scenario file or the paper's),
//! the planning channel, the layouts, the model error; and each environment built from them the
//! way the Rust trainer builds environment 0 of a run with the same seed
//! ([`planner::env::MissionEnv::for_training`], [`planner::vec_env::training_layout_rng`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use pyo3::PyResult;
use pyo3::exceptions::PyValueError;
use rand::rngs::StdRng;

use inference::channel::ChannelChoice;
use inference::choice::PlanningChannel;
use inference::ckm::DEFAULT_CKM;
use planner::channel::ChannelModel;
use planner::env::{MissionEnv, ModelError};
use planner::layouts::LayoutConfig;
use planner::mission::{MissionParams, TargetRule};
use planner::named::Named;
use planner::planners::closed_tour;
use planner::policy_actions::PolicyActions;
use planner::scenario::{Scenario, World};
use planner::vec_env::{LayoutSampler, random_layouts, training_layout_rng};

use planner::layouts::{HeldOutLayout, MAX_HELD_OUT_LAYOUTS};

use crate::errors::value;

/// The environment a Python `MissionEnv` steps.
pub type Env = MissionEnv<Arc<dyn ChannelModel>>;

/// The scenario file `scenario` (or the paper's), built.
pub fn world(scenario: Option<&str>) -> PyResult<World> {
    let s = match scenario {
        None => Scenario::paper(),
        Some(p) => Scenario::load(Path::new(p)).map_err(value)?,
    };
    s.build().map_err(value)
}

/// [`world`] with its GUs replaced by held-out evaluation layout `layout` (0-based) of those
/// seeded `seed` ([`planner::layouts::held_out`]: `ckmpilot-train eval-policy --seed` flies the
/// same ones); the scenario's own GUs if `layout` is None.
pub fn world_on_layout(scenario: Option<&str>, layout: Option<HeldOutLayout>) -> PyResult<World> {
    let mut w = world(scenario)?;
    if let Some(l) = layout {
        w.gus_enu_m = l
            .gus(&w)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
    }
    Ok(w)
}

/// Held-out layouts `0..n` of `world` seeded `seed`, at most [`MAX_HELD_OUT_LAYOUTS`].
pub fn held_out(world: &World, n: usize, seed: u64) -> PyResult<Vec<Vec<nalgebra::Vector3<f64>>>> {
    if n > MAX_HELD_OUT_LAYOUTS {
        return Err(PyValueError::new_err(format!(
            "{n} held-out layouts: at most {MAX_HELD_OUT_LAYOUTS} (layout indices 0 to {})",
            MAX_HELD_OUT_LAYOUTS - 1
        )));
    }
    planner::layouts::held_out(world, n, seed).ok_or_else(|| {
        PyValueError::new_err(format!(
            "the site has no room for {n} held-out layouts (seed {seed}): too few street points"
        ))
    })
}

/// The planning channel `name` (`a2g`, `truth`, `ckm`) with the CKM file `ckm` (the shipped one
/// if `None`; refused for another channel), to build, checked.
fn channel_choice(name: &str, ckm: Option<&str>) -> PyResult<ChannelChoice> {
    let choice = PlanningChannel::from_name(name).map_err(value)?;
    if ckm.is_some() && choice != PlanningChannel::Ckm {
        return Err(PyValueError::new_err(format!(
            "ckm= names a CKM file, which only channel=\"ckm\" reads (channel is {name:?})"
        )));
    }
    // Found as the command line finds it (inference::model_file::locate: the working folder,
    // then the source tree and CKMPILOT_DATA_DIR); a miss is a FileNotFoundError.
    Ok(choice.choice(&PathBuf::from(ckm.unwrap_or(DEFAULT_CKM))))
}

/// One instance of `choice` for `world`: as the trainer, one CKM call takes every GU slot.
fn build(world: &World, choice: &ChannelChoice) -> PyResult<Arc<dyn ChannelModel>> {
    let batch = world.scenario.env.max_gus;
    inference::channel::planning_channel(world, choice, batch).map_err(value)
}

/// Where a new episode's GUs come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Layouts {
    /// A random layout per episode (the trainer's: [`planner::layouts::random_layout`]).
    Random(LayoutConfig),
    /// The scenario's own layout every episode.
    Fixed,
}

impl Layouts {
    /// `"random"` (`gus` = (min, max) GUs per layout, else the scenario's count) or `"fixed"`.
    pub fn parse(world: &World, name: &str, gus: Option<(usize, usize)>) -> PyResult<Self> {
        let max_slots = world.scenario.env.max_gus;
        match (name, gus) {
            ("fixed", None) => Ok(Layouts::Fixed),
            ("fixed", Some(_)) => Err(PyValueError::new_err(
                "gus= sets the GU count of random layouts; layouts=\"fixed\" flies the scenario's own",
            )),
            ("random", None) => Ok(Layouts::Random(LayoutConfig::like(world))),
            ("random", Some((lo, hi))) if 1 <= lo && lo <= hi && hi <= max_slots => {
                Ok(Layouts::Random(LayoutConfig {
                    min_gus: lo,
                    max_gus: hi,
                }))
            }
            ("random", Some((lo, hi))) => Err(PyValueError::new_err(format!(
                "gus=({lo}, {hi}): need 1 <= min <= max <= {max_slots} (the observation's GU slots)"
            ))),
            (other, _) => Err(PyValueError::new_err(format!(
                "unknown layouts {other:?} (expected one of: random, fixed)"
            ))),
        }
    }
}

/// Everything an environment is built from.
#[derive(Clone)]
pub struct Settings {
    pub world: Arc<World>,
    pub channel: Arc<dyn ChannelModel>,
    /// How to build another instance of it (one per environment of a vector, as the trainer
    /// does: a CKM instance is not shared between threads).
    pub channel_choice: ChannelChoice,
    pub layouts: Layouts,
    /// The trainer's model error ([`ModelError::training`]); 0 for none (by default the
    /// trainer's for the channel, [`ChannelChoice::training_model_error_db`]).
    pub model_error_db: f64,
    /// The target rule ([`TargetRule`]): what the observation's target features describe.
    pub target: TargetRule,
}

impl std::fmt::Debug for Settings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Settings")
            .field("scenario", &self.world.scenario.name)
            .field("channel", &self.channel.name())
            .field("layouts", &self.layouts)
            .field("model_error_db", &self.model_error_db)
            .field("target", &self.target.name())
            .finish()
    }
}

impl Settings {
    pub fn new(
        scenario: Option<&str>,
        channel_name: &str,
        ckm: Option<&str>,
        layouts: &str,
        gus: Option<(usize, usize)>,
        model_error_db: Option<f64>,
        target: &str,
    ) -> PyResult<Self> {
        let target: TargetRule = target
            .parse()
            .map_err(|e: String| PyValueError::new_err(format!("target: {e}")))?;
        if let Some(db) = model_error_db
            && !ModelError::is_valid_sigma_db(db)
        {
            return Err(PyValueError::new_err(format!(
                "model_error_db={db}: expected a finite number of dB >= 0"
            )));
        }
        let world = world(scenario)?;
        let channel_choice = channel_choice(channel_name, ckm)?;
        // None: the trainer's default for this channel.
        let model_error_db =
            model_error_db.unwrap_or_else(|| channel_choice.training_model_error_db());
        let channel = build(&world, &channel_choice)?;
        let layouts = Layouts::parse(&world, layouts, gus)?;
        Ok(Settings {
            world: Arc::new(world),
            channel,
            channel_choice,
            layouts,
            model_error_db,
            target,
        })
    }

    /// The sampler of new episodes' GUs; under the stops target each layout comes with the
    /// closed tour's stops, planned at the reset with the planning channel (~0.2 s with a CKM, one at a time
    /// over a vector's environments: they share the channel).
    pub fn sampler(&self) -> Box<LayoutSampler> {
        let gus_of: Box<LayoutSampler> = match self.layouts {
            Layouts::Random(cfg) => random_layouts(&self.world, cfg),
            Layouts::Fixed => {
                let gus = self.world.gus_enu_m.clone();
                Box::new(move |_: &mut StdRng| gus.clone().into())
            }
        };
        if self.target != TargetRule::Stops {
            return gus_of;
        }
        let params = MissionParams::from_world(&self.world);
        let channel = self.channel.clone();
        Box::new(move |rng: &mut StdRng| {
            let mut layout = gus_of(rng);
            layout.visits = Some(closed_tour::visits_for(
                TargetRule::Stops,
                &params,
                &layout.gus_enu_m,
                channel.as_ref(),
            ));
            layout
        })
    }

    /// The observation layout of this target rule.
    pub fn spec(&self) -> planner::obs::ObsSpec {
        planner::obs::ObsSpec::with_target(self.world.scenario.env.max_gus, self.target)
    }

    /// Each observation feature's (low, high) ([`planner::obs::ObsSpec::bounds`]).
    pub fn obs_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.spec()
            .bounds(&MissionParams::from_world(&self.world))
            .into_iter()
            .unzip()
    }

    /// Another instance of the planning channel (a vector's environments each have their own,
    /// as the trainer's: a CKM instance is not shared between threads).
    pub fn new_channel(&self) -> PyResult<Arc<dyn ChannelModel>> {
        build(&self.world, &self.channel_choice)
    }

    /// The environment seeded `seed` over `channel` and its layout stream, not yet reset to a
    /// layout of it: environment 0 of a Rust training run seeded `seed`.
    pub fn env(&self, seed: u64, channel: Arc<dyn ChannelModel>) -> PyResult<(Env, StdRng)> {
        let error = ModelError::training(
            self.model_error_db,
            ModelError::TRAINING_DECORRELATION_M,
            seed,
            ModelError::TRAINING_LABEL,
            0,
        );
        let env = MissionEnv::for_training(
            &self.world,
            channel,
            self.world.scenario.env,
            PolicyActions::default(),
            error,
        )
        .map_err(value)?
        .with_target_rule(self.target);
        Ok((env, training_layout_rng(seed, 0)))
    }
}
