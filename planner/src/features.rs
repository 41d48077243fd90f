//! The CKM's input features, built by one function that training (models) and onboard inference
//! (agent) both call, so the two can never disagree.
//!
//! Layout version [`CKM_FEATURE_VERSION`], [`CKM_FEATURES`] values, all roughly in [−1, 1]:
//!
//! | index | feature | scaling |
//! |---|---|---|
//! | 0–2 | GU position | x/X, y/X, z/H_max |
//! | 3–5 | UAV position | x/X, y/X, (z − H_min)/(H_max − H_min) |
//! | 6 | link distance | d / (X·√2 + H_max) |
//! | 7 | elevation angle | θ / 90° |
//! | 8 … 8+K−1 | clearance profile | (roof height − ray height) / 50 m at `k·Δs` from the GU along the ground track, k = 1..K, clipped to [−1, 1]; −1 beyond the UAV |
//! | 8+K | built-up fraction | share of a disc of radius `density_radius_m` around the GU covered by buildings |
//! | 9+K | mean roof height | mean height over that disc / 50 m |
//!
//! The A2G prior `−L̂` (eq. 3) is not a feature here: the CKM graphs take it as a second input in
//! dB and normalise it inside the graph like the gain (KF: one more input; KD: added to the output).
//!
//! The profile starts at the GU because a link from a street is blocked, if at all, within the
//! first tens of metres, where the ray is still below the roofs.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::a2g::elevation_deg;
use crate::site::Site;

/// Version of the feature layout; bump on any change (models record it in their card).
pub const CKM_FEATURE_VERSION: u32 = 1;

/// Clearance-profile samples K.
pub const PROFILE_POINTS: usize = 16;

/// Number of features (without the KF model's extra A2G input).
pub const CKM_FEATURES: usize = 10 + PROFILE_POINTS;

/// Height scale of clearances and roof heights, m.
const HEIGHT_SCALE_M: f64 = 50.0;

/// Geometry of the feature builder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureSpec {
    pub version: u32,
    /// Area side X, m.
    pub size_m: f64,
    pub h_min_m: f64,
    pub h_max_m: f64,
    /// Spacing Δs of the clearance profile, m.
    pub profile_step_m: f64,
    /// Radius of the density disc around the GU, m.
    pub density_radius_m: f64,
}

impl FeatureSpec {
    pub fn new(size_m: f64, h_min_m: f64, h_max_m: f64) -> Self {
        FeatureSpec {
            version: CKM_FEATURE_VERSION,
            size_m,
            h_min_m,
            h_max_m,
            profile_step_m: 5.0,
            density_radius_m: 30.0,
        }
    }

    /// Documentation of each feature, in order.
    pub fn names(&self) -> Vec<String> {
        let mut v: Vec<String> = [
            "gu_x",
            "gu_y",
            "gu_z",
            "uav_x",
            "uav_y",
            "uav_z",
            "distance",
            "elevation",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.extend(
            (1..=PROFILE_POINTS).map(|k| format!("clearance_{}m", k as f64 * self.profile_step_m)),
        );
        v.push("built_up_fraction".into());
        v.push("mean_roof_height".into());
        v
    }
}

/// Writes the features of the link `gu`–`uav` into `out` (`out.len() == CKM_FEATURES`).
pub fn ckm_features(
    site: &Site,
    spec: &FeatureSpec,
    gu: &Vector3<f64>,
    uav: &Vector3<f64>,
    out: &mut [f32],
) {
    ckm_features_around(site, spec, gu, &gu_surroundings(site, spec, gu), uav, out);
}

/// The features that depend on the GU alone (the density disc around it, the last two), which a
/// caller flying over fixed GUs can compute once per GU ([`ckm_features_around`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuSurroundings {
    built_up_fraction: f32,
    mean_roof_height: f32,
}

/// The density disc around `gu`: an 8 × 8 lattice clipped to the disc of `density_radius_m`.
pub fn gu_surroundings(site: &Site, spec: &FeatureSpec, gu: &Vector3<f64>) -> GuSurroundings {
    let r = spec.density_radius_m;
    let (mut inside, mut built, mut height) = (0usize, 0usize, 0.0f64);
    for i in 0..8 {
        for j in 0..8 {
            let (ox, oy) = ((i as f64 + 0.5) / 4.0 - 1.0, (j as f64 + 0.5) / 4.0 - 1.0);
            if ox * ox + oy * oy > 1.0 {
                continue;
            }
            inside += 1;
            let h = site.roof_height_at([gu.x + ox * r, gu.y + oy * r]);
            if h > 0.0 {
                built += 1;
                height += h;
            }
        }
    }
    GuSurroundings {
        built_up_fraction: (built as f64 / inside.max(1) as f64) as f32,
        mean_roof_height: (height / inside.max(1) as f64 / HEIGHT_SCALE_M) as f32,
    }
}

/// [`ckm_features`] with the GU's surroundings already computed by [`gu_surroundings`] for the
/// same `gu`, `site` and `spec`: the same values, without the disc's 52 roof lookups.
pub fn ckm_features_around(
    site: &Site,
    spec: &FeatureSpec,
    gu: &Vector3<f64>,
    around: &GuSurroundings,
    uav: &Vector3<f64>,
    out: &mut [f32],
) {
    let x = spec.size_m;
    let dz_box = (spec.h_max_m - spec.h_min_m).max(1e-9);
    let d = uav - gu;
    let track = d.xy().norm();
    let head = [
        gu.x / x,
        gu.y / x,
        gu.z / spec.h_max_m,
        uav.x / x,
        uav.y / x,
        (uav.z - spec.h_min_m) / dz_box,
        d.norm() / (x * std::f64::consts::SQRT_2 + spec.h_max_m),
        elevation_deg(uav, gu) / 90.0,
    ];
    for (o, v) in out.iter_mut().zip(head) {
        *o = v as f32;
    }
    for k in 0..PROFILE_POINTS {
        let s = (k + 1) as f64 * spec.profile_step_m;
        let c = if s >= track {
            -1.0
        } else {
            let t = s / track;
            let p = [gu.x + t * d.x, gu.y + t * d.y];
            let ray = gu.z + t * d.z;
            ((site.roof_height_at(p) - ray) / HEIGHT_SCALE_M).clamp(-1.0, 1.0)
        };
        out[8 + k] = c as f32;
    }
    out[8 + PROFILE_POINTS] = around.built_up_fraction;
    out[9 + PROFILE_POINTS] = around.mean_roof_height;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::Building;

    #[test]
    fn clearance_profile_sees_the_wall_next_to_the_gu() {
        // A 30 m wall 10 m east of the GU, 5 m thick.
        let wall = Building::rectangle([10.0, -50.0], [15.0, 50.0], 30.0).expect("wall");
        let site = Site::new(vec![wall]);
        let spec = FeatureSpec::new(1000.0, 250.0, 750.0);
        let gu = Vector3::new(0.0, 0.0, 1.5);
        let mut f = vec![0.0f32; CKM_FEATURES];
        // East, low elevation: the ray at 10–15 m is far below the roof.
        ckm_features(&site, &spec, &gu, &Vector3::new(800.0, 0.0, 250.0), &mut f);
        let c10 = f[8 + 1]; // 10 m
        let ray = 1.5 + 10.0 / 800.0 * 248.5;
        assert!((c10 as f64 - (30.0 - ray) / 50.0).abs() < 1e-6, "{c10}");
        assert!(f[8] < 0.0); // 5 m: street, the ray is above the ground
        // West: nothing in the way.
        ckm_features(&site, &spec, &gu, &Vector3::new(-800.0, 0.0, 250.0), &mut f);
        assert!(f[8..8 + PROFILE_POINTS].iter().all(|c| *c < 0.0));
        // Density: the wall covers x ∈ [10, 15] of the 30 m disc.
        let frac = f[8 + PROFILE_POINTS];
        assert!(frac > 0.05 && frac < 0.25, "{frac}");
        assert_eq!(spec.names().len(), CKM_FEATURES);
    }

    #[test]
    fn features_are_bounded() {
        let site = crate::site::synthetic::SyntheticCity::preset(
            crate::site::synthetic::CityPreset::Urban,
            1000.0,
        )
        .generate(1);
        let spec = FeatureSpec::new(1000.0, 250.0, 750.0);
        let mut f = vec![0.0f32; CKM_FEATURES];
        for k in 0..200 {
            let gu = Vector3::new((k * 37 % 1000) as f64, (k * 91 % 1000) as f64, 1.5);
            let uav = Vector3::new(
                (k * 53 % 1000) as f64,
                (k * 17 % 1000) as f64,
                250.0 + (k % 50) as f64 * 10.0,
            );
            ckm_features(&site, &spec, &gu, &uav, &mut f);
            assert!(f.iter().all(|v| v.is_finite() && v.abs() <= 1.5), "{f:?}");
        }
    }
}
