//! The exported PPO policy across crates: trainer (models, burn) → ONNX file with its card → the
//! onboard loader (inference, tract) → the agent's control loop.

use std::sync::Arc;

use anyhow::{Context, Result};

use agent::flavour::Flavour;
use agent::plan::fly_in_process;
use agent::policy::PolicyModel;
use agent::setup::PlannerChoice;
use models::ppo::config::PpoConfig;
use models::ppo::eval::BurnPolicy;
use models::ppo::export::{RunInfo, card, write};
use models::ppo::set_encoder::Encoder;
use models::ppo::train::Trainer;
use planner::channel::{A2gChannel, ChannelModel};
use planner::env::{EnvConfig, MissionEnv};
use planner::layouts::LayoutConfig;
use planner::mission::MissionParams;
use planner::mission::{Planner, TargetRule};
use planner::obs::ObsSpec;
use planner::policy_card::TrainedFor;
use planner::scenario::{Scenario, World};

struct Exported {
    world: World,
    dir: tempfile::TempDir,
    trainer: Trainer<A2gChannel>,
}

fn a2g(world: &World) -> A2gChannel {
    A2gChannel {
        params: world.a2g,
        carrier_hz: world.scenario.radio.carrier_hz,
    }
}

/// The networks the onboard tests fly: the flat MLP and a small set encoder.
fn encoders() -> [Encoder; 2] {
    [Encoder::Flat, Encoder::Set(vec![8, 8])]
}

/// Two short updates on the paper scenario with `encoder`, exported.
fn exported(encoder: Encoder) -> Result<Exported> {
    exported_with(encoder, TargetRule::Nearest)
}

/// [`exported`] trained with the target rule `target`.
fn exported_with(encoder: Encoder, target: TargetRule) -> Result<Exported> {
    exported_seeded(encoder, target, PpoConfig::default().seed)
}

/// [`exported_with`] trained from the seed `seed`.
fn exported_seeded(encoder: Encoder, target: TargetRule, seed: u64) -> Result<Exported> {
    let world = Scenario::paper().build()?;
    let cfg = PpoConfig {
        seed,
        total_steps: 1024,
        n_envs: 4,
        n_steps: 128,
        minibatches: 4,
        epochs: 2,
        layouts: LayoutConfig::like(&world),
        encoder,
        target,
        ..PpoConfig::default()
    };
    let ch = a2g(&world);
    let mut trainer = Trainer::new(&world, world.scenario.env, cfg, |_| ch)?;
    while !trainer.is_finished() {
        trainer.step()?;
    }
    let net = trainer.policy();
    let run = RunInfo {
        world: &world,
        env: world.scenario.env,
        ppo: trainer.config(),
        channel: "a2g".into(),
        global_steps: trainer.global_step(),
        updates: trainer.updates_done(),
        train_time_s: 0.0,
        evaluation: None,
    };
    let c = card(&net, trainer.obs_rms(), &run);
    let dir = tempfile::tempdir()?;
    write(dir.path(), "policy", &net, &c)?;
    Ok(Exported {
        world,
        dir,
        trainer,
    })
}

/// The error's text, or nothing if it loaded.
fn refusal<T, E: std::fmt::Display>(loaded: std::result::Result<T, E>) -> String {
    loaded.err().map(|e| e.to_string()).unwrap_or_default()
}

fn mission_of(world: &World) -> (ObsSpec, TrainedFor) {
    let env = world.scenario.env;
    (
        ObsSpec::new(env.max_gus),
        TrainedFor::of(&MissionParams::from_world(world), env.power_range_db),
    )
}

#[test]
fn the_onboard_policy_matches_the_trainer_and_flies_the_control_loop() -> Result<()> {
    for encoder in encoders() {
        onboard_matches_the_trainer(encoder, TargetRule::Nearest)?;
    }
    // A policy trained with the tour target flies with it: its card says so and the onboard
    // loader, the evaluation and the control loop take the rule from the card.
    onboard_matches_the_trainer(Encoder::Flat, TargetRule::Tour)
}

fn onboard_matches_the_trainer(encoder: Encoder, target: TargetRule) -> Result<()> {
    let label = format!("{} with the {} target", encoder.label(), target.name());
    let e = exported_with(encoder, target)?;
    let path = e.dir.path().join("policy.onnx");
    let (spec, mission) = mission_of(&e.world);
    let mut onboard = PolicyModel::load(&path, spec, &mission).context("loading the policy")?;
    assert_eq!(onboard.name(), "ppo-a2g");
    assert_eq!(onboard.target_rule(), Some(target), "{label}");

    // The same action from the same observations along a flight of the onboard policy, in the
    // environment as `run_mission` sets it up for the onboard policy.
    let net = e.trainer.policy();
    let mut burn = BurnPolicy::new(&net, e.trainer.obs_rms(), e.trainer.config());
    assert_eq!(burn.target_rule(), Some(target), "{label}");
    let mut env = MissionEnv::new(&e.world, a2g(&e.world), EnvConfig::default())?;
    if let Some(rule) = onboard.target_rule() {
        env.set_target_rule(rule);
    }
    assert_eq!(env.spec().target_rule(), Some(target), "{label}");
    let mut obs = vec![0.0f32; env.spec().dim()];
    let mut worst = 0.0f64;
    for _ in 0..60 {
        env.observe(&mut obs);
        let input = env.planner_input(&obs);
        let (a, b) = (onboard.act(&input), burn.act(&input));
        for (x, y) in a.iter().zip(&b) {
            worst = worst.max((x - y).abs());
        }
        if env.step(&a)?.terminated || env.is_done() {
            break;
        }
    }
    assert!(
        worst <= 1e-5,
        "{label}: worst |tract − burn| action = {worst}"
    );

    // The agent's control loop flies it (in process, virtual clock): every step used it, and the
    // supervisor kept every setpoint within V_max.
    let planning: Arc<dyn ChannelModel> = Arc::new(a2g(&e.world));
    let (_, report) = fly_in_process(
        &e.world,
        &PlannerChoice::Policy(path.clone()),
        planning,
        Flavour::Ardupilot,
    )?;
    assert_eq!(report.planner, "ppo-a2g");
    assert!(report.steps.len() > 5, "{} steps", report.steps.len());
    let v_max = e.world.limits.v_max_mps;
    for s in &report.steps {
        assert!(s.setpoint.vel_enu_mps.norm() <= v_max + 1e-6, "{s:?}");
    }
    Ok(())
}

#[test]
fn a_policy_for_another_mission_or_a_ckm_is_refused_with_the_reason() -> Result<()> {
    let e = exported(Encoder::Flat)?;
    let path = e.dir.path().join("policy.onnx");
    let (spec, mut mission) = mission_of(&e.world);
    mission.v_max_mps = 15.0;
    let err = refusal(PolicyModel::load(&path, spec, &mission));
    assert!(
        err.contains("v_max_mps = 50") && err.contains("15") && err.contains("policy.onnx"),
        "{err}"
    );
    let (_, mission) = mission_of(&e.world);
    let err = refusal(PolicyModel::load(&path, ObsSpec::new(8), &mission));
    assert!(err.contains("max_gus"), "{err}");
    // A CKM is not a policy: its card does not parse as a policy card.
    let ckm = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models/pretrained/ckm_kd_compact.onnx");
    let err = refusal(PolicyModel::load(&ckm, spec, &mission));
    assert!(
        err.contains("ckm_kd_compact") && err.contains("model card"),
        "{err}"
    );
    Ok(())
}

#[test]
fn onnxruntime_accepts_the_policy_graph_and_agrees_with_tract() -> Result<()> {
    for encoder in encoders() {
        onnxruntime_agrees(encoder)?;
    }
    Ok(())
}

fn onnxruntime_agrees(encoder: Encoder) -> Result<()> {
    let e = exported(encoder)?;
    let onnx = e.dir.path().join("policy.onnx");
    let dim = ObsSpec::new(e.world.scenario.env.max_gus).dim();
    // Observations along a flight, so every feature is in its real range.
    let mut env = MissionEnv::new(&e.world, a2g(&e.world), EnvConfig::default())?;
    let mut x = vec![];
    let mut o = vec![0.0f32; dim];
    for k in 0..16 {
        env.observe(&mut o);
        x.extend_from_slice(&o);
        env.step(&[0.5, (k as f64 * 0.1).sin(), -0.2, 0.3])?;
    }
    let n = x.len() / dim;
    let out = models::onnx::TractRunner::new(&std::fs::read(&onnx)?, &[dim], n)
        .map_err(|e| anyhow::anyhow!("{e:#}"))?
        .run(&[&x])
        .map_err(|e| anyhow::anyhow!("{e:#}"))?;
    let case = serde_json::json!({
        "inputs": { planner::policy_card::INPUT_OBS: { "shape": [n, dim], "data": x } },
        "outputs": { planner::policy_card::OUTPUT_ACTION: { "shape": [n, 4], "data": out } },
        "rtol": 1e-5,
        "atol": 1e-6,
    });
    let report =
        ckmpilot_e2e::onnx_interop(&onnx, &case, "case_policy").map_err(anyhow::Error::msg)?;
    assert_eq!(report["check_model"], "ok");
    Ok(())
}

/// What `ckmpilot demo` flies by default: the shipped ckm-PPO policy (the ensemble of three
/// training seeds) with the shipped CKM as its
/// planning channel, through the agent's control loop against the simulated autopilot, on the
/// paper scenario, with the ground truth deciding delivery. It must complete the mission.
#[test]
fn the_shipped_policy_completes_the_paper_mission_through_the_control_loop() -> Result<()> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let world = Scenario::paper().build()?;
    let planning = agent::setup::planning_channel(
        &world,
        agent::setup::PlanningChannel::Ckm,
        &root.join(agent::setup::DEFAULT_CKM),
    )?;
    let policy = root.join(agent::setup::DEFAULT_POLICY);
    let (_, report) = fly_in_process(
        &world,
        &PlannerChoice::Policy(policy),
        planning,
        Flavour::Ardupilot,
    )?;
    assert_eq!(report.planner, "ppo-ckm:ckm_kd_compact.onnx ×3");
    assert_eq!(
        report.outcome,
        agent::fly::Outcome::Completed,
        "{:?}",
        report.events
    );
    assert_eq!(report.gus_done, world.gus_enu_m.len());
    let t = report.mission_time_s.context("no mission time")?;
    assert!(t < world.scenario.mission.t_max_s, "{t} s");
    eprintln!("shipped ckm-PPO on the paper mission: {t:.0} s");
    Ok(())
}

#[test]
fn an_ensemble_flies_the_mean_of_its_members_and_refuses_members_flown_otherwise() -> Result<()> {
    let (a, b) = (
        exported_seeded(Encoder::Flat, TargetRule::Nearest, 1)?,
        exported_seeded(Encoder::Flat, TargetRule::Nearest, 2)?,
    );
    let dir = a.dir.path();
    let pa = dir.join("policy.onnx");
    let pb = b.dir.path().join("policy.onnx");
    let ensemble = |name: &str, members: &[&std::path::Path]| -> Result<std::path::PathBuf> {
        let file = dir.join(name);
        let members: Vec<_> = members.iter().map(|m| m.display().to_string()).collect();
        let json = serde_json::json!({"format": "ckmpilot-policy-ensemble", "members": members});
        std::fs::write(&file, json.to_string())?;
        Ok(file)
    };
    let (spec, mission) = mission_of(&a.world);
    let load = |p: &std::path::Path| PolicyModel::load(p, spec, &mission);
    let mut one = load(&pa)?;
    let mut other = load(&pb)?;
    let mut both = load(&ensemble("both.json", &[&pa, &pb])?)?;
    // A member named relative to the ensemble's folder, twice: the member itself.
    let mut twice = load(&ensemble(
        "twice.json",
        &[std::path::Path::new("policy.onnx"); 2],
    )?)?;
    assert_eq!(both.card(), one.card());
    let mut env = MissionEnv::new(&a.world, a2g(&a.world), EnvConfig::default())?;
    let mut obs = vec![0.0f32; env.spec().dim()];
    let mut apart = 0.0f64;
    for _ in 0..40 {
        env.observe(&mut obs);
        let (x, y) = (one.action(&obs)?, other.action(&obs)?);
        let (mean, same) = (both.action(&obs)?, twice.action(&obs)?);
        assert_eq!(same, x, "an ensemble of one policy twice is that policy");
        for k in 0..x.len() {
            assert!(
                (mean[k] - (x[k] + y[k]) / 2.0).abs() < 1e-9,
                "{mean:?} {x:?} {y:?}"
            );
            apart = apart.max((x[k] - y[k]).abs());
        }
        let input = env.planner_input(&obs);
        if env.step(&both.act(&input))?.terminated || env.is_done() {
            break;
        }
    }
    assert!(apart > 1e-3, "the two seeds' policies differ ({apart})");
    // A member flown under another rule is refused, naming the card field.
    let guarded = dir.join("guarded.onnx");
    models::ppo::export::set_stall_guard(&pa, Some(9.0), None, &guarded)?;
    let err = refusal(load(&ensemble("mixed.json", &[&pa, &guarded])?));
    assert!(
        err.contains("mixed.json") && err.contains("guarded.onnx") && err.contains("`actions`"),
        "{err}"
    );
    let refused = |json: &str| -> String {
        let file = dir.join("bad.json");
        std::fs::write(&file, json).expect("write");
        refusal(load(&file))
    };
    let err = refused(r#"{"format": "something-else", "members": ["policy.onnx"]}"#);
    assert!(
        err.contains("bad.json") && err.contains("something-else"),
        "{err}"
    );
    let err = refused(r#"{"format": "ckmpilot-policy-ensemble", "members": []}"#);
    assert!(err.contains("no members"), "{err}");
    let err = refused(r#"{"format": "ckmpilot-policy-ensemble", "members": ["missing.onnx"]}"#);
    assert!(
        err.contains("bad.json") && err.contains("missing.onnx") && err.contains("not found"),
        "{err}"
    );
    let err = refused(r#"{"format": "ckmpilot-policy-ensemble", "members": ["both.json"]}"#);
    assert!(err.contains("not an exported policy"), "{err}");
    // Absolute headings cannot be averaged across the ±180° seam.
    let mut absolute = one.card().clone();
    absolute.actions.max_turn_rad = None;
    let abs_dir = tempfile::tempdir()?;
    write(abs_dir.path(), "policy", &a.trainer.policy(), &absolute)?;
    let abs = abs_dir.path().join("policy.onnx");
    let err = refusal(load(&ensemble("absolute.json", &[&abs, &abs])?));
    assert!(
        err.contains("absolute") && err.contains("max_turn_rad"),
        "{err}"
    );
    Ok(())
}
