//! Shared helpers for ckmpilot's cross-crate end-to-end tests.
//!
//! # Layout
//! - `scenarios.rs`: every shipped scenario loads, builds and is servable; surveys are deterministic.
//! - `ckm_onnx.rs`: exported CKMs — the agent's tract loader against burn, onnxruntime against
//!   tract (Python, `.venv` from `scripts/check.sh`), and clear errors for bad model files.

use std::path::PathBuf;

/// The repository's `sitl-configs/scenarios` folder.
pub fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("sitl-configs")
        .join("scenarios")
}

/// Every `*.toml` under `sitl-configs/scenarios`, sorted.
pub fn shipped_scenarios() -> std::io::Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(scenarios_dir())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    Ok(v)
}

/// The Python interpreter of the interoperability checks: `$CKMPILOT_PYTHON`, else the
/// repository's `.venv` that `scripts/check.sh` creates. An error (not a skip) when neither
/// exists, so a missing install step fails loudly.
pub fn interop_python() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("CKMPILOT_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    if venv.exists() {
        Ok(venv)
    } else {
        Err(format!(
            "no Python for the interop checks: set CKMPILOT_PYTHON or run scripts/check.sh, which \
             creates {} with scripts/requirements-interop.txt",
            venv.display()
        ))
    }
}

/// The repository's `scripts` folder.
pub fn scripts_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("scripts")
}
