//! `ckmpilot bench`: control-step latency and setpoint-stream jitter.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use agent::setup::PlannerKind;

use crate::args::{ChannelArgs, PlannerArgs, ScenarioArg, runtime, write_json};

#[derive(Debug, Args)]
pub struct BenchCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    #[command(flatten)]
    channel: ChannelArgs,
    #[command(flatten)]
    planner: PlannerArgs,
    /// Control steps to time.
    #[arg(long, default_value_t = 2000)]
    steps: usize,
    /// Real-time seconds of streaming to measure.
    #[arg(long, default_value_t = 20.0)]
    stream_seconds: f64,
    /// Flood the agent with this many telemetry messages per second (through a hostile proxy,
    /// from the autopilot's address) while the stream is measured; 0: no flood.
    #[arg(long, default_value_t = 0.0)]
    flood_hz: f64,
    /// Random datagrams for the decoder fuzz run.
    #[arg(long, default_value_t = 1_000_000)]
    fuzz_datagrams: usize,
    /// Also write the figures (JSON) here.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(c: BenchCmd) -> Result<std::process::ExitCode> {
    anyhow::ensure!(c.steps >= 1, "--steps must be at least 1");
    anyhow::ensure!(
        c.stream_seconds.is_finite() && c.stream_seconds >= 2.0,
        "--stream-seconds must be at least 2, got {}",
        c.stream_seconds
    );
    if cfg!(debug_assertions) {
        eprintln!(
            "warning: a debug build; run `cargo run --release -p agent --bin ckmpilot -- bench` for real figures"
        );
    }
    anyhow::ensure!(
        c.flood_hz.is_finite() && (0.0..=100_000.0).contains(&c.flood_hz),
        "--flood-hz must be 0–100000 messages/s, got {}",
        c.flood_hz
    );
    let world = c.scenario.world()?;
    let plan_ch = c.channel.planning(&world)?;
    let rt = runtime(false)?;
    let r = rt.block_on(agent::bench::run(
        &world,
        &c.planner.choice(PlannerKind::Heuristic)?,
        plan_ch,
        c.steps,
        c.stream_seconds,
        c.flood_hz,
        c.fuzz_datagrams,
    ))?;
    print!("{}", agent::bench::render(&r));
    if let Some(p) = &c.out {
        write_json(p, &r)?;
    }
    Ok(std::process::ExitCode::SUCCESS)
}
