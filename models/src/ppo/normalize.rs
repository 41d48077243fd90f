//! Running observation statistics (per feature mean and variance), merged batch by batch with
//! Chan et al.'s parallel update as gym's `RunningMeanStd` does, and the normalisation
//! `clip((x − μ) / √(σ² + ε), ±clip)` that the exported policy carries inside its graph.

use serde::{Deserialize, Serialize};

/// Per-feature running mean and variance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    /// Samples seen (starts at a tiny count so the first batch dominates, as in gym).
    pub count: f64,
}

/// ε under the square root, as gym's NormalizeObservation.
pub const NORM_EPS: f64 = 1e-8;

impl RunningMeanStd {
    pub fn new(dim: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch of rows (`batch.len()` a multiple of `dim`).
    pub fn update(&mut self, batch: &[f32]) {
        let d = self.dim();
        if d == 0 || batch.len() < d {
            return;
        }
        let n = (batch.len() / d) as f64;
        for k in 0..d {
            let col = batch.chunks_exact(d).map(|r| f64::from(r[k]));
            let b_mean = col.clone().sum::<f64>() / n;
            let b_var = col.map(|x| (x - b_mean).powi(2)).sum::<f64>() / n;
            let delta = b_mean - self.mean[k];
            let total = self.count + n;
            let m2 = self.var[k] * self.count + b_var * n + delta * delta * self.count * n / total;
            self.mean[k] += delta * n / total;
            self.var[k] = m2 / total;
        }
        self.count += n;
    }

    /// Normalises `row` in place, clipping to ±`clip`.
    pub fn normalize(&self, row: &mut [f32], clip: f64) {
        for ((x, m), v) in row.iter_mut().zip(&self.mean).zip(&self.var) {
            *x = ((f64::from(*x) - m) / (v + NORM_EPS).sqrt()).clamp(-clip, clip) as f32;
        }
    }

    /// A normalised copy of the rows `raw` (`raw.len()` a multiple of `dim`).
    pub fn normalized_rows(&self, raw: &[f32], clip: f64) -> Vec<f32> {
        let mut o = raw.to_vec();
        for row in o.chunks_mut(self.dim().max(1)) {
            self.normalize(row, clip);
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_merge_to_the_whole_sample_statistics() {
        let data: Vec<f32> = (0..60)
            .map(|i| ((i * 37) % 11) as f32 * 0.5 - (i % 2) as f32)
            .collect();
        // Two features, 30 rows, fed in uneven batches.
        let mut r = RunningMeanStd::new(2);
        r.update(&data[..8]);
        r.update(&data[8..30]);
        r.update(&data[30..]);
        for k in 0..2 {
            let col: Vec<f64> = data.chunks(2).map(|c| f64::from(c[k])).collect();
            let m = col.iter().sum::<f64>() / 30.0;
            let v = col.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 30.0;
            // The 1e-4 prior count shifts the result by about 1e-5 of the spread.
            assert!((r.mean[k] - m).abs() < 1e-4, "{} vs {m}", r.mean[k]);
            assert!(
                (r.var[k] - v).abs() < 1e-3 * v.max(1.0),
                "{} vs {v}",
                r.var[k]
            );
        }
        assert!((r.count - 30.0).abs() < 1e-3);
    }

    #[test]
    fn normalisation_centres_scales_and_clips() {
        let r = RunningMeanStd {
            mean: vec![1.0, -2.0],
            var: vec![4.0, 0.25],
            count: 10.0,
        };
        let mut row = [3.0f32, 10.0];
        r.normalize(&mut row, 5.0);
        assert!((row[0] - 1.0).abs() < 1e-6, "{row:?}");
        assert_eq!(row[1], 5.0, "(10 + 2) / 0.5 = 24, clipped to 5");
    }
}
