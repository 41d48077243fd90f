//! `ckmpilot-train`: offline work — datasets, baselines, CKM training and ONNX export, the
//! shipped default models, PPO policy training and evaluation, benchmarks.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use planner::scenario::Scenario;

#[derive(Debug, Parser)]
#[command(
    name = "ckmpilot-train",
    version,
    about = "Offline training and benchmarks for ckmpilot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Draw a site-specific channel dataset (ENU m; gains g = −loss in dB, noise included) and
    /// write it as CSV, with the resolved settings beside it as `<out>.json`.
    Dataset {
        /// Scenario TOML; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// `flights`: measurement flights, split by flight; `uniform`: UAV uniform in the box,
        /// split by GU region.
        #[arg(long, value_enum, default_value = "flights")]
        mode: models::dataset::SamplingMode,
        #[arg(long, default_value_t = 60_000)]
        samples: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output CSV.
        #[arg(long, default_value = "out/dataset.csv")]
        out: PathBuf,
    },
    /// Train CKM networks on a dataset's train split (early stopping on val), score them with the
    /// baselines on the test split, export each as ONNX with its model card, and write
    /// report.json, report.md, radar.svg, learning curves (curves_<variant>.csv, curves.svg)
    /// and the resolved settings (settings.json, scenario.toml) into `--out`.
    TrainCkm {
        /// Dataset CSV from `ckmpilot-train dataset`.
        #[arg(long)]
        data: PathBuf,
        /// The scenario the dataset was drawn on; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "all")]
        variant: VariantArg,
        /// Main-network widths: `paper` (512/256/128/64) or `compact` (128/64/32/16, the
        /// onboard model: about 1/4 of the multiply-adds).
        #[arg(long, value_enum, default_value = "paper")]
        size: models::ckm::Size,
        #[command(flatten)]
        train: TrainArgs,
        #[arg(long, default_value = "out/ckm")]
        out: PathBuf,
    },
    /// Produce the shipped default CKMs: draw the paper dataset (measurement flights), train the
    /// basic, KF and KD networks at the paper's widths and the compact KD network flown onboard,
    /// score them with the baselines, and write `ckm_<variant>[_compact].onnx` + model cards, report.{json,md}, radar.svg, curves.svg and the
    /// resolved settings into `--out`. The dataset CSV goes to `--work`.
    Pretrain {
        /// Scenario TOML; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Links drawn in all; the flight split leaves about 59 % for training, so 90,000 gives
        /// more than 50,000 training links.
        #[arg(long, default_value_t = 90_000)]
        samples: usize,
        #[command(flatten)]
        train: TrainArgs,
        #[arg(long, default_value = "models/pretrained")]
        out: PathBuf,
        #[arg(long, default_value = "out/pretrain")]
        work: PathBuf,
    },
    /// Fit and score the CKM baselines (A2G preset, A2G least-squares fit, kNN, ordinary Kriging) on a dataset's
    /// train/test split; writes report.json and report.md into `--out`.
    Baselines {
        /// Dataset CSV from `ckmpilot-train dataset`.
        #[arg(long)]
        data: PathBuf,
        /// The scenario the dataset was drawn on; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Neighbours of the kNN baseline.
        #[arg(long, default_value_t = 8)]
        k: usize,
        #[arg(long, default_value = "out/baselines")]
        out: PathBuf,
    },
    /// Train a PPO trajectory policy (Gaussian actor-critic, burn) over random GU layouts of the
    /// scenario with the given planning channel, and write into `--out`: train_log.csv
    /// (CleanRL's metric names), validation.json, learning_curve.svg, checkpoint/ (resume with
    /// `--resume`), policy.onnx + policy.json (the deterministic policy with its card) and the
    /// resolved settings (settings.json, scenario.toml).
    TrainPolicy {
        /// Scenario TOML; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Planning channel: `a2g` (the scenario's A2G model), `ckm` (the shipped compact
        /// KD-CKM, run by tract) or `ckm:FILE.onnx`.
        #[arg(long, default_value = "ckm")]
        channel: models::ppo::session::TrainChannel,
        #[command(flatten)]
        ppo: PpoArgs,
        /// Continue from a checkpoint folder (weights, Adam state, statistics; fresh episodes).
        #[arg(long)]
        resume: Option<PathBuf>,
        #[arg(long, default_value = "out/policy")]
        out: PathBuf,
    },
    /// Evaluate policies against the heuristic planner on held-out GU layouts of the scenario
    /// (never seen in training), scored under the ground truth; writes eval.json and eval.md.
    EvalPolicy {
        /// Scenario TOML; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// The policy trained with the CKM channel.
        #[arg(long, default_value = inference::policy::DEFAULT_POLICY)]
        ckm_policy: PathBuf,
        /// The policy trained with the A2G channel.
        #[arg(long, default_value = inference::policy::DEFAULT_A2G_POLICY)]
        a2g_policy: PathBuf,
        /// The CKM the ckm-PPO policy and the CKM heuristic observe.
        #[arg(long, default_value = models::ppo::session::DEFAULT_CKM)]
        ckm: PathBuf,
        /// Held-out layouts (at least 20 for the record).
        #[arg(long, default_value_t = 20)]
        layouts: usize,
        /// Seed of the held-out layouts.
        #[arg(long, default_value_t = 2026)]
        seed: u64,
        #[arg(long, default_value = "out/eval-policy")]
        out: PathBuf,
    },
    /// Print throughput figures: ground-truth link evaluations per second on a scenario's site,
    /// environment steps per second (one and many environments, A2G channel), and PPO training
    /// throughput (environment steps per second, A2G and CKM channels).
    Bench {
        /// Scenario TOML (ENU metres); the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Links evaluated per measurement.
        #[arg(long, default_value_t = 2_000_000)]
        links: usize,
        /// Environment steps per measurement.
        #[arg(long, default_value_t = 200_000)]
        steps: usize,
        /// Environments stepped together in the vectorised measurement.
        #[arg(long, default_value_t = 64)]
        envs: usize,
        /// Seed of the random UAV positions and actions.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// PPO updates timed per planning channel (0: skip the PPO figures).
        #[arg(long, default_value_t = 3)]
        ppo_updates: usize,
        /// The CKM of the ckm channel's PPO figure.
        #[arg(long, default_value = models::ppo::session::DEFAULT_CKM)]
        ckm: PathBuf,
    },
}

/// PPO settings (defaults: CleanRL's continuous PPO, 16 environments × 128 steps).
#[derive(Debug, Clone, clap::Args)]
struct PpoArgs {
    /// Environment steps in all.
    #[arg(long, default_value_t = 1_000_000)]
    total_steps: usize,
    #[arg(long, default_value_t = 16)]
    n_envs: usize,
    /// Steps per environment per rollout.
    #[arg(long, default_value_t = 128)]
    n_steps: usize,
    #[arg(long, default_value_t = 32)]
    minibatches: usize,
    #[arg(long, default_value_t = 10)]
    epochs: usize,
    /// Adam learning rate (annealed linearly to 0).
    #[arg(long, default_value_t = 3e-4)]
    lr: f64,
    #[arg(long, default_value_t = 0.0)]
    ent_coef: f32,
    /// Hidden widths of both MLPs, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "64,64")]
    hidden: Vec<usize>,
    /// GUs per training layout: min and max (the scenario's count if omitted).
    #[arg(long)]
    min_gus: Option<usize>,
    #[arg(long)]
    max_gus: Option<usize>,
    /// The heading action turns by at most this many degrees per step from the current heading
    /// (0: the action is the absolute heading, as the planner trait reads it).
    #[arg(long, default_value_t = 45.0)]
    max_turn_deg: f64,
    /// Make the policy fly the return leg itself (default: once every payload is in, the return
    /// is flown straight to the start at V_max, as onboard, and training episodes end there).
    #[arg(long)]
    policy_flies_home: bool,
    /// σ of the planning channel's error in training, dB: delivery is decided by the planning
    /// loss plus a correlated random field of this deviation (40 m over the GU, 120 m over the
    /// UAV), drawn anew each episode, so the policy learns to act on the association it observes
    /// rather than trust the model blindly (0: off).
    #[arg(long, default_value_t = 6.0)]
    model_error_db: f64,
    /// Stall guard, s: after this long slower than V_max/5 without data to the target GU, fly
    /// over it at H_min until it receives data, in training as in flight (0: off).
    #[arg(long, default_value_t = 5.0)]
    stall_rescue_s: f64,
    /// Validate on held-out layouts every this many updates.
    #[arg(long, default_value_t = 10)]
    eval_every: usize,
    #[arg(long, default_value_t = 8)]
    eval_layouts: usize,
    #[arg(long, default_value_t = 10)]
    checkpoint_every: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl PpoArgs {
    fn config(&self, world: &planner::scenario::World) -> models::ppo::config::PpoConfig {
        let n = world.gus_enu_m.len();
        models::ppo::config::PpoConfig {
            total_steps: self.total_steps,
            n_envs: self.n_envs,
            n_steps: self.n_steps,
            minibatches: self.minibatches,
            epochs: self.epochs,
            lr: self.lr,
            ent_coef: self.ent_coef,
            hidden: self.hidden.clone(),
            seed: self.seed,
            layouts: planner::layouts::LayoutConfig {
                min_gus: self.min_gus.unwrap_or(n),
                max_gus: self.max_gus.unwrap_or(n),
            },
            actions: planner::env::PolicyActions {
                max_turn_rad: (self.max_turn_deg > 0.0).then(|| self.max_turn_deg.to_radians()),
                auto_return: !self.policy_flies_home,
                fence_braking: true,
                stall_rescue_s: (self.stall_rescue_s > 0.0).then_some(self.stall_rescue_s),
            },
            model_error_db: self.model_error_db,
            ..Default::default()
        }
    }
}

/// CKM training settings shared by `train-ckm` and `pretrain`.
#[derive(Debug, Clone, Copy, clap::Args)]
struct TrainArgs {
    #[arg(long, default_value_t = 500)]
    max_epochs: usize,
    /// Adam learning rate (halved on validation plateaus).
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// L2 regularisation (Adam weight decay); 1e-4 was chosen over 1e-5 and 1e-3 by
    /// KD-CKM validation MSE on the paper dataset.
    #[arg(long, default_value_t = 1e-4)]
    weight_decay: f32,
    /// Seed of the training (and, for `pretrain`, of the dataset).
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl TrainArgs {
    fn config(&self) -> models::ckm::TrainConfig {
        models::ckm::TrainConfig {
            max_epochs: self.max_epochs,
            lr: self.lr,
            weight_decay: self.weight_decay,
            seed: self.seed,
            ..Default::default()
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum VariantArg {
    Basic,
    Kf,
    Kd,
    All,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let load = |p: Option<PathBuf>| -> Result<Scenario> {
        Ok(match p {
            Some(p) => Scenario::load(&p)?,
            None => Scenario::paper(),
        })
    };
    match cli.command {
        Command::Dataset {
            scenario,
            mode,
            samples,
            seed,
            out,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let cfg = models::dataset::DatasetConfig {
                mode,
                samples,
                seed,
                ..Default::default()
            };
            let data = measure(&world, &cfg)?;
            if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            models::dataset::write_csv(&out, &world, &data)?;
            let meta = out.with_extension("json");
            let json = serde_json::json!({
                "config": cfg,
                "scenario": world.scenario.to_toml(),
                "scenario_hash": planner::export::summary::scenario_hash(&world.scenario),
                "feature_spec": models::dataset::feature_spec(&world),
                "measurement_noise_db": world.scenario.channel.truth.measurement_noise_db,
            });
            std::fs::write(&meta, serde_json::to_string_pretty(&json)?)
                .with_context(|| format!("writing {}", meta.display()))?;
            let count = |sp| data.iter().filter(|s| s.split == sp).count();
            use models::dataset::Split;
            println!(
                "wrote {} samples to {} (train {}, val {}, test {}); settings in {}",
                data.len(),
                out.display(),
                count(Split::Train),
                count(Split::Val),
                count(Split::Test),
                meta.display()
            );
            Ok(())
        }
        Command::TrainCkm {
            data,
            scenario,
            variant,
            size,
            train,
            out,
        } => {
            use models::ckm::Variant;
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let samples = models::dataset::read_csv(&data)?;
            let variants: Vec<Variant> = match variant {
                VariantArg::Basic => vec![Variant::Basic],
                VariantArg::Kf => vec![Variant::Kf],
                VariantArg::Kd => vec![Variant::Kd],
                VariantArg::All => Variant::ALL.to_vec(),
            };
            let variants: Vec<_> = variants.into_iter().map(|v| (v, size)).collect();
            train_and_report(&world, &samples, &data, &variants, &train.config(), &out)
        }
        Command::Pretrain {
            scenario,
            samples,
            train,
            out,
            work,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let cfg = models::dataset::DatasetConfig {
                samples,
                seed: train.seed,
                ..Default::default()
            };
            let data = measure(&world, &cfg)?;
            std::fs::create_dir_all(&work)
                .with_context(|| format!("creating {}", work.display()))?;
            let csv = work.join("dataset.csv");
            models::dataset::write_csv(&csv, &world, &data)?;
            let cfg = train.config();
            use models::ckm::{Size, Variant};
            let models: Vec<_> = Variant::ALL
                .map(|v| (v, Size::Paper))
                .into_iter()
                .chain([(Variant::Kd, Size::Compact)])
                .collect();
            train_and_report(&world, &data, &csv, &models, &cfg, &out)
        }
        Command::Baselines {
            data,
            scenario,
            k,
            out,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let samples = models::dataset::read_csv(&data)?;
            let report = models::report::baselines(&world, &samples, k);
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            print!("{}", models::report::write(&report, &out)?);
            Ok(())
        }
        Command::TrainPolicy {
            scenario,
            channel,
            ppo,
            resume,
            out,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            if !(ppo.model_error_db >= 0.0 && ppo.model_error_db.is_finite()) {
                bail!(
                    "--model-error-db {} is out of range: use 0 (off) or more dB",
                    ppo.model_error_db
                );
            }
            if !(ppo.stall_rescue_s >= 0.0 && ppo.stall_rescue_s.is_finite()) {
                bail!(
                    "--stall-rescue-s {} is out of range: use 0 (off) or more seconds",
                    ppo.stall_rescue_s
                );
            }
            if !(0.0..=180.0).contains(&ppo.max_turn_deg) {
                bail!(
                    "--max-turn-deg {} is out of range: use 0 (absolute heading) to 180",
                    ppo.max_turn_deg
                );
            }
            let cfg = ppo.config(&world);
            let session = models::ppo::session::SessionConfig {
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
        Command::EvalPolicy {
            scenario,
            ckm_policy,
            a2g_policy,
            ckm,
            layouts,
            seed,
            out,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let c = eval_policies(&world, &ckm_policy, &a2g_policy, &ckm, layouts, seed)?;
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
        Command::Bench {
            scenario,
            links,
            steps,
            envs,
            seed,
            ppo_updates,
            ckm,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            models::bench::ground_truth(&world, links, seed);
            models::bench::environment(&world, envs, steps, seed)?;
            if ppo_updates > 0 {
                use models::ppo::session::TrainChannel;
                models::bench::ppo(
                    &world,
                    &[TrainChannel::A2g, TrainChannel::Ckm(ckm)],
                    ppo_updates,
                    seed,
                )?;
            }
            Ok(())
        }
    }
}

/// The held-out comparison: ckm-PPO, a2g-PPO and the heuristic planner (with the A2G model and
/// with the CKM).
fn eval_policies(
    world: &planner::scenario::World,
    ckm_policy: &std::path::Path,
    a2g_policy: &std::path::Path,
    ckm: &std::path::Path,
    layouts: usize,
    seed: u64,
) -> Result<models::ppo::compare::Comparison> {
    use models::ppo::compare::Method;
    use models::ppo::session::TrainChannel;
    use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
    anyhow::ensure!(layouts >= 1, "--layouts must be at least 1");
    let held =
        planner::layouts::held_out(world, layouts, seed).context("drawing the held-out layouts")?;
    let batch = world.scenario.env.max_gus;
    let a2g = TrainChannel::A2g.build(world, batch)?;
    let ckm_ch = TrainChannel::Ckm(ckm.to_path_buf()).build(world, batch)?;
    let params = planner::env::MissionParams::from_world(world);
    let env = world.scenario.env;
    let spec = planner::env::ObsSpec::new(env.max_gus);
    let mission = planner::policy_card::TrainedFor::of(&params, env.power_range_db);
    let policy = |path: &std::path::Path| -> Result<Box<models::ppo::compare::MakePlanner>> {
        // Loaded once up front so a bad file fails before any flying.
        inference::policy::PolicyModel::load(path, spec, &mission)
            .with_context(|| format!("loading the policy {}", path.display()))?;
        let path = path.to_path_buf();
        Ok(Box::new(move |_gus: &[nalgebra::Vector3<f64>]| {
            Ok(
                Box::new(inference::policy::PolicyModel::load(&path, spec, &mission)?)
                    as Box<dyn planner::planners::Planner>,
            )
        }))
    };
    let heuristic = |ch: std::sync::Arc<dyn planner::channel::ChannelModel>| -> Box<models::ppo::compare::MakePlanner> {
        let params = params.clone();
        Box::new(move |gus: &[nalgebra::Vector3<f64>]| {
            Ok(Box::new(HeuristicPlanner::plan(&params, gus, ch.as_ref(), HeuristicConfig::default()))
                as Box<dyn planner::planners::Planner>)
        })
    };
    let methods = vec![
        Method {
            name: "ckm-PPO".into(),
            planning: ckm_ch.clone(),
            make: policy(ckm_policy)?,
        },
        Method {
            name: "a2g-PPO".into(),
            planning: a2g.clone(),
            make: policy(a2g_policy)?,
        },
        Method {
            name: "heuristic (A2G)".into(),
            planning: a2g.clone(),
            make: heuristic(a2g.clone()),
        },
        Method {
            name: "heuristic (CKM)".into(),
            planning: ckm_ch.clone(),
            make: heuristic(ckm_ch.clone()),
        },
    ];
    models::ppo::compare::compare(world, &held, seed, &methods)
}

/// Draws a dataset with a progress bar.
fn measure(
    world: &planner::scenario::World,
    cfg: &models::dataset::DatasetConfig,
) -> Result<Vec<models::dataset::Sample>> {
    let bar = indicatif::ProgressBar::new(cfg.samples as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} samples ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message("measuring");
    let data = models::dataset::generate(world, cfg, |n| bar.set_position(n as u64))?;
    bar.finish_and_clear();
    Ok(data)
}

/// Trains `variants`, writes models, cards, report, plots and the resolved settings into `out`.
fn train_and_report(
    world: &planner::scenario::World,
    samples: &[models::dataset::Sample],
    data_path: &std::path::Path,
    variants: &[(models::ckm::Variant, models::ckm::Size)],
    cfg: &models::ckm::TrainConfig,
    out: &std::path::Path,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let toml_path = out.join("scenario.toml");
    std::fs::write(&toml_path, world.scenario.to_toml())
        .with_context(|| format!("writing {}", toml_path.display()))?;
    let settings = serde_json::json!({
        "producer": format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
        "data": data_path.display().to_string(),
        "data_sha256": models::dataset::samples_hash(samples),
        "scenario_hash": planner::export::summary::scenario_hash(&world.scenario),
        "models": variants.iter().map(|(v, s)| s.stem(*v)).collect::<Vec<_>>(),
        "train_config": cfg,
        "kriging_support": models::report::KRIGING_SUPPORT,
        "knn_k": 8,
    });
    let settings_path = out.join("settings.json");
    std::fs::write(&settings_path, serde_json::to_string_pretty(&settings)?)
        .with_context(|| format!("writing {}", settings_path.display()))?;
    let report = models::report::with_ckms(world, samples, 8, variants, cfg, out)?;
    print!("{}", models::report::write(&report, out)?);
    Ok(())
}
