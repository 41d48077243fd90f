//! One-command reproduction of the paper's results (`ckmpilot-train reproduce`): Table I on the
//! paper layout and, as mean ± std, on held-out layouts, beside the paper's own numbers; Fig. 6
//! (the four methods' tracks); the CKM table and radar chart (with the augmentation column).
//! Every method flies through the same mission environment with the ground truth deciding
//! delivery and is scored under the truth ([`crate::ppo::compare`]); no planner scores itself
//! (the BCD optimiser's own, planning-model mission time is reported beside, as "planned").
//!
//! - [`record`]: the model files, the settings and the record (`report.json`).
//! - [`table`]: the methods, the paper's numbers, the ordering verdict and the markdown.

pub mod record;
pub mod table;

use std::path::Path;

use anyhow::{Context, Result};

use planner::export::summary::scenario_hash;
use planner::scenario::World;

use crate::plots::{Track, tracks_svg};
use crate::ppo::compare::{Comparison, compare};
use crate::report::CkmReport;
pub use record::{ModelFiles, OrderingCheck, ReproduceConfig, Reproduction};

/// The paper's Fig. 6 from the paper-layout comparison: the four methods' tracks.
pub fn figure6(world: &World, paper: &Comparison) -> Result<String> {
    let tracks: Vec<Track> = table::FIGURE_METHODS
        .iter()
        .filter_map(|name| {
            let row = paper.rows.iter().find(|r| r.method == *name)?;
            Some(Track {
                label: format!(
                    "{name} ({})",
                    row.mission_time_s
                        .map_or("failed".to_string(), |t| format!("{t:.0} s"))
                ),
                points: row.track.clone(),
            })
        })
        .collect();
    let a = &world.scenario.area;
    let gus: Vec<(f64, f64)> = world.gus_enu_m.iter().map(|g| (g.x, g.y)).collect();
    Ok(tracks_svg(
        "Fig. 6: trajectories of the four methods on the paper layout (flown, ground truth)",
        a.size_m,
        (a.h_min_m, a.h_max_m),
        &gus,
        &tracks,
    )?)
}

fn write(out: &Path, name: &str, text: &str, files: &mut Vec<String>) -> Result<()> {
    let path = out.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    files.push(name.to_owned());
    Ok(())
}

/// Runs the reproduction on `world` with `models` and writes `report.md`, `report.json`,
/// `fig6_trajectories.svg`, `radar.svg` and the resolved `scenario.toml` into `out`.
pub fn run(
    world: &World,
    models: &ModelFiles,
    cfg: ReproduceConfig,
    out: &Path,
) -> Result<Reproduction> {
    anyhow::ensure!(cfg.layouts >= 1, "--layouts must be at least 1");
    let ckm_report: CkmReport = serde_json::from_str(
        &std::fs::read_to_string(&models.ckm_report)
            .with_context(|| format!("reading the CKM report {}", models.ckm_report.display()))?,
    )
    .with_context(|| format!("parsing the CKM report {}", models.ckm_report.display()))?;
    let methods = table::methods(world, models)?;
    let paper_layout = compare(
        world,
        std::slice::from_ref(&world.gus_enu_m),
        0,
        &methods,
        true,
    )?;
    let layouts = planner::layouts::held_out(world, cfg.layouts, cfg.seed)
        .context("drawing the held-out layouts")?;
    let held_out = compare(world, &layouts, cfg.seed, &methods, false)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = vec![];
    write(
        out,
        "fig6_trajectories.svg",
        &figure6(world, &paper_layout)?,
        &mut files,
    )?;
    write(
        out,
        "radar.svg",
        &crate::report::radar_svg(&ckm_report)?,
        &mut files,
    )?;
    write(out, "scenario.toml", &world.scenario.to_toml(), &mut files)?;
    let mut r = Reproduction {
        scenario: world.scenario.name.clone(),
        scenario_hash: scenario_hash(&world.scenario),
        models: models.clone(),
        config: cfg,
        ordering: table::ordering(&held_out),
        paper_layout,
        held_out,
        files: vec![],
    };
    files.push("report.md".into());
    files.push("report.json".into());
    r.files = files;
    let md = table::markdown(&r, &ckm_report);
    std::fs::write(out.join("report.md"), &md)
        .with_context(|| format!("writing {}", out.join("report.md").display()))?;
    std::fs::write(out.join("report.json"), serde_json::to_string_pretty(&r)?)
        .with_context(|| format!("writing {}", out.join("report.json").display()))?;
    Ok(r)
}
