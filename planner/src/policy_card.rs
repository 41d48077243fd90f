//! The policy model card: the contract between the PPO exporter (`models`) and the onboard loader
//! (`agent`). Like the CKM card it travels as JSON beside the ONNX file and inside its metadata
//! (`ckmpilot.card`).
//!
//! The graph maps the raw observation ([`crate::obs::ObsSpec`]) to the deterministic action in
//! [−1, 1]^4 ([`crate::mission::map_action`] gives the physical meaning); normalisation and squashing
//! are inside it. The card says which observation layout it expects (version and GU slots) and
//! which mission constants the actions were learned under, so a loader can refuse a policy that
//! would be silently wrong (a speed action means a fraction of the V_max it was trained with).

use serde::{Deserialize, Serialize};

use crate::mission::{ACTION_DIM, MissionParams};
use crate::obs::{
    HOME_LAST_TARGET_VERSION, NEAREST_TARGET_VERSION, ObsSpec, STOPS_TARGET_VERSION,
    TOUR_TARGET_VERSION,
};
use crate::policy_actions::PolicyActions;

/// `format` of every policy card.
pub const POLICY_CARD_FORMAT: &str = "ckmpilot-policy";
/// Version of the card layout; bump on any incompatible change.
pub const POLICY_CARD_VERSION: u32 = 2;
/// Input 0: raw observations, `[batch, ObsSpec::dim()]`.
pub const INPUT_OBS: &str = "obs";
/// Output 0: actions in [−1, 1], `[batch, ACTION_DIM]`.
pub const OUTPUT_ACTION: &str = "action";
/// Names of the action dimensions, in order.
pub const ACTION_NAMES: [&str; ACTION_DIM] = ["speed", "heading", "pitch", "tx_power"];

/// The mission constants an action's meaning depends on (and the observation's scaling).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainedFor {
    pub size_m: f64,
    pub h_min_m: f64,
    pub h_max_m: f64,
    pub v_max_mps: f64,
    pub a_max_mps2: f64,
    pub dt_s: f64,
    pub t_max_s: f64,
    pub p_max_dbm: f64,
    pub p_min_dbm: f64,
    pub payload_bits: f64,
    /// Lowest transmit power an action can ask for, dB below P_max.
    pub power_range_db: f64,
}

impl TrainedFor {
    pub fn of(p: &MissionParams, power_range_db: f64) -> Self {
        TrainedFor {
            size_m: p.side_m(),
            h_min_m: p.fence.min_enu_m[2],
            h_max_m: p.fence.max_enu_m[2],
            v_max_mps: p.limits.v_max_mps,
            a_max_mps2: p.limits.a_max_mps2,
            dt_s: p.dt_s,
            t_max_s: p.t_max_s,
            p_max_dbm: p.p_max_dbm,
            p_min_dbm: p.p_min_dbm,
            payload_bits: p.payload_bits,
            power_range_db,
        }
    }

    /// Every constant with its name, in the card's order.
    pub fn fields(&self) -> [(&'static str, f64); 11] {
        [
            ("size_m", self.size_m),
            ("h_min_m", self.h_min_m),
            ("h_max_m", self.h_max_m),
            ("v_max_mps", self.v_max_mps),
            ("a_max_mps2", self.a_max_mps2),
            ("dt_s", self.dt_s),
            ("t_max_s", self.t_max_s),
            ("p_max_dbm", self.p_max_dbm),
            ("p_min_dbm", self.p_min_dbm),
            ("payload_bits", self.payload_bits),
            ("power_range_db", self.power_range_db),
        ]
    }
}

/// The observation normalisation baked into the graph, repeated for the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsNorm {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub eps: f64,
    pub clip: f64,
}

/// Where the policy came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyProvenance {
    /// `ckmpilot-train <version>`.
    pub producer: String,
    pub seed: u64,
    /// SHA-256 of the resolved scenario it was trained on.
    pub scenario_sha256: String,
    pub global_steps: usize,
    pub updates: usize,
    pub train_time_s: f64,
    /// The PPO settings, as the trainer recorded them.
    pub ppo_config: serde_json::Value,
}

/// The card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyCard {
    pub format: String,
    pub card_version: u32,
    pub obs_spec: ObsSpec,
    /// One name per observation column ([`ObsSpec::layout`]).
    pub obs_names: Vec<String>,
    /// [`ACTION_NAMES`]; every action is in [−1, 1].
    pub action_names: Vec<String>,
    pub action_low: Vec<f64>,
    pub action_high: Vec<f64>,
    /// How the actions are read and what a fixed rule flies instead
    /// ([`crate::policy_driver::PolicyDriver`]).
    pub actions: PolicyActions,
    /// The planning channel it was trained with: `a2g`, or `ckm:<file>` with the CKM's file name.
    pub channel: String,
    pub trained_for: TrainedFor,
    pub obs_norm: ObsNorm,
    /// Hidden widths of the policy MLP (tanh).
    pub hidden: Vec<usize>,
    pub params: usize,
    pub provenance: PolicyProvenance,
    /// Held-out evaluation under the ground truth, when the exporter ran one.
    #[serde(default)]
    pub evaluation: Option<serde_json::Value>,
}

/// Why a policy card is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyCardError {
    #[error("not a ckmpilot policy card: format is {0:?}, expected {POLICY_CARD_FORMAT:?}")]
    Format(String),
    #[error("card_version {found} is not supported (this build reads {POLICY_CARD_VERSION})")]
    Version { found: u32 },
    #[error(
        "observation spec version {found} is not one this build reads ({NEAREST_TARGET_VERSION}: the nearest-GU target, {TOUR_TARGET_VERSION}: the tour target, {HOME_LAST_TARGET_VERSION}: the home-last target, {STOPS_TARGET_VERSION}: the stops target); retrain the policy"
    )]
    ObsVersion { found: u32 },
    #[error("field {field}: {msg}")]
    Field { field: &'static str, msg: String },
    #[error(
        "the policy was trained for {field} = {card} but the scenario has {scenario}; retrain or use the matching scenario"
    )]
    Mission {
        field: &'static str,
        card: f64,
        scenario: f64,
    },
}

impl PolicyCard {
    /// The card of a policy for the mission `params` (observation layout `obs_spec`, power
    /// range `power_range_db`), read as `actions`: every field the loader checks comes
    /// from here; the rest is the producer's record. The Rust exporter and the Python package's
    /// card writer both build theirs with it.
    #[allow(clippy::too_many_arguments)]
    pub fn for_mission(
        params: &MissionParams,
        obs_spec: ObsSpec,
        power_range_db: f64,
        actions: PolicyActions,
        channel: String,
        obs_norm: ObsNorm,
        hidden: Vec<usize>,
        n_params: usize,
        provenance: PolicyProvenance,
    ) -> PolicyCard {
        let spec = obs_spec;
        PolicyCard {
            format: POLICY_CARD_FORMAT.into(),
            card_version: POLICY_CARD_VERSION,
            obs_spec: spec,
            obs_names: spec.layout().into_iter().map(|f| f.name).collect(),
            action_names: ACTION_NAMES.iter().map(|s| s.to_string()).collect(),
            action_low: vec![-1.0; ACTION_DIM],
            action_high: vec![1.0; ACTION_DIM],
            actions,
            channel,
            trained_for: TrainedFor::of(params, power_range_db),
            obs_norm,
            hidden,
            params: n_params,
            provenance,
            evaluation: None,
        }
    }

    /// Checks the card on its own: format, versions, layout sizes.
    pub fn validate(&self) -> Result<(), PolicyCardError> {
        if self.format != POLICY_CARD_FORMAT {
            return Err(PolicyCardError::Format(self.format.clone()));
        }
        if self.card_version != POLICY_CARD_VERSION {
            return Err(PolicyCardError::Version {
                found: self.card_version,
            });
        }
        if self.obs_spec.target_rule().is_none() {
            return Err(PolicyCardError::ObsVersion {
                found: self.obs_spec.version,
            });
        }
        let dim = self.obs_spec.dim();
        for (field, len) in [
            ("obs_names", self.obs_names.len()),
            ("obs_norm.mean", self.obs_norm.mean.len()),
            ("obs_norm.var", self.obs_norm.var.len()),
        ] {
            if len != dim {
                return Err(PolicyCardError::Field {
                    field,
                    msg: format!("{len} entries, the observation has {dim}"),
                });
            }
        }
        if let Some(turn) = self.actions.max_turn_rad
            && !(turn.is_finite() && turn > 0.0 && turn <= std::f64::consts::PI)
        {
            return Err(PolicyCardError::Field {
                field: "actions.max_turn_rad",
                msg: format!("{turn}, expected (0, π] rad per step"),
            });
        }
        if let Some(s) = self.actions.stall_rescue_s
            && !(s.is_finite() && s > 0.0)
        {
            return Err(PolicyCardError::Field {
                field: "actions.stall_rescue_s",
                msg: format!("{s}, expected a positive number of seconds"),
            });
        }
        if let Some(s) = self.actions.stall_wander_s {
            if !(s.is_finite() && s > 0.0) {
                return Err(PolicyCardError::Field {
                    field: "actions.stall_wander_s",
                    msg: format!("{s}, expected a positive number of seconds"),
                });
            }
            if self.actions.stall_rescue_s.is_none() {
                return Err(PolicyCardError::Field {
                    field: "actions.stall_wander_s",
                    msg: "set while actions.stall_rescue_s is absent: there is no stall guard \
                          to fly"
                        .into(),
                });
            }
        }
        if let Some(m) = self.actions.early_return_margin_db
            && !(m.is_finite() && m >= 0.0)
        {
            return Err(PolicyCardError::Field {
                field: "actions.early_return_margin_db",
                msg: format!("{m}, expected a finite margin ≥ 0 dB"),
            });
        }
        if self.actions.early_return_margin_db.is_some() && !self.actions.auto_return {
            return Err(PolicyCardError::Field {
                field: "actions.early_return_margin_db",
                msg: "set while actions.auto_return is false: the early return hands the \
                      mission to the fixed return leg, which this policy does not have"
                    .into(),
            });
        }
        if let Some(k) = self.actions.fence_keep_out {
            for (field, v) in [
                ("actions.fence_keep_out.margin_m", k.margin_m),
                ("actions.fence_keep_out.lag_s", k.lag_s),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(PolicyCardError::Field {
                        field,
                        msg: format!("{v}, expected a finite number ≥ 0"),
                    });
                }
            }
        }
        if self.action_names != ACTION_NAMES {
            return Err(PolicyCardError::Field {
                field: "action_names",
                msg: format!("{:?}, expected {ACTION_NAMES:?}", self.action_names),
            });
        }
        let unit = vec![1.0; ACTION_DIM];
        if self.action_high != unit || self.action_low.iter().any(|v| *v != -1.0) {
            return Err(PolicyCardError::Field {
                field: "action_low/action_high",
                msg: format!(
                    "{:?}/{:?}, expected [−1, 1] per dimension",
                    self.action_low, self.action_high
                ),
            });
        }
        Ok(())
    }

    /// Checks that the mission constants match the ones the policy learned under.
    pub fn check_mission(
        &self,
        spec: ObsSpec,
        scenario: &TrainedFor,
    ) -> Result<(), PolicyCardError> {
        if spec.max_gus != self.obs_spec.max_gus {
            return Err(PolicyCardError::Mission {
                field: "max_gus",
                card: self.obs_spec.max_gus as f64,
                scenario: spec.max_gus as f64,
            });
        }
        for ((field, card), (_, scenario)) in
            self.trained_for.fields().into_iter().zip(scenario.fields())
        {
            if (card - scenario).abs() > 1e-9 * card.abs().max(1.0) {
                return Err(PolicyCardError::Mission {
                    field,
                    card,
                    scenario,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::TargetRule;
    use crate::scenario::Scenario;

    pub(crate) fn card() -> (PolicyCard, TrainedFor) {
        let world = Scenario::paper().build().expect("world");
        let p = MissionParams::from_world(&world);
        let dim = ObsSpec::new(16).dim();
        let card = PolicyCard::for_mission(
            &p,
            ObsSpec::new(16),
            30.0,
            PolicyActions::default(),
            "a2g".into(),
            ObsNorm {
                mean: vec![0.0; dim],
                var: vec![1.0; dim],
                eps: 1e-8,
                clip: 10.0,
            },
            vec![64, 64],
            1,
            PolicyProvenance {
                producer: "test".into(),
                seed: 1,
                scenario_sha256: String::new(),
                global_steps: 0,
                updates: 0,
                train_time_s: 0.0,
                ppo_config: serde_json::Value::Null,
            },
        );
        (card, TrainedFor::of(&p, 30.0))
    }

    #[test]
    fn a_good_card_passes_and_round_trips() {
        let (c, tf) = card();
        c.validate().expect("valid");
        c.check_mission(c.obs_spec, &tf).expect("same mission");
        let back: PolicyCard =
            serde_json::from_str(&serde_json::to_string(&c).expect("json")).expect("parse");
        assert_eq!(back, c);
    }

    #[test]
    fn cards_of_every_target_rule_validate_and_name_it() {
        let (c, _) = card();
        assert_eq!(c.obs_spec.target_rule(), Some(TargetRule::Nearest));
        for rule in TargetRule::ALL {
            let mut t = c.clone();
            t.obs_spec = ObsSpec::with_target(16, rule);
            t.validate().expect("a card of this target rule");
            assert_eq!(t.obs_spec.target_rule(), Some(rule));
        }
    }

    #[test]
    fn bad_cards_name_the_problem() {
        let (c, tf) = card();
        let mut v = c.clone();
        v.obs_spec.version = crate::obs::OBS_SPEC_VERSION + 1;
        assert!(matches!(
            v.validate(),
            Err(PolicyCardError::ObsVersion { .. })
        ));
        let mut v = c.clone();
        v.obs_names.pop();
        let e = v.validate().expect_err("short names").to_string();
        assert!(e.contains("obs_names"), "{e}");
        let mut v = c.clone();
        v.actions.max_turn_rad = Some(-0.5);
        let e = v.validate().expect_err("negative turn").to_string();
        assert!(e.contains("max_turn_rad") && e.contains("-0.5"), "{e}");
        let mut v = c.clone();
        v.actions.stall_rescue_s = Some(0.0);
        let e = v.validate().expect_err("zero stall time").to_string();
        assert!(
            e.contains("stall_rescue_s") && e.contains("positive"),
            "{e}"
        );
        let mut v = c.clone();
        v.actions.stall_wander_s = Some(20.0);
        assert!(v.validate().is_ok(), "with the guard");
        v.actions.stall_wander_s = Some(-1.0);
        let e = v
            .validate()
            .expect_err("a negative wander delay")
            .to_string();
        assert!(e.contains("stall_wander_s") && e.contains("-1"), "{e}");
        v.actions.stall_wander_s = Some(20.0);
        v.actions.stall_rescue_s = None;
        let e = v
            .validate()
            .expect_err("wandering without a guard")
            .to_string();
        assert!(e.contains("stall_wander_s"), "{e}");
        let mut v = c.clone();
        v.actions.early_return_margin_db = Some(-3.0);
        let e = v.validate().expect_err("negative margin").to_string();
        assert!(
            e.contains("early_return_margin_db") && e.contains("-3"),
            "{e}"
        );
        let mut v = c.clone();
        v.actions.early_return_margin_db = Some(9.0);
        assert!(v.validate().is_ok());
        v.actions.auto_return = false;
        let e = v
            .validate()
            .expect_err("margin without auto return")
            .to_string();
        assert!(
            e.contains("early_return_margin_db") && e.contains("auto_return"),
            "{e}"
        );
        let mut v = c.clone();
        v.actions.fence_keep_out = Some(crate::policy_actions::FenceKeepOut {
            margin_m: 2.0,
            lag_s: f64::NAN,
        });
        let e = v.validate().expect_err("NaN lag").to_string();
        assert!(
            e.contains("fence_keep_out.lag_s") && e.contains("NaN"),
            "{e}"
        );
        let mut v = c.clone();
        v.format = "ckmpilot-ckm".into();
        assert!(matches!(v.validate(), Err(PolicyCardError::Format(_))));
        let mut slow = tf;
        slow.v_max_mps = 15.0;
        let e = c
            .check_mission(c.obs_spec, &slow)
            .expect_err("other V_max")
            .to_string();
        assert!(e.contains("v_max_mps = 50") && e.contains("15"), "{e}");
        let e = c
            .check_mission(ObsSpec::new(8), &tf)
            .expect_err("other slots")
            .to_string();
        assert!(e.contains("max_gus"), "{e}");
    }
}
