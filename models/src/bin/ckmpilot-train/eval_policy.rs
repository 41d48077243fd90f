//! `ckmpilot-train eval-policy`: the held-out comparison of policies (the shipped ones, or
//! several per channel, one per training seed, or ensembles of seeds) with the heuristic and
//! closed-tour planners (and the BCD/SCA baselines with `--bcd`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};

use models::ppo::compare::{Comparison, Judge, Method};
use models::ppo::session::TrainChannel;
use models::reproduce::table::{LOS_BCD, LOS_BCD_LOOSE};
use planner::channel::ChannelModel;
use planner::planners::bcd::BcdVariant;
use planner::scenario::World;

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct EvalPolicyArgs {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The policy (or policies, comma-separated or repeated: one per training seed) trained
    /// with the CKM channel; several are also summarised as mean ± std over the seeds. A
    /// `.json` file is an ensemble of policies (README, `eval-policy`).
    #[arg(long, value_delimiter = ',', default_value = inference::policy::DEFAULT_POLICY)]
    ckm_policy: Vec<PathBuf>,
    /// The policy (or policies) trained with the A2G channel.
    #[arg(long, value_delimiter = ',', default_value = inference::policy::DEFAULT_A2G_POLICY)]
    a2g_policy: Vec<PathBuf>,
    /// The CKM the ckm-PPO policy and the CKM heuristic observe.
    #[arg(long, default_value = models::ppo::session::DEFAULT_CKM)]
    ckm: PathBuf,
    /// Held-out layouts (at least 20 for the record).
    #[arg(long, default_value_t = 20)]
    layouts: usize,
    /// Seed of the held-out layouts.
    #[arg(long, default_value_t = planner::layouts::EVAL_LAYOUT_SEED)]
    seed: u64,
    /// What decides delivery and scores the missions: `truth` (the site's ground truth, the
    /// record) or `planning` (each method's own planning channel, the world it believes: the
    /// difference to `truth` is what the model's errors cost).
    #[arg(long, default_value = "truth")]
    judge: Judge,
    /// Also fly the paper's BCD/SCA baselines (los-BCD and los-BCD-loose, planned with the A2G
    /// model; about 0.4 s of planning per layout each).
    #[arg(long)]
    bcd: bool,
    #[arg(long, default_value = "out/eval-policy")]
    out: PathBuf,
}

pub fn run(args: EvalPolicyArgs) -> Result<()> {
    let EvalPolicyArgs {
        scenario,
        ckm_policy,
        a2g_policy,
        ckm,
        layouts,
        seed,
        judge,
        bcd,
        out,
    } = args;
    let world = load_world(scenario.as_deref())?;
    let c = eval_policies(
        &world,
        &ckm_policy,
        &a2g_policy,
        &ckm,
        Held {
            layouts,
            seed,
            judge,
            bcd,
        },
    )?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let json = out.join("eval.json");
    std::fs::write(&json, serde_json::to_string_pretty(&c)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let md = models::ppo::compare::render(&c);
    std::fs::write(out.join("eval.md"), &md)
        .with_context(|| format!("writing {}", out.join("eval.md").display()))?;
    print!("{md}");
    Ok(())
}

/// The held-out layouts, their judge, and which baselines fly them.
struct Held {
    layouts: usize,
    seed: u64,
    judge: Judge,
    bcd: bool,
}

/// The held-out comparison: ckm-PPO, a2g-PPO (one row per policy given, `NAME #k` when
/// several; `NAME ensemble` for an ensemble file), los-BCD and los-BCD-loose when asked for, and
/// the heuristic and closed-tour planners with the A2G model and with the CKM.
fn eval_policies(
    world: &World,
    ckm_policy: &[PathBuf],
    a2g_policy: &[PathBuf],
    ckm: &Path,
    on: Held,
) -> Result<Comparison> {
    let Held {
        layouts,
        seed,
        judge,
        bcd,
    } = on;
    anyhow::ensure!(layouts >= 1, "--layouts must be at least 1");
    let held =
        planner::layouts::held_out(world, layouts, seed).context("drawing the held-out layouts")?;
    let batch = world.scenario.env.max_gus;
    let a2g = TrainChannel::A2g.build(world, batch)?;
    let ckm_ch = TrainChannel::Ckm(ckm.to_path_buf()).build(world, batch)?;
    let heuristic = |ch: Arc<dyn ChannelModel>| models::ppo::compare::heuristic_maker(world, ch);
    let closed = |ch: Arc<dyn ChannelModel>| models::ppo::compare::closed_tour_maker(world, ch);
    let mut methods = vec![];
    for (name, paths, ch) in [
        ("ckm-PPO", ckm_policy, &ckm_ch),
        ("a2g-PPO", a2g_policy, &a2g),
    ] {
        for (path, row) in paths.iter().zip(row_names(name, paths)) {
            methods.push(Method {
                name: row,
                planning: ch.clone(),
                make: models::ppo::compare::policy_maker(world, path, ch.clone())?,
            });
        }
    }
    if bcd {
        for (name, variant) in [
            (LOS_BCD, BcdVariant::Fixed),
            (LOS_BCD_LOOSE, BcdVariant::Loose),
        ] {
            methods.push(Method {
                name: name.into(),
                planning: a2g.clone(),
                make: models::ppo::compare::bcd_maker(world, variant),
            });
        }
    }
    for (name, ch) in [("A2G", &a2g), ("CKM", &ckm_ch)] {
        methods.push(Method {
            name: format!("heuristic ({name})"),
            planning: ch.clone(),
            make: heuristic(ch.clone()),
        });
        methods.push(Method {
            name: format!("closed tour ({name})"),
            planning: ch.clone(),
            make: closed(ch.clone()),
        });
    }
    models::ppo::compare::compare_judged(world, &held, seed, &methods, false, judge)
}

/// The rows' names of the policies `paths` of method `name`: an ensemble's rows (and their
/// summary) are named and numbered apart from single policies' (`NAME #k`, `NAME ensemble #k`),
/// each kind numbered where it has several.
fn row_names(name: &str, paths: &[PathBuf]) -> Vec<String> {
    let kind_of = |p: &PathBuf| {
        if inference::policy::is_ensemble_path(p) {
            format!("{name} ensemble")
        } else {
            name.to_string()
        }
    };
    let kinds: Vec<String> = paths.iter().map(kind_of).collect();
    kinds
        .iter()
        .enumerate()
        .map(|(i, kind)| {
            let of = kinds.iter().filter(|k| *k == kind).count();
            let k = kinds[..=i].iter().filter(|k| *k == kind).count();
            if of > 1 {
                format!("{kind} #{k}")
            } else {
                kind.clone()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_numbered_within_their_kind() {
        let p = |s: &str| PathBuf::from(s);
        assert_eq!(row_names("ckm-PPO", &[p("a.onnx")]), ["ckm-PPO"]);
        assert_eq!(
            row_names("ckm-PPO", &[p("a.json"), p("b.onnx"), p("c.json")]),
            ["ckm-PPO ensemble #1", "ckm-PPO", "ckm-PPO ensemble #2"]
        );
        assert_eq!(
            row_names("a2g-PPO", &[p("a.onnx"), p("b.onnx")]),
            ["a2g-PPO #1", "a2g-PPO #2"]
        );
    }
}
