//! The mission MDP of the paper's section III.C over any [`ChannelModel`] as the planning
//! channel: the environment state and its step (kinematics, then association and delivery by the
//! mission's rule, then the reward and termination), for training, dry runs and evaluation.
//!
//! # Step semantics
//! One step lasts `dt`. The action is mapped to physical bounds ([`map_action`]), the kinematics
//! advance the UAV ([`crate::kinematics::step`]), then the planning channel is evaluated for every
//! GU at the **new** position and held for the step: GU `i` associates (α_i = 1) iff
//! `P_T − L_i ≥ P_min` and it still needs data ([`deliver_step`]). The bandwidth is split equally
//! among the associated GUs ([`crate::service`]'s rule), and each receives
//! `min(rate·dt, remaining)` bits. The reward is [`crate::reward::step_reward`].
//!
//! # Planning and delivery channels
//! The planning channel `C` is what the UAV believes: it fills the observation (received power,
//! loss). By default it also decides what is delivered, as in training. For an honest dry run or
//! evaluation, [`MissionEnv::with_delivery_channel`] makes another channel (the ground truth)
//! decide association and delivery while the observation still comes from `C`; delivered bits
//! are fed back as the base station would learn them from acknowledgements.
//!
//! # Termination
//! Success: [`crate::mission::mission_complete`] (every GU finished, the UAV within
//! `return_radius_m` of the start). Time-out (truncation): `t ≥ T_max`.
//!
//! # Learned policies ([`PolicyActions`])
//! A policy's action is read the planner way (absolute heading; the policy flies home itself)
//! unless the environment is built [`MissionEnv::with_policy_actions`]: then a1 turns the heading
//! relative to the current one, and with `auto_return` the episode ends once every payload is in
//! (with `early_return_margin_db`, once the planning channel predicts that the flight home delivers the
//! rest, which is credited: [`crate::homeward`]), charged the shortest return time, because a
//! fixed rule flies the return leg ([`PolicyDriver`] in evaluation, the onboard controller in
//! flight).

use nalgebra::Vector3;

use crate::a2g::elevation_deg;
use crate::channel::ChannelModel;
use crate::kinematics::{UavState, min_travel_time_s};
use crate::mission::{
    ACTION_DIM, MissionParams, PhysicalAction, PlannerInput, StopPlan, Target, TargetRule, Visits,
    all_gus_finished, deliver_step, fly_action, gu_finished, is_home, remaining_bits, target_gu,
};
use crate::obs::{ObsInput, ObsSpec, build_observation};
use crate::policy_actions::PolicyActions;
use crate::policy_driver::PolicyDriver;
use crate::reward::{RewardTerms, potential, step_reward};
use crate::seed::splitmix64;
use crate::shadowing::ShadowingField;
use crate::tour::visits_for;

mod config;
pub use config::{EnvConfig, ModelError};

/// What one step did, beyond the observation.
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    pub action: PhysicalAction,
    /// Bits delivered to each GU this step.
    pub delivered_bits: Vec<f64>,
    pub associated: Vec<bool>,
    pub fence_contact: bool,
    pub flown_vel_enu_mps: Vector3<f64>,
}

/// The result of [`MissionEnv::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub reward: f64,
    /// Success: every payload delivered and back at the start.
    pub terminated: bool,
    /// T_max reached first.
    pub truncated: bool,
    pub info: StepInfo,
}

/// The environment over the planning channel `C`.
#[derive(Clone)]
pub struct MissionEnv<C> {
    params: MissionParams,
    cfg: EnvConfig,
    spec: ObsSpec,
    channel: C,
    /// Decides association and delivery when set; else `channel` does.
    delivery: Option<std::sync::Arc<dyn ChannelModel>>,
    delivery_loss_db: Vec<f64>,
    /// Set in training: the planning channel's error ([`ModelError`]), its field for this
    /// episode, and the episodes drawn so far.
    model_error: Option<(ModelError, ShadowingField, u64)>,
    /// Set in training: how the policy's actions are read ([`PolicyActions`]), with the
    /// stall guard's state.
    policy_actions: Option<PolicyDriver>,
    /// What the target rule picks the target by, planned at reset ([`target_gu`]).
    visits: Visits,
    /// The stops target's plan is missing: it comes with the layout ([`Self::reset_planned`]),
    /// and stepping without it is an error.
    unplanned: bool,
    gus: Vec<Vector3<f64>>,
    state: UavState,
    t_s: f64,
    delivered: Vec<f64>,
    /// When each GU last received data, s (0 until it has).
    last_progress_s: Vec<f64>,
    loss_db: Vec<f64>,
    associated: Vec<bool>,
    last_tx_dbm: f64,
    done: bool,
}

impl<C: ChannelModel> MissionEnv<C> {
    /// A new environment for the mission `params` with these GUs, already reset; more GUs than
    /// `cfg.max_gus` is an error. (`MissionEnv::new` builds one from a scenario's world.)
    pub fn with_params(
        params: MissionParams,
        gus_enu_m: Vec<Vector3<f64>>,
        channel: C,
        cfg: EnvConfig,
    ) -> Result<Self, EnvError> {
        let start = params.start_enu_m;
        let p_max_dbm = params.p_max_dbm;
        let mut env = MissionEnv {
            params,
            cfg,
            spec: ObsSpec::new(cfg.max_gus),
            channel,
            delivery: None,
            delivery_loss_db: vec![],
            policy_actions: None,
            model_error: None,
            visits: Visits::Nearest,
            unplanned: false,
            gus: vec![],
            state: UavState::at_rest(start),
            t_s: 0.0,
            delivered: vec![],
            last_progress_s: vec![],
            loss_db: vec![],
            associated: vec![],
            last_tx_dbm: p_max_dbm,
            done: false,
        };
        env.reset(gus_enu_m)?;
        Ok(env)
    }

    /// Lets `delivery` (typically the ground truth) decide association and delivery; the
    /// observation keeps coming from the planning channel.
    pub fn with_delivery_channel(mut self, delivery: std::sync::Arc<dyn ChannelModel>) -> Self {
        self.delivery = Some(delivery);
        self
    }

    /// Reads every action as a policy action under `pa` (training): relative heading, and with
    /// `pa.auto_return` success as soon as every payload is in.
    pub fn with_policy_actions(mut self, pa: PolicyActions) -> Self {
        self.policy_actions = Some(PolicyDriver::new(pa));
        self
    }

    /// Picks the target (shaping, observation, stall guard) by `rule`; with
    /// [`TargetRule::Tour`] the tour through the GUs is planned now and at every reset
    /// ([`visits_for`]). [`TargetRule::Stops`] needs the closed tour's stop plan, which this
    /// module cannot make: it comes with each layout ([`Self::reset_planned`], or
    /// [`Self::set_visits`]) and until then stepping is an error.
    pub fn with_target_rule(mut self, rule: TargetRule) -> Self {
        self.set_target_rule(rule);
        self
    }

    /// [`Self::with_target_rule`] in place (the observation's version follows the rule).
    pub fn set_target_rule(&mut self, rule: TargetRule) {
        self.spec = ObsSpec::with_target(self.cfg.max_gus, rule);
        self.plan_visits();
    }

    /// The target rule, as the observation's version names it.
    pub fn target_rule(&self) -> TargetRule {
        self.spec.target_rule().unwrap_or_default()
    }

    /// What the target rule picks the target by, planned at the last reset.
    pub fn visits(&self) -> &Visits {
        &self.visits
    }

    fn plan_visits(&mut self) {
        match visits_for(self.target_rule(), &self.params, &self.gus) {
            Some(v) => {
                self.visits = v;
                self.unplanned = false;
            }
            None => {
                self.visits = Visits::Stops(StopPlan::default());
                self.unplanned = true;
            }
        }
    }

    /// Makes `visits` (planned for the current GUs) what the target is picked by, and the
    /// observation's version that of their rule.
    pub fn set_visits(&mut self, visits: Visits) -> Result<(), EnvError> {
        if !visits.fits(self.gus.len()) {
            return Err(EnvError::Visits {
                rule: visits.rule().name(),
                gus: self.gus.len(),
            });
        }
        self.spec = ObsSpec::with_target(self.cfg.max_gus, visits.rule());
        self.visits = visits;
        self.unplanned = false;
        Ok(())
    }

    /// [`Self::reset`] to the layout's GUs; when its plan comes with it (a pool of pre-planned
    /// layouts, [`PlannedLayout`]), the target follows that plan and its rule ([`Self::set_visits`]).
    pub fn reset_planned(&mut self, layout: PlannedLayout) -> Result<(), EnvError> {
        let PlannedLayout { gus_enu_m, visits } = layout;
        let Some(visits) = visits else {
            return self.reset(gus_enu_m);
        };
        self.reset_gus(gus_enu_m)?;
        self.unplanned = true;
        self.set_visits(visits)
    }

    /// Lets the planning channel plus `err` decide delivery (training; ignored when a delivery
    /// channel is set). Takes effect from the next reset.
    pub fn with_model_error(mut self, err: ModelError) -> Self {
        let field = ShadowingField::new(
            err.seed,
            ModelError::FEATURES,
            err.decorrelation_gu_m,
            err.decorrelation_uav_m,
        );
        self.model_error = Some((err, field, 0));
        self
    }

    /// Name of the channel that decides delivery.
    pub fn delivery_channel_name(&self) -> &str {
        match &self.delivery {
            Some(d) => d.name(),
            None => self.channel.name(),
        }
    }

    pub fn channel(&self) -> &C {
        &self.channel
    }

    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// Which GUs were associated in the last step.
    pub fn associated(&self) -> &[bool] {
        &self.associated
    }

    pub fn spec(&self) -> ObsSpec {
        self.spec
    }

    pub fn params(&self) -> &MissionParams {
        &self.params
    }

    pub fn state(&self) -> &UavState {
        &self.state
    }

    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    pub fn gus(&self) -> &[Vector3<f64>] {
        &self.gus
    }

    pub fn delivered_bits(&self) -> &[f64] {
        &self.delivered
    }

    /// What a planner sees now, with `obs` the observation ([`Self::observe`]).
    pub fn planner_input<'a>(&'a self, obs: &'a [f32]) -> PlannerInput<'a> {
        PlannerInput {
            obs,
            state: &self.state,
            t_s: self.t_s,
            gus_enu_m: &self.gus,
            delivered_bits: &self.delivered,
            params: &self.params,
            commanded_vel_enu_mps: None,
            visits: &self.visits,
            way_home: Some((&self.channel, self.cfg.return_radius_m)),
        }
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// How many GUs have their whole payload ([`gu_finished`]).
    pub fn gus_finished(&self) -> usize {
        let payload = self.params.payload_bits;
        self.delivered
            .iter()
            .filter(|b| gu_finished(**b, payload))
            .count()
    }

    /// Starts a new episode at the start point, at rest, with these GUs. Under the stops target
    /// ([`TargetRule::Stops`]) the layout must come with its plan ([`Self::reset_planned`]).
    pub fn reset(&mut self, gus: Vec<Vector3<f64>>) -> Result<(), EnvError> {
        self.reset_gus(gus)?;
        self.plan_visits();
        if self.unplanned {
            return Err(EnvError::Unplanned);
        }
        Ok(())
    }

    /// [`Self::reset`] without planning the visits.
    fn reset_gus(&mut self, gus: Vec<Vector3<f64>>) -> Result<(), EnvError> {
        if gus.is_empty() || gus.len() > self.cfg.max_gus {
            return Err(EnvError::GuCount {
                got: gus.len(),
                max: self.cfg.max_gus,
            });
        }
        self.state = UavState::at_rest(self.params.start_enu_m);
        self.t_s = 0.0;
        self.delivered = vec![0.0; gus.len()];
        self.last_progress_s = vec![0.0; gus.len()];
        self.loss_db = vec![0.0; gus.len()];
        self.delivery_loss_db = vec![0.0; gus.len()];
        self.associated = vec![false; gus.len()];
        self.gus = gus;
        self.last_tx_dbm = self.params.p_max_dbm;
        self.done = false;
        if let Some((err, field, episodes)) = &mut self.model_error {
            *episodes += 1;
            *field = ShadowingField::new(
                splitmix64(err.seed ^ splitmix64(*episodes)),
                ModelError::FEATURES,
                err.decorrelation_gu_m,
                err.decorrelation_uav_m,
            );
        }
        self.channel
            .loss_db_batch(&self.state.pos_enu_m, &self.gus, &mut self.loss_db);
        Ok(())
    }

    fn remaining(&self, i: usize) -> f64 {
        remaining_bits(self.delivered[i], self.params.payload_bits)
    }

    /// The target ([`target_gu`]).
    fn target(&self) -> Option<Target> {
        target_gu(
            &self.state.pos_enu_m,
            &self.gus,
            &self.delivered,
            self.params.payload_bits,
            &self.visits,
        )
    }

    /// Φ(s) ([`potential`]) to the shaping target ([`Self::target`]), or the start once every
    /// GU is finished.
    fn potential(&self, target: Option<Target>) -> f64 {
        let d = match target {
            Some(t) => t.horizontal_m,
            None => (self.state.pos_enu_m - self.params.start_enu_m).norm(),
        };
        let unfinished = self.gus.len() - self.gus_finished();
        potential(&self.cfg.reward, unfinished, d, self.params.side_m())
    }

    /// Applies one action (in [−1, 1]^4). Stepping a finished episode is an error.
    pub fn step(&mut self, action: &[f64]) -> Result<Transition, EnvError> {
        if self.done {
            return Err(EnvError::Finished);
        }
        if self.unplanned {
            return Err(EnvError::Unplanned);
        }
        let p = &self.params;
        let w = self.cfg.reward;
        let mut a = [0.0; ACTION_DIM];
        for (a, v) in a.iter_mut().zip(action) {
            *a = *v;
        }
        // The driver is taken out while it reads the environment's own planner input.
        let action = match self.policy_actions.take() {
            Some(mut driver) => {
                let act = driver.act(&a, &self.planner_input(&[]));
                self.policy_actions = Some(driver);
                act
            }
            None => a,
        };
        let phi_before = self.potential(self.target());
        let (act, out) = fly_action(&self.state, &action, p, self.cfg.power_range_db);
        self.state = out.state;
        self.t_s += p.dt_s;
        self.last_tx_dbm = act.tx_power_dbm;
        self.channel
            .loss_db_batch(&self.state.pos_enu_m, &self.gus, &mut self.loss_db);
        let delivery_loss = match (&self.delivery, &self.model_error) {
            (Some(d), _) => {
                d.loss_db_batch(&self.state.pos_enu_m, &self.gus, &mut self.delivery_loss_db);
                &self.delivery_loss_db
            }
            (None, Some((err, field, _))) => {
                for ((d, l), g) in self
                    .delivery_loss_db
                    .iter_mut()
                    .zip(&self.loss_db)
                    .zip(&self.gus)
                {
                    *d = l + err.sigma_db * field.value(g, &self.state.pos_enu_m);
                }
                &self.delivery_loss_db
            }
            (None, None) => &self.loss_db,
        };

        let (associated, delivered_now) =
            deliver_step(p, act.tx_power_dbm, delivery_loss, &self.delivered);
        let n = self.gus.len();
        for ((d, b), last) in self
            .delivered
            .iter_mut()
            .zip(&delivered_now)
            .zip(&mut self.last_progress_s)
        {
            *d += b;
            if *b > 0.0 {
                *last = self.t_s;
            }
        }
        self.associated = associated.clone();

        let pos = self.state.pos_enu_m;
        self.visits.advance(&pos, &self.delivered, p.payload_bits);
        let target = self.target();
        let low_elevation = target
            .is_some_and(|t| elevation_deg(&pos, &self.gus[t.gu]) < w.elevation_threshold_deg);
        let all = all_gus_finished(&self.delivered, p.payload_bits);
        let home = is_home(&pos, &p.start_enu_m, self.cfg.return_radius_m);
        // With the return left to a fixed rule, the episode ends where that rule takes over.
        let hand_over = self
            .policy_actions
            .as_ref()
            .is_some_and(|d| d.actions().returns_home(&self.planner_input(&[])));
        let terminated = (all && home) || hand_over;
        // An early hand-over leaves data to the way home: credit it as delivered there.
        let credited_bits = if terminated && !all {
            (0..n).map(|i| self.remaining(i)).sum::<f64>()
        } else {
            0.0
        };
        let truncated = !terminated && self.t_s >= p.t_max_s - 1e-9;
        // Φ = 0 in the success state, so the completion bonus is the whole reward for finishing.
        let phi_after = if terminated {
            0.0
        } else {
            self.potential(target)
        };
        // With the return left to `fly_towards`, its shortest time is charged at termination.
        let return_s = if terminated && !home {
            min_travel_time_s(
                (pos - p.start_enu_m).norm() - self.cfg.return_radius_m,
                p.limits.v_max_mps,
                p.limits.a_max_mps2,
            )
        } else {
            0.0
        };
        let reward = step_reward(
            &w,
            &RewardTerms {
                dt_s: p.dt_s,
                fence_contact: out.fence_contact,
                delivered_bits: delivered_now.iter().sum::<f64>() + credited_bits,
                payload_bits: p.payload_bits,
                low_elevation,
                phi_before,
                phi_after,
                terminated,
                return_s,
                t_s: self.t_s,
                t_max_s: p.t_max_s,
                truncated,
                missing_share: (0..n).map(|i| self.remaining(i)).sum::<f64>()
                    / (n as f64 * p.payload_bits),
                complete_but_away: all && !home,
            },
        );
        self.done = terminated || truncated;
        Ok(Transition {
            reward,
            terminated,
            truncated,
            info: StepInfo {
                action: act,
                delivered_bits: delivered_now,
                associated,
                fence_contact: out.fence_contact,
                flown_vel_enu_mps: out.flown_vel_enu_mps,
            },
        })
    }

    /// Writes the observation ([`ObsSpec::layout`]) into `out` (`out.len() == spec().dim()`).
    pub fn observe(&self, out: &mut [f32]) {
        build_observation(
            &ObsInput {
                spec: self.spec,
                params: &self.params,
                state: &self.state,
                t_s: self.t_s,
                gus_enu_m: &self.gus,
                delivered_bits: &self.delivered,
                last_progress_s: &self.last_progress_s,
                loss_db: &self.loss_db,
                associated: &self.associated,
                last_tx_dbm: self.last_tx_dbm,
                visits: &self.visits,
            },
            out,
        );
    }
}

impl<C> std::fmt::Debug for MissionEnv<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MissionEnv")
            .field("t_s", &self.t_s)
            .field("state", &self.state)
            .field("delivered", &self.delivered)
            .field("done", &self.done)
            .finish_non_exhaustive()
    }
}

/// Misuse of the environment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvError {
    #[error("{got} GUs do not fit the observation's {max} slots (need 1 to {max})")]
    GuCount { got: usize, max: usize },
    #[error("the episode is over: reset the environment before stepping it again")]
    Finished,
    #[error(
        "the stops target needs the closed tour's stop plan for each layout: reset with a \
         planned layout (a stop pool, `ckmpilot-train plan-stops`)"
    )]
    Unplanned,
    #[error("a {rule} target plan that does not fit this layout's {gus} GUs")]
    Visits { rule: &'static str, gus: usize },
    #[error(
        "an earlier step or reset of the vector environment failed part-way: reset every \
         environment before stepping again"
    )]
    Broken,
}

/// A layout with, when its target rule needs a plan the environment cannot make itself (the
/// stops target), that plan.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlannedLayout {
    pub gus_enu_m: Vec<Vector3<f64>>,
    pub visits: Option<Visits>,
}

impl From<Vec<Vector3<f64>>> for PlannedLayout {
    fn from(gus_enu_m: Vec<Vector3<f64>>) -> Self {
        PlannedLayout {
            gus_enu_m,
            visits: None,
        }
    }
}

#[cfg(test)]
mod tests;
