//! `ckmpilot plan`: a dry run. The planner plans with its planning channel, the mission runs with
//! the ground truth deciding what is delivered, the flight is scored under the truth, and every
//! output is written into one folder.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use planner::bounds::LowerBound;
use planner::channel::ChannelModel;
use planner::env::EnvError;
use planner::evaluate::Evaluation;
use planner::export::summary::{PlanSummary, Scored, score_plan};
use planner::export::{ExportError, csv, geo, waypoints};
use planner::geodesy::LocalFrame;
use planner::kinematics::heading_pitch_of;
use planner::layouts::{HeldOutError, HeldOutLayout};
use planner::mission::{Planner, gu_finished};
use planner::rollout::MissionLog;
use planner::scenario::World;
use planner::trajectory::{Trajectory, TrajectoryPoint};

use crate::flavour::Flavour;
use crate::fly::{FlightReport, FlyConfig, FlyError, Outcome};
use crate::named::Named;
use crate::plot::PlotError;
use crate::setup::{ChoiceError, PlannerChoice};

/// How the dry run flies the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    /// The onboard control loop (`ckmpilot fly`: supervisor, 10 Hz stream, takeoff and landing)
    /// against the simulated autopilot over an in-process link, on a virtual clock.
    Loop,
    /// The ideal mission MDP (the training environment's kinematics, no autopilot).
    Mdp,
}

impl Named for Engine {
    const WHAT: &'static str = "engine";
    const ALL: &'static [Engine] = &[Engine::Loop, Engine::Mdp];
    fn name(self) -> &'static str {
        match self {
            Engine::Loop => "loop",
            Engine::Mdp => "mdp",
        }
    }
    fn help(self) -> &'static str {
        match self {
            Engine::Loop => {
                "The onboard control loop (`ckmpilot fly`: supervisor, 10 Hz stream, takeoff and landing) against the simulated autopilot over an in-process link, on a virtual clock"
            }
            Engine::Mdp => {
                "The ideal mission MDP (the training environment's kinematics, no autopilot)"
            }
        }
    }
}

/// Why a dry run failed.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Setup(#[from] ChoiceError),
    #[error("starting the virtual-clock runtime")]
    Runtime(#[source] std::io::Error),
    #[error(transparent)]
    Fly(#[from] FlyError),
    #[error("running the mission")]
    Mission(#[source] EnvError),
    #[error("creating the output folder {}", path.display())]
    CreateDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("writing {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Export(#[from] ExportError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    NoLayout(#[from] HeldOutError),
}

/// Everything a plan produced.
#[derive(Debug)]
pub struct PlanOutcome {
    pub log: MissionLog,
    pub evaluation: Evaluation,
    pub lower_bound: LowerBound,
    pub summary: PlanSummary,
    pub files: Vec<PathBuf>,
}

/// Flies the plan through the onboard control loop against the simulated autopilot (ArduPilot
/// rules, GPS origin) over the in-process link, on tokio's paused clock, and returns it as a
/// mission log: point `j` is the vehicle at planner step `j + 1` with the power chosen at step `j`.
pub fn fly_in_process(
    world: &World,
    choice: &PlannerChoice,
    planning: Arc<dyn ChannelModel>,
    flavour: Flavour,
) -> Result<(MissionLog, FlightReport), PlanError> {
    let planner = choice.build(world, planning.as_ref())?;
    fly_planner_in_process(world, planner, planning, flavour)
}

/// [`fly_in_process`] with a planner already built.
pub fn fly_planner_in_process(
    world: &World,
    planner: Box<dyn Planner>,
    planning: Arc<dyn ChannelModel>,
    flavour: Flavour,
) -> Result<(MissionLog, FlightReport), PlanError> {
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let delivery_channel = truth.name().to_owned();
    let mission = crate::setup::mission_with(world, planner, planning, truth);
    let cfg = FlyConfig {
        flavour: Some(flavour),
        ..FlyConfig::default()
    };
    let sc = crate::setup::sim_config(world, flavour, true);
    let rt = crate::setup::virtual_clock_runtime().map_err(PlanError::Runtime)?;
    let report = rt.block_on(async {
        let (a, s) = crate::link::ChannelLink::pair(cfg.identity, sc.identity);
        let rec = Arc::new(std::sync::Mutex::new(crate::sim::SimRecord::default()));
        let sim = tokio::spawn(crate::sim::run(Arc::new(s), sc, rec));
        let r = crate::fly::fly(Arc::new(a), mission, cfg, std::future::pending::<()>()).await;
        sim.abort();
        r
    })?;
    let log = flight_log(world, &report, &delivery_channel);
    Ok((log, report))
}

/// A flight as a mission log (what `plan` scores and draws): point `j` is the vehicle at
/// planner step `j + 1` with the power chosen at step `j`.
pub fn flight_log(world: &World, report: &FlightReport, delivery_channel: &str) -> MissionLog {
    let mut log = MissionLog {
        trajectory: Trajectory {
            planner: report.planner.clone(),
            dt_s: world.scenario.mission.dt_s,
            points: vec![],
        },
        associated: vec![],
        delivered_bits: vec![],
        terminated: report.outcome == Outcome::Completed,
        truncated: report.outcome != Outcome::Completed,
        total_reward: 0.0,
        delivery_channel: delivery_channel.to_owned(),
    };
    for w in report.steps.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let v = b.vel_enu_mps;
        log.trajectory.points.push(TrajectoryPoint {
            t_s: b.t_s,
            pos_enu_m: b.pos_enu_m,
            vel_enu_mps: v,
            heading_rad: a.setpoint.heading_enu_rad,
            pitch_rad: heading_pitch_of(&v).1,
            tx_power_dbm: a.setpoint.tx_power_dbm,
        });
        log.associated.push(b.associated.clone());
        log.delivered_bits.push(b.delivered_bits.clone());
    }
    log
}

/// `world` with its GUs replaced by the held-out evaluation layout `layout` (the GUs
/// `ckmpilot-train eval-policy --seed SEED` flies as its row `INDEX`); the scenario itself is
/// kept, and the summary names the layout ([`run`]).
pub fn world_on_held_out(mut world: World, layout: HeldOutLayout) -> Result<World, PlanError> {
    world.gus_enu_m = layout.gus(&world)?;
    Ok(world)
}

/// The picture of a flight (`plan`'s mission.svg style) as SVG text.
pub fn flight_svg(world: &World, report: &FlightReport) -> Result<String, PlotError> {
    crate::plot::mission_svg(world, &flight_log(world, report, &report.radio))
}

/// Runs the planner on the world, scores it and writes the outputs into `out`. `layout`: the
/// held-out layout `world`'s GUs were replaced with ([`world_on_held_out`]), for the summary.
pub fn run(
    world: &World,
    layout: Option<HeldOutLayout>,
    choice: &PlannerChoice,
    planning: Arc<dyn ChannelModel>,
    firmware: Flavour,
    engine: Engine,
    out: &Path,
) -> Result<PlanOutcome, PlanError> {
    let params = planner::mission::MissionParams::from_world(world);
    let (mut planner, plan_time_s) = choice.build_timed(world, planning.as_ref())?;
    let (log, planner_report) = match engine {
        Engine::Mdp => {
            let log = planner::rollout::dry_run(world, planning.clone(), planner.as_mut())
                .map_err(PlanError::Mission)?;
            (log, planner.planning_report())
        }
        Engine::Loop => {
            // The report as planned (the loop consumes the planner).
            let report = planner.planning_report();
            let log = fly_planner_in_process(world, planner, planning.clone(), firmware)?.0;
            (log, report)
        }
    };
    let Scored {
        evaluation,
        lower_bound,
        mut summary,
    } = score_plan(
        world,
        planning.name(),
        &log.trajectory,
        plan_time_s,
        planner_report,
    );

    summary.layout = layout;
    std::fs::create_dir_all(out).map_err(|source| PlanError::CreateDir {
        path: out.to_path_buf(),
        source,
    })?;
    let frame = LocalFrame::new(world.scenario.origin());
    let wps = waypoints::extract_waypoints(&log.trajectory, &world.start_enu_m, 0.5, 5.0);
    let items = waypoints::mission_items(&frame, &world.start_enu_m, &wps);
    let plan_json = waypoints::write_qgc_plan(
        &frame,
        &items,
        &params.fence,
        params.limits.v_max_mps,
        firmware.mav_autopilot(),
    );
    let files: Vec<(&str, String)> = vec![
        ("summary.json", serde_json::to_string_pretty(&summary)?),
        ("scenario.toml", world.scenario.to_toml()),
        ("trajectory.csv", csv::write_trajectory_csv(&log)?),
        (
            "mission.geojson",
            geo::write_mission_geojson(
                &frame,
                &world.start_enu_m,
                &log,
                &world.gus_enu_m,
                params.payload_bits,
                &world.site,
            ),
        ),
        ("mission.waypoints", waypoints::write_wpl(&frame, &items)),
        ("mission.plan", serde_json::to_string_pretty(&plan_json)?),
        ("mission.svg", crate::plot::mission_svg(world, &log)?),
    ];
    let mut written = vec![];
    for (name, text) in files {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(|source| PlanError::Write {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(PlanOutcome {
        log,
        evaluation,
        lower_bound,
        summary,
        files: written,
    })
}

/// The BCD optimiser's report in words (`None` for other planners' reports).
fn bcd_line(r: &serde_json::Value) -> Option<String> {
    let planned = r.get("planned_mission_s")?.as_f64()?;
    let trials = r.get("trials")?.as_array()?.len();
    let stats = r.get("stats")?;
    let num = |v: &serde_json::Value, k: &str| v.get(k).and_then(serde_json::Value::as_f64);
    Some(format!(
        "{planned:.0} s planned under the A2G model; {} BCD iterations over {trials} mission times, \
         {} conic solves ({:.2} s in the solver), {} solver failures, {} runs not converged, \
         {} fallback steps",
        num(r, "iterations")?,
        num(stats, "solves")?,
        num(stats, "solve_time_s")?,
        num(stats, "solver_failures")?,
        num(r, "runs_not_converged")?,
        num(r, "fallback_steps").unwrap_or(0.0),
    ))
}

/// The summary table printed after a plan.
pub fn render(world: &World, o: &PlanOutcome) -> String {
    let s = &o.summary;
    let mut t = String::new();
    let fmt_opt = |v: Option<f64>| v.map(|x| format!("{x:.1} s")).unwrap_or_else(|| "—".into());
    let _ = writeln!(
        t,
        "planner            {} (plans with {}, scored by {})",
        s.planner, s.planning_channel, s.scored_by
    );
    let _ = writeln!(
        t,
        "scenario           {} ({})",
        s.scenario,
        &s.scenario_hash[..12]
    );
    if let Some(l) = s.layout {
        let _ = writeln!(
            t,
            "GU layout          held-out layout {} of seed {} (not the scenario's GUs)",
            l.index, l.seed
        );
    }
    let _ = writeln!(t, "success            {}", s.success);
    let _ = writeln!(t, "mission time       {}", fmt_opt(s.mission_time_s));
    let _ = writeln!(t, "payload complete   {}", fmt_opt(s.payload_complete_s));
    let _ = writeln!(
        t,
        "lower bound        {:.1} s (grid {:.0} m) → ratio {}",
        s.lower_bound_s,
        o.lower_bound.config.grid_m,
        s.ratio_to_lower_bound
            .map(|r| format!("{r:.2}"))
            .unwrap_or_else(|| "—".into())
    );
    let _ = writeln!(
        t,
        "mean throughput    {:.2} Mbit/s",
        s.mean_throughput_bps / 1e6
    );
    if let Some(p) = s.plan_time_s {
        let _ = writeln!(t, "plan time          {p:.2} s");
    }
    if let Some(line) = s.planner_report.as_ref().and_then(bcd_line) {
        let _ = writeln!(t, "optimiser          {line}");
    }
    let m = &o.evaluation.margins;
    let _ = writeln!(
        t,
        "min margins        speed {:.2} m/s, accel {:.2} m/s², fence {:.1} m, power {:.1} dB",
        m.speed_mps, m.accel_mps2, m.fence_m, m.power_db
    );
    let _ = writeln!(t, "\n GU      x (m)    y (m)  delivered (Mbit)  done");
    for (i, g) in world.gus_enu_m.iter().enumerate() {
        let d = s.delivered_bits[i];
        let _ = writeln!(
            t,
            "{:>3} {:>9.1} {:>8.1} {:>17.2}  {}",
            i,
            g.x,
            g.y,
            d / 1e6,
            if gu_finished(d, s.payload_bits) {
                "yes"
            } else {
                "no"
            }
        );
    }
    t
}
