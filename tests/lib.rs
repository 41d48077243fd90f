//! Shared helpers for ckmpilot's cross-crate end-to-end tests.
//!
//! # Layout
//! - `scenarios.rs`: every shipped scenario loads, builds and is servable; surveys are deterministic.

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
