//! `ckmpilot-train train-policy`: train a PPO trajectory policy and export it. The flags'
//! defaults are [`PpoConfig::default`] and [`SessionConfig::default`].

use std::path::PathBuf;
use std::sync::LazyLock;

use anyhow::{Result, bail};

use models::ppo::config::{BcConfig, Expert, PpoConfig};
use models::ppo::session::{SessionConfig, TrainChannel};
use models::ppo::set_encoder::Encoder;
use planner::layouts::LayoutConfig;
use planner::mission::TargetRule;
use planner::policy_actions::{FenceKeepOut, PolicyActions};
use planner::scenario::World;

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct TrainPolicyArgs {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Planning channel: `a2g` (the scenario's A2G model), `ckm` (the shipped compact
    /// KD-CKM, run by tract) or `ckm:FILE.onnx`.
    #[arg(long, default_value = "ckm")]
    channel: TrainChannel,
    #[command(flatten)]
    ppo: PpoArgs,
    /// Continue from a checkpoint folder (weights, Adam state, statistics; fresh episodes).
    #[arg(long)]
    resume: Option<PathBuf>,
    #[arg(long, default_value = "out/policy")]
    out: PathBuf,
}

/// `PpoConfig::default().hidden` as the flag writes it (comma separated).
static DEFAULT_HIDDEN: LazyLock<String> = LazyLock::new(|| {
    PpoConfig::default()
        .hidden
        .iter()
        .map(|w| w.to_string())
        .collect::<Vec<_>>()
        .join(",")
});

/// The default heading action's turn limit, degrees (0: absolute heading).
fn default_max_turn_deg() -> f64 {
    PolicyActions::default()
        .max_turn_rad
        .map_or(0.0, f64::to_degrees)
}

/// PPO settings (defaults: CleanRL's continuous PPO, 16 environments × 128 steps).
#[derive(Debug, Clone, clap::Args)]
struct PpoArgs {
    /// Environment steps in all.
    #[arg(long, default_value_t = PpoConfig::default().total_steps)]
    total_steps: usize,
    #[arg(long, default_value_t = PpoConfig::default().n_envs)]
    n_envs: usize,
    /// Steps per environment per rollout.
    #[arg(long, default_value_t = PpoConfig::default().n_steps)]
    n_steps: usize,
    #[arg(long, default_value_t = PpoConfig::default().minibatches)]
    minibatches: usize,
    #[arg(long, default_value_t = PpoConfig::default().epochs)]
    epochs: usize,
    /// The first this many updates fit the critic alone on the starting policy's rollouts
    /// (after cloning: the cloned actor waits for a critic that has seen it fly); the cloning
    /// term decays from their end.
    #[arg(long, default_value_t = PpoConfig::default().critic_warmup_updates)]
    critic_warmup_updates: usize,
    /// Keep the observation statistics PPO starts with (after cloning: the demonstrations'),
    /// instead of merging each rollout's into them.
    #[arg(long)]
    freeze_obs_stats: bool,
    /// Adam learning rate (annealed linearly to 0).
    #[arg(long, default_value_t = PpoConfig::default().lr)]
    lr: f64,
    #[arg(long, default_value_t = PpoConfig::default().ent_coef)]
    ent_coef: f32,
    /// Hidden widths of both MLPs, comma separated.
    #[arg(long, value_delimiter = ',', default_value = DEFAULT_HIDDEN.as_str())]
    hidden: Vec<usize>,
    /// How both networks read the observation: `flat` (the whole observation into the MLP) or
    /// `set:W1-W2` (a per-GU ReLU network of those widths shared by the GU slots, masked mean,
    /// max and attention pooling: invariant to the GUs' order and to empty slots).
    #[arg(long, default_value_t = PpoConfig::default().encoder.label())]
    encoder: String,
    /// GUs per training layout: min and max (the scenario's count if omitted).
    #[arg(long)]
    min_gus: Option<usize>,
    #[arg(long)]
    max_gus: Option<usize>,
    /// The heading action turns by at most this many degrees per step from the current heading
    /// (0: the action is the absolute heading, as the planner trait reads it).
    #[arg(long, default_value_t = default_max_turn_deg())]
    max_turn_deg: f64,
    /// Make the policy fly the return leg itself (default: once every payload is in, the return
    /// is flown straight to the start at V_max, as onboard, and training episodes end there).
    #[arg(long)]
    policy_flies_home: bool,
    /// Hand the mission to the return leg as soon as the planning channel, its loss raised by
    /// this margin (dB), predicts that the flight home without hovering delivers the rest of
    /// every payload (with at most two GUs unfinished), not only once every payload is in;
    /// asked each step again, in training, in evaluation and onboard. Training episodes end
    /// there, credited the predicted rest. Off if omitted.
    #[arg(long, conflicts_with = "policy_flies_home")]
    early_return_margin_db: Option<f64>,
    /// σ of the planning channel's error in training, dB: delivery is decided by the planning
    /// loss plus a correlated random field of this deviation (40 m over the GU, 120 m over the
    /// UAV), drawn anew each episode, so the policy learns to act on the association it observes
    /// rather than trust the model blindly (0: off). Default: 3 dB with a CKM, 6 dB with a2g.
    #[arg(long)]
    model_error_db: Option<f64>,
    /// The target the shaping leads to, the observation's target features describe and the
    /// stall guard watches: `nearest` (the nearest unfinished GU), `tour` (the first
    /// unfinished GU of the closed tour through the GUs from the start, nearest neighbour and
    /// 2-opt, planned at each episode's start), `home-last` (the nearest, and with at most 3
    /// GUs unfinished the first of the shortest path through them back to the start) or `stops`
    /// (the closed tour's next stop that a GU still needs, planned with the planning channel;
    /// trains on --stop-pool). Recorded in the policy's observation version (2, 3, 4 or 5);
    /// onboard the same rule is applied.
    #[arg(long, default_value = "nearest")]
    target: TargetRule,
    /// The stops target's training layouts with their planned stops (`ckmpilot-train
    /// plan-stops`, planned with this run's channel); needed by `--target stops` only.
    #[arg(long)]
    stop_pool: Option<PathBuf>,
    /// Stall guard, s: after this long slower than V_max/5 without data to the target GU, fly
    /// over it at H_min until it receives data, in training as in flight (0: off).
    #[arg(long, default_value_t = PolicyActions::default().stall_rescue_s.unwrap_or(0.0))]
    stall_rescue_s: f64,
    /// The stall guard also flies after this long, s, without data to the target GU and
    /// without coming nearer to it than ever (at any speed: fast wandering), and holds until
    /// that GU is finished (0: off).
    #[arg(long, default_value_t = 0.0)]
    stall_wander_s: f64,
    /// Limit only the speed's change to a_max·dt per step, as the paper's kinematics do (the
    /// heading may jump), instead of the velocity's change as a vector, which is what the
    /// supervisor and an autopilot allow; the supervisor then clamps such turns in flight.
    #[arg(long)]
    speed_only_accel: bool,
    /// Brake for the fence the old way, stopping at the walls themselves in discrete steps,
    /// instead of the onboard supervisor's way (2 m margin, 0.5 s response lag); the supervisor
    /// then clamps the policy wherever it comes nearer than that.
    #[arg(long)]
    discrete_fence: bool,
    /// Validate on held-out layouts every this many updates.
    #[arg(long, default_value_t = SessionConfig::default().eval_every)]
    eval_every: usize,
    #[arg(long, default_value_t = SessionConfig::default().eval_layouts)]
    eval_layouts: usize,
    #[arg(long, default_value_t = SessionConfig::default().checkpoint_every)]
    checkpoint_every: usize,
    #[arg(long, default_value_t = PpoConfig::default().seed)]
    seed: u64,
    /// Behaviour cloning first: the expert flies this many training layouts through the
    /// policy's actions and the policy is fitted to its actions (0: none).
    #[arg(long, default_value_t = BcConfig::default().demo_layouts)]
    demos: usize,
    /// The planner demonstrations come from: closed-tour or heuristic.
    #[arg(long, default_value = "closed-tour")]
    expert: Expert,
    /// Passes over the demonstrations before PPO.
    #[arg(long, default_value_t = BcConfig::default().epochs)]
    bc_epochs: usize,
    /// Adam learning rate of the cloning passes.
    #[arg(long, default_value_t = BcConfig::default().lr)]
    bc_lr: f64,
    /// Weight of the cloning term in PPO's loss at the first update (0: PPO alone after cloning).
    #[arg(long, default_value_t = BcConfig::default().coef)]
    bc_coef: f32,
    /// Updates over which that weight decays linearly to 0.
    #[arg(long, default_value_t = BcConfig::default().decay_updates)]
    bc_decay_updates: usize,
    /// DAgger rounds after cloning: the policy flies --demos new layouts, the expert labels
    /// them, the policy is fitted again.
    #[arg(long, default_value_t = BcConfig::default().dagger_rounds)]
    dagger_rounds: usize,
    /// Weight of the anchor term in PPO's loss, constant over the run: the mean squared
    /// difference (action units²) between the actor's mean and the cloned policy's on PPO's own
    /// rollout states (0: none; needs --demos).
    #[arg(long, default_value_t = BcConfig::default().anchor_coef)]
    anchor_coef: f32,
    /// log σ of the policy after cloning (σ in action units; −1: σ ≈ 0.37).
    #[arg(long, allow_negative_numbers = true, default_value_t = BcConfig::default().log_std)]
    bc_log_std: f32,
}

impl PpoArgs {
    /// Fails naming the flag and its value if one is out of range.
    fn check(&self) -> Result<()> {
        if let Some(db) = self.model_error_db
            && !planner::env::ModelError::is_valid_sigma_db(db)
        {
            bail!("--model-error-db {db} is out of range: use 0 (off) or more dB");
        }
        if let Some(db) = self.early_return_margin_db
            && !(db >= 0.0 && db.is_finite())
        {
            bail!("--early-return-margin-db {db} is out of range: use 0 or more dB");
        }
        if !(self.stall_rescue_s >= 0.0 && self.stall_rescue_s.is_finite()) {
            bail!(
                "--stall-rescue-s {} is out of range: use 0 (off) or more seconds",
                self.stall_rescue_s
            );
        }
        let rate_ok = self.bc_lr > 0.0 && self.bc_lr.is_finite();
        let coef_ok = self.bc_coef >= 0.0 && self.bc_coef.is_finite();
        if !(rate_ok && coef_ok) {
            bail!(
                "--bc-lr {} and --bc-coef {} must be a positive rate and a weight ≥ 0",
                self.bc_lr,
                self.bc_coef
            );
        }
        if !(self.stall_wander_s >= 0.0 && self.stall_wander_s.is_finite()) {
            bail!(
                "--stall-wander-s {} is out of range: use 0 (off) or more seconds",
                self.stall_wander_s
            );
        }
        if self.stall_wander_s > 0.0 && self.stall_rescue_s == 0.0 {
            bail!("--stall-wander-s needs the stall guard: --stall-rescue-s must be > 0");
        }
        if !(self.anchor_coef >= 0.0 && self.anchor_coef.is_finite()) {
            bail!("--anchor-coef {} must be a weight ≥ 0", self.anchor_coef);
        }
        if !(0.0..=180.0).contains(&self.max_turn_deg) {
            bail!(
                "--max-turn-deg {} is out of range: use 0 (absolute heading) to 180",
                self.max_turn_deg
            );
        }
        Ok(())
    }

    /// The run's settings for `world`, training with `channel`.
    fn config(&self, world: &World, channel: &TrainChannel) -> anyhow::Result<PpoConfig> {
        let n = world.gus_enu_m.len();
        let encoder: Encoder = self
            .encoder
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--encoder: {e}"))?;
        Ok(PpoConfig {
            total_steps: self.total_steps,
            n_envs: self.n_envs,
            n_steps: self.n_steps,
            minibatches: self.minibatches,
            epochs: self.epochs,
            critic_warmup_updates: self.critic_warmup_updates,
            freeze_obs_stats: self.freeze_obs_stats,
            lr: self.lr,
            ent_coef: self.ent_coef,
            hidden: self.hidden.clone(),
            encoder,
            seed: self.seed,
            layouts: LayoutConfig {
                min_gus: self.min_gus.unwrap_or(n),
                max_gus: self.max_gus.unwrap_or(n),
            },
            actions: PolicyActions {
                max_turn_rad: (self.max_turn_deg > 0.0).then(|| self.max_turn_deg.to_radians()),
                auto_return: !self.policy_flies_home,
                fence_braking: true,
                fence_keep_out: (!self.discrete_fence).then_some(FenceKeepOut::ONBOARD),
                feasible_accel: !self.speed_only_accel,
                stall_rescue_s: (self.stall_rescue_s > 0.0).then_some(self.stall_rescue_s),
                stall_wander_s: (self.stall_wander_s > 0.0).then_some(self.stall_wander_s),
                early_return_margin_db: self.early_return_margin_db,
            },
            model_error_db: self
                .model_error_db
                .unwrap_or_else(|| channel.choice().training_model_error_db()),
            target: self.target,
            stop_pool: self.stop_pool.clone(),
            bc: BcConfig {
                demo_layouts: self.demos,
                expert: self.expert,
                epochs: self.bc_epochs,
                lr: self.bc_lr,
                coef: self.bc_coef,
                decay_updates: self.bc_decay_updates,
                log_std: self.bc_log_std,
                dagger_rounds: self.dagger_rounds,
                anchor_coef: self.anchor_coef,
                ..BcConfig::default()
            },
            ..Default::default()
        })
    }
}

pub fn run(args: TrainPolicyArgs) -> Result<()> {
    let TrainPolicyArgs {
        scenario,
        channel,
        ppo,
        resume,
        out,
    } = args;
    let world = load_world(scenario.as_deref())?;
    ppo.check()?;
    let cfg = ppo.config(&world, &channel)?;
    let session = SessionConfig {
        channel: channel.label(),
        eval_every: ppo.eval_every,
        eval_layouts: ppo.eval_layouts,
        checkpoint_every: ppo.checkpoint_every,
    };
    let bar = indicatif::ProgressBar::new(cfg.updates() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] update {pos}/{len} ({eta}) {prefix}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(format!("PPO ({})", channel.label()));
    let r = models::ppo::session::train_policy(
        &world,
        &channel,
        cfg,
        &session,
        resume.as_deref(),
        &out,
        |log, val| {
            bar.set_position(log.update as u64);
            bar.set_prefix(format!(
                "return {:.2}, success {:.0} %, SPS {:.0}",
                log.episodic_return,
                100.0 * log.success_rate,
                log.sps
            ));
            if let Some(v) = val {
                bar.println(format!(
                    "update {} ({} steps): validation success {:.0} %, mean time {}, return {:.2}",
                    v.update,
                    v.global_step,
                    100.0 * v.success_rate,
                    v.mean_mission_time_s
                        .map_or("–".into(), |t| format!("{t:.1} s")),
                    v.mean_return
                ));
            }
        },
    )?;
    bar.finish_and_clear();
    if let Some(bc) = &r.bc {
        let d = &bc.demonstrations;
        // The demonstrations' count includes the states DAgger added.
        let labelled: usize = bc.dagger.iter().map(|r| r.steps_kept).sum();
        let dagger = match bc.dagger.len() {
            0 => String::new(),
            n => format!(
                ", and {labelled} states of the policy's own flights labelled by the expert in \
                 {n} DAgger round{}",
                if n == 1 { "" } else { "s" }
            ),
        };
        println!(
            "behaviour cloning: {} of {} demonstrated steps kept from {} layouts ({} successes, \
             mean {}){dagger}; loss {:.4} → {:.4}; the cloned policy before PPO: success {:.0} %, \
             mean time {}",
            d.steps_kept.saturating_sub(labelled),
            d.steps_flown,
            d.layouts,
            d.successes,
            d.mean_time_s.map_or("–".into(), |t| format!("{t:.1} s")),
            bc.losses.first().copied().unwrap_or(f64::NAN),
            bc.losses.last().copied().unwrap_or(f64::NAN),
            100.0 * bc.validation.success_rate,
            bc.validation
                .mean_mission_time_s
                .map_or("–".into(), |t| format!("{t:.1} s"))
        );
    }
    println!(
        "trained in {:.0} s; wrote {} and {} (validation: {})",
        r.train_time_s,
        r.policy.display(),
        r.card.display(),
        r.validation.map_or("none".into(), |v| format!(
            "success {:.0} %, mean time {}",
            100.0 * v.success_rate,
            v.mean_mission_time_s
                .map_or("–".into(), |t| format!("{t:.1} s"))
        ))
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: TrainPolicyArgs,
    }

    #[test]
    fn without_flags_the_settings_are_the_default_impls() {
        let world = planner::scenario::Scenario::paper()
            .build()
            .expect("paper world");
        let cli = Cli::try_parse_from(["train-policy"]).expect("no flags");
        let ppo = cli.args.ppo;
        // The default channel is the shipped CKM, trained with the CKM's model error.
        assert_eq!(
            ppo.config(&world, &cli.args.channel)
                .expect("the default settings"),
            PpoConfig {
                layouts: LayoutConfig::like(&world),
                model_error_db: planner::env::ModelError::TRAINING_SIGMA_CKM_DB,
                ..PpoConfig::default()
            }
        );
        let a2g = ppo.config(&world, &TrainChannel::A2g).expect("a2g");
        assert_eq!(a2g.model_error_db, PpoConfig::default().model_error_db);
        let mut given = Cli::try_parse_from(["train-policy", "--model-error-db", "4.5"])
            .expect("an error given")
            .args;
        given.channel = TrainChannel::A2g;
        let cfg = given.ppo.config(&world, &given.channel).expect("given");
        assert_eq!(cfg.model_error_db, 4.5);
        let session = SessionConfig::default();
        assert_eq!(
            [ppo.eval_every, ppo.eval_layouts, ppo.checkpoint_every],
            [
                session.eval_every,
                session.eval_layouts,
                session.checkpoint_every
            ]
        );
        assert_eq!(cli.args.channel, TrainChannel::default());
    }
}
