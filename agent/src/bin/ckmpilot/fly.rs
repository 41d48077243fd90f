//! `ckmpilot fly`: fly the mission on a real or simulated autopilot over MAVLink 2.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use clap::Args;

use agent::flavour::Flavour;
use agent::fly::{Finish, FlyConfig, OnInterrupt};
use agent::link::{Identity, MavLink};
use agent::setup::PlannerKind;
use planner::channel::ChannelModel;

use crate::args::{
    ChannelArgs, PlannerArgs, ScenarioArg, SigningArgs, ensure_writable, flight_exit, fly_with_bar,
    named, print_summary, runtime, write_flight_svg, write_json,
};

#[derive(Debug, Args)]
pub struct FlyCmd {
    /// MAVLink address: udpin:HOST:PORT (listen, e.g. udpin:0.0.0.0:14550 for a SITL that
    /// sends to 14550; the address the autopilot's first heartbeat comes from is pinned and
    /// every other sender ignored), udpout:HOST:PORT (send to the autopilot, read only its
    /// replies), tcpout:HOST:PORT.
    #[arg(long)]
    connect: String,
    #[command(flatten)]
    scenario: ScenarioArg,
    #[command(flatten)]
    channel: ChannelArgs,
    #[command(flatten)]
    planner: PlannerArgs,
    /// What decides delivery (the radio): the scenario's ground truth (simulation), or the
    /// planning channel's estimate (a real flight without radio feedback).
    #[arg(long, value_enum, default_value = "truth")]
    delivery: Delivery,
    #[command(flatten)]
    fly: FlyArgs,
    /// Journal the mission here (JSON lines, fsync'd every step: delivered bits per GU, phase,
    /// position), so that a killed agent can be resumed.
    #[arg(long, default_value = "out/fly/journal.jsonl")]
    journal: PathBuf,
    /// Resume the mission of this journal: take over the airborne vehicle where it is (armed, in
    /// GUIDED/OFFBOARD or holding in LOITER/HOLD) and finish the mission without re-serving
    /// finished GUs; the journal goes on in the same file. The scenario must be the journal's.
    #[arg(long, value_name = "JOURNAL")]
    resume: Option<PathBuf>,
    #[command(flatten)]
    signing: SigningArgs,
    /// Print the summary as JSON on stdout instead of in words.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Delivery {
    Truth,
    Planning,
}

#[derive(Debug, Args)]
pub struct FlyArgs {
    /// Expected autopilot (auto: from its heartbeat).
    #[arg(long, value_enum, default_value = "auto")]
    autopilot: AutopilotArg,
    /// What to do back at the start.
    #[arg(long, value_parser = named::<Finish>(), default_value_t = FlyConfig::default().finish)]
    finish: Finish,
    /// What Ctrl-C or SIGTERM commands while the vehicle is armed: hold (ArduPilot LOITER, PX4
    /// HOLD), rtl or land. The report is written and the exit code is 6.
    #[arg(long, value_parser = named::<OnInterrupt>(), default_value_t = FlyConfig::default().on_interrupt)]
    on_interrupt: OnInterrupt,
    /// Setpoint stream rate, Hz (at least 10).
    #[arg(long, default_value_t = FlyConfig::default().stream_hz)]
    stream_hz: f64,
    /// Stop streaming when the planner has not produced a setpoint for this long, s.
    #[arg(long, default_value_t = FlyConfig::default().stall_timeout_s)]
    stall_timeout_s: f64,
    /// Stop commanding when the autopilot's heartbeat is missing for this long, s.
    #[arg(long, default_value_t = FlyConfig::default().heartbeat_timeout_s)]
    heartbeat_timeout_s: f64,
    /// Wait this long for the autopilot to be ready (GPS 3-D fix, pre-arm checks, a position
    /// estimate), showing what it waits for, s.
    #[arg(long, default_value_t = FlyConfig::default().ready_timeout_s)]
    ready_timeout: f64,
    /// Our MAVLink system id.
    #[arg(long, default_value_t = FlyConfig::default().identity.system_id)]
    system_id: u8,
    /// Our MAVLink component id (must differ from the autopilot's; 191 = onboard computer).
    #[arg(long, default_value_t = FlyConfig::default().identity.component_id)]
    component_id: u8,
    /// The autopilot's MAVLink system id: only its heartbeat and telemetry are followed.
    /// Default: the first autopilot heard, then pinned.
    #[arg(long)]
    autopilot_sysid: Option<u8>,
    /// Write the flight report (JSON) here; beside it (same name) the picture of the flown
    /// mission (.svg) and the telemetry log of every MAVLink frame both ways (.tlog).
    #[arg(long, default_value = "out/fly/flight.json")]
    report: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum AutopilotArg {
    Auto,
    Ardupilot,
    Px4,
}

impl FlyArgs {
    fn config(&self) -> Result<FlyConfig> {
        anyhow::ensure!(
            self.stream_hz.is_finite() && self.stream_hz >= 10.0 && self.stream_hz <= 100.0,
            "--stream-hz must be 10–100 Hz (PX4 drops OFFBOARD below 2 Hz), got {}",
            self.stream_hz
        );
        anyhow::ensure!(
            self.stall_timeout_s > 0.0 && self.heartbeat_timeout_s > 0.0,
            "--stall-timeout-s and --heartbeat-timeout-s must be positive"
        );
        anyhow::ensure!(
            self.ready_timeout.is_finite() && self.ready_timeout > 0.0,
            "--ready-timeout must be a positive number of seconds, got {}",
            self.ready_timeout
        );
        anyhow::ensure!(
            self.component_id != 1,
            "--component-id 1 is the autopilot's"
        );
        Ok(FlyConfig {
            identity: Identity {
                system_id: self.system_id,
                component_id: self.component_id,
            },
            flavour: match self.autopilot {
                AutopilotArg::Auto => None,
                AutopilotArg::Ardupilot => Some(Flavour::Ardupilot),
                AutopilotArg::Px4 => Some(Flavour::Px4),
            },
            stream_hz: self.stream_hz,
            stall_timeout_s: self.stall_timeout_s,
            heartbeat_timeout_s: self.heartbeat_timeout_s,
            ready_timeout_s: self.ready_timeout,
            finish: self.finish,
            on_interrupt: self.on_interrupt,
            autopilot_system_id: self.autopilot_sysid,
            ..FlyConfig::default()
        })
    }
}

pub fn run(c: FlyCmd) -> Result<std::process::ExitCode> {
    // Flags and outputs first: refused before anything is loaded, connected or armed.
    let signing = c.signing.signing()?;
    ensure_writable(&c.fly.report)?;
    let world = c.scenario.world()?;
    let cfg = c.fly.config()?;
    let plan_ch = c.channel.planning(&world)?;
    let deliver: Arc<dyn ChannelModel> = match c.delivery {
        Delivery::Truth => Arc::new(world.truth.clone()),
        Delivery::Planning => plan_ch.clone(),
    };
    let mut mission = agent::setup::mission(
        &world,
        &c.planner.choice(PlannerKind::Heuristic)?,
        plan_ch,
        deliver,
    )?;
    match &c.resume {
        Some(path) => {
            let state = agent::fly::journal::read(path)?;
            let here = agent::fly::journal::JournalHeader::of(
                &mission.params,
                &mission.gus_enu_m,
                mission.planner.name(),
            );
            if let Err(what) = state.header.same_mission(&here) {
                anyhow::bail!(
                    "journal {} is for another mission than {}: {what}",
                    path.display(),
                    c.scenario.describe()
                );
            }
            if let Some(o) = &state.outcome
                && o.starts_with("completed")
            {
                anyhow::bail!(
                    "journal {}: the mission already ended ({o})",
                    path.display()
                );
            }
            mission.resume = Some(state);
        }
        None => {
            ensure_writable(&c.journal)?;
            mission.journal = Some(c.journal.clone());
        }
    }
    let tlog = c.fly.report.with_extension("tlog");
    let rt = runtime(false)?;
    let report = rt.block_on(async {
        let link = MavLink::connect(&c.connect, cfg.identity, signing, cfg.peer_policy())
            .await?
            .with_capture(&tlog)?;
        anyhow::Ok(fly_with_bar(Arc::new(link), mission, cfg).await?)
    })?;
    write_json(&c.fly.report, &report)?;
    let svg = c.fly.report.with_extension("svg");
    write_flight_svg(&svg, &world, &report)?;
    print_summary(&report, &[&c.fly.report, &svg, &tlog], c.json)?;
    Ok(flight_exit(&report))
}
