//! The exported PPO policy run by tract behind the planner's [`Planner`] trait.
//!
//! Loading checks the card (beside and embedded copies agree; format, card and observation-spec
//! versions, action bounds), that the mission's constants are the ones the policy learned under
//! (a speed action is a fraction of the V_max it was trained with), and the graph's interface
//! (`obs [1, D]` → `action [1, 4]`, fixed at load, optimised once).
//!
//! A policy can also be an ensemble ([`ENSEMBLE_FORMAT`]): a JSON file naming exported
//! policies trained alike (one card's actions, observation, channel and mission), whose
//! deterministic actions are averaged each step before the one driver flies them.

use std::path::{Path, PathBuf};

use tract_onnx::prelude::*;

use planner::mission::ACTION_DIM;
use planner::mission::{Planner, PlannerInput, Visits};
use planner::obs::ObsSpec;
use planner::policy_card::{INPUT_OBS, OUTPUT_ACTION, PolicyCard, PolicyCardError, TrainedFor};
use planner::policy_driver::PolicyDriver;

use crate::model_file::{self, ModelFileError};

/// The shipped default policy (relative to the repository root): PPO trained with the default
/// CKM as its channel.
pub const DEFAULT_POLICY: &str = "models/pretrained/policy_ckm.onnx";
/// The shipped PPO policy trained with the A2G model as its channel.
pub const DEFAULT_A2G_POLICY: &str = "models/pretrained/policy_a2g.onnx";

/// Why a policy could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error(transparent)]
    File(#[from] ModelFileError),
    #[error("{path}: policy card: {source}")]
    Card {
        path: PathBuf,
        source: PolicyCardError,
    },
    #[error("policy inference failed: {0}")]
    Run(String),
    #[error("{path}: policy ensemble: {msg}")]
    Ensemble { path: PathBuf, msg: String },
}

/// The `format` of a policy ensemble file: `{"format": ENSEMBLE_FORMAT, "members": [paths]}`,
/// the members relative to the file's folder.
pub const ENSEMBLE_FORMAT: &str = "ckmpilot-policy-ensemble";

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct EnsembleFile {
    format: String,
    members: Vec<PathBuf>,
}

/// A loaded policy.
#[derive(Debug)]
pub struct PolicyModel {
    card: PolicyCard,
    name: String,
    /// One runnable graph per member (one for a single policy); their actions are averaged.
    members: Vec<TypedSimpleState>,
    dim: usize,
    driver: PolicyDriver,
    /// The stops target's plan for the mission this model will fly ([`Self::with_visits`]).
    visits: Option<Visits>,
}

impl PolicyModel {
    /// Loads `onnx` for a mission whose observation layout is `spec` and whose constants are
    /// `mission` ([`TrainedFor::of`] the mission parameters).
    /// A path ending in `.json` is an ensemble file ([`ENSEMBLE_FORMAT`]).
    pub fn load(path: &Path, spec: ObsSpec, mission: &TrainedFor) -> Result<Self, PolicyError> {
        if path.extension().is_some_and(|e| e == "json") {
            return Self::load_ensemble(path, spec, mission);
        }
        let (card, state) = Self::load_member(path, spec, mission)?;
        Ok(PolicyModel {
            name: format!("ppo-{}", card.channel),
            driver: PolicyDriver::new(card.actions),
            card,
            members: vec![state],
            dim: spec.dim(),
            visits: None,
        })
    }

    fn load_ensemble(
        path: &Path,
        spec: ObsSpec,
        mission: &TrainedFor,
    ) -> Result<Self, PolicyError> {
        let bad = |msg: String| PolicyError::Ensemble {
            path: path.to_path_buf(),
            msg,
        };
        let file = model_file::locate(path)?;
        let text = std::fs::read_to_string(&file).map_err(|e| bad(e.to_string()))?;
        let ens: EnsembleFile = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if ens.format != ENSEMBLE_FORMAT {
            return Err(bad(format!(
                "format is {:?}, expected {ENSEMBLE_FORMAT:?}",
                ens.format
            )));
        }
        let dir = file.parent().unwrap_or(Path::new("."));
        let mut members = Vec::with_capacity(ens.members.len());
        let mut first: Option<PolicyCard> = None;
        for m in &ens.members {
            let (card, state) = Self::load_member(&dir.join(m), spec, mission)?;
            if let Some(f) = &first {
                let differs = [
                    ("actions", f.actions != card.actions),
                    ("obs_spec", f.obs_spec != card.obs_spec),
                    ("channel", f.channel != card.channel),
                    ("trained_for", f.trained_for != card.trained_for),
                ];
                if let Some((field, _)) = differs.iter().find(|(_, d)| *d) {
                    return Err(bad(format!(
                        "member {} differs from the first member in its card's `{field}`: \
                         an ensemble's members must be flown alike",
                        m.display()
                    )));
                }
            } else {
                first = Some(card);
            }
            members.push(state);
        }
        let card = first.ok_or_else(|| bad("no members".into()))?;
        Ok(PolicyModel {
            name: format!("ppo-{} ×{}", card.channel, members.len()),
            driver: PolicyDriver::new(card.actions),
            card,
            members,
            dim: spec.dim(),
            visits: None,
        })
    }

    /// One exported policy's checked card and runnable graph.
    fn load_member(
        onnx: &Path,
        spec: ObsSpec,
        mission: &TrainedFor,
    ) -> Result<(PolicyCard, TypedSimpleState), PolicyError> {
        let (model, card): (_, PolicyCard) = model_file::read(onnx)?;
        let card_err = |source| PolicyError::Card {
            path: onnx.to_path_buf(),
            source,
        };
        card.validate().map_err(card_err)?;
        card.check_mission(spec, mission).map_err(card_err)?;
        let dim = spec.dim();
        let inputs = [(INPUT_OBS, dim)];
        model_file::check_inputs(&model, onnx, &inputs)?;
        let model = model_file::optimise(model, onnx, &inputs, 1, (OUTPUT_ACTION, ACTION_DIM))?;
        let plan = model
            .into_runnable()
            .map_err(|e| model_file::onnx_err(onnx, e))?;
        let state = plan.spawn().map_err(|e| model_file::onnx_err(onnx, e))?;
        Ok((card, state))
    }

    /// The model for one mission, with what its target rule picks the target by planned for
    /// that mission's GUs (the stops target needs it: [`planner::planners::closed_tour::visits_for`]).
    pub fn with_visits(mut self, visits: Visits) -> Self {
        self.visits = Some(visits);
        self
    }

    pub fn card(&self) -> &PolicyCard {
        &self.card
    }

    /// The deterministic action for one raw observation (an ensemble's: the members' mean).
    pub fn action(&mut self, obs: &[f32]) -> Result<[f64; ACTION_DIM], PolicyError> {
        if obs.len() != self.dim {
            return Err(PolicyError::Run(format!(
                "observation of {} values, the policy takes {}",
                obs.len(),
                self.dim
            )));
        }
        let input: TValue = Tensor::from_shape(&[1, self.dim], obs)
            .map_err(|e| PolicyError::Run(e.to_string()))?
            .into();
        let mut a = [0.0; ACTION_DIM];
        let n = self.members.len() as f64;
        for state in &mut self.members {
            model_file::run_f32(state, tvec![input.clone()], |vals| {
                for (a, v) in a.iter_mut().zip(vals) {
                    *a += f64::from(*v) / n;
                }
            })
            .map_err(PolicyError::Run)?;
        }
        Ok(a)
    }
}

impl Planner for PolicyModel {
    fn name(&self) -> &str {
        &self.name
    }

    /// On an inference error the action is NaN (and the error is logged): the trait is
    /// infallible, and NaN is what the safety supervisor turns into a hold (and, repeated, an
    /// abort).
    fn supervised_by(&mut self, keep_out: planner::kinematics::FenceKeepOut) {
        self.driver.supervised_by(keep_out);
    }

    fn rescue_steps(&self) -> u64 {
        self.driver.rescue_steps()
    }

    fn returns_home(&mut self, input: &planner::mission::PlannerInput<'_>) -> bool {
        self.driver.returns_home(input)
    }

    /// The card's (a validated card's observation version names one).
    fn target_rule(&self) -> Option<planner::mission::TargetRule> {
        self.card.obs_spec.target_rule()
    }

    fn planned_visits(&self) -> Option<&Visits> {
        self.visits.as_ref()
    }

    fn act(&mut self, input: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
        match self.action(input.obs) {
            Ok(a) => self.driver.act(&a, input),
            Err(e) => {
                tracing::error!("{e}");
                [f64::NAN; ACTION_DIM]
            }
        }
    }
}
