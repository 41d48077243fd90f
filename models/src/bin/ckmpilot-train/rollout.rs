//! `ckmpilot-train rollout`: a fixed action sequence flown through the training environment,
//! every step written out. The reference the Python package's `MissionEnv` is checked against
//! (python/tests), and a way to check any other implementation of the environment.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use models::ppo::config::PpoConfig;
use models::ppo::session::TrainChannel;
use planner::layouts::LayoutConfig;
use planner::mission::{ACTION_DIM, TargetRule};
use planner::vec_env::VecStep;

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
    /// The planning channel's error in training, dB (0: none; default: train-policy's for the
    /// channel, 3 dB with a CKM, 6 dB with the A2G model).
    #[arg(long)]
    model_error_db: Option<f64>,
    /// The target rule (train-policy's --target): nearest, tour, home-last or stops.
    #[arg(long, default_value = "nearest")]
    target: TargetRule,
    /// The stops target's pool of planned layouts (train-policy's --stop-pool).
    #[arg(long)]
    stop_pool: Option<PathBuf>,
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
    if let Some(db) = a.model_error_db
        && !planner::env::ModelError::is_valid_sigma_db(db)
    {
        bail!("--model-error-db {db} is out of range: use 0 (off) or more dB");
    }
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
    // Environment 0 of `train-policy --seed SEED` with its default layouts, built by the
    // trainer's own constructor.
    let cfg = PpoConfig {
        seed: a.seed,
        model_error_db: a
            .model_error_db
            .unwrap_or_else(|| a.channel.choice().training_model_error_db()),
        target: a.target,
        stop_pool: a.stop_pool.clone(),
        n_envs: 1,
        layouts: LayoutConfig::like(&world),
        ..PpoConfig::default()
    };
    let channel = a.channel.build(&world, env_cfg.max_gus)?;
    let mut venv = cfg.training_vec_env(&world, env_cfg, |_| channel.clone())?;
    let mut obs = vec![0.0f32; venv.obs_dim()];
    let mut out = VecStep::default();
    let mut lines = vec![];
    venv.observe(&mut obs);
    lines.push(serde_json::json!({ "obs": obs }));
    for act in &actions {
        venv.step(act, &mut obs, &mut out)?;
        let done = out.terminated[0] || out.truncated[0];
        lines.push(serde_json::json!({
            "obs": if done { &out.final_obs } else { &obs },
            "reward": out.rewards[0],
            "terminated": out.terminated[0],
            "truncated": out.truncated[0],
        }));
        if done {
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
