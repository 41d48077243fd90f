//! Table I: the methods compared, the paper's own numbers, the check of the paper's ordering,
//! and the report's markdown.

use std::fmt::Write as _;
use std::sync::Arc;

use anyhow::Result;

use planner::channel::ChannelModel;
use planner::planners::bcd::BcdVariant;
use planner::scenario::World;

use super::record::{ModelFiles, OrderingCheck, Reproduction};
use crate::ppo::compare::{
    Comparison, MakePlanner, Method, MethodSummary, bcd_maker, closed_tour_maker, heuristic_maker,
    policy_maker,
};
use crate::ppo::session::TrainChannel;
use crate::report::CkmReport;

pub const LOS_BCD: &str = "los-BCD";
pub const LOS_BCD_LOOSE: &str = "los-BCD-loose";
pub const LOS_PPO: &str = "los-PPO (a2g-PPO)";
pub const KDCKM_PPO: &str = "KDCKM-PPO (ckm-PPO)";

/// The paper's Table I: flight time (s) and throughput (its "bps" column; the values are
/// Mbit/s, e.g. 15 × 40 Mbit / 81 s ≈ 7.4).
pub const PAPER_TABLE_I: [(&str, f64, f64); 4] = [
    (LOS_BCD, 81.0, 7.16),
    (LOS_BCD_LOOSE, 50.0, 11.62),
    (LOS_PPO, 45.0, 14.97),
    (KDCKM_PPO, 37.0, 16.18),
];

/// The methods of Fig. 6.
pub const FIGURE_METHODS: [&str; 4] = [LOS_BCD, LOS_BCD_LOOSE, LOS_PPO, KDCKM_PPO];

/// Every method of the reproduction: the paper's four, the heuristic and the closed-tour
/// heuristic with the A2G model and with the CKM, and the closed tour planned with the truth
/// itself (the oracle: what perfect channel knowledge buys a non-learned planner).
pub fn methods(world: &World, models: &ModelFiles) -> Result<Vec<Method>> {
    let batch = world.scenario.env.max_gus;
    let a2g = TrainChannel::A2g.build(world, batch)?;
    let ckm = TrainChannel::Ckm(models.ckm.clone()).build(world, batch)?;
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let bcd = |variant: BcdVariant| bcd_maker(world, variant);
    let heuristic = |ch: Arc<dyn ChannelModel>| heuristic_maker(world, ch);
    let closed = |ch: Arc<dyn ChannelModel>| closed_tour_maker(world, ch);
    let m = |name: &str, planning: &Arc<dyn ChannelModel>, make: Box<MakePlanner>| Method {
        name: name.into(),
        planning: planning.clone(),
        make,
    };
    Ok(vec![
        m(LOS_BCD, &a2g, bcd(BcdVariant::Fixed)),
        m(LOS_BCD_LOOSE, &a2g, bcd(BcdVariant::Loose)),
        m(
            LOS_PPO,
            &a2g,
            policy_maker(world, &models.a2g_policy, a2g.clone())?,
        ),
        m(
            KDCKM_PPO,
            &ckm,
            policy_maker(world, &models.ckm_policy, ckm.clone())?,
        ),
        m("heuristic (A2G)", &a2g, heuristic(a2g.clone())),
        m("heuristic (CKM)", &ckm, heuristic(ckm.clone())),
        m("closed-tour (A2G)", &a2g, closed(a2g.clone())),
        m("closed-tour (CKM)", &ckm, closed(ckm.clone())),
        m("oracle: closed-tour (truth)", &truth, closed(truth.clone())),
    ])
}

/// The paper's KDCKM-PPO < los-PPO < los-BCD-loose < los-BCD, step by step.
pub fn ordering(c: &Comparison) -> Vec<OrderingCheck> {
    let time = |name: &str| {
        c.methods
            .iter()
            .find(|m| m.method == name)
            .map(|m| m.mean_time_failures_at_t_max_s)
    };
    [KDCKM_PPO, LOS_PPO, LOS_BCD_LOOSE, LOS_BCD]
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (time(w[0])?, time(w[1])?);
            Some(OrderingCheck {
                faster: w[0].into(),
                slower: w[1].into(),
                faster_s: a,
                slower_s: b,
                holds: a < b,
            })
        })
        .collect()
}

fn paper(name: &str) -> (String, String) {
    PAPER_TABLE_I
        .iter()
        .find(|p| p.0 == name)
        .map_or(("–".into(), "–".into()), |p| {
            (format!("{:.0}", p.1), format!("{:.2}", p.2))
        })
}

fn pm(mean: Option<f64>, std: Option<f64>, scale: f64, digits: usize) -> String {
    match (mean, std) {
        (Some(m), Some(s)) => format!("{:.digits$} ± {:.digits$}", m / scale, s / scale),
        (Some(m), None) => format!("{:.digits$}", m / scale),
        _ => "–".into(),
    }
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v.get(k).and_then(serde_json::Value::as_f64).unwrap_or(0.0)
}

/// The BCD optimiser's statistics of one method over a comparison's layouts.
fn bcd_row(set: &str, c: &Comparison, m: &MethodSummary) -> Option<String> {
    let rows: Vec<_> = c.rows.iter().filter(|r| r.method == m.method).collect();
    let reports: Vec<&serde_json::Value> = rows
        .iter()
        .filter_map(|r| r.planner_report.as_ref())
        .collect();
    if reports.is_empty() && m.planning_failures == 0 {
        return None;
    }
    let n = reports.len().max(1) as f64;
    let planned: Vec<f64> = reports
        .iter()
        .map(|r| num(r, "planned_mission_s"))
        .collect();
    let stats = |k: &str| reports.iter().map(|r| num(&r["stats"], k)).sum::<f64>();
    let fallback: f64 = reports.iter().map(|r| num(r, "fallback_steps")).sum();
    let steps: f64 = rows.iter().map(|r| r.steps as f64).sum();
    Some(format!(
        "| {} | {set} | {} | {:.1} | {} | {:.1} | {:.1} | {:.2} | {:.0} | {:.0} | {} | {:.0} ({:.1} %) |",
        m.method,
        rows.len(),
        planned.iter().sum::<f64>() / n,
        pm(m.mean_mission_time_s, m.std_mission_time_s, 1.0, 1),
        reports.iter().map(|r| num(r, "iterations")).sum::<f64>() / n,
        stats("solves") / n,
        stats("solve_time_s") / n,
        reports
            .iter()
            .map(|r| num(r, "runs_not_converged"))
            .sum::<f64>(),
        stats("solver_failures"),
        m.planning_failures,
        fallback,
        100.0 * fallback / steps.max(1.0),
    ))
}

/// The report as markdown.
pub fn markdown(r: &Reproduction, ckm: &CkmReport) -> String {
    let mut s = String::new();
    let p = &r.paper_layout;
    let h = &r.held_out;
    let _ = writeln!(
        s,
        "# Reproduction: the paper's Table I, Fig. 6 and CKM comparison\n\n\
         Scenario `{}` (hash `{}`); CKM `{}`, policies `{}` and `{}`. Every method flies the \
         mission environment with the ground truth deciding delivery and is scored under the \
         truth (the planner never scores itself); success means every payload delivered and \
         back within the return radius. Throughput is delivered data over mission time \
         (the paper's column). Plan time is the wall time to build the planner on this machine \
         (layouts in parallel on its cores); the policies decide online.\n",
        r.scenario,
        &r.scenario_hash[..12],
        r.models.ckm.display(),
        r.models.ckm_policy.display(),
        r.models.a2g_policy.display(),
    );
    let _ = writeln!(
        s,
        "## Table I on the paper layout\n\nLower bound {:.1} s.\n\n\
         | method | plans with | paper: flight time (s) | paper: throughput (Mbit/s) | mission time (s) | throughput (Mbit/s) | success | ratio to bound | plan time (s) |\n\
         |---|---|---|---|---|---|---|---|---|",
        p.mean_lower_bound_s
    );
    for m in &p.methods {
        let (pt, pr) = paper(&m.method);
        let row = p.rows.iter().find(|x| x.method == m.method);
        let _ = writeln!(
            s,
            "| {} | {} | {pt} | {pr} | {} | {} | {} | {} | {:.2} |",
            m.method,
            m.planning_channel,
            pm(m.mean_mission_time_s, None, 1.0, 0),
            row.map_or("–".into(), |x| format!(
                "{:.2}",
                x.mean_throughput_bps / 1e6
            )),
            if m.success_rate >= 1.0 { "yes" } else { "no" },
            pm(m.mean_ratio_to_bound, None, 1.0, 2),
            m.mean_plan_time_s,
        );
    }
    let _ = writeln!(
        s,
        "\n## Table I over {} held-out layouts (seed {}), mean ± std\n\n\
         Mean lower bound {:.1} s. Means over the successful missions; the last time column counts a failure as T_max = {:.0} s.\n\n\
         | method | plans with | paper: flight time (s) | paper: throughput (Mbit/s) | mission time (s) | throughput (Mbit/s) | success | time, failures at T_max (s) | mean ratio to bound | mean plan time (s) |\n\
         |---|---|---|---|---|---|---|---|---|---|",
        h.layouts, h.layout_seed, h.mean_lower_bound_s, h.t_max_s
    );
    for m in &h.methods {
        let (pt, pr) = paper(&m.method);
        let _ = writeln!(
            s,
            "| {} | {} | {pt} | {pr} | {} | {} | {:.0} % | {:.1} | {} | {:.2} |",
            m.method,
            m.planning_channel,
            pm(m.mean_mission_time_s, m.std_mission_time_s, 1.0, 1),
            pm(m.mean_throughput_bps, m.std_throughput_bps, 1e6, 2),
            100.0 * m.success_rate,
            m.mean_time_failures_at_t_max_s,
            pm(m.mean_ratio_to_bound, None, 1.0, 2),
            m.mean_plan_time_s,
        );
    }
    let _ = writeln!(
        s,
        "\n## The BCD optimiser\n\n\
         \"Planned\" is the optimiser's own mission time under the A2G planning model (what a \
         paper reporting the optimiser's objective would print); \"flown\" is the same plan flown \
         and scored under the ground truth. Fallback steps are flown after the plan ran out with \
         GUs unfinished (the truth is not the A2G model).\n\n\
         | method | set | layouts | planned (s), mean | flown (s) | BCD iterations, mean | conic solves, mean | solver time (s), mean | runs not converged | solver failures | no feasible plan | fallback steps (share) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for (set, c) in [("paper", p), ("held-out", h)] {
        for m in &c.methods {
            if let Some(row) = bcd_row(set, c, m) {
                let _ = writeln!(s, "{row}");
            }
        }
    }
    let _ = writeln!(s, "\n## Does the paper's ordering hold? (held-out means)\n");
    for o in &r.ordering {
        let _ = writeln!(
            s,
            "- {} ({:.1} s) faster than {} ({:.1} s): {}",
            o.faster,
            o.faster_s,
            o.slower,
            o.slower_s,
            if o.holds { "holds" } else { "does not hold" }
        );
    }
    let _ = writeln!(
        s,
        "\n## Fig. 6\n\n![Fig. 6: the four methods' trajectories](fig6_trajectories.svg)\n"
    );
    let ckm_md = crate::report::markdown(ckm).replacen("# ", "## ", 1);
    let _ = writeln!(s, "{ckm_md}\n![radar chart](radar.svg)");
    let _ = writeln!(s, "\nFiles: {}.", r.files.join(", "));
    s
}
