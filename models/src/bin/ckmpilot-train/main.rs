//! `ckmpilot-train`: offline work — datasets, baselines, CKM training and ONNX export, the
//! shipped default models, PPO policy training and evaluation, benchmarks.
//!
//! # Layout
//! One file per subcommand, each with its arguments (clap derive) and a `run` that calls the
//! `models` library; defaults come from the library's `Default` impls.
//! - [`dataset`]: `dataset` (and the progress bar of every dataset draw).
//! - [`train_ckm`]: `train-ckm` (and the CKM training settings and report shared with `pretrain`).
//! - [`pretrain`]: `pretrain`, the shipped default CKMs.
//! - [`baselines`]: the `baselines` subcommand.
//! - [`train_policy`]: `train-policy` (the PPO settings).
//! - [`eval_policy`]: `eval-policy`, the held-out comparison.
//! - [`wgan`]: `wgan` (train, export and judge a generator) and `generate` (from its ONNX).
//! - [`augment_study`]: the `augment-study` subcommand.
//! - [`bench`]: the `bench` subcommand.
//! - [`set_early_return`]: `set-early-return`, the early return of an exported policy.
//! - [`set_stall_guard`]: `set-stall-guard`, the stall guard of an exported policy.
//! - [`policy_copy`]: the arguments and the report the `set-*` commands share.
//! - [`plan_stops`]: `plan-stops`, the stops target's pool of planned training layouts.
//! - [`world`]: the scenario every subcommand runs on.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod augment_study;
mod baselines;
mod bench;
mod dataset;
mod eval_policy;
mod plan_stops;
mod policy_copy;
mod pretrain;
mod quality;
mod reproduce;
mod rollout;
mod set_early_return;
mod set_stall_guard;
mod train_ckm;
mod train_policy;
mod wgan;
mod world;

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
    Dataset(dataset::DatasetArgs),
    /// Train CKM networks on a dataset's train split (early stopping on val), score them with the
    /// baselines on the test split, export each as ONNX with its model card, and write
    /// report.json, report.md, radar.svg, learning curves (curves_<variant>.csv, curves.svg)
    /// and the resolved settings (settings.json, scenario.toml) into `--out`.
    TrainCkm(train_ckm::TrainCkmArgs),
    /// Produce the shipped default CKMs: draw the paper dataset (measurement flights), train the
    /// basic, KF and KD networks at the paper's widths and the compact KD network flown onboard,
    /// score them with the baselines, and write `ckm_<variant>[_compact].onnx` + model cards, report.{json,md}, radar.svg, curves.svg and the
    /// resolved settings into `--out`. The dataset CSV goes to `--work`.
    Pretrain(pretrain::PretrainArgs),
    /// Fit and score the CKM baselines (A2G preset, A2G least-squares fit, kNN, ordinary Kriging) on a dataset's
    /// train/test split; writes report.json and report.md into `--out`.
    Baselines(baselines::BaselinesArgs),
    /// Train a PPO trajectory policy (Gaussian actor-critic, burn) over random GU layouts of the
    /// scenario with the given planning channel, and write into `--out`: train_log.csv
    /// (CleanRL's metric names), validation.json, learning_curve.svg, checkpoint/ (resume with
    /// `--resume`), policy.onnx + policy.json (the deterministic policy with its card) and the
    /// resolved settings (settings.json, scenario.toml).
    TrainPolicy(train_policy::TrainPolicyArgs),
    /// Evaluate policies against the heuristic planner on held-out GU layouts of the scenario
    /// (never seen in training), scored under the ground truth (or, with `--judge planning`,
    /// under each method's own planning channel); writes eval.json and eval.md.
    EvalPolicy(eval_policy::EvalPolicyArgs),
    /// Judge one channel dataset against another (synthetic against real): KSComplement per
    /// column, CorrelationSimilarity, a logistic detection score, and the RMSE of the synthetic
    /// gains against the scenario's ground truth at their positions.
    Quality(quality::QualityArgs),
    /// Train a WGAN on a dataset's train split (the paper's Algorithm 1 by default), export the
    /// generator to ONNX with its card, and write samples and their quality report.
    Wgan(wgan::WganArgs),
    /// Write samples of an exported generator (through tract) as a dataset CSV.
    Generate(wgan::GenerateArgs),
    /// Does augmentation help the CKMs? Real-only vs real + WGAN / jitter / A2G links over data
    /// budgets and seeds (test MSE mean ± std, relative reduction, a plot and a conclusion).
    AugmentStudy(augment_study::AugmentStudyArgs),
    /// Reproduce the paper's Table I (los-BCD, los-BCD-loose, los-PPO, KDCKM-PPO beside the
    /// heuristics and the truth oracle, on the paper layout and as mean ± std over held-out
    /// layouts, scored under the ground truth, with the paper's numbers beside), Fig. 6 and the
    /// CKM table and radar chart; writes report.md and report.json into `--out`.
    Reproduce(reproduce::ReproduceArgs),
    /// Print throughput figures: ground-truth link evaluations per second on a scenario's site,
    /// environment steps per second (one and many environments, A2G channel), and PPO training
    /// throughput (environment steps per second, A2G and CKM channels).
    Bench(bench::BenchArgs),
    /// Fly a fixed action sequence (a JSON list) through the training environment (environment
    /// 0 of `train-policy` with the same seed: its layouts, model error and action reading) and
    /// write every step (observation, reward, terminated, truncated) as JSON lines.
    Rollout(rollout::RolloutArgs),
    /// Copy an exported policy with the early return at another margin (or off): a rule the
    /// runner applies in flight and the network never sees, so the graph and its weights are
    /// untouched; the card's held-out evaluation is dropped, its provenance kept.
    SetEarlyReturn(set_early_return::SetEarlyReturnArgs),
    /// Copy an exported policy with another stall guard (or none): like the early return, a
    /// rule of the runner's that the network never sees; the card's held-out evaluation is
    /// dropped, its provenance kept.
    SetStallGuard(set_stall_guard::SetStallGuardArgs),
    /// Plan the stops target's training layouts ahead: random layouts of the scenario, each
    /// with the closed tour's stops planned with the channel, written as one JSON pool for
    /// `train-policy --target stops --stop-pool`.
    PlanStops(plan_stops::PlanStopsArgs),
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Dataset(args) => dataset::run(args),
        Command::TrainCkm(args) => train_ckm::run(args),
        Command::Pretrain(args) => pretrain::run(args),
        Command::Baselines(args) => baselines::run(args),
        Command::TrainPolicy(args) => train_policy::run(args),
        Command::EvalPolicy(args) => eval_policy::run(args),
        Command::Reproduce(args) => reproduce::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Rollout(args) => rollout::run(args),
        Command::SetEarlyReturn(args) => set_early_return::run(args),
        Command::SetStallGuard(args) => set_stall_guard::run(args),
        Command::PlanStops(args) => plan_stops::run(args),
        Command::Quality(args) => quality::run(args),
        Command::Wgan(args) => wgan::run(args),
        Command::Generate(args) => wgan::run_generate(args),
        Command::AugmentStudy(args) => augment_study::run(args),
    }
}
