//! Shared helpers for ckmpilot's cross-crate end-to-end tests.
//!
//! # Layout
//! - `scenarios.rs`: every shipped scenario loads, builds and is servable; surveys are deterministic.
//! - `ckm_onnx.rs`: exported CKMs — the agent's tract loader against burn, onnxruntime against
//!   tract (Python, `.venv` from `scripts/check.sh`), and clear errors for bad model files.
//! - `policy_onnx.rs`: the exported PPO policy — tract against burn, onnxruntime against tract,
//!   the agent's control loop flying it, and refusals of mismatched files.
//! - `flight.rs`: the agent against the simulated autopilot over UDP loopback (both flavours,
//!   faults, pymavlink reading the signed stream), through [`harness`].
//! - `link_attack.rs`: hostile traffic on the link (injected frames from the autopilot's address
//!   and from a third one, signing, a flood of junk and forged frames).
//! - `resume.rs`: a killed flight resumed from its journal by a second agent.
//! - `hostile.rs`: the fault harness — a hostile proxy between agent and simulator (junk, forged
//!   identity, impossible positions, floods); truthful outcomes and the fence as tracked.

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

/// Runs `scripts/onnx_interop.py` (onnx full check, then onnxruntime against the outputs in
/// `case`) on `model`, writing the case beside it as `<case_name>.json`; returns the script's
/// JSON report, or the reason it failed.
pub fn onnx_interop(
    model: &std::path::Path,
    case: &serde_json::Value,
    case_name: &str,
) -> Result<serde_json::Value, String> {
    let python = interop_python()?;
    let script = scripts_dir().join("onnx_interop.py");
    let dir = model.parent().unwrap_or(std::path::Path::new("."));
    let case_path = dir.join(format!("{case_name}.json"));
    std::fs::write(&case_path, case.to_string())
        .map_err(|e| format!("writing {}: {e}", case_path.display()))?;
    let run = std::process::Command::new(&python)
        .arg(&script)
        .arg("--model")
        .arg(model)
        .arg("--case")
        .arg(&case_path)
        .output()
        .map_err(|e| format!("running {} {}: {e}", python.display(), script.display()))?;
    if !run.status.success() {
        return Err(format!(
            "interop check of {} failed:\n{}{}",
            model.display(),
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr)
        ));
    }
    serde_json::from_slice(&run.stdout).map_err(|e| format!("the interop report: {e}"))
}

pub mod harness;
