//! The fault matrix (`ckmpilot drill`): the heuristic mission flown against the simulated
//! autopilot over UDP loopback on the paper scenario, under loss, latency, silence windows in
//! every phase and a pilot's mode change, on both flavours and several seeds; each flight judged
//! by what the simulator recorded, not by what the agent believed.
//!
//! The judge ([`judge`]): an outcome of `Completed` (exit 0) is truthful only if the simulated
//! vehicle really was back within the return radius of the start by T_max, landed there and
//! disarmed, with every GU's payload acknowledged; and the vehicle never left the geofence during
//! the mission by more than [`FENCE_TOLERANCE_M`] as the simulator tracked it.

use std::sync::Arc;

use serde::Serialize;

use planner::channel::{A2gChannel, ChannelModel};
use planner::mission::{MissionParams, all_gus_finished};
use planner::scenario::World;

use crate::flavour::{Flavour, Mode};
use crate::fly::{FlightEvent, FlightReport, FlyConfig, fly};
use crate::setup::{PlannerChoice, mission, sim_config, start_loopback_sim};
use crate::sim::{Faults, SimRecord};

/// How far outside the geofence the tracked vehicle may be (f32 telemetry), m.
pub const FENCE_TOLERANCE_M: f64 = 1e-3;

/// One fault setting of the matrix.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    pub flavour: Flavour,
    /// What is injected, in words (the table's row).
    pub fault: String,
    #[serde(skip)]
    pub faults: Faults,
    /// The simulated airframe's own speed, horizontal and vertical acceleration limits, when
    /// lower than the scenario's (a real airframe's WPNAV_SPEED, WPNAV_ACCEL, PILOT_ACCEL_Z /
    /// MPC_XY_VEL_MAX, MPC_ACC_HOR, MPC_ACC_UP_MAX), (m/s, m/s², m/s²).
    pub airframe: Option<(f64, f64, f64)>,
}

/// One flight of the matrix, judged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Run {
    pub flavour: Flavour,
    pub fault: String,
    pub seed: u64,
    /// The agent's outcome, in words, or its error.
    pub outcome: String,
    /// The binary's exit code for it (1: an error before or during the flight).
    pub exit_code: u8,
    /// The simulator's record says the mission succeeded.
    pub truly_succeeded: bool,
    /// Worst excursion outside the geofence during the mission, as tracked, m (≤ 0: inside).
    pub fence_excursion_m: f64,
}

impl Run {
    /// Exit 0 only for a mission that truly succeeded.
    pub fn truthful(&self) -> bool {
        self.exit_code != 0 || self.truly_succeeded
    }
}

/// The matrix of the issue: loss 0/10/20/30 % × latency 0/200 ms, silence windows in take-off,
/// mission and landing, an airframe slower than the scenario asks, and a pilot's LOITER during
/// the mission and during the landing; each on both flavours.
pub fn matrix() -> Vec<Cell> {
    let mut cells = vec![];
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let cell = |fault: String, faults: Faults| Cell {
            flavour,
            fault,
            faults,
            airframe: None,
        };
        for loss in [0.0, 0.1, 0.2, 0.3] {
            for latency_ms in [0.0, 200.0] {
                cells.push(cell(
                    format!("loss {:.0} %, latency {latency_ms:.0} ms", 100.0 * loss),
                    Faults {
                        loss,
                        latency_s: latency_ms / 1e3,
                        ..Faults::default()
                    },
                ));
            }
        }
        for (phase, a, b) in [
            ("take-off", 12.0, 18.0),
            ("mission", 60.0, 66.0),
            ("landing", 110.0, 116.0),
        ] {
            cells.push(cell(
                format!("silence {a:.0}–{b:.0} s ({phase})"),
                Faults {
                    silence_s: Some((a, b)),
                    ..Faults::default()
                },
            ));
        }
        for (v, a, az) in [(18.0, 5.0, 2.5), (12.0, 2.5, 1.5)] {
            cells.push(Cell {
                airframe: Some((v, a, az)),
                ..cell(
                    format!("airframe limited to {v:.0} m/s, {a} m/s² (vertical {az} m/s²)"),
                    Faults::default(),
                )
            });
        }
        for (at, phase) in [(70.0, "mission"), (110.0, "landing")] {
            cells.push(cell(
                format!("pilot takes LOITER at {at:.0} s ({phase})"),
                Faults {
                    pilot_mode: Some((at, Mode::Loiter)),
                    ..Faults::default()
                },
            ));
        }
    }
    cells
}

/// Why a drill flight could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum DrillError {
    #[error(transparent)]
    Setup(#[from] crate::setup::ChoiceError),
    #[error(transparent)]
    Link(#[from] crate::link::LinkError),
}

/// Flies `cell` with `seed` (on the caller's runtime: a paused clock makes it take a fraction
/// of a second) and judges it.
pub async fn fly_cell(world: &World, cell: &Cell, seed: u64) -> Result<Run, DrillError> {
    let cfg = FlyConfig {
        flavour: Some(cell.flavour),
        ..FlyConfig::default()
    };
    let mut sc = sim_config(world, cell.flavour, true);
    sc.faults = Faults {
        seed,
        ..cell.faults
    };
    if let Some((v_max_mps, a_max_mps2, a_max_z_mps2)) = cell.airframe {
        let v = &mut sc.vehicle;
        v.limits.v_max_mps = v.limits.v_max_mps.min(v_max_mps);
        v.limits.a_max_mps2 = v.limits.a_max_mps2.min(a_max_mps2);
        v.a_max_z_mps2 = v.a_max_z_mps2.min(a_max_z_mps2);
    }
    let lb = start_loopback_sim(cfg.identity, sc).await?;
    let planning: Arc<dyn ChannelModel> = Arc::new(A2gChannel {
        params: world.a2g,
        carrier_hz: world.scenario.radio.carrier_hz,
    });
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let m = mission(world, &PlannerChoice::Heuristic, planning, truth)?;
    let params = m.params.clone();
    let r = fly(Arc::new(lb.agent), m, cfg, std::future::pending::<()>()).await;
    // What the autopilot does after the agent let go counts too (an RTL, a failsafe).
    tokio::time::sleep(std::time::Duration::from_secs(10)).await;
    lb.task.abort();
    let rec = lb
        .record
        .lock()
        .map(|r| r.clone())
        .unwrap_or_else(|e| e.into_inner().clone());
    let return_radius_m = world.scenario.env.return_radius_m;
    Ok(match r {
        Ok(report) => {
            let (truly_succeeded, fence_excursion_m) =
                judge(&report, &rec, &params, return_radius_m);
            Run {
                flavour: cell.flavour,
                fault: cell.fault.clone(),
                seed,
                outcome: report.outcome.to_string(),
                exit_code: report.outcome.exit_code(),
                truly_succeeded,
                fence_excursion_m,
            }
        }
        Err(e) => Run {
            flavour: cell.flavour,
            fault: cell.fault.clone(),
            seed,
            outcome: format!("error: {e}"),
            exit_code: 1,
            truly_succeeded: false,
            fence_excursion_m: mission_fence(&rec, &params, None).unwrap_or(f64::NEG_INFINITY),
        },
    })
}

/// Whether the simulator's record shows the mission succeeded, and the worst fence excursion
/// during the mission (from H_min on the climb to the start of the landing or RTL), m.
pub fn judge(
    report: &FlightReport,
    rec: &SimRecord,
    params: &MissionParams,
    return_radius_m: f64,
) -> (bool, f64) {
    let mission_start = report.events.iter().find_map(|(t, e)| match e {
        FlightEvent::MissionStarts { .. } => Some(*t),
        _ => None,
    });
    let excursion = mission_fence(rec, params, report.flavour).unwrap_or(f64::NEG_INFINITY);
    let (Some(t0), Some(last)) = (mission_start, rec.track.last()) else {
        return (false, excursion);
    };
    let home = |p: &[f64; 3]| {
        let e = crate::frame::vec_enu([p[0] as f32, p[1] as f32, p[2] as f32]);
        (e - params.start_enu_m).xy().norm() <= return_radius_m
    };
    // Back at the start (within the radius, at or above H_min) by T_max, as tracked.
    let back_in_time = rec.track.iter().any(|p| {
        p.t_s >= t0
            && p.t_s - t0 <= params.t_max_s
            && home(&p.pos_ned_m)
            && -p.pos_ned_m[2] >= params.fence.min_enu_m[2] - 1.0
    });
    let landed_home = !last.armed && last.pos_ned_m[2] >= -0.5 && home(&last.pos_ned_m);
    let payload = all_gus_finished(&report.delivered_bits, params.payload_bits);
    (back_in_time && landed_home && payload, excursion)
}

/// Worst excursion outside the fence from reaching H_min until the landing (or RTL) began.
fn mission_fence(rec: &SimRecord, params: &MissionParams, flavour: Option<Flavour>) -> Option<f64> {
    let h_min = params.fence.min_enu_m[2];
    let from = rec.track.iter().find(|p| -p.pos_ned_m[2] >= h_min)?.t_s;
    let to = flavour
        .and_then(|f| {
            rec.modes
                .iter()
                .filter(|(t, m)| *t > from && matches!(f.decode_mode(*m), Mode::Land | Mode::Rtl))
                .map(|(t, _)| *t)
                .next()
        })
        .unwrap_or(f64::INFINITY);
    rec.worst_fence_point(&params.fence, from, to).map(|w| w.0)
}

/// The matrix's table, one row per cell: completed, other outcomes, untruthful exits, the worst
/// fence excursion.
pub fn table(runs: &[Run]) -> String {
    let mut rows: Vec<(Flavour, String)> = vec![];
    for r in runs {
        if !rows.iter().any(|(f, c)| *f == r.flavour && *c == r.fault) {
            rows.push((r.flavour, r.fault.clone()));
        }
    }
    let mut out = String::from(
        "| autopilot | fault | completed | other outcomes | exit 0 untruthful | worst fence excursion |\n|---|---|---|---|---|---|\n",
    );
    for (flavour, fault) in rows {
        let cell: Vec<&Run> = runs
            .iter()
            .filter(|r| r.flavour == flavour && r.fault == fault)
            .collect();
        let done = cell.iter().filter(|r| r.exit_code == 0).count();
        let mut others: Vec<(String, Vec<u64>)> = vec![];
        for r in cell.iter().filter(|r| r.exit_code != 0) {
            let what = short(&r.outcome);
            match others.iter_mut().find(|(w, _)| *w == what) {
                Some((_, seeds)) => seeds.push(r.seed),
                None => others.push((what, vec![r.seed])),
            }
        }
        let others: Vec<String> = others
            .into_iter()
            .map(|(what, seeds)| {
                let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
                format!("{what} (seed {})", seeds.join(", "))
            })
            .collect();
        let untruthful = cell.iter().filter(|r| !r.truthful()).count();
        let worst = cell
            .iter()
            .map(|r| r.fence_excursion_m)
            .fold(f64::NEG_INFINITY, f64::max);
        let fence = if worst <= FENCE_TOLERANCE_M {
            "inside".to_owned()
        } else {
            format!("{worst:.2} m outside")
        };
        out.push_str(&format!(
            "| {flavour} | {fault} | {done} of {} | {} | {untruthful} | {fence} |\n",
            cell.len(),
            if others.is_empty() {
                "—".to_owned()
            } else {
                others.join("; ")
            },
        ));
    }
    out
}

/// The first clause of an outcome, for the table.
fn short(outcome: &str) -> String {
    let s = outcome.split(';').next().unwrap_or(outcome);
    s.chars().take(70).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::scenario::Scenario;

    /// The whole matrix, one seed: no flight claims a success the simulator does not show, and
    /// none leaves the geofence (issue 14's acceptance; `ckmpilot drill` runs more seeds).
    #[tokio::test(start_paused = true)]
    async fn the_fault_matrix_is_truthful_and_keeps_the_fence() {
        let world = Scenario::paper().build().expect("paper world");
        let mut runs = vec![];
        for cell in &matrix() {
            runs.push(fly_cell(&world, cell, 1).await.expect("drill flight"));
        }
        let table = table(&runs);
        assert!(runs.iter().all(Run::truthful), "{table}");
        assert!(
            runs.iter()
                .all(|r| r.fence_excursion_m <= FENCE_TOLERANCE_M),
            "{table}"
        );
        // The faults do bite: the pilot's LOITER (in the mission, in the landing) ends both
        // flavours' flights as yielded.
        let pilot: Vec<&Run> = runs
            .iter()
            .filter(|r| r.fault.starts_with("pilot"))
            .collect();
        assert!(
            pilot.len() == 4 && pilot.iter().all(|r| r.exit_code == 3),
            "{table}"
        );
    }

    /// The judge is not the agent: a record whose vehicle ended away from the start, or never
    /// started the mission, is not a success whatever the report says.
    #[tokio::test(start_paused = true)]
    async fn the_judge_believes_the_simulator_not_the_report() {
        let world = Scenario::paper().build().expect("paper world");
        let cfg = FlyConfig::default();
        let cell = &matrix()[0];
        let mut sc = sim_config(&world, cell.flavour, true);
        sc.faults = cell.faults;
        let lb = start_loopback_sim(cfg.identity, sc).await.expect("sim");
        let planning: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
        let m = mission(
            &world,
            &PlannerChoice::Heuristic,
            planning.clone(),
            planning,
        )
        .expect("mission");
        let params = m.params.clone();
        let report = fly(Arc::new(lb.agent), m, cfg, std::future::pending::<()>())
            .await
            .expect("flight");
        tokio::time::sleep(std::time::Duration::from_secs(5)).await;
        lb.task.abort();
        let rec = lb.record.lock().expect("record").clone();
        let r = world.scenario.env.return_radius_m;
        assert!(judge(&report, &rec, &params, r).0, "a real success");
        let mut away = rec.clone();
        if let Some(p) = away.track.last_mut() {
            p.pos_ned_m[1] += 620.0;
        }
        assert!(!judge(&report, &away, &params, r).0, "landed 620 m away");
        let mut no_start = report.clone();
        no_start
            .events
            .retain(|(_, e)| !matches!(e, FlightEvent::MissionStarts { .. }));
        assert!(!judge(&no_start, &rec, &params, r).0, "never started");
        let mut short = report.clone();
        short.delivered_bits[0] *= 0.5;
        assert!(
            !judge(&short, &rec, &params, r).0,
            "a GU short of its payload"
        );
    }
}
