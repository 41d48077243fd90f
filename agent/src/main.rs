//! `ckmpilot`: the onboard agent. For now: the scenario survey (`demo`) and dry-run planning
//! (`plan`); flight and the simulated autopilot land with the agent issue.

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
    /// Dry-run a mission: plan with the planning channel, fly it against the ground truth, score
    /// it under the truth, and write summary.json, scenario.toml, trajectory.csv (ENU m, m/s,
    /// rad, dBm, bits), mission.geojson, mission.waypoints (QGC WPL 110), mission.plan (QGC) and
    /// mission.svg into the output folder.
    Plan {
        /// Scenario TOML; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "heuristic")]
        planner: agent::plan::PlannerKind,
        /// Channel the planner plans with: the A2G model, the ground truth (oracle) or a CKM.
        #[arg(long, value_enum, default_value = "a2g")]
        channel: agent::plan::PlanningChannel,
        /// CKM (ONNX, card beside it) for `--channel ckm`.
        #[arg(long, default_value = agent::plan::DEFAULT_CKM)]
        ckm: PathBuf,
        /// Autopilot the mission files are for (QGC `firmwareType`).
        #[arg(long, value_enum, default_value = "ardupilot")]
        firmware: agent::plan::Firmware,
        /// Output folder (created if missing).
        #[arg(long, default_value = "out/plan")]
        out: PathBuf,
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
        Command::Plan {
            scenario,
            planner,
            channel,
            ckm,
            firmware,
            out,
        } => {
            let scenario = match scenario {
                Some(p) => Scenario::load(&p)?,
                None => Scenario::paper(),
            };
            let world = scenario.build().context("building the scenario's world")?;
            let planning = agent::plan::planning_channel(&world, channel, &ckm)?;
            let outcome = agent::plan::run(&world, planner, planning, firmware, &out)?;
            print!("{}", agent::plan::render(&world, &outcome));
            println!(
                "\nwrote {} files into {}",
                outcome.files.len(),
                out.display()
            );
            if !outcome.summary.success {
                anyhow::bail!(
                    "the mission did not succeed under the ground truth (see {})",
                    out.join("summary.json").display()
                );
            }
            Ok(())
        }
    }
}
