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
/// The newest observation version this build writes. Exported policies bake the layout and the
/// meaning of its features in, so a change to either needs a new version (and a new arm in
/// [`ObsSpec::with_target`] and [`ObsSpec::target_rule`]); this build reads versions 2 to 4.
pub const OBS_SPEC_VERSION: u32 = HOME_LAST_TARGET_VERSION;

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
        };
        ObsSpec { version, max_gus }
    }

    /// The target rule of this version; `None` for a version this build does not read.
    pub fn target_rule(&self) -> Option<TargetRule> {
        match self.version {
            NEAREST_TARGET_VERSION => Some(TargetRule::Nearest),
            TOUR_TARGET_VERSION => Some(TargetRule::Tour),
            HOME_LAST_TARGET_VERSION => Some(TargetRule::HomeLast),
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
    let target =
        target_gu(&q, o.gus_enu_m, o.delivered_bits, p.payload_bits, o.visits).map(|(i, _)| i);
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
