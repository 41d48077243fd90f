//! Shipped scenarios through the planner and the agent's survey.

use anyhow::{Context, Result, ensure};
use ckmpilot_e2e::shipped_scenarios;
use planner::scenario::Scenario;

#[test]
fn every_shipped_scenario_loads_and_builds() -> Result<()> {
    let files = shipped_scenarios().context("listing sitl-configs/scenarios")?;
    ensure!(!files.is_empty(), "no shipped scenarios found");
    for f in files {
        let s = Scenario::load(&f)?;
        let w = s
            .build()
            .with_context(|| format!("building {}", f.display()))?;
        ensure!(!w.gus_enu_m.is_empty(), "{}: no GUs", f.display());
        ensure!(
            w.fence.contains(&w.start_enu_m),
            "{}: start outside the box",
            f.display()
        );
    }
    Ok(())
}

#[test]
fn the_file_on_disk_is_the_built_in_paper_scenario() -> Result<()> {
    let path = ckmpilot_e2e::scenarios_dir().join("paper.toml");
    let on_disk = Scenario::load(&path)?;
    let built_in = Scenario::paper();
    ensure!(
        Scenario {
            source: Default::default(),
            ..on_disk
        } == Scenario {
            source: Default::default(),
            ..built_in
        },
        "paper.toml differs from the built-in copy"
    );
    Ok(())
}

#[test]
fn paper_survey_is_deterministic_and_every_gu_can_be_served() -> Result<()> {
    let world = Scenario::paper().build()?;
    let a = agent::survey::run(&world, 50.0);
    let b = agent::survey::run(&Scenario::paper().build()?, 50.0);
    ensure!(agent::survey::render(&world, &a) == agent::survey::render(&world, &b));
    for (k, g) in a.gus.iter().enumerate() {
        // Every GU must be reachable from somewhere, or no planner could complete the mission.
        ensure!(
            g.covered_truth > 0.0,
            "GU {k} at {:?} can never be served",
            g.pos_enu_m
        );
        ensure!((0.0..=1.0).contains(&g.los));
    }
    let hover = a.hover.context("some point serves some GU")?;
    ensure!(hover.mission_s > hover.service_s && hover.served >= 1);
    // The A2G model is a poor fit to the site: the gap the CKM exists to close.
    ensure!(a.a2g_rmse_db > 3.0, "A2G RMSE {} dB", a.a2g_rmse_db);
    Ok(())
}
