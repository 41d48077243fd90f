//! `ckmpilot._native`: the Rust core behind the `ckmpilot` Python package. The mission
//! environment ([`env`]), the planners and the ground-truth scoring ([`api`]) and the top-view
//! picture ([`render`]) are thin wrappers over `planner` and `inference`; the gymnasium classes,
//! argument checks users see first and the registration are in Python (`python/ckmpilot`).

use pyo3::prelude::*;

mod api;
mod env;
mod errors;
mod render;
mod settings;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::Env>()?;
    m.add_class::<env::VecEnv>()?;
    m.add_function(wrap_pyfunction!(api::plan, m)?)?;
    m.add_function(wrap_pyfunction!(api::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(api::policy_card, m)?)?;
    m.add_function(wrap_pyfunction!(api::policy_action, m)?)?;
    m.add_function(wrap_pyfunction!(api::held_out_layouts, m)?)?;
    m.add_function(wrap_pyfunction!(api::card_path, m)?)?;
    m.add("MAX_LAYOUTS", planner::layouts::MAX_HELD_OUT_LAYOUTS)?;
    m.add("ACTION_DIM", planner::mission::ACTION_DIM)?;
    m.add(
        "TRAINING_SIGMA_DB",
        planner::env::ModelError::TRAINING_SIGMA_DB,
    )?;
    m.add(
        "TRAINING_SIGMA_CKM_DB",
        planner::env::ModelError::TRAINING_SIGMA_CKM_DB,
    )?;
    m.add_function(wrap_pyfunction!(api::scenario_toml, m)?)?;
    m.add("EVAL_LAYOUT_SEED", planner::layouts::EVAL_LAYOUT_SEED)?;
    m.add("OBS_SPEC_VERSION", planner::obs::OBS_SPEC_VERSION)?;
    m.add("ACTION_NAMES", planner::policy_card::ACTION_NAMES.to_vec())?;
    Ok(())
}
