//! The trained policy as a [`Planner`] (burn forward pass, for evaluation during training), and
//! a summary of one mission flown by any planner.

use burn::prelude::*;

use planner::channel::ChannelModel;
use planner::env::{EnvError, MissionEnv, PlannedLayout};
use planner::mission::ACTION_DIM;
use planner::mission::{Planner, PlannerInput, TargetRule};
use planner::policy_driver::PolicyDriver;
use planner::rollout::run_mission;

use super::config::PpoConfig;
use super::net::ActorCritic;
use super::normalize::RunningMeanStd;

/// The deterministic policy μ(normalise(obs)), its action read under `actions`
/// ([`PolicyDriver`]) as the exported policy's is onboard.
#[derive(Debug)]
pub struct BurnPolicy<'a> {
    pub net: &'a ActorCritic,
    pub obs_rms: &'a RunningMeanStd,
    pub obs_clip: f64,
    pub driver: PolicyDriver,
    pub target: TargetRule,
}

impl<'a> BurnPolicy<'a> {
    /// The policy `net` with the statistics and action reading of the run configured by `cfg`.
    pub fn new(net: &'a ActorCritic, obs_rms: &'a RunningMeanStd, cfg: &PpoConfig) -> Self {
        BurnPolicy {
            net,
            obs_rms,
            obs_clip: cfg.obs_clip,
            driver: PolicyDriver::new(cfg.actions),
            target: cfg.target,
        }
    }
}

impl Planner for BurnPolicy<'_> {
    fn name(&self) -> &str {
        "ppo"
    }

    fn rescue_steps(&self) -> u64 {
        self.driver.rescue_steps()
    }

    fn returns_home(&mut self, input: &PlannerInput<'_>) -> bool {
        self.driver.returns_home(input)
    }

    fn target_rule(&self) -> Option<TargetRule> {
        Some(self.target)
    }

    fn act(&mut self, input: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
        let mut o = input.obs.to_vec();
        self.obs_rms.normalize(&mut o, self.obs_clip);
        let d = o.len();
        let x = Tensor::<2>::from_data(TensorData::new(o, [1, d]), &Device::flex());
        let m = self.net.mean(x).into_data();
        let mut a = [0.0; ACTION_DIM];
        for (a, v) in a.iter_mut().zip(m.as_slice::<f32>().unwrap_or(&[])) {
            *a = f64::from(*v);
        }
        self.driver.act(&a, input)
    }
}

/// One mission's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// Undiscounted return (the environment's reward).
    pub ret: f64,
    /// Every payload delivered and back at the start.
    pub success: bool,
    pub time_s: f64,
    /// Share of all GUs' payload delivered.
    pub delivered_fraction: f64,
}

/// Resets `env` to `layout` and flies one mission with `planner`.
pub fn run_episode<C: ChannelModel>(
    env: &mut MissionEnv<C>,
    layout: impl Into<PlannedLayout>,
    planner: &mut dyn Planner,
) -> Result<Episode, EnvError> {
    env.reset_planned(layout.into())?;
    let log = run_mission(env, planner)?;
    let p = env.params().payload_bits;
    let n = env.gus().len().max(1) as f64;
    Ok(Episode {
        ret: log.total_reward,
        success: log.terminated,
        time_s: env.time_s(),
        delivered_fraction: env
            .delivered_bits()
            .iter()
            .map(|b| (b / p).min(1.0))
            .sum::<f64>()
            / n,
    })
}
