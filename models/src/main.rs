//! `ckmpilot-train`: offline work — benchmarks now; datasets, CKM, WGAN and PPO training later.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use planner::scenario::Scenario;

#[derive(Debug, Parser)]
#[command(
    name = "ckmpilot-train",
    version,
    about = "Offline training and benchmarks for ckmpilot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print throughput figures: ground-truth link evaluations per second on a scenario's site,
    /// and environment steps per second (one and many environments, A2G channel).
    Bench {
        /// Scenario TOML (ENU metres); the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Links evaluated per measurement.
        #[arg(long, default_value_t = 2_000_000)]
        links: usize,
        /// Environment steps per measurement.
        #[arg(long, default_value_t = 200_000)]
        steps: usize,
        /// Environments stepped together in the vectorised measurement.
        #[arg(long, default_value_t = 64)]
        envs: usize,
        /// Seed of the random UAV positions and actions.
        #[arg(long, default_value_t = 1)]
        seed: u64,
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
    let cli = Cli::parse();
    match cli.command {
        Command::Bench {
            scenario,
            links,
            steps,
            envs,
            seed,
        } => {
            let scenario = match scenario {
                Some(p) => Scenario::load(&p)?,
                None => Scenario::paper(),
            };
            let world = scenario.build().context("building the scenario's world")?;
            models::bench::ground_truth(&world, links, seed);
            models::bench::environment(&world, envs, steps, seed)
        }
    }
}
