//! The CKM onboard: an exported ONNX model run by tract behind the planner's
//! [`ChannelModel`], one batched call for all GUs.
//!
//! Loading checks everything that could make predictions silently wrong, each with an error that
//! names the file: the card (JSON beside the model and the copy inside its metadata must agree;
//! format, versions, feature layout), the scene geometry the model was trained for, and the
//! graph's input names and shapes. Shapes are fixed at load (`[batch, 26]`, `[batch, 1]`) and
//! the plan is optimised once; calls with more GUs than `batch` run in chunks, fewer are padded.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use nalgebra::Vector3;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid as _;

use planner::channel::ChannelModel;
use planner::features::{CKM_FEATURES, FeatureSpec, ckm_features};
use planner::model_card::{
    CARD_METADATA_KEY, CardError, CkmCard, INPUT_A2G_GAIN, INPUT_FEATURES, OUTPUT_GAIN,
};
use planner::site::Site;

/// Why a CKM could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum CkmError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a readable ONNX model: {msg}")]
    Onnx { path: PathBuf, msg: String },
    #[error("{path}: model card: {msg}")]
    CardParse { path: PathBuf, msg: String },
    #[error("{path}: model card: {source}")]
    Card { path: PathBuf, source: CardError },
    #[error(
        "{path}: no model card: neither {beside} nor the ONNX metadata key `{CARD_METADATA_KEY}` exists"
    )]
    NoCard { path: PathBuf, beside: String },
    #[error("{path}: the card beside the model ({beside}) differs from the card inside it")]
    CardMismatch { path: PathBuf, beside: String },
    #[error("{path}: {what}: expected {expected}, found {found}")]
    Shape {
        path: PathBuf,
        what: String,
        expected: String,
        found: String,
    },
    #[error("CKM inference failed: {0}")]
    Run(String),
}

/// A loaded CKM.
#[derive(Debug)]
pub struct CkmModel {
    card: CkmCard,
    site: Arc<Site>,
    batch: usize,
    name: String,
    state: Mutex<Runner>,
}

#[derive(Debug)]
struct Runner {
    state: TypedSimpleState,
    features: Vec<f32>,
    prior: Vec<f32>,
}

fn onnx_err(path: &Path, e: impl std::fmt::Display) -> CkmError {
    CkmError::Onnx {
        path: path.to_path_buf(),
        msg: format!("{e:#}"),
    }
}

/// The card next to `model.onnx`: `model.json`.
pub fn card_path(onnx: &Path) -> PathBuf {
    onnx.with_extension("json")
}

impl CkmModel {
    /// Loads `onnx` (and its card beside it, if present) for a scene described by `spec`,
    /// fixing the batch to `batch` rows (the mission's GU count is the natural choice).
    pub fn load(
        onnx: &Path,
        site: Arc<Site>,
        spec: &FeatureSpec,
        batch: usize,
    ) -> Result<Self, CkmError> {
        let bytes = std::fs::read(onnx).map_err(|source| CkmError::Io {
            path: onnx.to_path_buf(),
            source,
        })?;
        let model = tract_onnx::onnx()
            .model_for_read(&mut &bytes[..])
            .map_err(|e| onnx_err(onnx, e))?;

        let embedded = model
            .properties
            .get(&format!("onnx.metadata_props.{CARD_METADATA_KEY}"))
            .and_then(|t| {
                t.try_as_plain_ram()
                    .ok()?
                    .to_scalar::<String>()
                    .ok()
                    .cloned()
            });
        let beside_path = card_path(onnx);
        let parse = |text: &str, path: &Path| -> Result<CkmCard, CkmError> {
            serde_json::from_str(text).map_err(|e| CkmError::CardParse {
                path: path.to_path_buf(),
                msg: e.to_string(),
            })
        };
        let beside = match std::fs::read_to_string(&beside_path) {
            Ok(text) => Some(parse(&text, &beside_path)?),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(source) => {
                return Err(CkmError::Io {
                    path: beside_path,
                    source,
                });
            }
        };
        let inside = embedded.as_deref().map(|t| parse(t, onnx)).transpose()?;
        let card = match (beside, inside) {
            (Some(b), Some(i)) if b != i => {
                return Err(CkmError::CardMismatch {
                    path: onnx.to_path_buf(),
                    beside: beside_path.display().to_string(),
                });
            }
            (Some(c), _) | (None, Some(c)) => c,
            (None, None) => {
                return Err(CkmError::NoCard {
                    path: onnx.to_path_buf(),
                    beside: beside_path.display().to_string(),
                });
            }
        };
        let card_err = |source| CkmError::Card {
            path: onnx.to_path_buf(),
            source,
        };
        card.validate().map_err(card_err)?;
        card.check_geometry(spec).map_err(card_err)?;

        // The graph's declared interface must be the card's.
        let shape_err = |what: String, expected: String, found: String| CkmError::Shape {
            path: onnx.to_path_buf(),
            what,
            expected,
            found,
        };
        let outlets = model
            .input_outlets()
            .map_err(|e| onnx_err(onnx, e))?
            .to_vec();
        let names: Vec<String> = outlets
            .iter()
            .map(|o| model.node(o.node).name.clone())
            .collect();
        if names != [INPUT_FEATURES, INPUT_A2G_GAIN] {
            return Err(shape_err(
                "graph inputs".into(),
                format!("[{INPUT_FEATURES}, {INPUT_A2G_GAIN}]"),
                format!("{names:?}"),
            ));
        }
        for (i, (name, cols)) in [(INPUT_FEATURES, CKM_FEATURES), (INPUT_A2G_GAIN, 1)]
            .into_iter()
            .enumerate()
        {
            let fact = model.input_fact(i).map_err(|e| onnx_err(onnx, e))?;
            let dims: Vec<String> = fact
                .shape
                .dims()
                .map(|d| match d.concretize() {
                    Some(d) => d.to_string(),
                    None => "?".into(),
                })
                .collect();
            let declared_cols = fact
                .shape
                .dims()
                .nth(1)
                .and_then(|d| d.concretize())
                .and_then(|d| d.as_i64());
            if dims.len() != 2 || declared_cols != Some(cols as i64) {
                return Err(shape_err(
                    format!("input `{name}` shape"),
                    format!("[batch, {cols}]"),
                    format!("[{}]", dims.join(", ")),
                ));
            }
        }
        let batch = batch.max(1);
        let model = model
            .with_input_fact(0, f32::fact([batch, CKM_FEATURES]).into())
            .and_then(|m| m.with_input_fact(1, f32::fact([batch, 1]).into()))
            .and_then(|m| m.into_optimized())
            .map_err(|e| onnx_err(onnx, e))?;
        let out_fact = model.output_fact(0).map_err(|e| onnx_err(onnx, e))?;
        let out_shape: Vec<String> = out_fact.shape.iter().map(|d| d.to_string()).collect();
        if model.output_outlets().map(|o| o.len()).unwrap_or(0) != 1
            || out_shape != [batch.to_string(), "1".to_string()]
        {
            return Err(shape_err(
                format!("output `{OUTPUT_GAIN}` shape"),
                format!("[{batch}, 1]"),
                format!("[{}]", out_shape.join(", ")),
            ));
        }
        let plan = model.into_runnable().map_err(|e| onnx_err(onnx, e))?;
        let state = plan.spawn().map_err(|e| onnx_err(onnx, e))?;
        Ok(CkmModel {
            // Widths go into the name only when they are not the paper's, so reports tell the
            // compact onboard network from the paper-width one.
            name: match card.widths.as_slice() {
                [] | [512, 256, 128, 64] => format!("ckm-{}", card.variant),
                w => format!(
                    "ckm-{}-{}",
                    card.variant,
                    w.iter()
                        .map(|x| x.to_string())
                        .collect::<Vec<_>>()
                        .join("/")
                ),
            },
            card,
            site,
            batch,
            state: Mutex::new(Runner {
                state,
                features: vec![0.0; batch * CKM_FEATURES],
                prior: vec![0.0; batch],
            }),
        })
    }

    pub fn card(&self) -> &CkmCard {
        &self.card
    }

    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Predicted gains (dB, `−loss`) from `uav_enu_m` to each of `gus_enu_m`.
    pub fn gain_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        gain_db: &mut [f64],
    ) -> Result<(), CkmError> {
        let mut guard = self
            .state
            .lock()
            .map_err(|_| CkmError::Run("the inference state was poisoned by a panic".into()))?;
        let r = &mut *guard;
        for (gus, out) in gus_enu_m
            .chunks(self.batch)
            .zip(gain_db.chunks_mut(self.batch))
        {
            for (k, gu) in gus.iter().enumerate() {
                let row = &mut r.features[k * CKM_FEATURES..(k + 1) * CKM_FEATURES];
                ckm_features(&self.site, &self.card.feature_spec, gu, uav_enu_m, row);
                r.prior[k] = -self
                    .card
                    .a2g
                    .mean_loss_db(self.card.carrier_hz, uav_enu_m, gu)
                    as f32;
            }
            // Padding rows: any finite input (rows are independent once BatchNorm is folded).
            r.features[gus.len() * CKM_FEATURES..].fill(0.0);
            r.prior[gus.len()..].fill(0.0);
            let inputs: TVec<TValue> = tvec![
                Tensor::from_shape(&[self.batch, CKM_FEATURES], &r.features)
                    .map_err(|e| CkmError::Run(e.to_string()))?
                    .into(),
                Tensor::from_shape(&[self.batch, 1], &r.prior)
                    .map_err(|e| CkmError::Run(e.to_string()))?
                    .into(),
            ];
            let res = r
                .state
                .run(inputs)
                .map_err(|e| CkmError::Run(format!("{e:#}")))?;
            let view = res
                .first()
                .ok_or_else(|| CkmError::Run("no output".into()))?
                .try_as_plain_ram()
                .map_err(|e| CkmError::Run(e.to_string()))?;
            let vals = view
                .as_slice::<f32>()
                .map_err(|e| CkmError::Run(e.to_string()))?;
            for (o, v) in out.iter_mut().zip(vals) {
                *o = f64::from(*v);
            }
        }
        Ok(())
    }
}

impl ChannelModel for CkmModel {
    fn name(&self) -> &str {
        &self.name
    }

    /// On an inference error every loss is NaN (and the error is logged): the planner's trait is
    /// infallible, and NaN is what the safety supervisor rejects.
    fn loss_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        match self.gain_db_batch(uav_enu_m, gus_enu_m, loss_db) {
            Ok(()) => loss_db.iter_mut().for_each(|l| *l = -*l),
            Err(e) => {
                tracing::error!("{e}");
                loss_db.fill(f64::NAN);
            }
        }
    }
}
