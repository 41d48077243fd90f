//! `ckmpilot plan`: a dry run of the mission, scored under the ground truth, with every output
//! written into one folder.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use agent::flavour::Flavour;
use agent::plan::Engine;
use agent::setup::{DEFAULT_CKM, PlannerKind, PlanningChannel};
use planner::layouts::HeldOutLayout;

use crate::args::{PlannerArgs, ScenarioArg, named, named_plain};

#[derive(Debug, Args)]
pub struct PlanCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    #[command(flatten)]
    planner: PlannerArgs,
    /// Channel the planner plans with: the A2G model, the ground truth (oracle) or a CKM.
    #[arg(long, value_parser = named::<PlanningChannel>(), default_value = "a2g")]
    channel: PlanningChannel,
    /// CKM (ONNX, card beside it) for `--channel ckm`.
    #[arg(long, default_value = DEFAULT_CKM)]
    ckm: PathBuf,
    /// Autopilot the mission files are for (QGC `firmwareType`), and whose rules the
    /// simulated autopilot follows in `--engine loop`.
    #[arg(long, value_parser = named_plain::<Flavour>(), default_value = "ardupilot")]
    firmware: Flavour,
    /// loop: the onboard control loop against the simulated autopilot (in process, virtual
    /// clock); mdp: the ideal training environment.
    #[arg(long, value_parser = named::<Engine>(), default_value = "loop")]
    engine: Engine,
    /// Fly held-out evaluation layout INDEX (from 0) of those seeded SEED instead of the
    /// scenario's GUs: the GUs `ckmpilot-train eval-policy --seed SEED` scores in its row
    /// INDEX (eval.json `rows[].layout`). Written SEED:INDEX, e.g. 2026:7.
    #[arg(long, value_name = "SEED:INDEX")]
    held_out: Option<HeldOutLayout>,
    /// Output folder (created if missing).
    #[arg(long, default_value = "out/plan")]
    out: PathBuf,
    /// Print summary.json on stdout instead of the summary in words.
    #[arg(long)]
    json: bool,
}

pub fn run(c: PlanCmd) -> Result<std::process::ExitCode> {
    let mut world = c.scenario.world()?;
    if let Some(layout) = c.held_out {
        world = agent::plan::world_on_held_out(world, layout)?;
    }
    let planning = agent::setup::planning_channel(&world, c.channel, &c.ckm)?;
    let out = &c.out;
    let outcome = agent::plan::run(
        &world,
        c.held_out,
        &c.planner.choice(PlannerKind::Heuristic)?,
        planning,
        c.firmware,
        c.engine,
        out,
    )?;
    if c.json {
        println!("{}", serde_json::to_string_pretty(&outcome.summary)?);
    } else {
        print!("{}", agent::plan::render(&world, &outcome));
        println!(
            "\nwrote {} files into {}",
            outcome.files.len(),
            out.display()
        );
    }
    if !outcome.summary.success {
        bail!(
            "the mission did not succeed under the ground truth (see {})",
            out.join("summary.json").display()
        );
    }
    Ok(std::process::ExitCode::SUCCESS)
}
