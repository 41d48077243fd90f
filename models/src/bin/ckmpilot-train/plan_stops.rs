//! `ckmpilot-train plan-stops`: the stops target's training layouts, planned ahead
//! ([`planner::stop_pool::StopPool`]).

use std::path::PathBuf;

use anyhow::{Context, Result};

use models::ppo::session::TrainChannel;
use planner::layouts::LayoutConfig;
use planner::stop_pool::StopPool;

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct PlanStopsArgs {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Planning channel the stops are planned with (the one `train-policy --channel` trains
    /// with): `a2g`, `ckm` (the shipped compact KD-CKM) or `ckm:FILE.onnx`.
    #[arg(long, default_value = "ckm")]
    channel: TrainChannel,
    /// Layouts in the pool (about 0.2 core-seconds each with a CKM; all cores plan).
    #[arg(long, default_value_t = 2000)]
    layouts: usize,
    /// GUs per layout: min and max (the scenario's count if omitted).
    #[arg(long)]
    min_gus: Option<usize>,
    #[arg(long)]
    max_gus: Option<usize>,
    /// Seed of the layouts (the stops follow from them).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The pool's JSON file.
    #[arg(long, default_value = "out/stop_pool.json")]
    out: PathBuf,
}

pub fn run(args: PlanStopsArgs) -> Result<()> {
    let world = load_world(args.scenario.as_deref())?;
    let n = world.gus_enu_m.len();
    let cfg = LayoutConfig {
        min_gus: args.min_gus.unwrap_or(n),
        max_gus: args.max_gus.unwrap_or(n),
    };
    let max = world.scenario.env.max_gus;
    if args.layouts == 0 || !(1 <= cfg.min_gus && cfg.min_gus <= cfg.max_gus && cfg.max_gus <= max)
    {
        anyhow::bail!(
            "--layouts {} --min-gus {} --max-gus {}: need at least one layout of 1 ≤ min ≤ max ≤ {max} GUs (the observation's slots)",
            args.layouts,
            cfg.min_gus,
            cfg.max_gus
        );
    }
    let bar = indicatif::ProgressBar::new(args.layouts as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "planning stops [{bar:30}] {pos}/{len} layouts ({eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let channel = &args.channel;
    let build = || channel.build(&world, max);
    let pool = StopPool::plan(&world, cfg, args.layouts, args.seed, &build, &|| bar.inc(1))?;
    bar.finish_and_clear();
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&args.out, serde_json::to_string(&pool)?)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let stops: usize = pool.layouts.iter().map(|l| l.plan.stops.len()).sum();
    println!(
        "wrote {}: {} layouts of {}–{} GUs (seed {}), {:.1} stops a layout planned with {} in {:.0} s",
        args.out.display(),
        pool.layouts.len(),
        cfg.min_gus,
        cfg.max_gus,
        args.seed,
        stops as f64 / pool.layouts.len() as f64,
        pool.channel,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
