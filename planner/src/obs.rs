//! The observation: its documented layout ([`ObsSpec`], versioned because exported policies
//! bake it in) and the one builder ([`build_observation`]) shared by the training environment
//! and the onboard controller, so a policy sees the same features in both.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

use crate::a2g::received_power_dbm;
use crate::kinematics::UavState;
use crate::mission::{MissionParams, TargetRule, Visits, gu_finished, remaining_bits, target_gu};

/// The observation version of the layout with the nearest-GU target ([`TargetRule::Nearest`]).
pub const NEAREST_TARGET_VERSION: u32 = 2;
/// The same features with the tour target ([`TargetRule::Tour`]).
pub const TOUR_TARGET_VERSION: u32 = 3;
/// The same features with the home-last target ([`TargetRule::HomeLast`]).
pub const HOME_LAST_TARGET_VERSION: u32 = 4;
/// The same features with the stops target ([`TargetRule::Stops`]): `target_fwd`, `target_left`
/// and `target_dz` describe the closed tour's next stop instead of the target GU.
pub const STOPS_TARGET_VERSION: u32 = 5;
/// The newest observation version this build writes. Exported policies bake the layout and the
/// meaning of its features in, so a change to either needs a new version (and a new arm in
/// [`ObsSpec::with_target`] and [`ObsSpec::target_rule`]); this build reads versions 2 to 5.
pub const OBS_SPEC_VERSION: u32 = STOPS_TARGET_VERSION;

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
    /// Index of `gu*_mask` (1 if the GU exists, 0 in an empty slot) within a GU block.
    pub const GU_MASK_FEATURE: usize = 7;
    /// Scale of the received-power margin features (`target_rx_margin`, `gu*_rx_margin`), dB.
    pub const RX_MARGIN_SCALE_DB: f64 = 40.0;
    /// Offset and scale of the `gu*_loss` features, dB.
    pub const LOSS_OFFSET_DB: f64 = 100.0;
    pub const LOSS_SCALE_DB: f64 = 20.0;
    /// The dB features are clamped to ± this (in scaled units).
    pub const DB_FEATURE_CLAMP: f64 = 5.0;

    /// The layout for `max_gus` GU slots with the nearest-GU target (version 2).
    pub fn new(max_gus: usize) -> Self {
        Self::with_target(max_gus, TargetRule::Nearest)
    }

    /// The layout for `max_gus` GU slots with the target picked by `rule`.
    pub fn with_target(max_gus: usize, rule: TargetRule) -> Self {
        let version = match rule {
            TargetRule::Nearest => NEAREST_TARGET_VERSION,
            TargetRule::Tour => TOUR_TARGET_VERSION,
            TargetRule::HomeLast => HOME_LAST_TARGET_VERSION,
            TargetRule::Stops => STOPS_TARGET_VERSION,
        };
        ObsSpec { version, max_gus }
    }

    /// The target rule of this version; `None` for a version this build does not read.
    pub fn target_rule(&self) -> Option<TargetRule> {
        match self.version {
            NEAREST_TARGET_VERSION => Some(TargetRule::Nearest),
            TOUR_TARGET_VERSION => Some(TargetRule::Tour),
            HOME_LAST_TARGET_VERSION => Some(TargetRule::HomeLast),
            STOPS_TARGET_VERSION => Some(TargetRule::Stops),
            _ => None,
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
            // The shaping target (by the version's rule, else the start) in the heading frame:
            // what a relative-heading policy steers by, without learning atan2 and its ±π seam.
            // Its point is the target GU, or from version 5 the closed tour's stop for it.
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

impl ObsSpec {
    /// The range of every feature in order ([`Self::layout`]), for a mission `p` whose GUs lie
    /// inside the fence's horizontal square at heights from 0 to H_min: each feature's scaling
    /// applied to the extremes of what it scales (a position inside the fence, a speed up to
    /// V_max, a clamped dB feature, a share). What a gymnasium `Box` declares.
    pub fn bounds(&self, p: &MissionParams) -> Vec<(f64, f64)> {
        let x_m = p.side_m();
        let (lo, hi) = (p.fence.min_enu_m, p.fence.max_enu_m);
        let h_m = hi[2] - lo[2];
        // A horizontal offset inside the square, in either body axis, and a 3-D distance.
        let across = std::f64::consts::SQRT_2;
        let diagonal = (2.0 * x_m * x_m + hi[2] * hi[2]).sqrt() / x_m;
        let db = ObsSpec::DB_FEATURE_CLAMP;
        let unit = (0.0, 1.0);
        let sym = |b: f64| (-b, b);
        let mut v = vec![
            (lo[0] / x_m, hi[0] / x_m),
            (lo[1] / x_m, hi[1] / x_m),
            unit,
            unit,
            sym(1.0),
            sym(1.0),
            sym(1.0),
            // The last step may pass T_max by up to one step.
            (0.0, 1.0 + p.dt_s / p.t_max_s),
            (0.0, diagonal),
            unit,
            sym(across),
            sym(across),
            sym(1.0),
            sym(db),
            unit,
            unit,
            sym(across),
            sym(across),
        ];
        debug_assert_eq!(v.len(), Self::UAV_FEATURES);
        debug_assert!(h_m > 0.0);
        for _ in 0..self.max_gus {
            v.extend([
                sym(1.0),
                sym(1.0),
                sym(1.0),
                sym(db),
                sym(db),
                unit,
                unit,
                unit,
            ]);
        }
        v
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
    /// Mission time at which each GU last acknowledged data, s (0 until it has).
    pub last_progress_s: &'a [f64],
    /// Planning-channel loss to each GU at the UAV's position, dB.
    pub loss_db: &'a [f64],
    /// Which GUs were associated in the last step.
    pub associated: &'a [bool],
    /// Transmit power of the last step, dBm.
    pub last_tx_dbm: f64,
    /// What the target rule picks the target by ([`target_gu`]).
    pub visits: &'a Visits,
}

/// `(P_r − P_min) / 40 dB`, clamped: how far above (or below) association a link is.
fn rx_margin_feature(rx_dbm: f64, p_min_dbm: f64) -> f64 {
    ((rx_dbm - p_min_dbm) / ObsSpec::RX_MARGIN_SCALE_DB)
        .clamp(-ObsSpec::DB_FEATURE_CLAMP, ObsSpec::DB_FEATURE_CLAMP)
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
    let remaining = |i: usize| remaining_bits(o.delivered_bits[i], p.payload_bits);
    let done = (0..n)
        .filter(|&i| gu_finished(o.delivered_bits[i], p.payload_bits))
        .count();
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
    // The shaping target of the environment ([`target_gu`]), else the start.
    debug_assert!(
        o.spec.target_rule() == Some(o.visits.rule()),
        "the visits must follow the observation version's rule"
    );
    let target = target_gu(&q, o.gus_enu_m, o.delivered_bits, p.payload_bits, o.visits);
    let (cy, sy) = (s.yaw_rad.cos(), s.yaw_rad.sin());
    let body = |d: Vector3<f64>| ((d.x * cy + d.y * sy) / x_m, (-d.x * sy + d.y * cy) / x_m);
    let (start_fwd, start_left) = body(p.start_enu_m - q);
    let (tgt_fwd, tgt_left, tgt_dz, tgt_margin, tgt_remaining, tgt_idle) = match target {
        Some(t) => {
            let i = t.gu;
            let (f, l) = body(t.point_enu_m - q);
            let rx = received_power_dbm(o.last_tx_dbm, o.loss_db[i]);
            (
                f,
                l,
                (t.point_enu_m.z - q.z) / p.fence.max_enu_m[2],
                rx_margin_feature(rx, p.p_min_dbm),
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
            rx_margin_feature(rx, p.p_min_dbm),
            ((o.loss_db[i] - ObsSpec::LOSS_OFFSET_DB) / ObsSpec::LOSS_SCALE_DB)
                .clamp(-ObsSpec::DB_FEATURE_CLAMP, ObsSpec::DB_FEATURE_CLAMP),
            remaining(i) / p.payload_bits,
            f64::from(u8::from(o.associated[i])),
        ];
        for (k, v) in f.into_iter().enumerate() {
            out[base + k] = v as f32;
        }
        out[base + ObsSpec::GU_MASK_FEATURE] = 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mask_index_names_the_mask_feature_of_every_block() {
        let spec = ObsSpec::new(3);
        let names = spec.layout();
        assert_eq!(names.len(), spec.dim());
        for i in 0..3 {
            let k = ObsSpec::UAV_FEATURES + i * ObsSpec::GU_FEATURES + ObsSpec::GU_MASK_FEATURE;
            assert_eq!(names[k].name, format!("gu{i}_mask"));
        }
    }

    proptest::proptest! {
        #[test]
        fn every_feature_stays_within_its_bounds(
            uav in (0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64),
            speed in 0.0..1.0f64,
            yaw in -7.0..7.0f64,
            pitch in -1.5..1.5f64,
            t in 0.0..1.0f64,
            gus in proptest::collection::vec((0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64, -60.0..260.0f64), 1..=4),
            delivered in proptest::collection::vec(0.0..1.2f64, 4),
            tx in 0.0..1.0f64,
            rule in 0..4usize,
            stop in (0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64),
        ) {
            use crate::mission::{PlannedStop, StopPlan};
            let world = crate::scenario::Scenario::paper().build().expect("world");
            let p = MissionParams::from_world(&world);
            let (lo, hi) = (p.fence.min_enu_m, p.fence.max_enu_m);
            let at = |f: f64, k: usize| lo[k] + f * (hi[k] - lo[k]);
            let state = UavState {
                pos_enu_m: Vector3::new(at(uav.0, 0), at(uav.1, 1), at(uav.2, 2)),
                speed_mps: speed * p.limits.v_max_mps,
                yaw_rad: yaw,
                pitch_rad: pitch,
                ..UavState::at_rest(p.start_enu_m)
            };
            let g: Vec<Vector3<f64>> = gus
                .iter()
                .map(|&(x, y, z, _)| Vector3::new(at(x, 0), at(y, 1), z * lo[2]))
                .collect();
            let n = g.len();
            let loss: Vec<f64> = gus.iter().map(|q| q.3).collect();
            let d: Vec<f64> = delivered[..n].iter().map(|f| f * p.payload_bits).collect();
            let rule = TargetRule::ALL[rule];
            let visits = match rule {
                TargetRule::Stops => Visits::Stops(StopPlan::new(
                    vec![PlannedStop {
                        pos_enu_m: Vector3::new(at(stop.0, 0), at(stop.1, 1), at(stop.2, 2)),
                        gus: (0..n).collect(),
                        credit_bits: vec![0.0; n],
                    }],
                    &p,
                )),
                r => crate::tour::visits_for(r, &p, &g).expect("planned without a channel"),
            };
            let spec = ObsSpec::with_target(4, rule);
            let mut out = vec![0.0f32; spec.dim()];
            build_observation(
                &ObsInput {
                    spec,
                    params: &p,
                    state: &state,
                    t_s: t * (p.t_max_s + p.dt_s),
                    gus_enu_m: &g,
                    delivered_bits: &d,
                    last_progress_s: &vec![0.0; n],
                    loss_db: &loss,
                    associated: &vec![true; n],
                    last_tx_dbm: p.p_min_dbm + tx * (p.p_max_dbm - p.p_min_dbm),
                    visits: &visits,
                },
                &mut out,
            );
            let names = spec.layout();
            for (k, ((v, (a, b)), f)) in out.iter().zip(spec.bounds(&p)).zip(&names).enumerate() {
                let v = f64::from(*v);
                proptest::prop_assert!(
                    a - 1e-6 <= v && v <= b + 1e-6,
                    "{k} {}: {v} outside [{a}, {b}]", f.name
                );
            }
        }
    }

    #[test]
    fn each_version_this_build_reads_names_its_target_rule() {
        for rule in TargetRule::ALL {
            assert_eq!(ObsSpec::with_target(4, rule).target_rule(), Some(rule));
        }
        assert_eq!(ObsSpec::new(4).target_rule(), Some(TargetRule::Nearest));
        let newest = ObsSpec {
            version: OBS_SPEC_VERSION,
            max_gus: 4,
        };
        assert!(newest.target_rule().is_some());
        for version in [1, OBS_SPEC_VERSION + 1] {
            assert_eq!(
                ObsSpec {
                    version,
                    max_gus: 4
                }
                .target_rule(),
                None
            );
        }
    }
}
