//! `ckmpilot survey`: a scenario's site, each GU's coverage and the best single hover point.

use anyhow::Result;
use clap::Args;

use crate::args::ScenarioArg;

#[derive(Debug, Args)]
pub struct SurveyCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Horizontal grid spacing of the survey, m.
    #[arg(long, default_value_t = 25.0)]
    grid_m: f64,
}

pub fn run(c: SurveyCmd) -> Result<std::process::ExitCode> {
    let grid_m = c.grid_m;
    anyhow::ensure!(
        grid_m.is_finite() && grid_m >= 1.0,
        "--grid-m must be at least 1 m, got {grid_m}"
    );
    let world = c.scenario.world()?;
    let survey = agent::survey::run(&world, grid_m);
    print!("{}", agent::survey::render(&world, &survey));
    Ok(std::process::ExitCode::SUCCESS)
}
