//! `ckmpilot demo`: the simulated autopilot and the agent over UDP loopback.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;

use agent::flavour::Flavour;
use agent::fly::FlyConfig;
use agent::setup::PlannerKind;
use planner::channel::ChannelModel;

use crate::args::{
    ChannelArgs, PlannerArgs, ScenarioArg, ensure_writable, flight_exit, fly_with_bar, named,
    print_summary, runtime, write_flight_svg, write_json,
};
use crate::sim::FaultArgs;

#[derive(Debug, Args)]
pub struct DemoCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    #[arg(long, value_parser = named::<Flavour>(), default_value = "ardupilot")]
    flavour: Flavour,
    #[command(flatten)]
    channel: ChannelArgs,
    #[command(flatten)]
    planner: PlannerArgs,
    #[command(flatten)]
    faults: FaultArgs,
    /// Run on a virtual clock (as fast as the CPU allows) instead of real time.
    #[arg(long)]
    virtual_time: bool,
    /// Output folder: flight.json, sim.json, mission.svg (the flown mission), flight.tlog (every
    /// MAVLink frame both ways, for pymavlink / MAVExplorer).
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Print the summary as JSON on stdout instead of in words.
    #[arg(long)]
    json: bool,
}

pub fn run(c: DemoCmd) -> Result<std::process::ExitCode> {
    ensure_writable(&c.out.join("flight.json"))?;
    let world = c.scenario.world()?;
    let plan_ch = c.channel.planning(&world)?;
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let mission = agent::setup::mission(
        &world,
        &c.planner.choice(PlannerKind::Policy)?,
        plan_ch,
        truth,
    )?;
    let flavour = c.flavour;
    let mut sc = agent::setup::sim_config(&world, flavour, true);
    sc.faults = c.faults.faults();
    let cfg = FlyConfig {
        flavour: Some(flavour),
        ..FlyConfig::default()
    };
    std::fs::create_dir_all(&c.out).with_context(|| format!("creating {}", c.out.display()))?;
    let tlog = c.out.join("flight.tlog");
    let rt = runtime(c.virtual_time)?;
    let (report, rec) = rt.block_on(async {
        let lb = agent::setup::start_loopback_sim(cfg.identity, sc).await?;
        eprintln!(
            "simulated {flavour} on 127.0.0.1:{}; the agent connects with udpout",
            lb.port
        );
        let link = lb.agent.with_capture(&tlog)?;
        let r = fly_with_bar(Arc::new(link), mission, cfg).await;
        lb.task.abort();
        anyhow::Ok((r, lb.record))
    })?;
    let out = &c.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // What the simulated autopilot saw is written even when the flight failed: it is what
    // explains the failure.
    let r = rec
        .lock()
        .map_err(|_| anyhow::anyhow!("simulator record poisoned"))?;
    write_json(&out.join("sim.json"), &*r)?;
    let report = report.with_context(|| {
        format!(
            "the flight failed (what the simulator saw: {})",
            out.join("sim.json").display()
        )
    })?;
    write_json(&out.join("flight.json"), &report)?;
    let svg = out.join("mission.svg");
    write_flight_svg(&svg, &world, &report)?;
    print_summary(
        &report,
        &[&out.join("flight.json"), &out.join("sim.json"), &svg, &tlog],
        c.json,
    )?;
    Ok(flight_exit(&report))
}
