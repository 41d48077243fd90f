//! The mission's contract, below everything that plans, simulates or scores a mission: its
//! constants ([`MissionParams`]), the action space and its one mapping to physical bounds
//! ([`map_action`], eqs. 13c and 13h, and its inverse [`action_from_physical`]), the association
//! and delivery rule of one step ([`deliver_step`], 13i–13k), what a planner sees and returns
//! ([`PlannerInput`], [`Planner`]), and the mission's rules, each written once:
//! - "a GU is finished": [`gu_finished`] (acknowledged bits within [`PAYLOAD_TOLERANCE_BITS`] of
//!   the payload), with [`remaining_bits`] and [`all_gus_finished`];
//! - "back at the start": [`is_home`] (within the return radius);
//! - "the mission is complete": [`mission_complete`] (every GU finished and back at the start);
//! - "the target": [`target_gu`], under one of four [`TargetRule`]s (the nearest unfinished GU,
//!   the first unfinished one in the planned tour, the nearest with the last few taken towards
//!   home, or the closed tour's next planned stop).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

use crate::a2g::received_power_dbm;
use crate::channel::ChannelModel;
use crate::kinematics::{
    FenceKeepOut, FlightBox, KinematicCommand, KinematicLimits, StepOutcome, UavState, step,
};
use crate::service::equal_share_rate_bps;

mod payload;
mod stops;
pub use payload::{PAYLOAD_TOLERANCE_BITS, all_gus_finished, gu_finished, remaining_bits};
pub use stops::{PlannedStop, StopPlan, stop_pending};

/// Action dimensions: target speed, heading, pitch, transmit power, each in [−1, 1].
pub const ACTION_DIM: usize = 4;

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
    /// Side X of the square flight area, m.
    pub fn side_m(&self) -> f64 {
        self.fence.max_enu_m[0] - self.fence.min_enu_m[0]
    }
}

/// Whether the UAV at `pos_enu_m` is back at the start: within `return_radius_m` of it.
pub fn is_home(pos_enu_m: &Vector3<f64>, start_enu_m: &Vector3<f64>, return_radius_m: f64) -> bool {
    (pos_enu_m - start_enu_m).norm() <= return_radius_m
}

/// The mission's success state: every GU finished and the UAV back at the start. The evaluation
/// scores by it; the environment terminates on it (or, when a fixed rule flies the return, on
/// [`all_gus_finished`] alone), and the agent's landed outcome checks its two parts one by one to
/// say which is missing.
pub fn mission_complete(
    delivered_bits: &[f64],
    payload_bits: f64,
    pos_enu_m: &Vector3<f64>,
    start_enu_m: &Vector3<f64>,
    return_radius_m: f64,
) -> bool {
    all_gus_finished(delivered_bits, payload_bits)
        && is_home(pos_enu_m, start_enu_m, return_radius_m)
}

/// How "the target" is picked: the GU the shaping leads to, the observation's target features
/// describe and the stall guard watches. A policy is trained with one and must fly with it, so
/// the observation version records it ([`crate::obs::ObsSpec::target_rule`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TargetRule {
    /// The unfinished GU horizontally nearest the UAV (greedy: the way home is left to the end).
    #[default]
    Nearest,
    /// The unfinished GU that comes first in the closed tour through the GUs planned at the
    /// mission's start ([`crate::tour::visit_ranks`]): an order that ends near home.
    Tour,
    /// The nearest unfinished GU while more than [`HOME_LAST_GUS`] are unfinished; then the
    /// first GU of the shortest path from the UAV through the unfinished ones to the start
    /// ([`home_last_first`]): greedy until the end, where the last GUs are taken towards home.
    HomeLast,
    /// The next stop of the closed tour planned with the planning channel at the mission's
    /// start ([`crate::planners::closed_tour::visits_for`]), passed as the tour leaves its stops
    /// ([`StopPlan::advance`]); the target's point is the stop, not the GU. With every stop
    /// passed, the nearest unfinished GU.
    Stops,
}

impl TargetRule {
    pub const ALL: [TargetRule; 4] = [
        TargetRule::Nearest,
        TargetRule::Tour,
        TargetRule::HomeLast,
        TargetRule::Stops,
    ];

    pub fn name(self) -> &'static str {
        match self {
            TargetRule::Nearest => "nearest",
            TargetRule::Tour => "tour",
            TargetRule::HomeLast => "home-last",
            TargetRule::Stops => "stops",
        }
    }
}

impl std::str::FromStr for TargetRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        TargetRule::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| {
                format!("{s:?} is not a target rule: use nearest, tour, home-last or stops")
            })
    }
}

/// What one mission's [`TargetRule`] needs to pick the target, planned at the mission's start
/// ([`crate::tour::visits_for`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub enum Visits {
    /// [`TargetRule::Nearest`].
    #[default]
    Nearest,
    /// [`TargetRule::Tour`]: each GU's visit rank (lowest first).
    Ranked(Vec<usize>),
    /// [`TargetRule::HomeLast`]: the start the last GUs are ordered towards.
    HomeLast { home_enu_m: Vector3<f64> },
    /// [`TargetRule::Stops`]: the closed tour's stops and how far along them the UAV is.
    Stops(StopPlan),
}

// Here, not beside the type: the stop plan's module stays below the mission's constants.
impl StopPlan {
    /// `stops` from the first, passed within half a step's flight at V_max.
    pub fn new(stops: Vec<PlannedStop>, params: &MissionParams) -> Self {
        StopPlan {
            stops,
            pass_radius_m: 0.5 * params.limits.v_max_mps * params.dt_s,
            next: 0,
        }
    }
}

impl Visits {
    /// The rule these visits follow.
    pub fn rule(&self) -> TargetRule {
        match self {
            Visits::Nearest => TargetRule::Nearest,
            Visits::Ranked(_) => TargetRule::Tour,
            Visits::HomeLast { .. } => TargetRule::HomeLast,
            Visits::Stops(_) => TargetRule::Stops,
        }
    }

    /// Whether these visits refer only to GUs below `n_gus` (a stop plan is made for one layout).
    pub fn fits(&self, n_gus: usize) -> bool {
        match self {
            Visits::Ranked(rank) => rank.len() == n_gus,
            Visits::Stops(plan) => plan
                .stops
                .iter()
                .all(|s| s.gus.len() == s.credit_bits.len() && s.gus.iter().all(|&g| g < n_gus)),
            Visits::Nearest | Visits::HomeLast { .. } => true,
        }
    }

    /// Moves the stops target past the stops the UAV is done with ([`StopPlan::advance`]); the
    /// other rules keep no progress. Called after each step's delivery, by the environment and
    /// the onboard controller alike.
    pub fn advance(&mut self, pos_enu_m: &Vector3<f64>, delivered_bits: &[f64], payload_bits: f64) {
        if let Visits::Stops(plan) = self {
            plan.advance(pos_enu_m, delivered_bits, payload_bits);
        }
    }

    /// [`StopPlan::resume`] for the stops target; nothing for the other rules.
    pub fn resume(&mut self, delivered_bits: &[f64], payload_bits: f64) {
        if let Visits::Stops(plan) = self {
            plan.resume(delivered_bits, payload_bits);
        }
    }
}

/// The target of [`target_gu`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// The GU the target serves.
    pub gu: usize,
    /// Where the target is: the GU, or under [`TargetRule::Stops`] its planned stop.
    pub point_enu_m: Vector3<f64>,
    /// Horizontal distance from the UAV to `point_enu_m`, m.
    pub horizontal_m: f64,
}

/// The home-last target ([`TargetRule::HomeLast`]) orders the unfinished GUs towards home once
/// at most this many are left (every order is tried: 3! = 6 paths).
pub const HOME_LAST_GUS: usize = 3;

/// The target: among the unfinished GUs ([`gu_finished`] false), the one `visits` picks, with
/// its point and the point's horizontal distance from `pos_enu_m`. [`Visits::Nearest`]: the
/// horizontally nearest (the first of equals). [`Visits::Ranked`]: the lowest rank, the nearest
/// among equals. [`Visits::HomeLast`]: the nearest, or with at most [`HOME_LAST_GUS`] unfinished
/// the first of [`home_last_first`]. [`Visits::Stops`]: at the plan's next stop, its first GU
/// still pending ([`stop_pending`]) or else its first unfinished one, at the stop's point; the
/// nearest once every stop is passed. The one definition of "the target" that the shaping, the observation's target
/// features and the stall guard must agree on.
pub fn target_gu(
    pos_enu_m: &Vector3<f64>,
    gus_enu_m: &[Vector3<f64>],
    delivered_bits: &[f64],
    payload_bits: f64,
    visits: &Visits,
) -> Option<Target> {
    let n_gus = gus_enu_m.len().min(delivered_bits.len());
    let unfinished = || (0..n_gus).filter(|&i| !gu_finished(delivered_bits[i], payload_bits));
    let at_gu = |i: usize| Target {
        gu: i,
        point_enu_m: gus_enu_m[i],
        horizontal_m: horizontal_m(&gus_enu_m[i], pos_enu_m),
    };
    match visits {
        Visits::HomeLast { home_enu_m } => {
            let mut last = [0; HOME_LAST_GUS];
            let mut n = 0;
            for i in unfinished() {
                if n == HOME_LAST_GUS {
                    n += 1;
                    break;
                }
                last[n] = i;
                n += 1;
            }
            if (2..=HOME_LAST_GUS).contains(&n) {
                let i = last[home_last_first(pos_enu_m, gus_enu_m, &last[..n], home_enu_m)];
                return Some(at_gu(i));
            }
        }
        Visits::Stops(plan) => {
            let delivered_bits = &delivered_bits[..n_gus];
            let at_stop = plan.stops.get(plan.next).and_then(|s| {
                s.pending_gu(delivered_bits, payload_bits)
                    .or_else(|| s.unfinished_gu(delivered_bits, payload_bits))
                    .map(|g| (g, s.pos_enu_m))
            });
            if let Some((gu, point_enu_m)) = at_stop {
                return Some(Target {
                    gu,
                    point_enu_m,
                    horizontal_m: horizontal_m(&point_enu_m, pos_enu_m),
                });
            }
        }
        Visits::Nearest | Visits::Ranked(_) => {}
    }
    let rank = |i: usize| match visits {
        Visits::Ranked(rank) => {
            debug_assert_eq!(rank.len(), gus_enu_m.len());
            rank.get(i).copied().unwrap_or(0)
        }
        _ => 0,
    };
    unfinished()
        .map(|i| (i, rank(i), horizontal_m(&gus_enu_m[i], pos_enu_m)))
        .min_by(|a, b| a.1.cmp(&b.1).then(a.2.total_cmp(&b.2)))
        .map(|(i, _, _)| at_gu(i))
}

/// The place in `gus` (indices into `gus_enu_m`, at most [`HOME_LAST_GUS`]) of the first GU of
/// the shortest horizontal path from `pos_enu_m` through all of them to `home_enu_m` (every
/// order tried; the first of equally short paths).
pub fn home_last_first(
    pos_enu_m: &Vector3<f64>,
    gus_enu_m: &[Vector3<f64>],
    gus: &[usize],
    home_enu_m: &Vector3<f64>,
) -> usize {
    debug_assert!(gus.len() <= HOME_LAST_GUS);
    (0..gus.len())
        .map(|k| {
            let g = &gus_enu_m[gus[k]];
            let via_k =
                horizontal_m(pos_enu_m, g) + shortest_rest_m(g, 1 << k, gus, gus_enu_m, home_enu_m);
            (k, via_k)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(k, _)| k)
}

fn horizontal_m(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).xy().norm()
}

/// The shortest horizontal path from `at` through the GUs of `gus` not in `used` (a bit mask
/// over `gus`) to `home_enu_m`, m ([`home_last_first`]).
fn shortest_rest_m(
    at: &Vector3<f64>,
    used: u32,
    gus: &[usize],
    gus_enu_m: &[Vector3<f64>],
    home_enu_m: &Vector3<f64>,
) -> f64 {
    (0..gus.len())
        .filter(|k| used & (1 << k) == 0)
        .map(|k| {
            let g = &gus_enu_m[gus[k]];
            horizontal_m(at, g) + shortest_rest_m(g, used | (1 << k), gus, gus_enu_m, home_enu_m)
        })
        .min_by(f64::total_cmp)
        .unwrap_or_else(|| horizontal_m(at, home_enu_m))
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

/// The inverse of [`map_action`] for speed, heading and pitch: the action that asks for
/// `speed_mps` along `heading_rad` at `pitch_rad`, with `a3` as the power action. Used by every
/// rule that flies a physical command through the action space (approach, fence braking).
pub fn action_from_physical(
    speed_mps: f64,
    heading_rad: f64,
    pitch_rad: f64,
    a3: f64,
    v_max_mps: f64,
) -> [f64; ACTION_DIM] {
    [
        speed_mps / v_max_mps * 2.0 - 1.0,
        heading_rad / PI,
        pitch_rad / FRAC_PI_2,
        a3,
    ]
}

/// One step of the mission's kinematics under the planner action `action`: [`map_action`], then
/// the speed change over dt with the heading and pitch as the command (13a–13g). The one place
/// an action is flown, for the environment and the rehearsal of the way home.
pub fn fly_action(
    state: &UavState,
    action: &[f64],
    p: &MissionParams,
    power_range_db: f64,
) -> (PhysicalAction, StepOutcome) {
    let act = map_action(action, p.limits.v_max_mps, p.p_max_dbm, power_range_db);
    let out = step(
        state,
        &KinematicCommand {
            accel_mps2: (act.speed_mps - state.speed_mps) / p.dt_s,
            roll_rad: 0.0,
            pitch_rad: act.pitch_rad,
            yaw_rad: act.heading_rad,
        },
        &p.limits,
        &p.fence,
        p.dt_s,
    );
    (act, out)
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
    let remaining = |i: usize| remaining_bits(delivered_bits[i], p.payload_bits);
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

/// What a planner sees at one step: what the UAV knows onboard.
#[derive(Clone, Copy)]
pub struct PlannerInput<'a> {
    /// The normalised observation ([`crate::obs::ObsSpec`]).
    pub obs: &'a [f32],
    pub state: &'a UavState,
    pub t_s: f64,
    pub gus_enu_m: &'a [Vector3<f64>],
    pub delivered_bits: &'a [f64],
    pub params: &'a MissionParams,
    /// The velocity the last step commanded, as the onboard supervisor passed it: what the
    /// supervisor limits this step's change from, ENU m/s. `None` where the state's velocity is
    /// that velocity (the environment flies each command exactly).
    pub commanded_vel_enu_mps: Option<Vector3<f64>>,
    /// What the target rule picks the target by ([`target_gu`]).
    pub visits: &'a Visits,
    /// The planning channel and the return radius, m, for rules that rehearse the way home
    /// ([`crate::homeward::way_home_finishes`]); `None` where there is no channel to ask.
    pub way_home: Option<(&'a dyn ChannelModel, f64)>,
}

impl std::fmt::Debug for PlannerInput<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerInput")
            .field("obs", &self.obs)
            .field("state", self.state)
            .field("t_s", &self.t_s)
            .field("gus_enu_m", &self.gus_enu_m)
            .field("delivered_bits", &self.delivered_bits)
            .field("params", self.params)
            .field("commanded_vel_enu_mps", &self.commanded_vel_enu_mps)
            .field("visits", self.visits)
            .field(
                "way_home",
                &self.way_home.map(|(c, r)| (c.name().to_owned(), r)),
            )
            .finish()
    }
}

/// A planner: one action in [−1, 1]^4 per step ([`map_action`]).
pub trait Planner: Send {
    fn name(&self) -> &str;
    fn act(&mut self, input: &PlannerInput<'_>) -> [f64; ACTION_DIM];

    /// The target rule the observation must follow for this planner (a learned policy's, from
    /// its card); `None` for planners that do not read the observation (the environment keeps
    /// its own).
    fn target_rule(&self) -> Option<TargetRule> {
        None
    }

    /// What this planner's target rule picks the target by for the mission it was made for,
    /// when the planner planned it itself (a learned policy with the stops target carries its
    /// stop plan); `None` lets the environment plan them ([`crate::tour::visits_for`]).
    fn planned_visits(&self) -> Option<&Visits> {
        None
    }

    /// Whether a fixed rule flies the way home at `input` instead of the planner (a learned
    /// policy's automatic or early return, by its card); the onboard controller flies its own
    /// return phase then. Asked at most once per step (a learned policy's rule remembers the mission:
    /// [`crate::policy_driver::PolicyDriver::returns_home`]). `false` for planners that fly home
    /// themselves.
    fn returns_home(&mut self, _input: &PlannerInput<'_>) -> bool {
        false
    }

    /// Steps of this mission that a fixed rule flew instead of the planner's own decision (a
    /// learned policy's stall guard); 0 for planners without one.
    fn rescue_steps(&self) -> u64 {
        0
    }

    /// The planner's own account of its planning (an optimiser's iterations, solve time,
    /// failures), for `summary.json`; `None` for planners that have none.
    fn planning_report(&self) -> Option<serde_json::Value> {
        None
    }

    /// The fence margin and response lag of the supervisor that rules this planner's output in
    /// flight (the link's round trip included), for a planner that brakes for the fence the
    /// supervisor's way (a learned policy's keep-out); others ignore it.
    fn supervised_by(&mut self, _keep_out: FenceKeepOut) {}
}

#[cfg(test)]
mod tests;
