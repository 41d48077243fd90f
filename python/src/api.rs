//! The module's functions: `plan` (a planner's dry run scored as `ckmpilot plan --engine mdp`
//! scores it), `evaluate` (a trajectory from anywhere, a Python planner's, scored the same way),
//! `policy_card` (the card a Python-trained policy needs beside its ONNX file), `policy_action`
//! (an exported policy run by tract, as `ckmpilot fly` runs it) and `scenario_toml`.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use inference::choice::{PlannerChoice, PlannerKind, PlanningChannel, planning_channel};
use inference::ckm::DEFAULT_CKM;
use inference::policy::PolicyModel;
use planner::export::summary::{PlanSummary, score, score_plan};
use planner::kinematics::heading_pitch_of;
use planner::layouts::EVAL_LAYOUT_SEED;
use planner::layouts::HeldOutLayout;
use planner::mission::{MissionParams, TargetRule};
use planner::named::Named;
use planner::obs::ObsSpec;
use planner::policy_actions::PolicyActions;
use planner::policy_card::{ObsNorm, PolicyCard, PolicyProvenance, TrainedFor};
use planner::trajectory::{Trajectory, TrajectoryPoint};

use crate::errors::{runtime, value};
use crate::settings::{held_out, world, world_on_layout};

fn to_json<T: serde::Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(runtime)
}

/// The held-out layout asked for (`layout` = its index), or None for the scenario's GUs.
fn held_out_layout(layout: Option<usize>, seed: u64) -> Option<HeldOutLayout> {
    layout.map(|index| HeldOutLayout { index, seed })
}

/// Plans the mission of `scenario` (the paper's if None) with `planner` planning over `channel`,
/// flies it in the mission environment with the ground truth deciding delivery, and returns the
/// summary JSON `ckmpilot plan --engine mdp --json` prints. `planner` None: the policy if
/// `policy` is given, else the heuristic (the command line's rule).
#[pyfunction]
#[pyo3(signature = (scenario=None, planner=None, channel="a2g", ckm=None, policy=None, layout=None, layout_seed=EVAL_LAYOUT_SEED))]
#[allow(clippy::too_many_arguments)]
pub fn plan(
    py: Python<'_>,
    scenario: Option<&str>,
    planner: Option<&str>,
    channel: &str,
    ckm: Option<&str>,
    policy: Option<&str>,
    layout: Option<usize>,
    layout_seed: u64,
) -> PyResult<String> {
    let layout = held_out_layout(layout, layout_seed);
    let world = world_on_layout(scenario, layout)?;
    let kind = planner
        .map(PlannerKind::from_name)
        .transpose()
        .map_err(value)?;
    let choice = PlannerChoice::from_args(kind, policy.map(Path::new), PlannerKind::Heuristic)
        .map_err(value)?;
    // The command line's planning channel (`ckmpilot plan --channel`).
    let channel = PlanningChannel::from_name(channel).map_err(value)?;
    let ckm = PathBuf::from(ckm.unwrap_or(DEFAULT_CKM));
    let planning = planning_channel(&world, channel, &ckm).map_err(value)?;
    py.detach(|| -> PyResult<String> {
        let (mut planner, plan_time_s) = choice
            .build_timed(&world, planning.as_ref())
            .map_err(value)?;
        let log = planner::rollout::dry_run(&world, planning.clone(), planner.as_mut())
            .map_err(runtime)?;
        let report = planner.planning_report();
        let mut summary = score_plan(
            &world,
            planning.name(),
            &log.trajectory,
            plan_time_s,
            report,
        )
        .summary;
        summary.layout = layout;
        to_json(&summary)
    })
}

/// Scores a trajectory under the ground truth of `scenario`: `points` is T × 5, one row per step
/// of the mission's dt (the first at t = dt), columns t_s, x_enu_m, y_enu_m, z_enu_m,
/// tx_power_dbm. Velocities (and heading, pitch) are the differences of the positions, from the
/// start point. Returns the summary JSON `ckmpilot plan` writes.
#[pyfunction]
#[pyo3(signature = (points, scenario=None, planner="python", planning_channel="unknown", layout=None, layout_seed=EVAL_LAYOUT_SEED))]
pub fn evaluate(
    py: Python<'_>,
    points: PyReadonlyArray2<'_, f64>,
    scenario: Option<&str>,
    planner: &str,
    planning_channel: &str,
    layout: Option<usize>,
    layout_seed: u64,
) -> PyResult<String> {
    let layout = held_out_layout(layout, layout_seed);
    let world = world_on_layout(scenario, layout)?;
    let shape = points.shape().to_vec();
    if shape.len() != 2 || shape[1] != 5 || shape[0] == 0 {
        return Err(PyValueError::new_err(format!(
            "points have shape {shape:?}, expected [T >= 1, 5] (t_s, x_enu_m, y_enu_m, z_enu_m, tx_power_dbm)"
        )));
    }
    let rows = points.as_array();
    let dt = world.scenario.mission.dt_s;
    let mut prev = world.start_enu_m;
    let mut out = Vec::with_capacity(shape[0]);
    for (k, r) in rows.outer_iter().enumerate() {
        if let Some(j) = r.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "points[{k}, {j}] is {}: every value must be finite",
                r[j]
            )));
        }
        let want_t = (k + 1) as f64 * dt;
        if (r[0] - want_t).abs() > 1e-6 * want_t.max(1.0) {
            return Err(PyValueError::new_err(format!(
                "points[{k}, 0] (t_s) is {}, expected {want_t}: one row per step of dt = {dt} s, the first at t = dt",
                r[0]
            )));
        }
        let pos = Vector3::new(r[1], r[2], r[3]);
        let vel = (pos - prev) / dt;
        let (heading_rad, pitch_rad) = heading_pitch_of(&vel);
        out.push(TrajectoryPoint {
            t_s: r[0],
            pos_enu_m: pos,
            vel_enu_mps: vel,
            heading_rad,
            pitch_rad,
            tx_power_dbm: r[4],
        });
        prev = pos;
    }
    let traj = Trajectory {
        planner: planner.to_owned(),
        dt_s: dt,
        points: out,
    };
    let mut summary: PlanSummary = py.detach(|| score(&world, planning_channel, &traj).summary);
    summary.layout = layout;
    to_json(&summary)
}

/// The policy card for a policy trained on `scenario`'s mission (the paper's if None) with the
/// project's observation and action reading, as JSON. `obs_mean`/`obs_var`/`obs_clip`: the
/// normalisation the graph holds, for the record (identity and no clipping if None). `target`:
/// the target rule the policy was trained with, "nearest", "tour", "home-last" or "stops" (its
/// observation version).
#[pyfunction]
#[pyo3(signature = (scenario=None, channel="a2g", producer="python", seed=0, hidden=vec![], params=0, global_steps=0, updates=0, train_time_s=0.0, config="{}", obs_mean=None, obs_var=None, obs_eps=0.0, obs_clip=None, target="nearest"))]
#[allow(clippy::too_many_arguments)]
pub fn policy_card(
    scenario: Option<&str>,
    channel: &str,
    producer: &str,
    seed: u64,
    hidden: Vec<usize>,
    params: usize,
    global_steps: usize,
    updates: usize,
    train_time_s: f64,
    config: &str,
    obs_mean: Option<Vec<f64>>,
    obs_var: Option<Vec<f64>>,
    obs_eps: f64,
    obs_clip: Option<f64>,
    target: &str,
) -> PyResult<String> {
    let target: TargetRule = target
        .parse()
        .map_err(|e: String| PyValueError::new_err(format!("target: {e}")))?;
    for (field, v) in [("train_time_s", train_time_s), ("obs_eps", obs_eps)]
        .into_iter()
        .chain(obs_clip.map(|c| ("obs_clip", c)))
    {
        if !v.is_finite() || v < 0.0 {
            return Err(PyValueError::new_err(format!(
                "{field}={v}: expected a finite number >= 0 (JSON has no infinity; obs_clip=None means no clipping)"
            )));
        }
    }
    for (field, vals) in [("obs_mean", &obs_mean), ("obs_var", &obs_var)] {
        if let Some(k) = vals
            .as_ref()
            .and_then(|v| v.iter().position(|x| !x.is_finite()))
        {
            return Err(PyValueError::new_err(format!(
                "{field}[{k}] is not a finite number"
            )));
        }
    }
    let world = world(scenario)?;
    let env = world.scenario.env;
    let dim = ObsSpec::new(env.max_gus).dim();
    let config: serde_json::Value = serde_json::from_str(config)
        .map_err(|e| PyValueError::new_err(format!("config is not JSON: {e}")))?;
    let obs_norm = ObsNorm {
        mean: obs_mean.unwrap_or_else(|| vec![0.0; dim]),
        var: obs_var.unwrap_or_else(|| vec![1.0; dim]),
        eps: obs_eps,
        clip: obs_clip.unwrap_or(f64::MAX),
    };
    let card = PolicyCard::for_mission(
        &MissionParams::from_world(&world),
        ObsSpec::with_target(env.max_gus, target),
        env.power_range_db,
        PolicyActions::default(),
        channel.to_owned(),
        obs_norm,
        hidden,
        params,
        PolicyProvenance {
            producer: producer.to_owned(),
            seed,
            scenario_sha256: planner::export::summary::scenario_hash(&world.scenario),
            global_steps,
            updates,
            train_time_s,
            ppo_config: config,
        },
    );
    card.validate().map_err(value)?;
    to_json(&card)
}

/// The action the exported policy `onnx` (card beside it or inside) gives for `obs`, run by
/// tract as `ckmpilot fly` runs it; the card is checked against `scenario`'s mission first.
#[pyfunction]
#[pyo3(signature = (onnx, obs, scenario=None))]
pub fn policy_action(
    onnx: &str,
    obs: PyReadonlyArray1<'_, f32>,
    scenario: Option<&str>,
) -> PyResult<Vec<f64>> {
    let world = world(scenario)?;
    let path = PathBuf::from(onnx);
    let env = world.scenario.env;
    let mission = TrainedFor::of(&MissionParams::from_world(&world), env.power_range_db);
    let mut model = PolicyModel::load(&path, ObsSpec::new(env.max_gus), &mission).map_err(value)?;
    Ok(model.action(obs.as_slice()?).map_err(value)?.to_vec())
}

/// The GUs (ENU m) of held-out evaluation layouts `0..n` seeded `seed`, one n_gus × 3 list each.
#[pyfunction]
#[pyo3(signature = (n, scenario=None, seed=EVAL_LAYOUT_SEED))]
pub fn held_out_layouts(
    n: usize,
    scenario: Option<&str>,
    seed: u64,
) -> PyResult<Vec<Vec<[f64; 3]>>> {
    let w = world(scenario)?;
    let layouts = held_out(&w, n, seed)?;
    Ok(layouts
        .iter()
        .map(|l| l.iter().map(|g| [g.x, g.y, g.z]).collect())
        .collect())
}

/// Where the card of the ONNX file `onnx` goes (`model.onnx` → `model.json`), as the loader looks.
#[pyfunction]
pub fn card_path(onnx: &str) -> String {
    inference::model_file::card_path(Path::new(onnx))
        .display()
        .to_string()
}

/// The resolved scenario (the paper's if None) as TOML.
#[pyfunction]
#[pyo3(signature = (scenario=None))]
pub fn scenario_toml(scenario: Option<&str>) -> PyResult<String> {
    Ok(world(scenario)?.scenario.to_toml())
}
