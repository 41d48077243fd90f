//! The CKM model card: the contract between the ONNX file `ckmpilot-train` writes and the
//! onboard loader. It travels twice — as JSON beside the model and inside the ONNX metadata
//! (`ckmpilot.card`) — and the loader checks that the two agree and that the model's input and
//! output shapes match what the card declares.
//!
//! The card holds what inference needs to reproduce the training inputs exactly (feature layout
//! and geometry, the A2G prior's parameters and carrier) and what a reader needs to judge the
//! model (variant, data hash, seed, metrics). Gain normalisation is *inside* the graph; the card
//! repeats its constants for the record.

use serde::{Deserialize, Serialize};

use crate::a2g::A2gParams;
use crate::features::{CKM_FEATURE_VERSION, CKM_FEATURES, FeatureSpec};

/// `format` of every CKM card.
pub const CKM_CARD_FORMAT: &str = "ckmpilot-ckm";
/// Version of the card layout; bump on any incompatible change.
pub const CKM_CARD_VERSION: u32 = 1;
/// ONNX metadata key holding the card JSON.
pub const CARD_METADATA_KEY: &str = "ckmpilot.card";

/// Input 0: the feature matrix, `[batch, CKM_FEATURES]`.
pub const INPUT_FEATURES: &str = "features";
/// Input 1: the A2G prior gain `−L̂` of eq. (3), `[batch, 1]`, dB.
pub const INPUT_A2G_GAIN: &str = "a2g_gain_db";
/// Output 0: the predicted channel gain `−L`, `[batch, 1]`, dB.
pub const OUTPUT_GAIN: &str = "gain_db";

/// One named tensor of the graph. `shape` uses −1 for the batch dimension.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensorSpec {
    pub name: String,
    pub shape: Vec<i64>,
    pub dtype: String,
    pub units: String,
}

/// Test-split scores of the model, dB (gains).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardMetrics {
    pub n: usize,
    pub rmse_db: f64,
    pub mse_db2: f64,
    /// Mean absolute percentage error of the gain, %.
    pub mape_percent: f64,
    /// Mean prediction error (bias), dB.
    pub mean_error_db: f64,
    /// σ_meas of the ground truth, dB: the floor any model meets on measured test data.
    pub measurement_noise_db: f64,
}

/// Where the model came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// `ckmpilot-train <version>`.
    pub producer: String,
    pub seed: u64,
    /// SHA-256 of the training samples (see `models::dataset::samples_hash`).
    pub data_sha256: String,
    /// SHA-256 of the resolved scenario the data was drawn on.
    pub scenario_sha256: String,
    pub n_train: usize,
    pub n_val: usize,
    pub n_test: usize,
    pub best_epoch: usize,
    pub epochs: usize,
    pub train_time_s: f64,
    /// The training settings, as the trainer recorded them.
    pub train_config: serde_json::Value,
}

/// The card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CkmCard {
    pub format: String,
    pub card_version: u32,
    /// `basic`, `kf` or `kd`.
    pub variant: String,
    pub feature_spec: FeatureSpec,
    /// One name per column of [`INPUT_FEATURES`] (see [`crate::features`] for units/scaling).
    pub feature_names: Vec<String>,
    pub inputs: Vec<TensorSpec>,
    pub outputs: Vec<TensorSpec>,
    /// Min–max gain normalisation applied inside the graph, dB.
    pub gain_min_db: f64,
    pub gain_max_db: f64,
    /// The A2G parameters and carrier the prior input must be computed with.
    pub a2g: A2gParams,
    pub carrier_hz: f64,
    /// Widths of the main network's layers (the paper's 512/256/128/64, or the compact
    /// onboard network); empty in cards written before the field existed.
    #[serde(default)]
    pub widths: Vec<usize>,
    pub params: usize,
    pub metrics: Option<CardMetrics>,
    pub provenance: Provenance,
}

/// Why a card is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CardError {
    #[error("not a ckmpilot CKM card: format is {0:?}, expected {CKM_CARD_FORMAT:?}")]
    Format(String),
    #[error("card_version {found} is not supported (this build reads {CKM_CARD_VERSION})")]
    Version { found: u32 },
    #[error(
        "feature layout version {found} does not match this build's feature builder ({CKM_FEATURE_VERSION})"
    )]
    FeatureVersion { found: u32 },
    #[error("field {field}: {msg}")]
    Field { field: &'static str, msg: String },
    #[error(
        "the model was trained for {field} = {card} but the scenario has {scenario}; retrain or use the matching scenario"
    )]
    Geometry {
        field: &'static str,
        card: f64,
        scenario: f64,
    },
}

/// The two inputs and one output every CKM graph has, for `batch` rows (−1: any).
pub fn io_specs(batch: i64) -> (Vec<TensorSpec>, Vec<TensorSpec>) {
    let t = |name: &str, cols: i64, units: &str| TensorSpec {
        name: name.into(),
        shape: vec![batch, cols],
        dtype: "float32".into(),
        units: units.into(),
    };
    (
        vec![
            t(
                INPUT_FEATURES,
                CKM_FEATURES as i64,
                "scaled features, see feature_names and planner::features",
            ),
            t(INPUT_A2G_GAIN, 1, "dB (−L̂ of eq. 3 with the card's a2g)"),
        ],
        vec![t(OUTPUT_GAIN, 1, "dB (−path loss)")],
    )
}

impl CkmCard {
    /// Checks the card on its own: format, versions, the fixed tensor layout.
    pub fn validate(&self) -> Result<(), CardError> {
        if self.format != CKM_CARD_FORMAT {
            return Err(CardError::Format(self.format.clone()));
        }
        if self.card_version != CKM_CARD_VERSION {
            return Err(CardError::Version {
                found: self.card_version,
            });
        }
        if self.feature_spec.version != CKM_FEATURE_VERSION {
            return Err(CardError::FeatureVersion {
                found: self.feature_spec.version,
            });
        }
        if !matches!(self.variant.as_str(), "basic" | "kf" | "kd") {
            return Err(CardError::Field {
                field: "variant",
                msg: format!("{:?} is not one of basic, kf, kd", self.variant),
            });
        }
        if self.feature_names.len() != CKM_FEATURES {
            return Err(CardError::Field {
                field: "feature_names",
                msg: format!(
                    "{} names, the feature builder makes {CKM_FEATURES}",
                    self.feature_names.len()
                ),
            });
        }
        let (inputs, outputs) = io_specs(-1);
        let names = |v: &[TensorSpec]| -> Vec<(String, i64)> {
            v.iter()
                .map(|t| (t.name.clone(), t.shape.last().copied().unwrap_or(0)))
                .collect()
        };
        if names(&self.inputs) != names(&inputs) {
            return Err(CardError::Field {
                field: "inputs",
                msg: format!("{:?}, expected {:?}", names(&self.inputs), names(&inputs)),
            });
        }
        if names(&self.outputs) != names(&outputs) {
            return Err(CardError::Field {
                field: "outputs",
                msg: format!("{:?}, expected {:?}", names(&self.outputs), names(&outputs)),
            });
        }
        // NaN bounds fail too.
        if self.gain_max_db.partial_cmp(&self.gain_min_db) != Some(std::cmp::Ordering::Greater) {
            return Err(CardError::Field {
                field: "gain_min_db/gain_max_db",
                msg: format!("[{}, {}] is empty", self.gain_min_db, self.gain_max_db),
            });
        }
        Ok(())
    }

    /// Checks that the model was trained for the geometry `spec` describes (scene size, heights,
    /// profile spacing): features scaled for another scene would be silently wrong.
    pub fn check_geometry(&self, spec: &FeatureSpec) -> Result<(), CardError> {
        let c = &self.feature_spec;
        for (field, card, scenario) in [
            ("size_m", c.size_m, spec.size_m),
            ("h_min_m", c.h_min_m, spec.h_min_m),
            ("h_max_m", c.h_max_m, spec.h_max_m),
            ("profile_step_m", c.profile_step_m, spec.profile_step_m),
            (
                "density_radius_m",
                c.density_radius_m,
                spec.density_radius_m,
            ),
        ] {
            if (card - scenario).abs() > 1e-9 * card.abs().max(1.0) {
                return Err(CardError::Geometry {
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
    use crate::features::FeatureSpec;

    pub(crate) fn card() -> CkmCard {
        let spec = FeatureSpec::new(1000.0, 50.0, 150.0);
        let (inputs, outputs) = io_specs(-1);
        CkmCard {
            format: CKM_CARD_FORMAT.into(),
            card_version: CKM_CARD_VERSION,
            variant: "kd".into(),
            feature_names: spec.names(),
            feature_spec: spec,
            inputs,
            outputs,
            gain_min_db: -140.0,
            gain_max_db: -70.0,
            a2g: crate::a2g::A2gEnvironment::Urban.params(),
            carrier_hz: 2e9,
            widths: vec![512, 256, 128, 64],
            params: 1,
            metrics: None,
            provenance: Provenance {
                producer: "test".into(),
                seed: 1,
                data_sha256: String::new(),
                scenario_sha256: String::new(),
                n_train: 0,
                n_val: 0,
                n_test: 0,
                best_epoch: 0,
                epochs: 0,
                train_time_s: 0.0,
                train_config: serde_json::Value::Null,
            },
        }
    }

    #[test]
    fn a_good_card_validates_and_round_trips() {
        let c = card();
        c.validate().expect("valid");
        let back: CkmCard =
            serde_json::from_str(&serde_json::to_string(&c).expect("json")).expect("parse");
        assert_eq!(back, c);
    }

    #[test]
    fn bad_cards_name_what_is_wrong() {
        let mut c = card();
        c.variant = "huge".into();
        assert!(
            c.validate()
                .expect_err("rejected")
                .to_string()
                .contains("variant")
        );
        let mut c = card();
        c.feature_spec.version = 99;
        assert!(matches!(
            c.validate(),
            Err(CardError::FeatureVersion { found: 99 })
        ));
        let mut c = card();
        c.inputs.pop();
        assert!(
            c.validate()
                .expect_err("rejected")
                .to_string()
                .contains("inputs")
        );
        let c = card();
        let err = c
            .check_geometry(&FeatureSpec::new(800.0, 50.0, 150.0))
            .expect_err("rejected");
        assert!(err.to_string().contains("size_m = 1000"), "{err}");
    }
}
