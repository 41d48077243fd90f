//! `ckmpilot`: the onboard agent — fly a mission over MAVLink, simulate an autopilot, run the
//! loopback demo, dry-run plans, survey a scenario, benchmark the control step.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};

use agent::flavour::{Flavour, Mode};
use agent::fly::{Finish, FlightReport, FlyConfig, Outcome, Progress, ProgressFn};
use agent::link::{Identity, MavLink, Signing, SigningKey};
use agent::plan::{DEFAULT_CKM, PlannerChoice, PlannerKind, PlanningChannel};
use agent::sim::{Faults, SimRecord};
use planner::channel::ChannelModel;
use planner::scenario::{Scenario, World};

#[derive(Debug, Parser)]
#[command(
    name = "ckmpilot",
    version,
    about = "Plan and fly CKM-aware UAV trajectories. Positions are ENU metres (x east, y north, z up) \
             from the scenario's origin; speeds m/s; powers dBm."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Args)]
struct ScenarioArg {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
}

impl ScenarioArg {
    fn world(&self) -> Result<World> {
        let scenario = match &self.scenario {
            Some(p) => Scenario::load(p)?,
            None => Scenario::paper(),
        };
        scenario.build().context("building the scenario's world")
    }
}

#[derive(Debug, Args)]
struct ChannelArgs {
    /// Channel the planner plans with: the A2G model, the ground truth (oracle) or a CKM.
    #[arg(long, value_enum, default_value = "ckm")]
    channel: PlanningChannel,
    /// CKM (ONNX, card beside it) for `--channel ckm`.
    #[arg(long, default_value = DEFAULT_CKM)]
    ckm: PathBuf,
}

#[derive(Debug, Args)]
struct PlannerArgs {
    /// heuristic: hover-and-fly over a planned tour; policy: a trained PPO policy (`--policy`).
    /// Default: policy for `demo`, heuristic otherwise.
    #[arg(long, value_enum)]
    planner: Option<PlannerKind>,
    /// Policy (ONNX, card beside it) for `--planner policy`; giving one selects that planner.
    /// Default: the shipped models/pretrained/policy_ckm.onnx.
    #[arg(long)]
    policy: Option<PathBuf>,
}

impl PlannerArgs {
    /// The planner asked for, `default` if none was.
    fn choice(&self, default: PlannerKind) -> PlannerChoice {
        PlannerChoice::new(self.planner.unwrap_or(default), self.policy.as_deref())
    }
}

#[derive(Debug, Args)]
struct SigningArgs {
    /// MAVLink 2 signing key file (64 hex digits or 32 raw bytes). With a key, every frame we
    /// send is signed and unsigned or wrongly signed frames are rejected and counted.
    #[arg(long)]
    signing_key: Option<PathBuf>,
    /// Signing link id of our frames.
    #[arg(long, default_value_t = 1)]
    signing_link_id: u8,
    /// With a key, still accept unsigned frames (migration only).
    #[arg(long)]
    allow_unsigned: bool,
}

impl SigningArgs {
    fn signing(&self) -> Result<Option<Signing>> {
        self.signing_key
            .as_deref()
            .map(|p| {
                Ok(Signing {
                    key: SigningKey::load(p)?,
                    link_id: self.signing_link_id,
                    allow_unsigned: self.allow_unsigned,
                })
            })
            .transpose()
    }
}

#[derive(Debug, Args)]
struct FlyArgs {
    /// Expected autopilot (auto: from its heartbeat).
    #[arg(long, value_enum, default_value = "auto")]
    autopilot: AutopilotArg,
    /// What to do back at the start.
    #[arg(long, value_enum, default_value = "land")]
    finish: Finish,
    /// Setpoint stream rate, Hz (at least 10).
    #[arg(long, default_value_t = 10.0)]
    stream_hz: f64,
    /// Stop streaming when the planner has not produced a setpoint for this long, s.
    #[arg(long, default_value_t = 1.5)]
    stall_timeout_s: f64,
    /// Stop commanding when the autopilot's heartbeat is missing for this long, s.
    #[arg(long, default_value_t = 3.0)]
    heartbeat_timeout_s: f64,
    /// Our MAVLink system id.
    #[arg(long, default_value_t = 1)]
    system_id: u8,
    /// Our MAVLink component id (must differ from the autopilot's; 191 = onboard computer).
    #[arg(long, default_value_t = 191)]
    component_id: u8,
    /// Write the flight report (JSON) here.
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
            finish: self.finish,
            ..FlyConfig::default()
        })
    }
}

#[derive(Debug, Args)]
struct FaultArgs {
    /// Probability that a message is lost, each way (0–1).
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// Added latency on everything the simulator sends, ms.
    #[arg(long, default_value_t = 0.0)]
    latency_ms: f64,
    /// Send nothing from START to END seconds after start ("START:END").
    #[arg(long)]
    silence: Option<String>,
    /// The "pilot" switches mode at T seconds ("T:MODE", MODE = loiter|manual|land|rtl).
    #[arg(long)]
    pilot_mode: Option<String>,
    /// Fail the pre-arm checks: arming is denied with a STATUSTEXT reason.
    #[arg(long)]
    refuse_arm: bool,
    /// Seed of the loss process.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl FaultArgs {
    fn faults(&self) -> Result<Faults> {
        anyhow::ensure!(
            (0.0..=1.0).contains(&self.loss),
            "--loss must be in [0, 1], got {}",
            self.loss
        );
        anyhow::ensure!(
            self.latency_ms.is_finite() && self.latency_ms >= 0.0,
            "--latency-ms must be ≥ 0, got {}",
            self.latency_ms
        );
        let pair = |s: &str, what: &str| -> Result<(String, String)> {
            let (a, b) = s
                .split_once(':')
                .with_context(|| format!("{what} must look like A:B, got {s:?}"))?;
            Ok((a.trim().to_owned(), b.trim().to_owned()))
        };
        let silence_s = match &self.silence {
            None => None,
            Some(s) => {
                let (a, b) = pair(s, "--silence")?;
                let a: f64 = a
                    .parse()
                    .with_context(|| format!("--silence start {a:?}"))?;
                let b: f64 = b.parse().with_context(|| format!("--silence end {b:?}"))?;
                anyhow::ensure!(
                    b > a && a >= 0.0,
                    "--silence needs 0 ≤ START < END, got {s}"
                );
                Some((a, b))
            }
        };
        let pilot_mode = match &self.pilot_mode {
            None => None,
            Some(s) => {
                let (t, m) = pair(s, "--pilot-mode")?;
                let t: f64 = t
                    .parse()
                    .with_context(|| format!("--pilot-mode time {t:?}"))?;
                let mode = match m.to_ascii_lowercase().as_str() {
                    "loiter" => Mode::Loiter,
                    "manual" => Mode::Manual,
                    "land" => Mode::Land,
                    "rtl" => Mode::Rtl,
                    other => {
                        bail!("--pilot-mode: unknown mode {other:?} (loiter, manual, land, rtl)")
                    }
                };
                Some((t, mode))
            }
        };
        Ok(Faults {
            loss: self.loss,
            latency_s: self.latency_ms / 1000.0,
            silence_s,
            pilot_mode,
            refuse_arm: self.refuse_arm,
            seed: self.seed,
        })
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fly the mission on a real or simulated autopilot over MAVLink 2: take control (ArduPilot
    /// GUIDED / PX4 OFFBOARD), take off to H_min, stream velocity setpoints (LOCAL_NED, ≥ 10 Hz)
    /// from the planner through the safety supervisor, fly back to the start and land.
    Fly {
        /// MAVLink address: udpin:HOST:PORT (listen, e.g. udpin:0.0.0.0:14550 for a SITL that
        /// sends to 14550), udpout:HOST:PORT (send to the autopilot), tcpout:HOST:PORT.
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
        #[command(flatten)]
        signing: SigningArgs,
    },
    /// A simulated autopilot (ArduPilot Copter or PX4 rules) listening for the agent; runs until
    /// Ctrl-C, then writes what it saw.
    Sim {
        /// Address to listen on, HOST:PORT (the agent connects with udpout:HOST:PORT).
        #[arg(long)]
        listen: String,
        #[arg(long, value_enum, default_value = "ardupilot")]
        flavour: Flavour,
        #[command(flatten)]
        scenario: ScenarioArg,
        /// Boot without an EKF origin (no GPS): the agent must set one.
        #[arg(long)]
        no_gps: bool,
        #[command(flatten)]
        faults: FaultArgs,
        #[command(flatten)]
        signing: SigningArgs,
        /// Write the simulator's record (JSON) here on exit.
        #[arg(long, default_value = "out/sim/record.json")]
        record: PathBuf,
    },
    /// The main job: the simulated autopilot and the agent over UDP loopback on the scenario,
    /// with the shipped CKM, live progress and the flight scored under the ground truth.
    Demo {
        #[command(flatten)]
        scenario: ScenarioArg,
        #[arg(long, value_enum, default_value = "ardupilot")]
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
        /// Output folder: flight.json, sim.json.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
    },
    /// Print the control-step latency (CKM for every GU + observation + planner + supervisor:
    /// p50/p99 µs) and the setpoint stream's period jitter (a real-time loopback flight: p50/p99
    /// ms), against the targets p99 ≤ 0.5 ms and ≤ 2 ms. Build with --release.
    Bench {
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
        /// Also write the figures (JSON) here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Survey a scenario: its site, each GU's coverage under the ground truth and under the A2G
    /// model, and the best single hover point.
    Survey {
        #[command(flatten)]
        scenario: ScenarioArg,
        /// Horizontal grid spacing of the survey, m.
        #[arg(long, default_value_t = 25.0)]
        grid_m: f64,
    },
    /// Dry-run a mission: plan with the planning channel, fly it against the ground truth, score
    /// it under the truth, and write summary.json, scenario.toml, trajectory.csv (ENU m, m/s,
    /// rad, dBm, bits), mission.geojson, mission.waypoints (QGC WPL 110), mission.plan (QGC) and
    /// mission.svg into the output folder.
    Plan {
        #[command(flatten)]
        scenario: ScenarioArg,
        #[command(flatten)]
        planner: PlannerArgs,
        /// Channel the planner plans with: the A2G model, the ground truth (oracle) or a CKM.
        #[arg(long, value_enum, default_value = "a2g")]
        channel: PlanningChannel,
        /// CKM (ONNX, card beside it) for `--channel ckm`.
        #[arg(long, default_value = DEFAULT_CKM)]
        ckm: PathBuf,
        /// Autopilot the mission files are for (QGC `firmwareType`), and whose rules the
        /// simulated autopilot follows in `--engine loop`.
        #[arg(long, value_enum, default_value = "ardupilot")]
        firmware: agent::plan::Firmware,
        /// loop: the onboard control loop against the simulated autopilot (in process, virtual
        /// clock); mdp: the ideal training environment.
        #[arg(long, value_enum, default_value = "loop")]
        engine: agent::plan::Engine,
        /// Output folder (created if missing).
        #[arg(long, default_value = "out/plan")]
        out: PathBuf,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Delivery {
    Truth,
    Planning,
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse().command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn runtime(virtual_time: bool) -> Result<tokio::runtime::Runtime> {
    let rt = if virtual_time {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()
    } else {
        tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
    };
    rt.context("starting the tokio runtime")
}

fn planning(world: &World, c: &ChannelArgs) -> Result<Arc<dyn ChannelModel>> {
    agent::plan::planning_channel(world, c.channel, &c.ckm)
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, serde_json::to_string_pretty(value)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Exit code of a flight: 0 completed, 3 yielded to the pilot, 4 aborted/stalled/land timeout.
fn flight_exit(r: &FlightReport) -> std::process::ExitCode {
    match r.outcome {
        Outcome::Completed => std::process::ExitCode::SUCCESS,
        Outcome::Yielded { .. } => std::process::ExitCode::from(3),
        _ => std::process::ExitCode::from(4),
    }
}

fn progress_bar(gus: usize) -> (indicatif::ProgressBar, ProgressFn) {
    let bar = indicatif::ProgressBar::new(gus as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} {prefix:>10} [{bar:30}] {pos}/{len} GUs served  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let b = bar.clone();
    let f: ProgressFn = Arc::new(move |p: &Progress| {
        b.set_prefix(p.stage.clone());
        b.set_position(p.gus_done as u64);
        b.set_message(format!(
            "t {:5.1} s  at ({:6.1}, {:6.1}, {:5.1}) m  P_T {:4.1} dBm",
            p.mission_t_s, p.pos_enu_m.x, p.pos_enu_m.y, p.pos_enu_m.z, p.tx_power_dbm
        ));
        b.tick();
    });
    (bar, f)
}

fn summary(r: &FlightReport) -> String {
    let fmt = |v: Option<f64>| v.map(|x| format!("{x:.1} s")).unwrap_or_else(|| "—".into());
    let jitter = jitter_ms(&r.stream_intervals_s);
    format!(
        "outcome            {:?}\nautopilot          {}\nplanner            {} (plans with {})\nradio              {}\nmission time       {}\npayload complete   {}\nGUs served         {} of {}\nsetpoints sent     {} (interval p50 {:.1} ms, jitter p99 {:.2} ms)\nsupervisor         {:?}\nlink               {:?}\n",
        r.outcome,
        r.flavour.map(|f| f.to_string()).unwrap_or_default(),
        r.planner,
        r.planning_channel,
        r.radio,
        fmt(r.mission_time_s),
        fmt(r.payload_complete_s),
        r.gus_done,
        r.delivered_bits.len(),
        r.setpoints_sent,
        jitter.0,
        jitter.1,
        r.supervisor,
        r.link,
    )
}

/// (median interval, p99 of |interval − median|), ms.
fn jitter_ms(intervals_s: &[f64]) -> (f64, f64) {
    if intervals_s.is_empty() {
        return (0.0, 0.0);
    }
    let mut v: Vec<f64> = intervals_s.iter().map(|x| x * 1e3).collect();
    v.sort_by(f64::total_cmp);
    let med = v[v.len() / 2];
    let mut dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
    dev.sort_by(f64::total_cmp);
    (
        med,
        dev[((dev.len() as f64 * 0.99) as usize).min(dev.len() - 1)],
    )
}

fn run(cmd: Command) -> Result<std::process::ExitCode> {
    match cmd {
        Command::Fly {
            connect,
            scenario,
            channel,
            planner,
            delivery,
            fly,
            signing,
        } => {
            let world = scenario.world()?;
            let cfg = fly.config()?;
            let plan_ch = planning(&world, &channel)?;
            let deliver: Arc<dyn ChannelModel> = match delivery {
                Delivery::Truth => Arc::new(world.truth.clone()),
                Delivery::Planning => plan_ch.clone(),
            };
            let mission = agent::setup::mission(
                &world,
                &planner.choice(PlannerKind::Heuristic),
                plan_ch,
                deliver,
            )?;
            let signing = signing.signing()?;
            let rt = runtime(false)?;
            let report = rt.block_on(async {
                let link = MavLink::connect(&connect, cfg.identity, signing).await?;
                let (bar, progress) = progress_bar(world.gus_enu_m.len());
                let r = agent::fly::fly(Arc::new(link), mission, cfg, Some(progress)).await;
                bar.finish_and_clear();
                anyhow::Ok(r?)
            })?;
            write_json(&fly.report, &report)?;
            print!("{}", summary(&report));
            println!("\nflight report: {}", fly.report.display());
            Ok(flight_exit(&report))
        }
        Command::Sim {
            listen,
            flavour,
            scenario,
            no_gps,
            faults,
            signing,
            record,
        } => {
            let world = scenario.world()?;
            let mut sc = agent::setup::sim_config(&world, flavour, !no_gps);
            sc.faults = faults.faults()?;
            let signing = signing.signing()?;
            let rt = runtime(false)?;
            let rec = Arc::new(Mutex::new(SimRecord::default()));
            rt.block_on(async {
                let link =
                    MavLink::connect(&format!("udpin:{listen}"), sc.identity, signing).await?;
                eprintln!("simulated {flavour} listening on {listen} (Ctrl-C to stop)");
                tokio::select! {
                    r = agent::sim::run(Arc::new(link), sc, rec.clone()) => r?,
                    _ = tokio::signal::ctrl_c() => {}
                }
                anyhow::Ok(())
            })?;
            let r = rec
                .lock()
                .map_err(|_| anyhow::anyhow!("simulator record poisoned"))?;
            write_json(&record, &*r)?;
            println!(
                "{} setpoints received; record: {}",
                r.setpoints.len(),
                record.display()
            );
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::Demo {
            scenario,
            flavour,
            channel,
            planner,
            faults,
            virtual_time,
            out,
        } => {
            let world = scenario.world()?;
            let plan_ch = planning(&world, &channel)?;
            let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
            let mission = agent::setup::mission(
                &world,
                &planner.choice(PlannerKind::Policy),
                plan_ch,
                truth,
            )?;
            let mut sc = agent::setup::sim_config(&world, flavour, true);
            sc.faults = faults.faults()?;
            let cfg = FlyConfig {
                flavour: Some(flavour),
                ..FlyConfig::default()
            };
            let rt = runtime(virtual_time)?;
            let (report, rec) = rt.block_on(async {
                let lb = agent::setup::start_loopback_sim(cfg.identity, sc).await?;
                eprintln!(
                    "simulated {flavour} on 127.0.0.1:{}; the agent connects with udpout",
                    lb.port
                );
                let (bar, progress) = progress_bar(world.gus_enu_m.len());
                let r = agent::fly::fly(Arc::new(lb.agent), mission, cfg, Some(progress)).await;
                bar.finish_and_clear();
                lb.task.abort();
                anyhow::Ok((r?, lb.record))
            })?;
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            write_json(&out.join("flight.json"), &report)?;
            let r = rec
                .lock()
                .map_err(|_| anyhow::anyhow!("simulator record poisoned"))?;
            write_json(&out.join("sim.json"), &*r)?;
            print!("{}", summary(&report));
            println!(
                "\nwrote {} and {}",
                out.join("flight.json").display(),
                out.join("sim.json").display()
            );
            Ok(flight_exit(&report))
        }
        Command::Bench {
            scenario,
            channel,
            planner,
            steps,
            stream_seconds,
            out,
        } => {
            anyhow::ensure!(steps >= 1, "--steps must be at least 1");
            anyhow::ensure!(
                stream_seconds.is_finite() && stream_seconds >= 2.0,
                "--stream-seconds must be at least 2, got {stream_seconds}"
            );
            if cfg!(debug_assertions) {
                eprintln!(
                    "warning: a debug build; run `cargo run --release -p agent --bin ckmpilot -- bench` for real figures"
                );
            }
            let world = scenario.world()?;
            let plan_ch = planning(&world, &channel)?;
            let rt = runtime(false)?;
            let r = rt.block_on(agent::bench::run(
                &world,
                &planner.choice(PlannerKind::Heuristic),
                plan_ch,
                steps,
                stream_seconds,
            ))?;
            print!("{}", agent::bench::render(&r));
            if let Some(p) = out {
                write_json(&p, &r)?;
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::Survey { scenario, grid_m } => {
            anyhow::ensure!(
                grid_m.is_finite() && grid_m >= 1.0,
                "--grid-m must be at least 1 m, got {grid_m}"
            );
            let world = scenario.world()?;
            let survey = agent::survey::run(&world, grid_m);
            print!("{}", agent::survey::render(&world, &survey));
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::Plan {
            scenario,
            planner,
            channel,
            ckm,
            firmware,
            engine,
            out,
        } => {
            let world = scenario.world()?;
            let planning = agent::plan::planning_channel(&world, channel, &ckm)?;
            let outcome = agent::plan::run(
                &world,
                &planner.choice(PlannerKind::Heuristic),
                planning,
                firmware,
                engine,
                &out,
            )?;
            print!("{}", agent::plan::render(&world, &outcome));
            println!(
                "\nwrote {} files into {}",
                outcome.files.len(),
                out.display()
            );
            if !outcome.summary.success {
                bail!(
                    "the mission did not succeed under the ground truth (see {})",
                    out.join("summary.json").display()
                );
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
    }
}
