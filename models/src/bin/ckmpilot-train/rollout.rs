//! `ckmpilot-train rollout`: a fixed action sequence flown through the training environment,
//! every step written out. The reference the Python package's `MissionEnv` is checked against
//! (python/tests), and a way to check any other implementation of the environment.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use models::ppo::config::PpoConfig;
use models::ppo::session::TrainChannel;
use planner::env::ModelError;
use planner::mission::ACTION_DIM;
use planner::vec_env::{random_layouts, training_layout_rng};

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct RolloutArgs {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Planning channel: `a2g`, `ckm` (the shipped compact KD-CKM) or `ckm:FILE.onnx`.
    #[arg(long, default_value = "a2g")]
    channel: TrainChannel,
    /// The run's seed: the environment is environment 0 of `train-policy --seed SEED`.
    #[arg(long, default_value_t = PpoConfig::default().seed)]
    seed: u64,
    /// The planning channel's error in training, dB (0: none).
    #[arg(long, default_value_t = PpoConfig::default().model_error_db)]
    model_error_db: f64,
    /// JSON file: a list of actions, each 4 numbers in [-1, 1] (speed, heading, pitch,
    /// tx_power).
    #[arg(long)]
    actions: PathBuf,
    /// Output (JSON lines); stdout if omitted. Line 0: {"obs"} of the first episode; then per
    /// action {"obs", "reward", "terminated", "truncated"}, and after a step that ends an episode
    /// a line {"reset_obs"} with the next episode's first observation.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(a: RolloutArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.actions)
        .with_context(|| format!("reading {}", a.actions.display()))?;
    let actions: Vec<Vec<f64>> = serde_json::from_str(&text)
        .with_context(|| format!("{}: expected a JSON list of actions", a.actions.display()))?;
    if let Some((k, row)) = actions
        .iter()
        .enumerate()
        .find(|(_, r)| r.len() != ACTION_DIM)
    {
        bail!(
            "{}: action {k} has {} numbers, expected {ACTION_DIM}",
            a.actions.display(),
            row.len()
        );
    }
    let world = load_world(a.scenario.as_deref())?;
    let env_cfg = world.scenario.env;
    let cfg = PpoConfig {
        seed: a.seed,
        model_error_db: a.model_error_db,
        ..PpoConfig::default()
    };
    let channel = a.channel.build(&world, env_cfg.max_gus)?;
    let mut env = cfg.training_env(&world, env_cfg, channel, ModelError::TRAINING_LABEL, 0)?;
    let sampler = random_layouts(&world, cfg.layouts);
    let mut rng = training_layout_rng(cfg.seed, 0);
    let mut obs = vec![0.0f32; env.spec().dim()];
    let mut lines = vec![];
    env.reset(sampler(&mut rng))?;
    env.observe(&mut obs);
    lines.push(serde_json::json!({ "obs": obs }));
    for act in &actions {
        let tr = env.step(act)?;
        env.observe(&mut obs);
        lines.push(serde_json::json!({
            "obs": obs,
            "reward": tr.reward,
            "terminated": tr.terminated,
            "truncated": tr.truncated,
        }));
        if tr.terminated || tr.truncated {
            env.reset(sampler(&mut rng))?;
            env.observe(&mut obs);
            lines.push(serde_json::json!({ "reset_obs": obs }));
        }
    }
    let mut text = String::new();
    for l in lines {
        text.push_str(&serde_json::to_string(&l)?);
        text.push('\n');
    }
    match &a.out {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?,
        None => std::io::stdout().write_all(text.as_bytes())?,
    }
    Ok(())
}
