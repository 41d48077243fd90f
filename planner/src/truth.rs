//! The site-specific ground-truth channel: the "measurement" the CKM learns from and every planner
//! is finally scored by.
//!
//! `L = FSPL + η_LoS + σ_LoS·s` when the straight GU–UAV segment clears every building, and
//! `L = FSPL + min(Deygout(edges), cap) + σ_NLoS·s` when it does not, with `s` the unit-variance
//! correlated shadowing field of [`crate::shadowing`]. The knife edges are the roof edges where
//! the segment enters and leaves each blocking building, in the vertical plane of the link
//! (ITU-R P.526, [`crate::diffraction`]). A measurement adds i.i.d. Gaussian noise of σ_meas on
//! top: that part is unlearnable by construction and sets the accuracy floor of any predictor.

use std::ops::ControlFlow;
use std::sync::Arc;

use nalgebra::Vector3;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::a2g::{SPEED_OF_LIGHT_MPS, fspl_db};
use crate::diffraction::{ProfilePoint, deygout_loss_db};
use crate::shadowing::ShadowingField;
use crate::site::Site;

/// Parameters of the ground truth. Defaults are documented values for 2 GHz urban links.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundTruthParams {
    /// Mean excess loss of a clear link, dB (Al-Hourani urban η_LoS).
    pub eta_los_db: f64,
    /// Shadowing σ of clear links, dB (measured A2G LoS shadowing: 2.6 dB, Matolak & Sun).
    pub los_shadow_sigma_db: f64,
    /// Shadowing σ of blocked links, dB (measured A2G NLoS: up to 5.3 dB, Khawaja et al.).
    pub nlos_shadow_sigma_db: f64,
    /// Distance the GU must move to decorrelate the shadowing to 1/e, m (3GPP: tens of metres).
    pub decorrelation_gu_m: f64,
    /// Distance the UAV must move to decorrelate the shadowing to 1/e, m. Larger than the GU's:
    /// the UAV is hundreds of metres away, so its motion changes the path's angle little.
    pub decorrelation_uav_m: f64,
    /// Random Fourier features of the shadowing field.
    pub shadow_features: usize,
    /// i.i.d. measurement noise σ_meas, dB (0 disables it).
    pub measurement_noise_db: f64,
    /// Cap on the diffraction loss, dB: beyond it other paths (reflections, scattering) dominate.
    pub diffraction_cap_db: f64,
    /// Deygout recursion depth (2 = principal edge plus one secondary edge on each side).
    pub deygout_depth: u32,
}

impl Default for GroundTruthParams {
    fn default() -> Self {
        GroundTruthParams {
            eta_los_db: 1.0,
            los_shadow_sigma_db: 2.6,
            nlos_shadow_sigma_db: 5.3,
            decorrelation_gu_m: 40.0,
            decorrelation_uav_m: 120.0,
            shadow_features: 64,
            measurement_noise_db: 1.0,
            diffraction_cap_db: 40.0,
            deygout_depth: 2,
        }
    }
}

/// One evaluated link, with its loss broken down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkTruth {
    pub los: bool,
    pub distance_m: f64,
    pub fspl_db: f64,
    /// η_LoS for a clear link, the capped diffraction loss for a blocked one.
    pub excess_db: f64,
    pub shadowing_db: f64,
    /// Total noise-free loss, dB.
    pub loss_db: f64,
}

/// The ground-truth channel over a site.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    site: Arc<Site>,
    params: GroundTruthParams,
    carrier_hz: f64,
    wavelength_m: f64,
    shadow: ShadowingField,
}

impl GroundTruth {
    pub fn new(site: Arc<Site>, carrier_hz: f64, params: GroundTruthParams, seed: u64) -> Self {
        let shadow = ShadowingField::new(
            seed,
            params.shadow_features,
            params.decorrelation_gu_m,
            params.decorrelation_uav_m,
        );
        GroundTruth {
            site,
            params,
            carrier_hz,
            wavelength_m: SPEED_OF_LIGHT_MPS / carrier_hz,
            shadow,
        }
    }

    pub fn site(&self) -> &Arc<Site> {
        &self.site
    }

    pub fn params(&self) -> &GroundTruthParams {
        &self.params
    }

    pub fn carrier_hz(&self) -> f64 {
        self.carrier_hz
    }

    /// Noise-free loss of the link between a GU and the UAV, with its breakdown.
    pub fn link(&self, gu: &Vector3<f64>, uav: &Vector3<f64>) -> LinkTruth {
        let distance_m = (uav - gu).norm();
        let fspl = fspl_db(self.carrier_hz, distance_m);
        let diffraction = self.diffraction_db(gu, uav);
        let (los, excess_db, sigma) = match diffraction {
            None => (
                true,
                self.params.eta_los_db,
                self.params.los_shadow_sigma_db,
            ),
            Some(d) => (false, d, self.params.nlos_shadow_sigma_db),
        };
        let shadowing_db = sigma * self.shadow.value(gu, uav);
        LinkTruth {
            los,
            distance_m,
            fspl_db: fspl,
            excess_db,
            shadowing_db,
            loss_db: fspl + excess_db + shadowing_db,
        }
    }

    /// Noise-free loss in dB.
    pub fn loss_db(&self, gu: &Vector3<f64>, uav: &Vector3<f64>) -> f64 {
        self.link(gu, uav).loss_db
    }

    /// A "measured" loss: the noise-free loss plus i.i.d. N(0, σ_meas²) noise drawn from `rng`.
    pub fn measured_loss_db(
        &self,
        gu: &Vector3<f64>,
        uav: &Vector3<f64>,
        rng: &mut impl Rng,
    ) -> f64 {
        let noise: f64 = rng.sample(StandardNormal);
        self.loss_db(gu, uav) + self.params.measurement_noise_db * noise
    }

    /// `None` for a clear link, else the capped multiple knife-edge loss in dB.
    fn diffraction_db(&self, p: &Vector3<f64>, q: &Vector3<f64>) -> Option<f64> {
        let mut edges: Vec<ProfilePoint> = Vec::new();
        let (lo, hi) = Site::ordered(p, q);
        let track_m = ((hi.x - lo.x).powi(2) + (hi.y - lo.y).powi(2)).sqrt();
        let _ = self.site.for_each_blocking(lo, hi, |b| {
            // Both roof edges are candidates; Deygout picks the one that matters.
            edges.push(ProfilePoint {
                s_m: b.t_in * track_m,
                z_m: b.roof_m,
            });
            edges.push(ProfilePoint {
                s_m: b.t_out * track_m,
                z_m: b.roof_m,
            });
            ControlFlow::Continue(())
        });
        if edges.is_empty() {
            return None;
        }
        let a = ProfilePoint {
            s_m: 0.0,
            z_m: lo.z,
        };
        let b = ProfilePoint {
            s_m: track_m,
            z_m: hi.z,
        };
        let loss = deygout_loss_db(a, b, &edges, self.wavelength_m, self.params.deygout_depth);
        // A blocked link is never better than grazing (J(0) ≈ 6 dB) even if an edge sits exactly
        // at an end point of the track, where Deygout cannot place it strictly inside.
        Some(
            loss.max(crate::diffraction::knife_edge_loss_db(0.0))
                .min(self.params.diffraction_cap_db),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::Building;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    fn no_shadow() -> GroundTruthParams {
        GroundTruthParams {
            los_shadow_sigma_db: 0.0,
            nlos_shadow_sigma_db: 0.0,
            ..GroundTruthParams::default()
        }
    }

    #[test]
    fn clear_link_is_fspl_plus_eta_los() {
        let site = Arc::new(Site::new(vec![]));
        let gt = GroundTruth::new(site, 2.0e9, no_shadow(), 1);
        let l = gt.link(&v(0.0, 0.0, 1.5), &v(600.0, 800.0, 1.5));
        assert!(l.los);
        assert!((l.loss_db - (fspl_db(2.0e9, 1000.0) + 1.0)).abs() < 1e-9);
    }

    #[test]
    fn wall_grazing_the_line_gives_six_db() {
        // GU at (0, 0, 1.5), UAV at (100, 0, 201.5): the ray is at 99.5 m where it meets a 2 m
        // thick wall at x = 49. A roof just above that puts the near roof edge on the line: ν ≈ 0,
        // J ≈ 6 dB; the far roof edge lies 4 m under the line from the near edge to the UAV and
        // costs nothing.
        let wall = Building::rectangle([49.0, -50.0], [51.0, 50.0], 99.5 + 1e-3).expect("wall");
        let gt = GroundTruth::new(Arc::new(Site::new(vec![wall])), 2.0e9, no_shadow(), 1);
        let l = gt.link(&v(0.0, 0.0, 1.5), &v(100.0, 0.0, 201.5));
        assert!(!l.los);
        assert!((l.excess_db - 6.03).abs() < 0.05, "{l:?}");
    }

    #[test]
    fn deeper_blockage_costs_more_and_is_capped() {
        let tall = |h: f64| {
            let w = Building::rectangle([20.0, -50.0], [30.0, 50.0], h).expect("wall");
            GroundTruth::new(Arc::new(Site::new(vec![w])), 2.0e9, no_shadow(), 1)
        };
        let (gu, uav) = (v(0.0, 0.0, 1.5), v(400.0, 0.0, 300.0));
        let shallow = tall(25.0).link(&gu, &uav);
        let deep = tall(60.0).link(&gu, &uav);
        assert!(!shallow.los && !deep.los);
        assert!(
            deep.excess_db > shallow.excess_db + 5.0,
            "{shallow:?} {deep:?}"
        );
        let capped = GroundTruth::new(
            Arc::new(Site::new(vec![
                Building::rectangle([2.0, -50.0], [30.0, 50.0], 150.0).expect("tower"),
            ])),
            2.0e9,
            no_shadow(),
            1,
        )
        .link(&gu, &uav);
        assert_eq!(capped.excess_db, 40.0);
    }

    #[test]
    fn shadowing_uses_the_state_sigma_and_noise_is_iid() {
        use rand::{SeedableRng, rngs::StdRng};
        let site = Arc::new(Site::new(vec![]));
        let gt = GroundTruth::new(site, 2.0e9, GroundTruthParams::default(), 3);
        let (gu, uav) = (v(10.0, 10.0, 1.5), v(300.0, 300.0, 400.0));
        let l = gt.link(&gu, &uav);
        let s = l.shadowing_db / 2.6;
        assert!(s.abs() < 5.0);
        let mut rng = StdRng::seed_from_u64(1);
        let n = 4000;
        let errs: Vec<f64> = (0..n)
            .map(|_| gt.measured_loss_db(&gu, &uav, &mut rng) - l.loss_db)
            .collect();
        let mean = errs.iter().sum::<f64>() / n as f64;
        let sd = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(mean.abs() < 0.06 && (sd - 1.0).abs() < 0.05, "{mean} {sd}");
    }
}
