//! The scenario every subcommand runs on.

use std::path::Path;

use anyhow::{Context, Result};

use planner::scenario::{Scenario, World};

/// The world of the scenario TOML `scenario`, or of the built-in paper scenario if `None`.
pub fn load_world(scenario: Option<&Path>) -> Result<World> {
    let scenario = match scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario::paper(),
    };
    scenario.build().context("building the scenario's world")
}
