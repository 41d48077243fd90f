//! `ckmpilot`: the onboard agent — fly a mission over MAVLink, simulate an autopilot, run the
//! loopback demo, dry-run plans, survey a scenario, benchmark the control step. One file per
//! subcommand; the command line is the only place `clap` appears, and its defaults come from the
//! library's `Default` impls.

mod args;
mod bench;
mod demo;
mod drill;
mod fly;
mod plan;
mod sim;
mod survey;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "ckmpilot",
    version,
    about = "Plan and fly CKM-aware UAV trajectories. Positions are ENU metres (x east, y north, z up) \
             from the scenario's origin; speeds m/s; powers dBm."
)]
struct Cli {
    /// Log only warnings and errors (and no progress bar).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// More log: -v debug, -vv trace (RUST_LOG overrides both).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fly the mission on a real or simulated autopilot over MAVLink 2: take control (ArduPilot
    /// GUIDED / PX4 OFFBOARD), take off to H_min, stream velocity setpoints (LOCAL_NED, ≥ 10 Hz)
    /// from the planner through the safety supervisor, fly back to the start and land.
    Fly(fly::FlyCmd),
    /// A simulated autopilot (ArduPilot Copter or PX4 rules) listening for the agent; runs until
    /// Ctrl-C, then writes what it saw.
    Sim(sim::SimCmd),
    /// The main job: the simulated autopilot and the agent over UDP loopback on the scenario,
    /// with the shipped CKM, live progress and the flight scored under the ground truth.
    Demo(demo::DemoCmd),
    /// Print the control-step latency (CKM for every GU + observation + planner + supervisor:
    /// p50/p99 µs) and the setpoint stream's period jitter (a real-time loopback flight: p50/p99
    /// ms), against the targets p99 ≤ 0.5 ms and ≤ 2 ms. Build with --release.
    Bench(bench::BenchCmd),
    /// The fault matrix: the mission against the simulated autopilot (virtual time) under loss
    /// 0–30 %, latency 0/200 ms, silence in take-off, mission and landing, and a pilot's mode
    /// change, on both flavours and several seeds; a table of outcomes, each judged by the
    /// simulator's record. Exits 1 if any flight ended with exit 0 without truly succeeding or
    /// left the geofence.
    Drill(drill::DrillCmd),
    /// Survey a scenario: its site, each GU's coverage under the ground truth and under the A2G
    /// model, and the best single hover point.
    Survey(survey::SurveyCmd),
    /// Dry-run a mission: plan with the planning channel, fly it against the ground truth, score
    /// it under the truth, and write summary.json, scenario.toml, trajectory.csv (ENU m, m/s,
    /// rad, dBm, bits), mission.geojson, mission.waypoints (QGC WPL 110), mission.plan (QGC) and
    /// mission.svg into the output folder.
    Plan(plan::PlanCmd),
}

fn main() -> std::process::ExitCode {
    use std::io::IsTerminal;
    let cli = Cli::parse();
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => "warn",
        (false, 0) => "info",
        (false, 1) => "debug",
        (false, _) => "trace",
    };
    args::set_quiet(cli.quiet);
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level)),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Fly(c) => fly::run(c),
        Command::Sim(c) => sim::run(c),
        Command::Demo(c) => demo::run(c),
        Command::Bench(c) => bench::run(c),
        Command::Drill(c) => drill::run(c),
        Command::Survey(c) => survey::run(c),
        Command::Plan(c) => plan::run(c),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
