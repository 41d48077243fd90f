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
/// CKM as its channel, as the ensemble of its training seeds 1, 2 and 3 (`scripts/pretrain-policy.sh`;
/// members [`SEED1_POLICY`], `policy_ckm_s2.onnx`, `policy_ckm_s3.onnx`).
pub const DEFAULT_POLICY: &str = "models/pretrained/policy_ckm_ensemble.json";
/// The shipped ckm-PPO policy of training seed 1 on its own (a member of [`DEFAULT_POLICY`]).
pub const SEED1_POLICY: &str = "models/pretrained/policy_ckm.onnx";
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

/// Whether the policy file `path` names an ensemble (a `.json` file: [`ENSEMBLE_FORMAT`]) rather
/// than one exported policy (`.onnx`).
pub fn is_ensemble_path(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "json")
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
    /// Loads the policy `path` (an exported `.onnx`, or an ensemble `.json` of them:
    /// [`ENSEMBLE_FORMAT`]) for a mission whose observation layout is `spec` and whose
    /// constants are `mission` ([`TrainedFor::of`] the mission parameters). An ensemble's
    /// [`Self::card`] is its first member's.
    pub fn load(path: &Path, spec: ObsSpec, mission: &TrainedFor) -> Result<Self, PolicyError> {
        if is_ensemble_path(path) {
            return Self::load_ensemble(path, spec, mission);
        }
        let (card, state) = Self::load_member(path, spec, mission)?;
        Ok(Self::flying(card, vec![state], spec, false))
    }

    /// The model flying `members` (one policy's, or an ensemble's: `ensemble`) under `card`'s
    /// rules.
    fn flying(
        card: PolicyCard,
        members: Vec<TypedSimpleState>,
        spec: ObsSpec,
        ensemble: bool,
    ) -> Self {
        let name = if ensemble {
            format!("ppo-{} ×{}", card.channel, members.len())
        } else {
            format!("ppo-{}", card.channel)
        };
        PolicyModel {
            name,
            driver: PolicyDriver::new(card.actions),
            card,
            members,
            dim: spec.dim(),
            visits: None,
        }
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
            // Beside the ensemble only: no search of the data folders for a member.
            let member = dir.join(m);
            if is_ensemble_path(&member) {
                return Err(bad(format!(
                    "member {} is not an exported policy (.onnx)",
                    m.display()
                )));
            }
            if !member.exists() {
                return Err(bad(format!(
                    "member {} not found at {}",
                    m.display(),
                    member.display()
                )));
            }
            let (card, state) = Self::load_member(&member, spec, mission)
                .map_err(|e| bad(format!("member {}: {e}", m.display())))?;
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
                // The mean of absolute headings (or of turns of π or more) is meaningless across
                // the ±180° seam: +179° and −179° would average to 0°.
                if !card
                    .actions
                    .max_turn_rad
                    .is_some_and(|t| t < std::f64::consts::PI)
                {
                    return Err(bad(format!(
                        "member {} reads its heading as {}: an ensemble averages headings, \
                         so its members need a relative turn under 180° (`actions.max_turn_rad`)",
                        m.display(),
                        match card.actions.max_turn_rad {
                            Some(t) => format!("a turn of up to {:.0}°", t.to_degrees()),
                            None => "absolute".to_owned(),
                        }
                    )));
                }
                first = Some(card);
            }
            members.push(state);
        }
        let card = first.ok_or_else(|| bad("no members".into()))?;
        Ok(Self::flying(card, members, spec, true))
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
        for (k, state) in self.members.iter_mut().enumerate() {
            model_file::run_f32(state, tvec![input.clone()], |vals| {
                for (a, v) in a.iter_mut().zip(vals) {
                    // The first member's values as they are (a single policy's exactly).
                    *a = if k == 0 {
                        f64::from(*v)
                    } else {
                        *a + f64::from(*v)
                    };
                }
            })
            .map_err(PolicyError::Run)?;
        }
        if self.members.len() > 1 {
            let n = self.members.len() as f64;
            a.iter_mut().for_each(|a| *a /= n);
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
