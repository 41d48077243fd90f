//! `ckmpilot`: the onboard agent. For now it holds the planner demo; flight, simulation and
//! dry-run planning land with the agent issue.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use planner::scenario::Scenario;

#[derive(Debug, Parser)]
#[command(
    name = "ckmpilot",
    version,
    about = "Plan and fly CKM-aware UAV trajectories"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Survey a scenario: its site, each GU's coverage under the ground truth and under the A2G
    /// model, and the best single hover point. Positions are ENU metres from the start point.
    Demo {
        /// Scenario TOML; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Horizontal grid spacing of the survey, m.
        #[arg(long, default_value_t = 25.0)]
        grid_m: f64,
    },
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Demo { scenario, grid_m } => {
            anyhow::ensure!(
                grid_m.is_finite() && grid_m >= 1.0,
                "--grid-m must be at least 1 m, got {grid_m}"
            );
            let scenario = match scenario {
                Some(p) => Scenario::load(&p)?,
                None => Scenario::paper(),
            };
            let world = scenario.build().context("building the scenario's world")?;
            let survey = agent::survey::run(&world, grid_m);
            print!("{}", agent::survey::render(&world, &survey));
            Ok(())
        }
    }
}
