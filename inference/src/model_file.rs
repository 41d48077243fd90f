//! Reading an exported model: the ONNX graph, its card (JSON beside the file and/or embedded as
//! metadata `ckmpilot.card`; when both exist they must agree), and checks of the graph's declared
//! inputs. Every error names the file.
//!
//! A relative model path that does not exist from the current folder is looked for where the
//! shipped models live ([`locate`]): under `$CKMPILOT_DATA_DIR`, beside the executable and in its
//! parent folders (a build tree, or an install prefix with `share/ckmpilot/`), and in the source
//! checkout the binary was built from; a miss says every place it looked.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid as _;

use planner::model_card::CARD_METADATA_KEY;

/// Why a model file could not be read or does not have the declared interface.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    #[error(
        "model file {path} not found; looked in {looked} (set {DATA_DIR_ENV} to the folder that holds models/pretrained)",
        looked = looked.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    NotFound { path: PathBuf, looked: Vec<PathBuf> },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a readable ONNX model: {msg}")]
    Onnx { path: PathBuf, msg: String },
    #[error("{path}: model card: {msg}")]
    CardParse { path: PathBuf, msg: String },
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
}

/// Runs `state` on `inputs` and hands the first output's f32 values to `read`; an error as text.
pub(crate) fn run_f32<R>(
    state: &mut TypedSimpleState,
    inputs: TVec<TValue>,
    read: impl FnOnce(&[f32]) -> R,
) -> Result<R, String> {
    let out = state.run(inputs).map_err(|e| format!("{e:#}"))?;
    let view = out
        .first()
        .ok_or("no output")?
        .try_as_plain_ram()
        .map_err(|e| e.to_string())?;
    Ok(read(view.as_slice::<f32>().map_err(|e| e.to_string())?))
}

pub(crate) fn onnx_err(path: &Path, e: impl std::fmt::Display) -> ModelFileError {
    ModelFileError::Onnx {
        path: path.to_path_buf(),
        msg: format!("{e:#}"),
    }
}

/// The environment variable naming a data folder that holds `models/pretrained/…`.
pub const DATA_DIR_ENV: &str = "CKMPILOT_DATA_DIR";

/// Where a relative `path` is looked for, in order (the current folder first).
pub fn search_paths(path: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = vec![PathBuf::new()];
    if let Some(d) = std::env::var_os(DATA_DIR_ENV) {
        dirs.push(PathBuf::from(d));
    }
    if let Some(exe_dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        for a in exe_dir.ancestors().take(5) {
            dirs.push(a.to_path_buf());
            dirs.push(a.join("share").join("ckmpilot"));
        }
    }
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    let mut out: Vec<PathBuf> = vec![];
    for d in dirs {
        let p = d.join(path);
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out
}

/// `path` itself if it exists or is absolute; else the first of [`search_paths`] that exists.
pub fn locate(path: &Path) -> Result<PathBuf, ModelFileError> {
    if path.is_absolute() || path.exists() {
        return Ok(path.to_path_buf());
    }
    let looked = search_paths(path);
    match looked.iter().find(|p| p.exists()) {
        Some(p) => {
            tracing::info!("model {} found at {}", path.display(), p.display());
            Ok(p.clone())
        }
        None => Err(ModelFileError::NotFound {
            path: path.to_path_buf(),
            looked,
        }),
    }
}

/// The card next to `model.onnx`: `model.json`.
pub fn card_path(onnx: &Path) -> PathBuf {
    onnx.with_extension("json")
}

/// The graph of `onnx` and its card.
pub fn read<T: DeserializeOwned + PartialEq>(
    onnx: &Path,
) -> Result<(InferenceModel, T), ModelFileError> {
    let onnx = &locate(onnx)?;
    let bytes = std::fs::read(onnx).map_err(|source| ModelFileError::Io {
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
    let parse = |text: &str, path: &Path| -> Result<T, ModelFileError> {
        serde_json::from_str(text).map_err(|e| ModelFileError::CardParse {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })
    };
    let beside = match std::fs::read_to_string(&beside_path) {
        Ok(text) => Some(parse(&text, &beside_path)?),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(source) => {
            return Err(ModelFileError::Io {
                path: beside_path,
                source,
            });
        }
    };
    let inside = embedded.as_deref().map(|t| parse(t, onnx)).transpose()?;
    let card = match (beside, inside) {
        (Some(b), Some(i)) if b != i => {
            return Err(ModelFileError::CardMismatch {
                path: onnx.to_path_buf(),
                beside: beside_path.display().to_string(),
            });
        }
        (Some(c), _) | (None, Some(c)) => c,
        (None, None) => {
            return Err(ModelFileError::NoCard {
                path: onnx.to_path_buf(),
                beside: beside_path.display().to_string(),
            });
        }
    };
    Ok((model, card))
}

/// Checks that the graph declares exactly `inputs` (name, column count), each `[batch, cols]`.
pub fn check_inputs(
    model: &InferenceModel,
    onnx: &Path,
    inputs: &[(&str, usize)],
) -> Result<(), ModelFileError> {
    let shape_err = |what: String, expected: String, found: String| ModelFileError::Shape {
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
    let want: Vec<&str> = inputs.iter().map(|(n, _)| *n).collect();
    if names != want {
        return Err(shape_err(
            "graph inputs".into(),
            format!("[{}]", want.join(", ")),
            format!("{names:?}"),
        ));
    }
    for (i, (name, cols)) in inputs.iter().enumerate() {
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
        if dims.len() != 2 || declared_cols != Some(*cols as i64) {
            return Err(shape_err(
                format!("input `{name}` shape"),
                format!("[batch, {cols}]"),
                format!("[{}]", dims.join(", ")),
            ));
        }
    }
    Ok(())
}

/// Fixes every input to `[batch, cols]`, optimises, and checks the single output is
/// `[batch, out_cols]`.
pub fn optimise(
    model: InferenceModel,
    onnx: &Path,
    inputs: &[(&str, usize)],
    batch: usize,
    output: (&str, usize),
) -> Result<TypedModel, ModelFileError> {
    let mut model = model;
    for (i, (_, cols)) in inputs.iter().enumerate() {
        model = model
            .with_input_fact(i, f32::fact([batch, *cols]).into())
            .map_err(|e| onnx_err(onnx, e))?;
    }
    let model = model.into_optimized().map_err(|e| onnx_err(onnx, e))?;
    let out_fact = model.output_fact(0).map_err(|e| onnx_err(onnx, e))?;
    let out_shape: Vec<String> = out_fact.shape.iter().map(|d| d.to_string()).collect();
    if model.output_outlets().map(|o| o.len()).unwrap_or(0) != 1
        || out_shape != [batch.to_string(), output.1.to_string()]
    {
        return Err(ModelFileError::Shape {
            path: onnx.to_path_buf(),
            what: format!("output `{}` shape", output.0),
            expected: format!("[{batch}, {}]", output.1),
            found: format!("[{}]", out_shape.join(", ")),
        });
    }
    Ok(model)
}
