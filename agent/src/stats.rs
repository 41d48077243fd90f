//! Sample statistics shared by the flight summary and the benchmark: one percentile rule.

use serde::Serialize;

/// The `q`-quantile of an ascending `sorted` sample: the element at `⌊n·q⌋` (the last for
/// q = 1); NaN for an empty sample.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() as f64 * q) as usize).min(sorted.len() - 1)]
}

/// Percentiles of a sample, in the sample's unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    pub n: usize,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Percentiles {
    pub fn of(mut v: Vec<f64>) -> Percentiles {
        v.sort_by(f64::total_cmp);
        Percentiles {
            n: v.len(),
            p50: percentile(&v, 0.5),
            p99: percentile(&v, 0.99),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// A stream's period and jitter: (median interval, p99 of |interval − median|), ms, from
/// intervals in s; (0, 0) without intervals.
pub fn jitter_ms(intervals_s: &[f64]) -> (f64, f64) {
    if intervals_s.is_empty() {
        return (0.0, 0.0);
    }
    let med = Percentiles::of(intervals_s.iter().map(|x| x * 1e3).collect()).p50;
    let dev = intervals_s.iter().map(|x| (x * 1e3 - med).abs()).collect();
    (med, Percentiles::of(dev).p99)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_pick_the_floor_rank() {
        let p = Percentiles::of((1..=100).rev().map(f64::from).collect());
        assert_eq!((p.n, p.p50, p.p99, p.max), (100, 51.0, 100.0, 100.0));
        let one = Percentiles::of(vec![7.0]);
        assert_eq!((one.p50, one.p99), (7.0, 7.0));
        assert!(Percentiles::of(vec![]).p50.is_nan());
    }

    #[test]
    fn jitter_is_the_spread_around_the_median_period() {
        let (med, p99) = jitter_ms(&[0.1, 0.1, 0.102, 0.1, 0.097]);
        assert!((med - 100.0).abs() < 1e-9, "{med}");
        assert!((p99 - 3.0).abs() < 1e-9, "{p99}");
        assert_eq!(jitter_ms(&[]), (0.0, 0.0));
    }
}
