//! Seeded synthetic city from ITU-R P.1410 statistics.
//!
//! α is the built-up area ratio, β the number of buildings per km² and γ the scale of the
//! Rayleigh distribution of building heights (m). On a Manhattan grid this gives square buildings
//! of width `W = 1000·√(α/β)` m separated by streets of width `S = 1000/√β − W` m. Street centre
//! lines run along x = k·(W + S) and y = k·(W + S), so the origin (the UAV's start) is a crossing.

use rand::{Rng, SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};

use super::{Building, Site};

/// ITU-R P.1410 environment presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CityPreset {
    Suburban,
    Urban,
    DenseUrban,
    HighRiseUrban,
}

impl CityPreset {
    /// `(α, β per km², γ m)`.
    pub fn p1410(self) -> (f64, f64, f64) {
        match self {
            CityPreset::Suburban => (0.1, 750.0, 8.0),
            CityPreset::Urban => (0.3, 500.0, 15.0),
            CityPreset::DenseUrban => (0.5, 300.0, 20.0),
            CityPreset::HighRiseUrban => (0.5, 300.0, 50.0),
        }
    }
}

/// Parameters of a synthetic Manhattan-grid city covering `[0, size_m]²`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SyntheticCity {
    /// Built-up area ratio α, in (0, 1).
    pub alpha: f64,
    /// Buildings per km², β.
    pub beta_per_km2: f64,
    /// Rayleigh height scale γ, m.
    pub gamma_m: f64,
    /// Side of the covered square, m.
    pub size_m: f64,
    /// Heights are clamped to this range, m: a Rayleigh draw can be ~0 (no one-storey-less
    /// buildings) and the paper assumes every roof below the UAV's lowest altitude.
    pub min_height_m: f64,
    pub max_height_m: f64,
}

impl SyntheticCity {
    pub fn preset(preset: CityPreset, size_m: f64) -> Self {
        let (alpha, beta_per_km2, gamma_m) = preset.p1410();
        SyntheticCity {
            alpha,
            beta_per_km2,
            gamma_m,
            size_m,
            min_height_m: 3.0,
            max_height_m: 200.0,
        }
    }

    /// Building width W, m.
    pub fn building_width_m(&self) -> f64 {
        1000.0 * (self.alpha / self.beta_per_km2).sqrt()
    }

    /// Street width S, m.
    pub fn street_width_m(&self) -> f64 {
        1000.0 / self.beta_per_km2.sqrt() - self.building_width_m()
    }

    /// Grid pitch W + S, m.
    pub fn pitch_m(&self) -> f64 {
        1000.0 / self.beta_per_km2.sqrt()
    }

    /// The city for `seed`: same parameters and seed → the same buildings.
    pub fn generate(&self, seed: u64) -> Site {
        let mut rng = StdRng::seed_from_u64(seed);
        let (w, s, p) = (
            self.building_width_m(),
            self.street_width_m(),
            self.pitch_m(),
        );
        let n = (self.size_m / p).ceil() as usize;
        let mut buildings = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let x0 = i as f64 * p + s / 2.0;
                let y0 = j as f64 * p + s / 2.0;
                // Inverse-CDF Rayleigh draw: h = γ·√(−2 ln(1 − U)).
                let u: f64 = rng.random();
                let h = (self.gamma_m * (-2.0 * (1.0 - u).ln()).sqrt())
                    .clamp(self.min_height_m, self.max_height_m);
                if x0 >= self.size_m || y0 >= self.size_m {
                    continue;
                }
                if let Ok(b) = Building::rectangle([x0, y0], [x0 + w, y0 + w], h) {
                    buildings.push(b);
                }
            }
        }
        Site::with_cell_size(buildings, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urban_grid_has_the_p1410_geometry() {
        let city = SyntheticCity::preset(CityPreset::Urban, 1000.0);
        assert!((city.building_width_m() - 24.49).abs() < 0.01);
        assert!((city.street_width_m() - 20.23).abs() < 0.01);
        let site = city.generate(1);
        // ceil(1000 / 44.72) = 23 blocks a side.
        assert_eq!(site.buildings().len(), 23 * 23);
        let built: f64 = site.buildings().iter().map(|b| b.area_m2()).sum();
        let covered = 23.0 * 44.72f64;
        let ratio = built / (covered * covered);
        assert!((ratio - 0.3).abs() < 0.01, "{ratio}");
        // Rayleigh(15) has mean 15·√(π/2) = 18.8 m.
        let mean_h: f64 = site.buildings().iter().map(|b| b.height_m()).sum::<f64>()
            / site.buildings().len() as f64;
        assert!((mean_h - 18.8).abs() < 1.5, "{mean_h}");
        // The start point is in a street.
        assert!(!site.is_inside_building([0.0, 0.0]));
        assert!(site.is_inside_building([10.115 + 12.0, 10.115 + 12.0]));
    }

    #[test]
    fn same_seed_same_city() {
        let city = SyntheticCity::preset(CityPreset::DenseUrban, 500.0);
        let (a, b, c) = (city.generate(3), city.generate(3), city.generate(4));
        assert_eq!(a.buildings(), b.buildings());
        assert_ne!(a.buildings(), c.buildings());
    }
}
