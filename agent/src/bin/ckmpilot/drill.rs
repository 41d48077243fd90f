//! `ckmpilot drill`: the fault matrix (`agent::drill`).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::args::{ScenarioArg, runtime, write_json};

#[derive(Debug, Args)]
pub struct DrillCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Seeds per cell (the faults' random numbers: which datagrams are lost).
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Also write every flight (JSON) here.
    #[arg(long)]
    json: Option<PathBuf>,
}

pub fn run(c: DrillCmd) -> Result<std::process::ExitCode> {
    anyhow::ensure!(c.seeds >= 1, "--seeds must be at least 1");
    let world = c.scenario.world()?;
    let cells = agent::drill::matrix();
    let bar = indicatif::ProgressBar::new(cells.len() as u64 * c.seeds);
    let rt = runtime(true)?;
    let runs = rt.block_on(async {
        let mut runs = vec![];
        for cell in &cells {
            for seed in 1..=c.seeds {
                bar.set_message(format!("{} · {}", cell.flavour, cell.fault));
                runs.push(agent::drill::fly_cell(&world, cell, seed).await?);
                bar.inc(1);
            }
        }
        anyhow::Ok(runs)
    })?;
    bar.finish_and_clear();
    print!("{}", agent::drill::table(&runs));
    if let Some(p) = &c.json {
        write_json(p, &runs)?;
    }
    let untruthful = runs.iter().filter(|r| !r.truthful()).count();
    let outside = runs
        .iter()
        .filter(|r| r.fence_excursion_m > agent::drill::FENCE_TOLERANCE_M)
        .count();
    let done = runs.iter().filter(|r| r.exit_code == 0).count();
    println!(
        "\n{} flights: {done} completed; {untruthful} ended with exit 0 without truly succeeding; {outside} left the geofence",
        runs.len()
    );
    Ok(if untruthful == 0 && outside == 0 {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::FAILURE
    })
}
