//! The mission MDP of the paper's section III.C: observation, action, association, delivery,
//! reward and termination, over any [`ChannelModel`] as the planning channel.
//!
//! # Step semantics
//! One step lasts `dt`. The action is mapped to physical bounds ([`map_action`]), the kinematics
//! advance the UAV ([`crate::kinematics::step`]), then the planning channel is evaluated for every
//! GU at the **new** position and held for the step: GU `i` associates (α_i = 1) iff
//! `P_T − L_i ≥ P_min` and it still needs data. The bandwidth is split equally among the
//! associated GUs ([`crate::service`]'s rule), and each receives `min(rate·dt, remaining)` bits.
//!
//! # Planning and delivery channels
//! The planning channel `C` is what the UAV believes: it fills the observation (received power,
//! loss). By default it also decides what is delivered, as in training. For an honest dry run or
//! evaluation, [`MissionEnv::with_delivery_channel`] makes another channel (the ground truth)
//! decide association and delivery while the observation still comes from `C`; delivered bits
//! are fed back as the base station would learn them from acknowledgements.
//!
//! # Termination
//! Success: every GU has its payload and the UAV is within `return_radius_m` of the start.
//! Time-out (truncation): `t ≥ T_max`.
//!
//! # Learned policies ([`PolicyActions`])
//! A policy's action is read the planner way (absolute heading; the policy flies home itself)
//! unless the environment is built [`MissionEnv::with_policy_actions`]: then a1 turns the heading
//! relative to the current one, and with `auto_return` the episode ends once every payload is in,
//! charged the shortest return time, because a fixed rule flies the return leg
//! ([`crate::planners::PolicyDriver`] in evaluation, the onboard controller in flight).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

use crate::a2g::{elevation_deg, received_power_dbm};
use crate::channel::ChannelModel;
use crate::kinematics::{
    FlightBox, KinematicCommand, KinematicLimits, UavState, min_travel_time_s, step, wrap_pi,
};
use crate::planners::{PlannerInput, PolicyDriver, max_approach_speed_mps};
use crate::scenario::World;
use crate::seed::splitmix64;
use crate::service::equal_share_rate_bps;
use crate::shadowing::ShadowingField;

/// Version of the observation layout; bump it whenever [`ObsSpec::layout`] changes, since exported
/// policies bake the layout in.
pub const OBS_SPEC_VERSION: u32 = 2;

/// Action dimensions: target speed, heading, pitch, transmit power, each in [−1, 1].
pub const ACTION_DIM: usize = 4;

/// The fixed-size observation layout: UAV features, then `max_gus` blocks of GU features (a
/// block is all zeros, mask included, for an absent GU).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObsSpec {
    pub version: u32,
    pub max_gus: usize,
}

/// One observation feature: its name and how it was scaled.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FeatureDoc {
    pub name: String,
    pub scaling: &'static str,
}

impl ObsSpec {
    pub const UAV_FEATURES: usize = 18;
    /// Scale of the `target_idle` feature, s.
    pub const IDLE_SCALE_S: f64 = 10.0;
    pub const GU_FEATURES: usize = 8;

    pub fn new(max_gus: usize) -> Self {
        ObsSpec {
            version: OBS_SPEC_VERSION,
            max_gus,
        }
    }

    pub fn dim(&self) -> usize {
        Self::UAV_FEATURES + self.max_gus * Self::GU_FEATURES
    }

    /// Every feature in order, with its scaling (X: area side, H: H_max − H_min).
    pub fn layout(&self) -> Vec<FeatureDoc> {
        let f = |name: &str, scaling: &'static str| FeatureDoc {
            name: name.to_owned(),
            scaling,
        };
        let mut v = vec![
            f("uav_x", "x / X"),
            f("uav_y", "y / X"),
            f("uav_z", "(z − H_min) / H"),
            f("uav_speed", "V / V_max"),
            f("uav_heading_sin", "sin ψ"),
            f("uav_heading_cos", "cos ψ"),
            f("uav_pitch", "θ / (π/2)"),
            f("time_used", "t / T_max"),
            f("dist_to_start", "|q − q0| / X"),
            f("fraction_done", "GUs complete / GUs present"),
            // The shaping target (nearest unfinished GU, else the start) in the heading frame:
            // what a relative-heading policy steers by, without learning atan2 and its ±π seam.
            f("target_fwd", "along the heading / X"),
            f("target_left", "left of the heading / X"),
            f("target_dz", "(z_target − z) / H_max"),
            f("target_rx_margin", "as gu_rx_margin, 0 for the start"),
            f("target_remaining", "remaining / payload, 0 for the start"),
            // Without it a deterministic policy has no way to notice that it has been waiting
            // where the model promised a link the real channel does not give.
            f(
                "target_idle",
                "min(1, s since the target last received data / 10 s), 0 for the start",
            ),
            f("start_fwd", "along the heading / X"),
            f("start_left", "left of the heading / X"),
        ];
        for i in 0..self.max_gus {
            v.extend([
                f(&format!("gu{i}_dx"), "(x_i − x) / X"),
                f(&format!("gu{i}_dy"), "(y_i − y) / X"),
                f(&format!("gu{i}_dz"), "(z_i − z) / H_max"),
                f(
                    &format!("gu{i}_rx_margin"),
                    "(P_r,i − P_min) / 40 dB, P_r at the last P_T",
                ),
                f(&format!("gu{i}_loss"), "(L_i − 100 dB) / 20 dB"),
                f(&format!("gu{i}_remaining"), "remaining / payload"),
                f(&format!("gu{i}_associated"), "α_i ∈ {0, 1}"),
                f(&format!("gu{i}_mask"), "1 if the GU exists"),
            ]);
        }
        v
    }
}

/// Reward weights (all per the documented unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    /// r1: cost of each second spent (the objective is time), per s.
    pub time_per_s: f64,
    /// r1: cost of a step that hits the geofence.
    pub fence_contact: f64,
    /// r2: reward for delivering one whole payload (proportional to the bits delivered).
    pub data_per_payload: f64,
    /// r3: early-completion bonus, scaled by the unused fraction of T_max.
    pub completion_bonus: f64,
    /// r4: time-out penalty, scaled by the fraction of all payload still missing (plus the same
    /// again if the payload is complete but the UAV is not back).
    pub timeout_penalty: f64,
    /// Penalty per second while the elevation angle to the nearest unfinished GU is below
    /// `elevation_threshold_deg` (the paper's elevation penalty: low angles mean NLoS).
    pub low_elevation_per_s: f64,
    pub elevation_threshold_deg: f64,
    /// Potential-based shaping `γΦ(s') − Φ(s)` with
    /// `Φ = −(per_gu · unfinished GUs + distance / X)`: distance to the nearest unfinished GU
    /// while serving, to the start once every GU is complete (the return leg); Φ = 0 at success.
    pub shaping: f64,
    /// Φ's term per unfinished GU. It must exceed the largest jump in distance when the target
    /// switches (√2: the box's diagonal over X), or finishing a GU would *lower* Φ and a policy
    /// learns to leave the last bits of each payload undelivered.
    pub shaping_per_gu: f64,
    /// Discount used by the shaping term (match the learner's γ to keep it policy-invariant).
    pub gamma: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            time_per_s: 0.03,
            fence_contact: 0.05,
            data_per_payload: 1.0,
            completion_bonus: 5.0,
            timeout_penalty: 5.0,
            low_elevation_per_s: 0.005,
            elevation_threshold_deg: 30.0,
            shaping: 1.0,
            shaping_per_gu: 1.5,
            gamma: 0.99,
        }
    }
}

/// Environment settings beyond the scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// GU slots in the observation.
    pub max_gus: usize,
    /// Distance from the start that counts as back, m.
    pub return_radius_m: f64,
    /// Lowest transmit power an action can ask for, dB below P_max.
    pub power_range_db: f64,
    pub reward: RewardWeights,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            max_gus: 16,
            return_radius_m: 25.0,
            power_range_db: 30.0,
            reward: RewardWeights::default(),
        }
    }
}

/// How a learned policy's action is read and what is left to a fixed rule; recorded in the
/// policy card, applied by the training environment ([`MissionEnv::with_policy_actions`]) and
/// by [`crate::planners::PolicyDriver`] wherever the policy flies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyActions {
    /// `Some(Δ)`: a1 turns the heading by `a1·Δ` from the current one per step (a bounded turn
    /// rate, and no ±π seam in what the network must output); `None`: a1 is the absolute heading.
    pub max_turn_rad: Option<f64>,
    /// Once every payload is in, the return is flown by [`crate::planners::fly_towards`], not by
    /// the policy; training episodes end there, charged the shortest return time.
    pub auto_return: bool,
    /// Cap the commanded velocity per axis so the UAV can still brake within a_max before each
    /// wall of the flight box, and slide along a wall it is at (a stop at the wall would change
    /// the flown speed faster than a_max, which the evaluation counts as a violation).
    #[serde(default)]
    pub fence_braking: bool,
    /// A deadlock breaker ([`crate::planners::StallGuard`]): after this long slower than
    /// V_max/5 without data to the target GU, fly to the point above it at H_min (a vertical path
    /// from a street is never blocked) until it receives data again. A deterministic policy can
    /// otherwise wait for ever where its channel model promised a link the real one does not give.
    #[serde(default)]
    pub stall_rescue_s: Option<f64>,
}

impl Default for PolicyActions {
    fn default() -> Self {
        PolicyActions {
            max_turn_rad: Some(std::f64::consts::FRAC_PI_4),
            auto_return: true,
            fence_braking: true,
            stall_rescue_s: Some(5.0),
        }
    }
}

impl PolicyActions {
    /// The planner trait's own reading: absolute heading, the policy flies home.
    pub const PLANNER: PolicyActions = PolicyActions {
        max_turn_rad: None,
        auto_return: false,
        fence_braking: false,
        stall_rescue_s: None,
    };

    /// The policy action `a` as a planner action (absolute heading) from `state`.
    pub fn to_planner_action(
        &self,
        a: &[f64; ACTION_DIM],
        state: &UavState,
        p: &MissionParams,
    ) -> [f64; ACTION_DIM] {
        let mut out = *a;
        if let Some(turn) = self.max_turn_rad {
            let a1 = if a[1].is_finite() {
                a[1].clamp(-1.0, 1.0)
            } else {
                0.0
            };
            out[1] = wrap_pi(state.yaw_rad + a1 * turn) / PI;
        }
        if self.fence_braking {
            out = brake_for_fence(&out, state, p);
        }
        out
    }
}

/// `a` with its velocity `V·(cos ψ cos θ, sin ψ cos θ, −sin θ)` capped per axis at the speed
/// from which the UAV can still stop before that axis's wall ([`max_approach_speed_mps`]).
/// The speed cannot drop by more than `a_max·dt` in one step, so when the capped velocity is
/// slower than that, the missing speed goes to the axes still free (the UAV turns along the
/// wall rather than into it).
fn brake_for_fence(
    a: &[f64; ACTION_DIM],
    state: &UavState,
    p: &MissionParams,
) -> [f64; ACTION_DIM] {
    let (v_max, a_max) = (p.limits.v_max_mps, p.limits.a_max_mps2);
    let act = map_action(a, v_max, p.p_max_dbm, 0.0);
    let (ps, pc) = act.pitch_rad.sin_cos();
    let (hs, hc) = act.heading_rad.sin_cos();
    // The speed the kinematics will reach this step, not the one asked for.
    let dv = a_max * p.dt_s;
    let slowest = (state.speed_mps - dv).max(0.0);
    let speed = act
        .speed_mps
        .clamp(slowest, (state.speed_mps + dv).min(v_max));
    let v = speed * Vector3::new(hc * pc, hs * pc, -ps);
    let q = state.pos_enu_m;
    let f = &p.fence;
    let cap = |k: usize, toward_max: bool| {
        let room = if toward_max {
            f.max_enu_m[k] - q[k]
        } else {
            q[k] - f.min_enu_m[k]
        };
        max_approach_speed_mps(room, a_max, p.dt_s, v_max)
    };
    let clamp = |x: f64, k: usize| x.clamp(-cap(k, false), cap(k, true));
    let mut w = Vector3::from_fn(|k, _| clamp(v[k], k));
    if w == v {
        return *a;
    }
    // Too slow for what the UAV can brake to this step: lengthen w one axis at a time, where
    // its box [−cap(min wall), cap(max wall)] still has room, preferring the way the UAV already
    // moves along that axis, so it turns along the wall rather than into it.
    let current = state.vel_enu_mps();
    for _ in 0..3 {
        let short = slowest * slowest - w.norm_squared();
        if short <= 1e-9 {
            break;
        }
        let (lo, hi) = (
            Vector3::from_fn(|k, _| -cap(k, false)),
            Vector3::from_fn(|k, _| cap(k, true)),
        );
        // Per axis: the sign to grow in and the room left that way. An axis at (about) zero
        // may grow either way: the way the UAV moves along it if that has room, else the
        // roomier one.
        let grow = |k: usize| {
            let up = (1.0, (hi[k] - w[k]).max(0.0));
            let down = (-1.0, (w[k] - lo[k]).max(0.0));
            if w[k].abs() > 1e-9 {
                return if w[k] > 0.0 { up } else { down };
            }
            let along = if current[k] >= 0.0 { up } else { down };
            if along.1 > 1e-9 {
                along
            } else if up.1 >= down.1 {
                up
            } else {
                down
            }
        };
        let Some(k) = (0..3)
            .filter(|&k| grow(k).1 > 1e-9)
            .max_by(|&a, &b| grow(a).1.total_cmp(&grow(b).1))
        else {
            break;
        };
        let (sign, room) = grow(k);
        let delta = ((w[k] * w[k] + short).sqrt() - w[k].abs()).min(room);
        w[k] += sign * delta;
    }
    // Still too slow: every axis is against its wall in the direction it moves (heading into a
    // corner). The direction may change at once (the DCM model), so turn away from the wall
    // along the axis with the most room behind it.
    for _ in 0..3 {
        let short = slowest * slowest - w.norm_squared();
        if short <= 1e-9 {
            break;
        }
        let away = |k: usize| {
            if w[k] <= 0.0 {
                cap(k, true)
            } else {
                cap(k, false)
            }
        };
        let Some(k) = (0..3).max_by(|&a, &b| away(a).total_cmp(&away(b))) else {
            break;
        };
        let mag = (w[k] * w[k] + short).sqrt().min(away(k));
        if mag <= 1e-9 {
            break;
        }
        w[k] = if w[k] <= 0.0 { mag } else { -mag };
    }
    let speed = w.norm();
    let horiz = w.xy().norm();
    let heading = if horiz > 1e-9 {
        w.y.atan2(w.x)
    } else {
        act.heading_rad
    };
    let pitch = if speed > 1e-9 { -w.z.atan2(horiz) } else { 0.0 };
    [
        speed / v_max * 2.0 - 1.0,
        heading / PI,
        pitch / FRAC_PI_2,
        a[3],
    ]
}

/// The planning channel's own error, as training sees it: delivery is decided by the planning
/// loss plus `sigma_db` times a spatially correlated unit field ([`ShadowingField`]) drawn anew
/// each episode. A policy trained where the channel it believes is exactly the one that delivers
/// learns to hover where the model promises a link; under the ground truth it then waits forever
/// where the model is wrong. With the error it learns to act on the association it observes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelError {
    /// Standard deviation of the error, dB (the channel's RMSE against measurements).
    pub sigma_db: f64,
    /// Decorrelation distances of the field over the GU and the UAV position, m.
    pub decorrelation_gu_m: f64,
    pub decorrelation_uav_m: f64,
    pub seed: u64,
}

impl ModelError {
    /// Random Fourier features per field.
    const FEATURES: usize = 32;
}

/// An action in physical units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PhysicalAction {
    pub speed_mps: f64,
    /// ENU heading, from east counter-clockwise, rad.
    pub heading_rad: f64,
    /// Body pitch θ (positive = nose down, climb angle = −θ), rad.
    pub pitch_rad: f64,
    pub tx_power_dbm: f64,
}

/// The one place where actions in [−1, 1] meet physical bounds (clamped first; NaN → 0):
/// a0 → target speed `(a0 + 1)/2 · V_max`; a1 → heading `a1·π`; a2 → pitch `a2·π/2` (13c);
/// a3 → power `P_max − (1 − a3)/2 · power_range_db` (13h; `0 ≤ P_T` in watts is met by any dBm).
/// Roll is not an action: with `v_B = (V, 0, 0)` it does not change the velocity.
pub fn map_action(
    a: &[f64],
    v_max_mps: f64,
    p_max_dbm: f64,
    power_range_db: f64,
) -> PhysicalAction {
    let c = |k: usize| {
        let x = a.get(k).copied().unwrap_or(0.0);
        if x.is_finite() {
            x.clamp(-1.0, 1.0)
        } else {
            0.0
        }
    };
    PhysicalAction {
        speed_mps: (c(0) + 1.0) / 2.0 * v_max_mps,
        heading_rad: c(1) * PI,
        pitch_rad: c(2) * FRAC_PI_2,
        tx_power_dbm: p_max_dbm - (1.0 - c(3)) / 2.0 * power_range_db,
    }
}

/// The association and delivery rule of one step, shared by the environment and by
/// [`crate::evaluate`]: GU `i` associates iff it still needs data and `P_T − L_i ≥ P_min`
/// (13i–13j); the associated GUs split the bandwidth equally; each receives
/// `min(rate·dt, remaining)` bits (13k). Returns `(α, bits delivered this step)`.
pub fn deliver_step(
    p: &MissionParams,
    tx_power_dbm: f64,
    loss_db: &[f64],
    delivered_bits: &[f64],
) -> (Vec<bool>, Vec<f64>) {
    let n = loss_db.len();
    let remaining = |i: usize| (p.payload_bits - delivered_bits[i]).max(0.0);
    let associated: Vec<bool> = (0..n)
        .map(|i| remaining(i) > 0.0 && received_power_dbm(tx_power_dbm, loss_db[i]) >= p.p_min_dbm)
        .collect();
    let k = associated.iter().filter(|a| **a).count();
    let mut bits = vec![0.0; n];
    for i in (0..n).filter(|&i| associated[i]) {
        let rx = received_power_dbm(tx_power_dbm, loss_db[i]);
        let rate = equal_share_rate_bps(rx, k, p.bandwidth_hz, p.noise_figure_db);
        bits[i] = (rate * p.dt_s).min(remaining(i));
    }
    (associated, bits)
}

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

/// Constants of one mission, taken from the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionParams {
    pub fence: FlightBox,
    pub limits: KinematicLimits,
    pub start_enu_m: Vector3<f64>,
    pub dt_s: f64,
    pub t_max_s: f64,
    pub payload_bits: f64,
    pub p_max_dbm: f64,
    pub p_min_dbm: f64,
    pub bandwidth_hz: f64,
    pub noise_figure_db: f64,
}

impl MissionParams {
    pub fn from_world(world: &World) -> Self {
        let s = &world.scenario;
        MissionParams {
            fence: world.fence,
            limits: world.limits,
            start_enu_m: world.start_enu_m,
            dt_s: s.mission.dt_s,
            t_max_s: s.mission.t_max_s,
            payload_bits: s.mission.payload_bits,
            p_max_dbm: s.radio.p_max_dbm,
            p_min_dbm: s.radio.p_min_dbm,
            bandwidth_hz: s.radio.bandwidth_hz,
            noise_figure_db: s.radio.noise_figure_db,
        }
    }

    /// Side X of the square flight area, m.
    pub fn side_m(&self) -> f64 {
        self.fence.max_enu_m[0] - self.fence.min_enu_m[0]
    }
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
    /// A new environment with the world's GUs, already reset; more GUs than `cfg.max_gus` is an
    /// error.
    pub fn new(world: &World, channel: C, cfg: EnvConfig) -> Result<Self, EnvError> {
        let mut env = MissionEnv {
            params: MissionParams::from_world(world),
            cfg,
            spec: ObsSpec::new(cfg.max_gus),
            channel,
            delivery: None,
            delivery_loss_db: vec![],
            policy_actions: None,
            model_error: None,
            gus: vec![],
            state: UavState::at_rest(world.start_enu_m),
            t_s: 0.0,
            delivered: vec![],
            last_progress_s: vec![],
            loss_db: vec![],
            associated: vec![],
            last_tx_dbm: world.scenario.radio.p_max_dbm,
            done: false,
        };
        env.reset(world.gus_enu_m.clone())?;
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

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Starts a new episode at the start point, at rest, with these GUs.
    pub fn reset(&mut self, gus: Vec<Vector3<f64>>) -> Result<(), EnvError> {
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
        (self.params.payload_bits - self.delivered[i]).max(0.0)
    }

    fn all_delivered(&self) -> bool {
        (0..self.gus.len()).all(|i| self.remaining(i) <= 0.0)
    }

    /// The unfinished GU horizontally nearest the UAV, with that distance in metres.
    fn nearest_unfinished(&self) -> Option<(usize, f64)> {
        nearest_unfinished_gu(
            &self.state.pos_enu_m,
            &self.gus,
            &self.delivered,
            self.params.payload_bits,
        )
    }

    /// Φ(s) = −(per_gu · unfinished + distance / X) to the shaping target: the nearest
    /// unfinished GU (horizontally), or the start once every GU is complete.
    fn potential(&self, nearest: Option<(usize, f64)>) -> f64 {
        let d = match nearest {
            Some((_, d)) => d,
            None => (self.state.pos_enu_m - self.params.start_enu_m).norm(),
        };
        let unfinished = (0..self.gus.len())
            .filter(|&i| self.remaining(i) > 0.0)
            .count();
        -(self.cfg.reward.shaping_per_gu * unfinished as f64 + d / self.params.side_m())
    }

    /// Applies one action (in [−1, 1]^4). Stepping a finished episode is an error.
    pub fn step(&mut self, action: &[f64]) -> Result<Transition, EnvError> {
        if self.done {
            return Err(EnvError::Finished);
        }
        let p = &self.params;
        let w = self.cfg.reward;
        let mut a = [0.0; ACTION_DIM];
        for (a, v) in a.iter_mut().zip(action) {
            *a = *v;
        }
        let action = match &mut self.policy_actions {
            Some(driver) => driver.act(
                &a,
                &PlannerInput {
                    obs: &[],
                    state: &self.state,
                    t_s: self.t_s,
                    gus_enu_m: &self.gus,
                    delivered_bits: &self.delivered,
                    params: &self.params,
                },
            ),
            None => a,
        };
        let act = map_action(
            &action,
            p.limits.v_max_mps,
            p.p_max_dbm,
            self.cfg.power_range_db,
        );
        let phi_before = self.potential(self.nearest_unfinished());
        let accel = (act.speed_mps - self.state.speed_mps) / p.dt_s;
        let out = step(
            &self.state,
            &KinematicCommand {
                accel_mps2: accel,
                roll_rad: 0.0,
                pitch_rad: act.pitch_rad,
                yaw_rad: act.heading_rad,
            },
            &p.limits,
            &p.fence,
            p.dt_s,
        );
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

        let mut reward = -w.time_per_s * p.dt_s;
        if out.fence_contact {
            reward -= w.fence_contact;
        }
        reward += w.data_per_payload * delivered_now.iter().sum::<f64>() / p.payload_bits;
        let pos = self.state.pos_enu_m;
        let nearest = self.nearest_unfinished();
        if let Some((i, _)) = nearest
            && elevation_deg(&pos, &self.gus[i]) < w.elevation_threshold_deg
        {
            reward -= w.low_elevation_per_s * p.dt_s;
        }
        let all = self.all_delivered();
        let dist_home_m = (pos - p.start_enu_m).norm();
        let home = dist_home_m <= self.cfg.return_radius_m;
        let auto_return = self
            .policy_actions
            .as_ref()
            .is_some_and(|d| d.actions().auto_return);
        let terminated = all && (home || auto_return);
        let truncated = !terminated && self.t_s >= p.t_max_s - 1e-9;
        // Φ = 0 in the success state, so the bonus below is the whole reward for finishing.
        let phi_after = if terminated {
            0.0
        } else {
            self.potential(nearest)
        };
        reward += w.shaping * (w.gamma * phi_after - phi_before);
        if terminated {
            // With the return left to `fly_towards`, charge its shortest time now: finishing
            // the service far from the start must not look cheaper than it is.
            let return_s = if home {
                0.0
            } else {
                min_travel_time_s(
                    dist_home_m - self.cfg.return_radius_m,
                    p.limits.v_max_mps,
                    p.limits.a_max_mps2,
                )
            };
            reward -= w.time_per_s * return_s;
            reward += w.completion_bonus * (1.0 - (self.t_s + return_s) / p.t_max_s).max(0.0);
        }
        if truncated {
            let missing: f64 =
                (0..n).map(|i| self.remaining(i)).sum::<f64>() / (n as f64 * p.payload_bits);
            reward -= w.timeout_penalty * (missing + if all && !home { 1.0 } else { 0.0 });
        }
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
            },
            out,
        );
    }
}

/// The unfinished GU (acknowledged bits below the payload) horizontally nearest `pos_enu_m`,
/// with that distance in metres; the first of equals. The one definition of "the target" that
/// the shaping, the observation's target features and the stall guard must agree on.
pub fn nearest_unfinished_gu(
    pos_enu_m: &Vector3<f64>,
    gus_enu_m: &[Vector3<f64>],
    delivered_bits: &[f64],
    payload_bits: f64,
) -> Option<(usize, f64)> {
    gus_enu_m
        .iter()
        .zip(delivered_bits)
        .enumerate()
        .filter(|(_, (_, d))| **d < payload_bits)
        .map(|(i, (g, _))| (i, (g - pos_enu_m).xy().norm()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Everything the observation is built from: what the UAV knows onboard at one instant.
#[derive(Debug, Clone, Copy)]
pub struct ObsInput<'a> {
    pub spec: ObsSpec,
    pub params: &'a MissionParams,
    pub state: &'a UavState,
    pub t_s: f64,
    pub gus_enu_m: &'a [Vector3<f64>],
    /// Bits each GU has acknowledged so far.
    pub delivered_bits: &'a [f64],
    /// Mission time at which each GU last acknowledged data, s (0 until it has).
    pub last_progress_s: &'a [f64],
    /// Planning-channel loss to each GU at the UAV's position, dB.
    pub loss_db: &'a [f64],
    /// Which GUs were associated in the last step.
    pub associated: &'a [bool],
    /// Transmit power of the last step, dBm.
    pub last_tx_dbm: f64,
}

/// The observation ([`ObsSpec::layout`]) of `o` written into `out` (`out.len() == spec.dim()`).
/// Shared by the training environment and the onboard controller, so a policy sees the same
/// features in both.
pub fn build_observation(o: &ObsInput<'_>, out: &mut [f32]) {
    let p = o.params;
    let x_m = p.side_m();
    let h_m = p.fence.max_enu_m[2] - p.fence.min_enu_m[2];
    let s = o.state;
    let q = s.pos_enu_m;
    let n = o.gus_enu_m.len();
    let remaining = |i: usize| (p.payload_bits - o.delivered_bits[i]).max(0.0);
    let done = (0..n).filter(|&i| remaining(i) <= 0.0).count();
    let uav = [
        q.x / x_m,
        q.y / x_m,
        (q.z - p.fence.min_enu_m[2]) / h_m,
        s.speed_mps / p.limits.v_max_mps,
        s.yaw_rad.sin(),
        s.yaw_rad.cos(),
        s.pitch_rad / FRAC_PI_2,
        o.t_s / p.t_max_s,
        (q - p.start_enu_m).norm() / x_m,
        done as f64 / n.max(1) as f64,
    ];
    // The shaping target of the environment: nearest unfinished GU horizontally, else the start.
    let target =
        nearest_unfinished_gu(&q, o.gus_enu_m, o.delivered_bits, p.payload_bits).map(|(i, _)| i);
    let (cy, sy) = (s.yaw_rad.cos(), s.yaw_rad.sin());
    let body = |d: Vector3<f64>| ((d.x * cy + d.y * sy) / x_m, (-d.x * sy + d.y * cy) / x_m);
    let (start_fwd, start_left) = body(p.start_enu_m - q);
    let (tgt_fwd, tgt_left, tgt_dz, tgt_margin, tgt_remaining, tgt_idle) = match target {
        Some(i) => {
            let (f, l) = body(o.gus_enu_m[i] - q);
            let rx = received_power_dbm(o.last_tx_dbm, o.loss_db[i]);
            (
                f,
                l,
                (o.gus_enu_m[i].z - q.z) / p.fence.max_enu_m[2],
                ((rx - p.p_min_dbm) / 40.0).clamp(-5.0, 5.0),
                remaining(i) / p.payload_bits,
                ((o.t_s - o.last_progress_s[i]) / ObsSpec::IDLE_SCALE_S).clamp(0.0, 1.0),
            )
        }
        None => (
            start_fwd,
            start_left,
            (p.start_enu_m.z - q.z) / p.fence.max_enu_m[2],
            0.0,
            0.0,
            0.0,
        ),
    };
    let uav_extra = [
        tgt_fwd,
        tgt_left,
        tgt_dz,
        tgt_margin,
        tgt_remaining,
        tgt_idle,
        start_fwd,
        start_left,
    ];
    out.fill(0.0);
    for (v, u) in out.iter_mut().zip(uav.into_iter().chain(uav_extra)) {
        *v = u as f32;
    }
    for i in 0..n.min(o.spec.max_gus) {
        let g = o.gus_enu_m[i];
        let base = ObsSpec::UAV_FEATURES + i * ObsSpec::GU_FEATURES;
        let rx = received_power_dbm(o.last_tx_dbm, o.loss_db[i]);
        let f = [
            (g.x - q.x) / x_m,
            (g.y - q.y) / x_m,
            (g.z - q.z) / p.fence.max_enu_m[2],
            ((rx - p.p_min_dbm) / 40.0).clamp(-5.0, 5.0),
            ((o.loss_db[i] - 100.0) / 20.0).clamp(-5.0, 5.0),
            remaining(i) / p.payload_bits,
            f64::from(u8::from(o.associated[i])),
            1.0,
        ];
        for (k, v) in f.into_iter().enumerate() {
            out[base + k] = v as f32;
        }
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::a2g::{A2gParams, fspl_db};
    use crate::channel::A2gChannel;
    use crate::scenario::Scenario;
    use proptest::prelude::*;

    /// The paper scenario with one GU at `gu` (1.5 m high) and an A2G channel that is exactly FSPL.
    fn fspl_env(gu: [f64; 2], payload_bits: f64) -> MissionEnv<A2gChannel> {
        let mut s = Scenario::paper();
        s.mission.payload_bits = payload_bits;
        s.gus.count = None;
        s.gus.positions_enu_m = Some(vec![gu]);
        let world = s.build().expect("world");
        let fspl_only = A2gChannel {
            params: A2gParams {
                a: 9.61,
                b: 0.16,
                eta_los_db: 0.0,
                eta_nlos_db: 0.0,
            },
            carrier_hz: 2.0e9,
        };
        MissionEnv::new(&world, fspl_only, EnvConfig::default()).expect("env")
    }

    #[test]
    fn scripted_flight_matches_hand_computation() {
        // A payload too large to complete, so no step is capped by what remains.
        let mut env = fspl_env([300.0, 0.0], 1e9);
        // Full speed east, level, full power: speed 20, 40, 50 m/s (a_max 20 m/s², dt 1 s).
        let east = [1.0, 0.0, 0.0, 1.0];
        let mut xs = vec![];
        let mut bits = vec![];
        for _ in 0..3 {
            let tr = env.step(&east).expect("step");
            xs.push(env.state().pos_enu_m.x);
            bits.push(tr.info.delivered_bits[0]);
            assert!(tr.info.associated[0]);
            assert!(!tr.terminated && !tr.truncated);
        }
        assert_eq!(xs, vec![20.0, 60.0, 110.0]);
        assert_eq!(env.state().pos_enu_m.z, 250.0);
        // Step 3 ends at (110, 0, 250): d = √(190² + 248.5²) = 312.81 m, FSPL 88.37 dB,
        // P_r = 33 − 88.37 = −55.37 dBm; alone on 1 MHz, noise −107 dBm, SNR 51.63 dB,
        // rate = 1e6·log2(1 + 10^5.163) = 17.15 Mbit/s, over 1 s.
        let d = (190.0f64.powi(2) + 248.5f64.powi(2)).sqrt();
        assert!((d - 312.81).abs() < 0.01);
        let rx = 33.0 - fspl_db(2.0e9, d);
        assert!((rx + 55.37).abs() < 0.01, "{rx}");
        let expected = 1e6 * (1.0 + 10f64.powf((rx + 107.0) / 10.0)).log2();
        assert!(
            (bits[2] - expected).abs() < 1e-6,
            "{} vs {expected}",
            bits[2]
        );
        assert!((expected - 17.15e6).abs() < 0.01e6);
        let total: f64 = bits.iter().sum();
        assert!((env.delivered_bits()[0] - total).abs() < 1e-6);
    }

    #[test]
    fn low_power_does_not_associate_and_completion_terminates_at_home() {
        let mut env = fspl_env([20.0, 0.0], 40e6);
        // Minimum power P_max − 30 = 3 dBm at ~250 m: FSPL 86.4 dB → −83 dBm < −70: silent.
        let tr = env.step(&[-1.0, 0.0, 0.0, -1.0]).expect("step");
        assert!(!tr.info.associated[0]);
        assert_eq!(tr.info.delivered_bits[0], 0.0);
        // Hover at the start with full power until the payload is in: then the episode ends there.
        let mut steps = 1;
        loop {
            let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
            steps += 1;
            if tr.terminated {
                assert!(tr.reward > 0.0);
                break;
            }
            assert!(
                !tr.truncated && steps < 10,
                "should finish in a few seconds"
            );
        }
        assert!((env.delivered_bits()[0] - 40e6).abs() < 1e-3);
        assert_eq!(env.step(&[0.0; 4]), Err(EnvError::Finished));
    }

    #[test]
    fn time_out_truncates_with_a_penalty() {
        let mut s = Scenario::paper();
        s.mission.t_max_s = 3.0;
        s.gus.count = None;
        s.gus.positions_enu_m = Some(vec![[900.0, 900.0]]);
        let world = s.build().expect("world");
        let ch = A2gChannel {
            params: world.a2g,
            carrier_hz: 2.0e9,
        };
        let mut env = MissionEnv::new(&world, ch, EnvConfig::default()).expect("env");
        let mut last = None;
        for _ in 0..3 {
            last = Some(env.step(&[-1.0, 0.0, 0.0, -1.0]).expect("step"));
        }
        let last = last.expect("stepped");
        assert!(last.truncated && !last.terminated && env.is_done());
        assert!(last.reward < -4.0, "{}", last.reward);
    }

    #[test]
    fn observation_layout_matches_its_documentation() {
        let env = fspl_env([300.0, 0.0], 40e6);
        let spec = env.spec();
        assert_eq!(spec.layout().len(), spec.dim());
        let mut obs = vec![f32::NAN; spec.dim()];
        env.observe(&mut obs);
        assert!(obs.iter().all(|v| v.is_finite()));
        let gu0 = ObsSpec::UAV_FEATURES;
        assert!((obs[gu0] - 0.3).abs() < 1e-6); // dx / X
        assert_eq!(obs[gu0 + 7], 1.0); // mask
        assert_eq!(obs[gu0 + ObsSpec::GU_FEATURES + 7], 0.0); // absent GU
        assert_eq!(obs[gu0 + 5], 1.0); // full payload remaining
    }

    #[test]
    fn a_delivery_channel_decides_what_arrives_while_the_planning_channel_fills_the_observation() {
        // The planning channel is FSPL only (optimistic); delivery is a channel 60 dB worse.
        #[derive(Debug)]
        struct Worse(A2gChannel);
        impl ChannelModel for Worse {
            fn name(&self) -> &str {
                "worse"
            }
            fn loss_db_batch(&self, u: &Vector3<f64>, g: &[Vector3<f64>], l: &mut [f64]) {
                self.0.loss_db_batch(u, g, l);
                l.iter_mut().for_each(|x| *x += 60.0);
            }
        }
        let optimistic = fspl_env([20.0, 0.0], 40e6);
        let worse = Worse(*optimistic.channel());
        let mut env = optimistic.with_delivery_channel(std::sync::Arc::new(worse));
        assert_eq!(env.delivery_channel_name(), "worse");
        let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
        assert!(!tr.info.associated[0]);
        assert_eq!(env.delivered_bits()[0], 0.0);
        // The observation still shows the optimistic received power: margin > 0.
        let mut obs = vec![0.0f32; env.spec().dim()];
        env.observe(&mut obs);
        assert!(obs[ObsSpec::UAV_FEATURES + 3] > 0.0);
    }

    /// The paper scenario with GUs at `gus` and a channel in which only GUs within 100 m
    /// (horizontally) of the UAV hear it, at 80 dB (others 200 dB).
    fn near_only_env(gus: Vec<[f64; 2]>, cfg: EnvConfig) -> MissionEnv<NearOnly> {
        let mut s = Scenario::paper();
        s.gus.count = None;
        s.gus.positions_enu_m = Some(gus);
        let world = s.build().expect("world");
        MissionEnv::new(&world, NearOnly, cfg).expect("env")
    }

    #[derive(Debug, Clone, Copy)]
    struct NearOnly;
    impl ChannelModel for NearOnly {
        fn name(&self) -> &str {
            "near-only"
        }
        fn loss_db_batch(&self, u: &Vector3<f64>, g: &[Vector3<f64>], l: &mut [f64]) {
            for (l, g) in l.iter_mut().zip(g) {
                *l = if (g - u).xy().norm() < 100.0 {
                    80.0
                } else {
                    200.0
                };
            }
        }
    }

    /// Hovers at the start (full power) until GU 0 completes; returns that step's reward.
    fn reward_when_the_near_gu_completes(per_gu: f64) -> f64 {
        let mut cfg = EnvConfig::default();
        cfg.reward.shaping_per_gu = per_gu;
        let mut env = near_only_env(vec![[20.0, 0.0], [1000.0, 1000.0]], cfg);
        for _ in 0..20 {
            let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
            if env.delivered_bits()[0] >= env.params().payload_bits {
                return tr.reward;
            }
        }
        panic!("GU 0 never completed");
    }

    #[test]
    fn finishing_a_gu_is_rewarded_even_when_the_next_one_is_far() {
        // The shaping target jumps from GU 0 (20 m) to GU 1 (1.41 km): without the per-GU term
        // of Φ that jump makes the completing step a loss, the trap of leaving payloads at 99 %.
        assert!(reward_when_the_near_gu_completes(0.0) < -1.0);
        let r = reward_when_the_near_gu_completes(EnvConfig::default().reward.shaping_per_gu);
        assert!(r > 0.0, "{r}");
    }

    #[test]
    fn auto_return_ends_training_episodes_at_service_completion_and_charges_the_way_home() {
        let run = |pa: Option<PolicyActions>, w: RewardWeights| {
            let cfg = EnvConfig {
                reward: w,
                ..EnvConfig::default()
            };
            let mut env = near_only_env(vec![[300.0, 0.0]], cfg);
            if let Some(pa) = pa {
                env = env.with_policy_actions(pa);
            }
            // East at full speed for 7 steps (20, 40, 50, ... m/s → 310 m), then hover.
            let mut last = None;
            for k in 0..40 {
                let a = if k < 7 {
                    [1.0, 0.0, 0.0, 1.0]
                } else {
                    [-1.0, 0.0, 0.0, 1.0]
                };
                let tr = env.step(&a).expect("step");
                let done = tr.terminated || tr.truncated;
                last = Some(tr);
                if done {
                    break;
                }
            }
            let tr = last.expect("stepped");
            (
                env.time_s(),
                env.state().pos_enu_m - env.params().start_enu_m,
                tr,
            )
        };
        let w = RewardWeights::default();
        let pa = Some(PolicyActions::default());
        let (t, pos, tr) = run(pa, w);
        assert!(tr.terminated, "served: success without flying back");
        // The charged return: from `pos` to the 25 m sphere around the start, at best.
        let return_s = min_travel_time_s(pos.norm() - 25.0, 50.0, 20.0);
        assert!(return_s > 7.0, "{pos} {return_s}");
        // The last reward's bonus and time terms, isolated by changing one weight at a time.
        let (_, _, no_bonus) = run(
            pa,
            RewardWeights {
                completion_bonus: 0.0,
                ..w
            },
        );
        let bonus = tr.reward - no_bonus.reward;
        assert!(
            (bonus - 5.0 * (1.0 - (t + return_s) / 300.0)).abs() < 1e-9,
            "{bonus}"
        );
        let (_, _, dearer) = run(
            pa,
            RewardWeights {
                time_per_s: 2.0 * w.time_per_s,
                ..w
            },
        );
        let time_cost = tr.reward - dearer.reward;
        assert!(
            (time_cost - w.time_per_s * (1.0 + return_s)).abs() < 1e-9,
            "{time_cost}"
        );
        // Read the planner way, the same flight has not succeeded: the UAV is 300 m out.
        let (_, _, tr) = run(None, w);
        assert!(!tr.terminated);
    }

    #[test]
    fn a_model_error_makes_some_promised_links_fail_reproducibly() {
        // GU 20 m away: planning loss 80 dB, margin 23 dB over P_min at full power.
        let links = |sigma_db: f64, seed: u64| {
            let err = ModelError {
                sigma_db,
                decorrelation_gu_m: 40.0,
                decorrelation_uav_m: 120.0,
                seed,
            };
            let mut env =
                near_only_env(vec![[20.0, 0.0]], EnvConfig::default()).with_model_error(err);
            (0..200)
                .map(|_| {
                    env.reset(vec![Vector3::new(20.0, 0.0, 1.5)])
                        .expect("reset");
                    let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
                    tr.info.associated[0]
                })
                .collect::<Vec<_>>()
        };
        assert!(links(0.0, 1).iter().all(|a| *a));
        // σ = 20 dB: the link fails where the error exceeds 23 dB, P(N > 1.15) ≈ 12 %.
        let a = links(20.0, 1);
        let failed = a.iter().filter(|x| !**x).count();
        assert!((8..=45).contains(&failed), "{failed} of 200 failed");
        assert_eq!(a, links(20.0, 1));
        assert_ne!(a, links(20.0, 2));
    }

    #[test]
    fn the_stall_guard_flies_over_a_gu_the_policy_waits_for_in_vain() {
        // A policy that only ever hovers, 150 m from a GU it cannot reach from there.
        let run = |stall_rescue_s: Option<f64>| {
            let pa = PolicyActions {
                stall_rescue_s,
                ..PolicyActions::default()
            };
            let mut env =
                near_only_env(vec![[150.0, 0.0]], EnvConfig::default()).with_policy_actions(pa);
            let mut first_move = None;
            for k in 1..=40 {
                let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
                if first_move.is_none() && env.state().speed_mps > 0.0 {
                    first_move = Some(k);
                }
                if tr.terminated || tr.truncated {
                    return (first_move, tr.terminated, env.delivered_bits()[0]);
                }
            }
            (first_move, false, env.delivered_bits()[0])
        };
        let (moved, served, _) = run(Some(5.0));
        assert_eq!(moved, Some(6), "the guard takes over after 5 idle seconds");
        assert!(served, "and flies over the GU until it is served");
        let (moved, served, bits) = run(None);
        assert_eq!((moved, served, bits), (None, false, 0.0));
    }

    #[test]
    fn relative_heading_turns_from_the_current_heading_across_the_seam() {
        let pa = PolicyActions {
            max_turn_rad: Some(FRAC_PI_2),
            auto_return: false,
            fence_braking: true,
            stall_rescue_s: None,
        };
        let p = MissionParams::from_world(&Scenario::paper().build().expect("world"));
        let at = |yaw_rad: f64| UavState {
            yaw_rad,
            ..UavState::at_rest(Vector3::new(500.0, 500.0, 500.0))
        };
        // Heading 170°, turn left by 45° → 215° = −145°.
        let a = pa.to_planner_action(&[0.3, 0.5, -0.2, 1.0], &at(170f64.to_radians()), &p);
        assert!(
            (a[1] * PI - (-145f64).to_radians()).abs() < 1e-12,
            "{}",
            a[1]
        );
        assert_eq!([a[0], a[2], a[3]], [0.3, -0.2, 1.0], "far from the walls");
        // Out-of-range and NaN turns are clamped / ignored; absolute mode passes a1 through.
        let a = pa.to_planner_action(&[0.0, 7.0, 0.0, 0.0], &at(0.0), &p);
        assert!((a[1] - 0.5).abs() < 1e-12);
        let a = pa.to_planner_action(&[0.0, f64::NAN, 0.0, 0.0], &at(1.0), &p);
        assert!((a[1] * PI - 1.0).abs() < 1e-12);
        assert_eq!(
            PolicyActions::PLANNER.to_planner_action(&[0.1, 0.9, 0.0, 0.0], &at(1.0), &p)[1],
            0.9
        );
    }

    #[test]
    fn fence_braking_slides_along_the_floor_instead_of_stopping_at_it() {
        let p = MissionParams::from_world(&Scenario::paper().build().expect("world"));
        let pa = PolicyActions::default();
        // At the start (on the floor, H_min): full speed east, 30° nose down.
        let s = UavState::at_rest(p.start_enu_m);
        let a = pa.to_planner_action(&[1.0, 0.0, 1.0 / 3.0, 1.0], &s, &p);
        let act = map_action(&a, 50.0, 33.0, 30.0);
        assert!(act.pitch_rad.abs() < 1e-12, "level: {}", act.pitch_rad);
        // From rest the UAV reaches a_max·dt = 20 m/s this step; the floor keeps its level part.
        assert!((act.speed_mps - 20.0 * (PI / 6.0).cos()).abs() < 1e-9);
        assert!(act.heading_rad.abs() < 1e-12);
    }

    #[test]
    fn the_target_features_point_at_the_nearest_unfinished_gu_in_the_heading_frame() {
        let mut env = near_only_env(vec![[600.0, 0.0], [0.0, 50.0]], EnvConfig::default());
        let mut obs = vec![0.0f32; env.spec().dim()];
        env.observe(&mut obs);
        let t = 10; // first target feature
        // Heading east: GU 1 (50 m north) is nearest, 0 ahead and 0.05 X to the left.
        assert!(
            obs[t].abs() < 1e-6 && (obs[t + 1] - 0.05).abs() < 1e-6,
            "{obs:?}"
        );
        assert_eq!(obs[t + 4], 1.0);
        // Turn to face north: it is now ahead.
        env.step(&[-1.0, 0.5, 0.0, -1.0]).expect("step");
        env.observe(&mut obs);
        assert!(
            (obs[t] - 0.05).abs() < 1e-6 && obs[t + 1].abs() < 1e-6,
            "{obs:?}"
        );
        // At minimum power (3 dBm − 80 dB < P_min) it got nothing for 1 s: idle 1/10.
        assert!((obs[t + 5] - 0.1).abs() < 1e-6, "{obs:?}");
        assert!(obs[t + 6].abs() < 1e-6, "at the start: start_fwd 0");
        // Served at full power, it is no longer idle.
        env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
        env.observe(&mut obs);
        assert_eq!(obs[t + 5], 0.0);
    }

    #[test]
    fn too_many_gus_is_an_error() {
        let mut env = fspl_env([300.0, 0.0], 40e6);
        let e = env
            .reset(vec![Vector3::new(1.0, 1.0, 1.5); 17])
            .expect_err("17 > 16");
        assert_eq!(e, EnvError::GuCount { got: 17, max: 16 });
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn policy_actions_never_hit_the_fence(
            actions in prop::collection::vec(prop::array::uniform4(-1.0f64..1.0), 1..120),
        ) {
            let mut env = fspl_env([500.0, 500.0], 1e12)
                .with_policy_actions(PolicyActions::default());
            for a in actions {
                let Ok(tr) = env.step(&a) else { break };
                prop_assert!(!tr.info.fence_contact, "at {:?}", env.state().pos_enu_m);
                if tr.terminated || tr.truncated { break; }
            }
        }
    }

    proptest! {
        #[test]
        fn random_actions_keep_the_geofence_and_limits(
            actions in prop::collection::vec(prop::array::uniform4(-3.0f64..3.0), 1..80),
        ) {
            let mut env = fspl_env([500.0, 500.0], 40e6);
            let fence = env.params().fence;
            let limits = env.params().limits;
            for a in actions {
                let before = env.state().speed_mps;
                let Ok(tr) = env.step(&a) else { break };
                let s = env.state();
                prop_assert!(fence.contains(&s.pos_enu_m));
                prop_assert!((0.0..=limits.v_max_mps).contains(&s.speed_mps));
                prop_assert!((s.speed_mps - before).abs() <= limits.a_max_mps2 * env.params().dt_s + 1e-9);
                prop_assert!(tr.info.action.tx_power_dbm <= 33.0 && tr.info.action.tx_power_dbm >= 3.0);
                prop_assert!(env.delivered_bits()[0] <= 40e6 + 1e-6);
                if tr.terminated || tr.truncated { break; }
            }
        }
    }
}
