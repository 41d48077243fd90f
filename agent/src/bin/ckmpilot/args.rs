//! Arguments and helpers shared by several subcommands: the scenario, the planning channel, the
//! planner, MAVLink signing, the runtime, JSON output and the flight summary.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};

use agent::fly::{FlightReport, FlyConfig, FlyError, Mission, Progress, ProgressFn};
use agent::link::{Signing, SigningKey, VehicleLink};
use agent::named::Named;
use agent::setup::{DEFAULT_CKM, PlannerChoice, PlannerKind, PlanningChannel};
use planner::channel::ChannelModel;
use planner::scenario::{Scenario, World};

/// The command-line parser of a library enumeration: its names (with their help) as the
/// possible values.
pub fn named<T: Named + Clone + Send + Sync>() -> impl TypedValueParser<Value = T> {
    parser(true)
}

/// [`named`] listing the names only.
pub fn named_plain<T: Named + Clone + Send + Sync>() -> impl TypedValueParser<Value = T> {
    parser(false)
}

fn parser<T: Named + Clone + Send + Sync>(with_help: bool) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(T::ALL.iter().map(move |v| {
        let p = PossibleValue::new(v.name());
        if with_help && !v.help().is_empty() {
            p.help(v.help())
        } else {
            p
        }
    }))
    .try_map(|s| T::from_name(&s))
}

#[derive(Debug, Args)]
pub struct ScenarioArg {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
}

impl ScenarioArg {
    pub fn world(&self) -> Result<World> {
        let scenario = match &self.scenario {
            Some(p) => Scenario::load(p)?,
            None => Scenario::paper(),
        };
        scenario.build().context("building the scenario's world")
    }

    /// The scenario in words: its file, or the built-in one.
    pub fn describe(&self) -> String {
        match &self.scenario {
            Some(p) => format!("scenario {}", p.display()),
            None => "the built-in paper scenario".into(),
        }
    }
}

#[derive(Debug, Args)]
pub struct ChannelArgs {
    /// Channel the planner plans with: the A2G model, the ground truth (oracle) or a CKM.
    #[arg(long, value_parser = named::<PlanningChannel>(), default_value = "ckm")]
    pub channel: PlanningChannel,
    /// CKM (ONNX, card beside it) for `--channel ckm`.
    #[arg(long, default_value = DEFAULT_CKM)]
    pub ckm: PathBuf,
}

impl ChannelArgs {
    pub fn planning(&self, world: &World) -> Result<Arc<dyn ChannelModel>> {
        Ok(agent::setup::planning_channel(
            world,
            self.channel,
            &self.ckm,
        )?)
    }
}

#[derive(Debug, Args)]
pub struct PlannerArgs {
    /// heuristic: hover-and-fly over a planned tour; closed-tour: the same stops, hovering only
    /// for what the way home will not deliver; bcd / bcd-loose: the paper's BCD/SCA
    /// baselines (A2G model); policy: a trained PPO policy (`--policy`).
    /// Default: policy for `demo`, heuristic otherwise.
    #[arg(long, value_parser = named::<PlannerKind>())]
    planner: Option<PlannerKind>,
    /// Policy (ONNX, card beside it; or an ensemble `.json` of them) for `--planner policy`;
    /// giving one selects that planner.
    /// Default: the shipped ensemble models/pretrained/policy_ckm_ensemble.json (ckm-PPO,
    /// training seeds 1–3).
    #[arg(long)]
    policy: Option<PathBuf>,
}

impl PlannerArgs {
    /// The planner asked for, `default` if none was. `--policy` with another `--planner` is
    /// refused: one of the two would be silently ignored.
    pub fn choice(&self, default: PlannerKind) -> Result<PlannerChoice> {
        Ok(PlannerChoice::from_args(
            self.planner,
            self.policy.as_deref(),
            default,
        )?)
    }
}

#[derive(Debug, Args)]
pub struct SigningArgs {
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
    pub fn signing(&self) -> Result<Option<Signing>> {
        if self.allow_unsigned && self.signing_key.is_none() {
            anyhow::bail!(
                "--allow-unsigned only relaxes a signed link: give --signing-key FILE (without a key nothing is signed or checked)"
            );
        }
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

pub fn runtime(virtual_time: bool) -> Result<tokio::runtime::Runtime> {
    let rt = if virtual_time {
        agent::setup::virtual_clock_runtime()
    } else {
        tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
    };
    rt.context("starting the tokio runtime")
}

/// Checks before a flight that `path` can be written (creating its folder): a report that
/// cannot be written must stop the flight before take-off, not after the mission. An existing
/// file is left as it is until the report replaces it; a probe file is removed again.
pub fn ensure_writable(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let existed = path.exists();
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("the report {} cannot be written", path.display()))?;
    if !existed {
        std::fs::remove_file(path).with_context(|| format!("removing {}", path.display()))?;
    }
    Ok(())
}

pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, serde_json::to_string_pretty(value)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Writes the picture of the flown mission (`plan`'s mission.svg style) to `path`.
pub fn write_flight_svg(path: &Path, world: &World, report: &FlightReport) -> Result<()> {
    std::fs::write(path, agent::plan::flight_svg(world, report)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Exit code of a flight: 0 completed (by the mission's success rule), 3 yielded to the pilot,
/// 4 aborted/stalled/land timeout, 5 flown and landed but not completed.
pub fn flight_exit(r: &FlightReport) -> std::process::ExitCode {
    std::process::ExitCode::from(r.outcome.exit_code())
}

/// Flies `mission` over `link` with a live progress bar over its GUs, cleared at the end.
/// Ctrl-C (SIGINT) or SIGTERM interrupts the flight: the mission stops, the vehicle is put in
/// `cfg.on_interrupt`'s mode if armed, and the report comes back as usual (exit code 6).
pub async fn fly_with_bar<L: VehicleLink>(
    link: Arc<L>,
    mission: Mission,
    cfg: FlyConfig,
) -> Result<FlightReport, FlyError> {
    let (bar, progress) = progress_bar(mission.gus_enu_m.len());
    let b = bar.clone();
    let on = cfg.on_interrupt;
    let shutdown = async move {
        let which = interrupt_signal().await;
        b.suspend(|| eprintln!("{which}: stopping the mission ({on} if armed)"));
    };
    let r = agent::fly::fly_with_progress(link, mission, cfg, Some(progress), shutdown).await;
    bar.finish_and_clear();
    r
}

/// Resolves on the first SIGINT (Ctrl-C) or SIGTERM, naming it. If the handlers cannot be
/// installed it says so and never resolves (the flight then ends only by itself).
async fn interrupt_signal() -> &'static str {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match (
            signal(SignalKind::interrupt()),
            signal(SignalKind::terminate()),
        ) {
            (Ok(mut int), Ok(mut term)) => tokio::select! {
                _ = int.recv() => "SIGINT",
                _ = term.recv() => "SIGTERM",
            },
            (Err(e), _) | (_, Err(e)) => {
                tracing::warn!(
                    "cannot handle SIGINT/SIGTERM ({e}): an interrupt kills the process"
                );
                std::future::pending().await
            }
        }
    }
    #[cfg(not(unix))]
    {
        match tokio::signal::ctrl_c().await {
            Ok(()) => "Ctrl-C",
            Err(e) => {
                tracing::warn!("cannot handle Ctrl-C ({e}): an interrupt kills the process");
                std::future::pending().await
            }
        }
    }
}

static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// `-q`: no progress bar (set once, from the command line).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, std::sync::atomic::Ordering::Relaxed);
}

fn progress_bar(gus: usize) -> (indicatif::ProgressBar, ProgressFn) {
    let bar = if QUIET.load(std::sync::atomic::Ordering::Relaxed) {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(gus as u64)
    };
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

/// The flight's summary for machines (`--json`): what [`summary`] says in words, with the
/// outcome in words and as its exit code, and the files written; the per-step record stays in
/// the report file.
pub fn summary_json(r: &FlightReport, files: &[&Path]) -> serde_json::Value {
    let (p50_ms, jitter_p99_ms) = agent::stats::jitter_ms(&r.stream_intervals_s);
    serde_json::json!({
        "outcome": r.outcome.to_string(),
        "exit_code": r.outcome.exit_code(),
        "autopilot": r.flavour.map(|f| f.to_string()),
        "planner": r.planner,
        "planning_channel": r.planning_channel,
        "radio": r.radio,
        "mission_time_s": r.mission_time_s,
        "payload_complete_s": r.payload_complete_s,
        "gus_done": r.gus_done,
        "gus": r.delivered_bits.len(),
        "delivered_bits": r.delivered_bits,
        "setpoints_sent": r.setpoints_sent,
        "setpoint_interval_p50_ms": p50_ms,
        "setpoint_jitter_p99_ms": jitter_p99_ms,
        "supervisor": r.supervisor,
        "link": r.link,
        "implausible_positions": r.implausible_positions,
        "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
    })
}

/// Prints the flight's summary: in words, or as JSON on stdout with `json`.
pub fn print_summary(r: &FlightReport, files: &[&Path], json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(&summary_json(r, files))?);
    } else {
        print!("{}", summary(r));
        let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
        println!("\nwrote {}", names.join(" and "));
    }
    Ok(())
}

/// The flight's summary table.
pub fn summary(r: &FlightReport) -> String {
    let fmt = |v: Option<f64>| v.map(|x| format!("{x:.1} s")).unwrap_or_else(|| "—".into());
    let jitter = agent::stats::jitter_ms(&r.stream_intervals_s);
    format!(
        "outcome            {}\nautopilot          {}\nplanner            {} (plans with {})\nradio              {}\nmission time       {}\npayload complete   {}\nGUs served         {} of {}\nsetpoints sent     {} (interval p50 {:.1} ms, jitter p99 {:.2} ms)\nsupervisor         {}\nlink               {}\ntelemetry          {} implausible position reports refused\n",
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
        r.implausible_positions,
    )
}
