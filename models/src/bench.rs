//! Throughput benchmarks. Figures are printed, never asserted: timing belongs here, not in tests.

use std::time::Instant;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::StdRng};
use rayon::prelude::*;

use planner::scenario::World;

/// Ground-truth link evaluations per second on the world's site, one thread and all threads.
pub fn ground_truth(world: &World, links: usize, seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let f = world.fence;
    let uavs: Vec<Vector3<f64>> = (0..links.max(1))
        .map(|_| {
            Vector3::new(
                rng.random_range(f.min_enu_m[0]..=f.max_enu_m[0]),
                rng.random_range(f.min_enu_m[1]..=f.max_enu_m[1]),
                rng.random_range(f.min_enu_m[2]..=f.max_enu_m[2]),
            )
        })
        .collect();
    let gus = &world.gus_enu_m;
    let pair = |i: usize| (&gus[i % gus.len()], &uavs[i]);
    let truth = &world.truth;

    // Warm-up (page faults, caches) on a tenth of the links.
    let warm: f64 = (0..uavs.len() / 10)
        .map(|i| {
            let (g, u) = pair(i);
            truth.loss_db(g, u)
        })
        .sum();

    let t0 = Instant::now();
    let (mut los, mut sum) = (0usize, 0.0f64);
    for i in 0..uavs.len() {
        let (g, u) = pair(i);
        let l = truth.link(g, u);
        los += usize::from(l.los);
        sum += l.loss_db;
    }
    let single = uavs.len() as f64 / t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let par_sum: f64 = (0..uavs.len())
        .into_par_iter()
        .map(|i| {
            let (g, u) = pair(i);
            truth.loss_db(g, u)
        })
        .sum();
    let parallel = uavs.len() as f64 / t1.elapsed().as_secs_f64();

    println!("ground-truth links on scenario `{}`", world.scenario.name);
    println!(
        "  site: {} buildings, tallest {:.1} m; {} GUs; {} links (UAV uniform in the flight box)",
        world.site.buildings().len(),
        world.site.max_height_m(),
        gus.len(),
        uavs.len()
    );
    println!(
        "  LoS fraction {:.3}, mean loss {:.2} dB (checksums {:.0} {:.0})",
        los as f64 / uavs.len() as f64,
        sum / uavs.len() as f64,
        warm,
        par_sum
    );
    println!("  1 thread:  {:>12.0} links/s", single);
    println!(
        "  {} threads: {:>11.0} links/s",
        rayon::current_num_threads(),
        parallel
    );
}

/// Environment steps per second with the A2G planning channel: one environment, then `n_envs`
/// stepped together, with uniformly random actions drawn up front.
pub fn environment(world: &World, n_envs: usize, steps: usize, seed: u64) -> anyhow::Result<()> {
    use planner::env::{EnvConfig, MissionEnv};
    use planner::mission::ACTION_DIM;
    use planner::vec_env::{LayoutSampler, VecEnv, VecStep};

    let ch = world.a2g_channel();
    let mut rng = StdRng::seed_from_u64(seed);
    let n_gus = world.gus_enu_m.len();
    let actions: Vec<f64> = (0..steps.max(1) * ACTION_DIM)
        .map(|_| rng.random_range(-1.0..=1.0))
        .collect();

    let mut env = MissionEnv::new(world, ch, EnvConfig::default())?;
    let mut obs = vec![0.0f32; env.spec().dim()];
    let t0 = Instant::now();
    for a in actions.chunks(ACTION_DIM) {
        let tr = env.step(a)?;
        env.observe(&mut obs);
        if tr.terminated || tr.truncated {
            env.reset(world.gus_enu_m.clone())?;
        }
    }
    let single = (actions.len() / ACTION_DIM) as f64 / t0.elapsed().as_secs_f64();

    let gus = world.gus_enu_m.clone();
    let sampler: Box<LayoutSampler> = Box::new(move |_r: &mut StdRng| gus.clone().into());
    let envs = (0..n_envs.max(1))
        .map(|_| MissionEnv::new(world, ch, EnvConfig::default()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut venv = VecEnv::new(envs, sampler, seed)?;
    let mut vobs = vec![0.0f32; venv.len() * venv.obs_dim()];
    let mut out = VecStep::default();
    let rounds = (steps / venv.len()).max(1);
    let batch: Vec<f64> = (0..venv.len() * ACTION_DIM)
        .map(|_| rng.random_range(-1.0..=1.0))
        .collect();
    let t1 = Instant::now();
    for _ in 0..rounds {
        venv.step(&batch, &mut vobs, &mut out)?;
    }
    let vec_rate = (rounds * venv.len()) as f64 / t1.elapsed().as_secs_f64();

    println!("environment steps, A2G planning channel, {n_gus} GUs");
    println!(
        "  1 env:        {:>10.0} steps/s = {:>11.0} GU-links/s",
        single,
        single * n_gus as f64
    );
    println!(
        "  {} envs ({} threads): {:>8.0} steps/s = {:>11.0} GU-links/s",
        venv.len(),
        rayon::current_num_threads(),
        vec_rate,
        vec_rate * n_gus as f64
    );
    Ok(())
}

/// PPO training throughput: environment steps per second over `updates` whole updates (rollout +
/// optimisation, CleanRL's defaults) with each planning channel and each encoder, and the
/// update's arithmetic ([`crate::ppo::train::Trainer::update_flop`]) with the rate it ran at.
pub fn ppo(
    world: &World,
    channels: &[crate::ppo::session::TrainChannel],
    encoders: &[crate::ppo::set_encoder::Encoder],
    updates: usize,
    seed: u64,
) -> anyhow::Result<()> {
    use crate::ppo::config::PpoConfig;
    use crate::ppo::train::Trainer;
    let n = world.gus_enu_m.len();
    let d = PpoConfig::default();
    println!(
        "PPO training ({} envs × {} steps, {} minibatches × {} epochs, {} MLPs, {n} GUs)",
        d.n_envs,
        d.n_steps,
        d.minibatches,
        d.epochs,
        d.hidden
            .iter()
            .map(|w| w.to_string())
            .collect::<Vec<_>>()
            .join("-")
    );
    for ch in channels {
        for encoder in encoders {
            let cfg = PpoConfig {
                total_steps: usize::MAX / 2,
                seed,
                layouts: planner::layouts::LayoutConfig::like(world),
                encoder: encoder.clone(),
                model_error_db: ch.choice().training_model_error_db(),
                ..PpoConfig::default()
            };
            let batch = world.scenario.env.max_gus;
            let models = (0..cfg.n_envs)
                .map(|_| ch.build(world, batch))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let mut t = Trainer::new(world, world.scenario.env, cfg, |k| models[k].clone())?;
            let (mut steps, mut roll, mut upd) = (0usize, 0.0, 0.0);
            for _ in 0..updates.max(1) {
                let log = t.step()?;
                steps += t.config().batch();
                roll += log.rollout_s;
                upd += log.update_s;
            }
            let upd_s = upd / updates.max(1) as f64;
            println!(
                "  {:<28} {:<10} {:>7.0} env steps/s (rollout {:>7.0} steps/s, update {:.2} s per {} steps: {:.1} GFLOP, {:.1} GFLOP/s)",
                ch.label(),
                encoder.label(),
                steps as f64 / (roll + upd),
                steps as f64 / roll,
                upd_s,
                t.config().batch(),
                t.update_flop() / 1e9,
                t.update_flop() / 1e9 / upd_s
            );
        }
    }
    Ok(())
}
