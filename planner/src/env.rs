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

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

use crate::a2g::{elevation_deg, received_power_dbm};
use crate::channel::ChannelModel;
use crate::kinematics::{FlightBox, KinematicCommand, KinematicLimits, UavState, step};
use crate::scenario::World;
use crate::service::equal_share_rate_bps;

/// Version of the observation layout; bump it whenever [`ObsSpec::layout`] changes, since exported
/// policies bake the layout in.
pub const OBS_SPEC_VERSION: u32 = 1;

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
    pub const UAV_FEATURES: usize = 10;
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
    /// Potential-based shaping `γΦ(s') − Φ(s)` with `Φ = −distance / X`: to the nearest
    /// unfinished GU while serving, to the start once every GU is complete (the return leg).
    pub shaping: f64,
    /// Discount used by the shaping term (match the learner's γ to keep it policy-invariant).
    pub gamma: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            time_per_s: 0.01,
            fence_contact: 0.05,
            data_per_payload: 1.0,
            completion_bonus: 5.0,
            timeout_penalty: 5.0,
            low_elevation_per_s: 0.005,
            elevation_threshold_deg: 30.0,
            shaping: 1.0,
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
    gus: Vec<Vector3<f64>>,
    state: UavState,
    t_s: f64,
    delivered: Vec<f64>,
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
            gus: vec![],
            state: UavState::at_rest(world.start_enu_m),
            t_s: 0.0,
            delivered: vec![],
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
        self.loss_db = vec![0.0; gus.len()];
        self.delivery_loss_db = vec![0.0; gus.len()];
        self.associated = vec![false; gus.len()];
        self.gus = gus;
        self.last_tx_dbm = self.params.p_max_dbm;
        self.done = false;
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
        let p = self.state.pos_enu_m;
        (0..self.gus.len())
            .filter(|&i| self.remaining(i) > 0.0)
            .map(|i| (i, (self.gus[i] - p).xy().norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Φ(s) = −distance / X to the shaping target: the nearest unfinished GU (horizontally), or
    /// the start once every GU is complete.
    fn potential(&self, nearest: Option<(usize, f64)>) -> f64 {
        let d = match nearest {
            Some((_, d)) => d,
            None => (self.state.pos_enu_m - self.params.start_enu_m).norm(),
        };
        -d / self.params.side_m()
    }

    /// Applies one action (in [−1, 1]^4). Stepping a finished episode is an error.
    pub fn step(&mut self, action: &[f64]) -> Result<Transition, EnvError> {
        if self.done {
            return Err(EnvError::Finished);
        }
        let p = &self.params;
        let w = self.cfg.reward;
        let act = map_action(
            action,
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
        let delivery_loss = match &self.delivery {
            Some(d) => {
                d.loss_db_batch(&self.state.pos_enu_m, &self.gus, &mut self.delivery_loss_db);
                &self.delivery_loss_db
            }
            None => &self.loss_db,
        };

        let (associated, delivered_now) =
            deliver_step(p, act.tx_power_dbm, delivery_loss, &self.delivered);
        let n = self.gus.len();
        for (d, b) in self.delivered.iter_mut().zip(&delivered_now) {
            *d += b;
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
        reward += w.shaping * (w.gamma * self.potential(nearest) - phi_before);

        let all = self.all_delivered();
        let home = (pos - p.start_enu_m).norm() <= self.cfg.return_radius_m;
        let terminated = all && home;
        let truncated = !terminated && self.t_s >= p.t_max_s - 1e-9;
        if terminated {
            reward += w.completion_bonus * (1.0 - self.t_s / p.t_max_s).max(0.0);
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
                loss_db: &self.loss_db,
                associated: &self.associated,
                last_tx_dbm: self.last_tx_dbm,
            },
            out,
        );
    }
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
    out.fill(0.0);
    for (v, u) in out.iter_mut().zip(uav) {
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

    #[test]
    fn too_many_gus_is_an_error() {
        let mut env = fspl_env([300.0, 0.0], 40e6);
        let e = env
            .reset(vec![Vector3::new(1.0, 1.0, 1.5); 17])
            .expect_err("17 > 16");
        assert_eq!(e, EnvError::GuCount { got: 17, max: 16 });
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
