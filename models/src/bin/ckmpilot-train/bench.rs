//! `ckmpilot-train bench`: throughput figures.

use std::path::PathBuf;

use anyhow::Result;

use models::ppo::config::PpoConfig;
use models::ppo::session::TrainChannel;
use models::ppo::set_encoder::Encoder;

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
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
    /// PPO updates timed per planning channel and encoder (flat and the default set:32-32; 0:
    /// skip the PPO figures).
    #[arg(long, default_value_t = 3)]
    ppo_updates: usize,
    /// The CKM of the ckm channel's PPO figure.
    #[arg(long, default_value = models::ppo::session::DEFAULT_CKM)]
    ckm: PathBuf,
}

pub fn run(args: BenchArgs) -> Result<()> {
    let BenchArgs {
        scenario,
        links,
        steps,
        envs,
        seed,
        ppo_updates,
        ckm,
    } = args;
    let world = load_world(scenario.as_deref())?;
    models::bench::ground_truth(&world, links, seed);
    models::bench::environment(&world, envs, steps, seed)?;
    if ppo_updates > 0 {
        models::bench::ppo(
            &world,
            &[TrainChannel::A2g, TrainChannel::Ckm(ckm)],
            &[Encoder::Flat, PpoConfig::default().encoder],
            ppo_updates,
            seed,
        )?;
    }
    Ok(())
}
