//! Column transforms between channel samples and the WGAN's model space.
//!
//! A sample's columns are those of [`crate::quality::COLUMNS`]: UAV x, y, z, GU x, y, z, gain.
//! Two transforms:
//! - [`Transform::MinMax`] (the paper's, section IV: "normalised to the scene's size", gains
//!   "min–max"): every column min–max scaled to [−1, 1] over the real data; the generator's
//!   outputs are linear, so nothing keeps a generated position inside the box.
//! - [`Transform::Physical`]: positions scaled from their *box* (the geofence for the UAV, the
//!   area for the GU) and generated through tanh, so every generated position is inside it; the
//!   value generated is not the gain but the **excess loss over free space**,
//!   `e = −g − FSPL(d)` (standardised), whose range is a few tens of dB instead of the gain's
//!   ~60 dB of distance-driven spread, and whose NLoS tail is the part left to learn.
//!
//! Constant columns (the GU height of a campaign) are not generated: they are fixed at their
//! value. In [`Mode::Conditional`] only the value is generated, for given positions; its
//! condition is the shared CKM feature vector ([`planner::features`]) of those positions.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use planner::a2g::fspl_db;
use planner::scenario::World;

use crate::dataset::{Sample, Split};

/// Position columns: UAV x, y, z, GU x, y, z.
pub const POSITIONS: usize = 6;

/// Group id given to generated samples (they belong to no measurement flight).
pub const SYNTHETIC_GROUP: u32 = u32::MAX;

/// What the generator produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The whole tuple (positions and gain) from noise: the paper's WGAN.
    Joint,
    /// The gain for given positions, from noise and the positions' CKM features.
    Conditional,
}

/// How columns are mapped to model space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Transform {
    MinMax,
    Physical,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Joint => "joint",
            Mode::Conditional => "conditional",
        }
    }
}

impl Transform {
    pub fn name(self) -> &'static str {
        match self {
            Transform::MinMax => "minmax",
            Transform::Physical => "physical",
        }
    }
}

/// The fitted transform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Codec {
    pub mode: Mode,
    pub transform: Transform,
    pub carrier_hz: f64,
    /// Per position column, the range mapped to [−1, 1].
    pub lo: [f64; POSITIONS],
    pub hi: [f64; POSITIONS],
    /// Position columns that are constant in the data, with their value (not generated).
    pub fixed: [Option<f64>; POSITIONS],
    /// The generated value `v` (gain for MinMax, excess loss for Physical) is `offset + m·scale`
    /// for the model-space value `m`.
    pub value_offset: f64,
    pub value_scale: f64,
}

fn span(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    })
}

fn position(s: &Sample, k: usize) -> f64 {
    match k {
        0..=2 => s.uav[k],
        _ => s.gu[k - 3],
    }
}

/// The excess loss of a link over free space, dB: `−g − FSPL(d)`.
pub fn excess_loss_db(carrier_hz: f64, uav: &Vector3<f64>, gu: &Vector3<f64>, gain_db: f64) -> f64 {
    -gain_db - fspl_db(carrier_hz, (uav - gu).norm())
}

impl Codec {
    /// Fits the transform on `real` (non-empty); the Physical boxes come from `world`.
    pub fn fit(mode: Mode, transform: Transform, world: &World, real: &[Sample]) -> Codec {
        let carrier_hz = world.scenario.radio.carrier_hz;
        let (mut lo, mut hi, mut fixed) = ([0.0; POSITIONS], [1.0; POSITIONS], [None; POSITIONS]);
        let f = world.fence;
        let size = world.scenario.area.size_m;
        for k in 0..POSITIONS {
            let (a, b) = span(real.iter().map(|s| position(s, k)));
            if b - a < 1e-9 {
                fixed[k] = Some(a);
            }
            (lo[k], hi[k]) = match transform {
                Transform::MinMax => (a, if b > a { b } else { a + 1.0 }),
                Transform::Physical => match k {
                    0..=2 => (f.min_enu_m[k], f.max_enu_m[k]),
                    3 | 4 => (0.0, size),
                    _ => (a.min(0.0), if b > a.min(0.0) { b } else { a + 1.0 }),
                },
            };
        }
        let values: Vec<f64> = real
            .iter()
            .map(|s| match transform {
                Transform::MinMax => s.gain_db,
                Transform::Physical => excess_loss_db(carrier_hz, &s.uav, &s.gu, s.gain_db),
            })
            .collect();
        let (value_offset, value_scale) = match transform {
            Transform::MinMax => {
                let (a, b) = span(values.iter().copied());
                ((a + b) / 2.0, ((b - a) / 2.0).max(1e-6))
            }
            Transform::Physical => {
                let n = values.len().max(1) as f64;
                let mean = values.iter().sum::<f64>() / n;
                let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
                (mean, var.sqrt().max(1e-6))
            }
        };
        Codec {
            mode,
            transform,
            carrier_hz,
            lo,
            hi,
            fixed,
            value_offset,
            value_scale,
        }
    }

    /// The generated position columns (those not fixed), in order.
    pub fn free_positions(&self) -> Vec<usize> {
        (0..POSITIONS)
            .filter(|k| self.fixed[*k].is_none())
            .collect()
    }

    /// Width of the generator's output.
    pub fn out_dim(&self) -> usize {
        match self.mode {
            Mode::Joint => self.free_positions().len() + 1,
            Mode::Conditional => 1,
        }
    }

    /// Which generator outputs pass through tanh (the Physical positions).
    pub fn tanh_outputs(&self) -> Vec<bool> {
        let mut t = vec![];
        if self.mode == Mode::Joint {
            t.extend(
                self.free_positions()
                    .iter()
                    .map(|_| self.transform == Transform::Physical),
            );
        }
        t.push(false);
        t
    }

    fn to_unit(&self, k: usize, v: f64) -> f64 {
        2.0 * (v - self.lo[k]) / (self.hi[k] - self.lo[k]) - 1.0
    }

    fn unit_to(&self, k: usize, m: f64) -> f64 {
        self.lo[k] + (m + 1.0) / 2.0 * (self.hi[k] - self.lo[k])
    }

    /// The model-space value of a sample's gain.
    pub fn encode_value(&self, s: &Sample) -> f64 {
        let v = match self.transform {
            Transform::MinMax => s.gain_db,
            Transform::Physical => excess_loss_db(self.carrier_hz, &s.uav, &s.gu, s.gain_db),
        };
        (v - self.value_offset) / self.value_scale
    }

    /// The gain, dB, of the model-space value `m` for a link between `uav` and `gu`.
    pub fn decode_gain(&self, m: f64, uav: &Vector3<f64>, gu: &Vector3<f64>) -> f64 {
        let v = self.value_offset + m * self.value_scale;
        match self.transform {
            Transform::MinMax => v,
            Transform::Physical => -(v + fspl_db(self.carrier_hz, (uav - gu).norm())),
        }
    }

    /// A sample as its joint model-space row: the free positions, then the value.
    pub fn encode_joint(&self, s: &Sample) -> Vec<f32> {
        let mut row: Vec<f32> = self
            .free_positions()
            .iter()
            .map(|&k| self.to_unit(k, position(s, k)) as f32)
            .collect();
        row.push(self.encode_value(s) as f32);
        row
    }

    /// The sample of a joint model-space row (as [`Codec::encode_joint`] lays it out).
    pub fn decode_joint(&self, row: &[f32]) -> Sample {
        let mut p = [0.0; POSITIONS];
        let mut it = row.iter();
        for (k, slot) in p.iter_mut().enumerate() {
            *slot = match self.fixed[k] {
                Some(v) => v,
                None => self.unit_to(k, f64::from(*it.next().unwrap_or(&0.0))),
            };
        }
        let uav = Vector3::new(p[0], p[1], p[2]);
        let gu = Vector3::new(p[3], p[4], p[5]);
        let m = f64::from(*it.next().unwrap_or(&0.0));
        Sample {
            gain_db: self.decode_gain(m, &uav, &gu),
            uav,
            gu,
            group: SYNTHETIC_GROUP,
            split: Split::Train,
        }
    }

    /// Share of `samples` with a position outside this codec's box (the MinMax generator's
    /// linear outputs can leave it).
    pub fn outside_box_fraction(&self, world: &World, samples: &[Sample]) -> f64 {
        let size = world.scenario.area.size_m;
        let out = samples
            .iter()
            .filter(|s| {
                !world.fence.contains(&s.uav)
                    || !(0.0..=size).contains(&s.gu.x)
                    || !(0.0..=size).contains(&s.gu.y)
            })
            .count();
        out as f64 / samples.len().max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{DatasetConfig, generate};
    use planner::scenario::Scenario;

    #[test]
    fn rows_round_trip_and_constant_columns_are_fixed() -> anyhow::Result<()> {
        let world = Scenario::paper().build()?;
        let real = generate(
            &world,
            &DatasetConfig {
                samples: 500,
                ..DatasetConfig::default()
            },
            |_| {},
        )?;
        for t in [Transform::MinMax, Transform::Physical] {
            let c = Codec::fit(Mode::Joint, t, &world, &real);
            // The GU height is constant: five positions and the value are generated.
            assert_eq!(c.fixed[5], Some(world.scenario.gus.height_m));
            assert_eq!(c.out_dim(), 6);
            for s in real.iter().take(50) {
                let row = c.encode_joint(s);
                assert!(row[..5].iter().all(|v| (-1.0..=1.0).contains(v)), "{row:?}");
                let back = c.decode_joint(&row);
                assert!((back.uav - s.uav).norm() < 1e-3 && (back.gu - s.gu).norm() < 1e-3);
                assert!((back.gain_db - s.gain_db).abs() < 1e-3, "{t:?}");
            }
            let values: Vec<f64> = real.iter().map(|s| c.encode_value(s)).collect();
            match t {
                // Min–max: exactly [−1, 1].
                Transform::MinMax => {
                    let (a, b) = span(values.iter().copied());
                    assert!((a + 1.0).abs() < 1e-9 && (b - 1.0).abs() < 1e-9);
                }
                // Standardised excess loss: mean 0, std 1.
                Transform::Physical => {
                    let mean = values.iter().sum::<f64>() / values.len() as f64;
                    assert!(mean.abs() < 1e-9);
                }
            }
        }
        Ok(())
    }
}
