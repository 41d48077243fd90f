//! How close synthetic channel samples are to real ones: the SDMetrics-style fidelity metrics
//! of the augmentation report (issue 15), on plain columns of numbers.
//!
//! - [`ks_complement`]: 1 − sup_x |F_R(x) − F_S(x)| per column (the two-sample KS statistic).
//! - [`correlation_similarity`]: 1 − |ρ_S − ρ_R| / 2 per column pair (Pearson; a constant
//!   column's correlation counts as 0).
//! - [`detection`]: how well a classifier tells real rows from synthetic ones on held-out rows —
//!   SDMetrics' LogisticDetection: stratified 3-fold, a robust scaler fitted on the training fold,
//!   L2-regularised logistic regression (C = 1, as scikit-learn's default), the held-out AUC, and
//!   the score 1 − mean_f(2·max(AUC_f, 0.5) − 1).
//!
//! Hand-written (about 150 lines) rather than a crate: the KS statistic and Pearson's ρ are a few
//! lines each, and linfa's logistic regression (ndarray + argmin) would add a second
//! linear-algebra stack for a problem of fewer than ten features, which Newton's method solves
//! exactly here with `nalgebra` (already a dependency).

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand::seq::SliceRandom;

/// 1 − the two-sample Kolmogorov–Smirnov statistic of `real` and `synthetic` (NaNs dropped):
/// 1 for identical empirical distributions, 0 for disjoint ones. `None` if either is empty.
pub fn ks_complement(real: &[f64], synthetic: &[f64]) -> Option<f64> {
    let sorted = |v: &[f64]| {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
        s.sort_by(f64::total_cmp);
        s
    };
    let (r, s) = (sorted(real), sorted(synthetic));
    if r.is_empty() || s.is_empty() {
        return None;
    }
    let (mut i, mut j, mut d) = (0usize, 0usize, 0.0f64);
    while i < r.len() && j < s.len() {
        // Step past every value equal to the smaller of the two heads, in both samples.
        let x = r[i].min(s[j]);
        while i < r.len() && r[i] <= x {
            i += 1;
        }
        while j < s.len() && s[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / r.len() as f64 - j as f64 / s.len() as f64).abs());
    }
    Some(1.0 - d)
}

/// Pearson's correlation of `a` and `b` (pairs with a NaN dropped); 0 when either is constant.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let pairs: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x, *y))
        .collect();
    let n = pairs.len() as f64;
    if pairs.len() < 2 {
        return 0.0;
    }
    let (ma, mb) = pairs
        .iter()
        .fold((0.0, 0.0), |(sa, sb), (x, y)| (sa + x / n, sb + y / n));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in &pairs {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let r = sab / (saa * sbb).sqrt();
    if r.is_finite() { r } else { 0.0 }
}

/// 1 − |ρ_S − ρ_R| / 2 for the column pair (a, b): 1 when the synthetic data keeps the real
/// correlation, 0 when it reverses a perfect one.
pub fn correlation_similarity(real: (&[f64], &[f64]), synthetic: (&[f64], &[f64])) -> f64 {
    1.0 - (pearson(synthetic.0, synthetic.1) - pearson(real.0, real.1)).abs() / 2.0
}

/// The area under the ROC curve of `scores` for the `labels` (true = positive), ties counted
/// half (the Mann–Whitney statistic). `None` without both classes.
pub fn auc(scores: &[f64], labels: &[bool]) -> Option<f64> {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    idx.sort_by(|a, b| scores[*a].total_cmp(&scores[*b]));
    // Average ranks (1-based) over ties.
    let mut rank = vec![0.0; scores.len()];
    let mut k = 0;
    while k < idx.len() {
        let mut e = k;
        while e + 1 < idx.len() && scores[idx[e + 1]] == scores[idx[k]] {
            e += 1;
        }
        let r = (k + e) as f64 / 2.0 + 1.0;
        for i in &idx[k..=e] {
            rank[*i] = r;
        }
        k = e + 1;
    }
    let pos = labels.iter().filter(|l| **l).count() as f64;
    let neg = labels.len() as f64 - pos;
    if pos == 0.0 || neg == 0.0 {
        return None;
    }
    let sum: f64 = rank
        .iter()
        .zip(labels)
        .filter(|(_, l)| **l)
        .map(|(r, _)| r)
        .sum();
    Some((sum - pos * (pos + 1.0) / 2.0) / (pos * neg))
}

/// The columns of a channel sample the metrics compare (the WGAN's tuple).
pub const COLUMNS: [&str; 7] = [
    "uav_x_m", "uav_y_m", "uav_z_m", "gu_x_m", "gu_y_m", "gu_z_m", "gain_db",
];

/// One sample as its [`COLUMNS`].
pub fn row(s: &crate::dataset::Sample) -> Vec<f64> {
    vec![s.uav.x, s.uav.y, s.uav.z, s.gu.x, s.gu.y, s.gu.z, s.gain_db]
}

/// The fidelity of `synthetic` samples against `real` ones.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct QualityReport {
    /// KSComplement per column of [`COLUMNS`] (NaN where a side is empty).
    pub ks_complement: Vec<f64>,
    pub ks_complement_mean: f64,
    /// CorrelationSimilarity averaged over the column pairs.
    pub correlation_similarity_mean: f64,
    pub detection: Option<Detection>,
    /// RMSE of the synthetic gain against the ground truth at the synthetic positions, dB — is
    /// the generated gain physically right? (The real data's own noise floor is σ_meas.)
    pub truth_rmse_db: Option<f64>,
}

/// The report of `synthetic` against `real`; `truth` gives the physical check.
pub fn report(
    real: &[crate::dataset::Sample],
    synthetic: &[crate::dataset::Sample],
    truth: Option<&dyn planner::channel::ChannelModel>,
    seed: u64,
) -> QualityReport {
    let (r, s): (Vec<Vec<f64>>, Vec<Vec<f64>>) = (
        real.iter().map(row).collect(),
        synthetic.iter().map(row).collect(),
    );
    let col = |rows: &[Vec<f64>], k: usize| rows.iter().map(|x| x[k]).collect::<Vec<f64>>();
    let ks: Vec<f64> = (0..COLUMNS.len())
        .map(|k| ks_complement(&col(&r, k), &col(&s, k)).unwrap_or(f64::NAN))
        .collect();
    let mut pairs = vec![];
    for a in 0..COLUMNS.len() {
        for b in a + 1..COLUMNS.len() {
            let (ra, rb, sa, sb) = (col(&r, a), col(&r, b), col(&s, a), col(&s, b));
            pairs.push(correlation_similarity((&ra, &rb), (&sa, &sb)));
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let truth_rmse_db = truth.and_then(|t| truth_rmse_db(synthetic, t));
    QualityReport {
        ks_complement_mean: mean(&ks),
        ks_complement: ks,
        correlation_similarity_mean: mean(&pairs),
        detection: detection(&r, &s, seed),
        truth_rmse_db,
    }
}

/// RMSE of `samples`' gains against `truth` at their positions, dB (None when empty).
pub fn truth_rmse_db(
    samples: &[crate::dataset::Sample],
    truth: &dyn planner::channel::ChannelModel,
) -> Option<f64> {
    if samples.is_empty() {
        return None;
    }
    let mut loss = [0.0];
    let se: f64 = samples
        .iter()
        .map(|x| {
            truth.loss_db_batch(&x.uav, std::slice::from_ref(&x.gu), &mut loss);
            (x.gain_db + loss[0]).powi(2)
        })
        .sum();
    Some((se / samples.len() as f64).sqrt())
}

/// The detection result.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Held-out AUC of real vs synthetic, mean over the folds.
    pub auc: f64,
    /// 1 − mean_f(2·max(AUC_f, 0.5) − 1): 1 when the classifier cannot tell them apart.
    pub score: f64,
}

/// Folds of the detection.
const FOLDS: usize = 3;

/// SDMetrics' LogisticDetection on rows of features (`real` and `synthetic` rows of equal
/// width), with `seed` for the fold shuffle. `None` if either has fewer rows than folds.
pub fn detection(real: &[Vec<f64>], synthetic: &[Vec<f64>], seed: u64) -> Option<Detection> {
    if real.len() < FOLDS || synthetic.len() < FOLDS {
        return None;
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    // Stratified folds: each class shuffled and dealt round-robin.
    let mut fold_of = |n: usize| {
        let mut f: Vec<usize> = (0..n).map(|i| i % FOLDS).collect();
        f.shuffle(&mut rng);
        f
    };
    let rows: Vec<(&Vec<f64>, bool)> = real
        .iter()
        .map(|r| (r, true))
        .chain(synthetic.iter().map(|s| (s, false)))
        .collect();
    let folds: Vec<usize> = fold_of(real.len())
        .into_iter()
        .chain(fold_of(synthetic.len()))
        .collect();
    let mut aucs = vec![];
    for f in 0..FOLDS {
        let (train, test): (Vec<usize>, Vec<usize>) = (0..rows.len()).partition(|i| folds[*i] != f);
        let scaler = RobustScaler::fit(train.iter().map(|i| rows[*i].0));
        let xs = |ix: &[usize]| {
            ix.iter()
                .map(|i| scaler.apply(rows[*i].0))
                .collect::<Vec<_>>()
        };
        let ys = |ix: &[usize]| ix.iter().map(|i| rows[*i].1).collect::<Vec<_>>();
        let w = logistic_fit(&xs(&train), &ys(&train));
        let scores: Vec<f64> = xs(&test).iter().map(|x| logit(&w, x)).collect();
        aucs.push(auc(&scores, &ys(&test))?);
    }
    let n = aucs.len() as f64;
    Some(Detection {
        auc: aucs.iter().sum::<f64>() / n,
        score: 1.0 - aucs.iter().map(|a| 2.0 * a.max(0.5) - 1.0).sum::<f64>() / n,
    })
}

/// Centre by the median, scale by the interquartile range (scikit-learn's RobustScaler).
struct RobustScaler {
    median: Vec<f64>,
    iqr: Vec<f64>,
}

impl RobustScaler {
    fn fit<'a>(rows: impl Iterator<Item = &'a Vec<f64>>) -> Self {
        let rows: Vec<&Vec<f64>> = rows.collect();
        let d = rows.first().map_or(0, |r| r.len());
        let q = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        let (mut median, mut iqr) = (vec![0.0; d], vec![1.0; d]);
        for k in 0..d {
            let mut c: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            c.sort_by(f64::total_cmp);
            median[k] = q(&c, 0.5);
            let r = q(&c, 0.75) - q(&c, 0.25);
            iqr[k] = if r > 0.0 { r } else { 1.0 };
        }
        RobustScaler { median, iqr }
    }

    fn apply(&self, row: &[f64]) -> Vec<f64> {
        row.iter()
            .zip(self.median.iter().zip(&self.iqr))
            .map(|(x, (m, s))| (x - m) / s)
            .collect()
    }
}

/// The linear score w₀ + w·x.
fn logit(w: &DVector<f64>, x: &[f64]) -> f64 {
    w[0] + x
        .iter()
        .zip(w.iter().skip(1))
        .map(|(a, b)| a * b)
        .sum::<f64>()
}

/// L2-regularised logistic regression (penalty ½‖w‖², intercept free, C = 1) by Newton's
/// method: at most 50 steps, stopping when the step is below 1e-8.
fn logistic_fit(x: &[Vec<f64>], y: &[bool]) -> DVector<f64> {
    let d = x.first().map_or(0, |r| r.len()) + 1;
    let mut w = DVector::zeros(d);
    for _ in 0..50 {
        let mut g = DVector::zeros(d);
        let mut h = DMatrix::zeros(d, d);
        for (row, label) in x.iter().zip(y) {
            let z: Vec<f64> = std::iter::once(1.0).chain(row.iter().copied()).collect();
            let zv = DVector::from_vec(z);
            let p = 1.0 / (1.0 + (-w.dot(&zv)).exp());
            g += &zv * (p - f64::from(u8::from(*label)));
            h += &zv * zv.transpose() * (p * (1.0 - p));
        }
        for k in 1..d {
            g[k] += w[k];
            h[(k, k)] += 1.0;
        }
        h[(0, 0)] += 1e-9;
        let Some(step) = h.lu().solve(&g) else { break };
        w -= &step;
        if step.norm() < 1e-8 {
            break;
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn ks_complement_of_known_samples() {
        assert_eq!(ks_complement(&[1.0, 2.0, 3.0], &[3.0, 1.0, 2.0]), Some(1.0));
        assert_eq!(ks_complement(&[1.0, 2.0], &[5.0, 6.0]), Some(0.0));
        // F_R − F_S peaks at x ∈ [2, 3): 2/4 − 0.
        assert_eq!(
            ks_complement(&[1.0, 2.0, 3.0, 4.0], &[3.0, 4.0, 5.0, 6.0]),
            Some(0.5)
        );
        assert_eq!(ks_complement(&[f64::NAN, 1.0], &[1.0]), Some(1.0));
        assert_eq!(ks_complement(&[], &[1.0]), None);
    }

    #[test]
    fn correlation_similarity_keeps_or_loses_the_sign() {
        let a = [1.0, 2.0, 3.0, 4.0];
        let up = [2.0, 4.0, 6.0, 8.0];
        let down = [8.0, 6.0, 4.0, 2.0];
        assert!((correlation_similarity((&a, &up), (&a, &up)) - 1.0).abs() < 1e-12);
        assert!(correlation_similarity((&a, &up), (&a, &down)).abs() < 1e-12);
        // A constant column's correlation counts as 0.
        assert_eq!(pearson(&a, &[1.0; 4]), 0.0);
    }

    #[test]
    fn auc_ranks_with_ties_half() {
        assert_eq!(
            auc(&[0.1, 0.2, 0.8, 0.9], &[false, false, true, true]),
            Some(1.0)
        );
        assert_eq!(
            auc(&[0.9, 0.8, 0.2, 0.1], &[false, false, true, true]),
            Some(0.0)
        );
        assert_eq!(auc(&[0.5; 4], &[false, true, false, true]), Some(0.5));
        assert_eq!(auc(&[0.5, 0.6], &[true, true]), None);
    }

    fn gaussian(n: usize, mean: f64, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let d = Normal::new(0.0, 1.0).expect("normal");
        (0..n)
            .map(|_| {
                let x: f64 = d.sample(&mut rng);
                vec![mean + x, rng.random::<f64>()]
            })
            .collect()
    }

    #[test]
    fn a_report_of_real_against_itself_and_against_noise() {
        use crate::dataset::{Sample, Split};
        use nalgebra::Vector3;
        use planner::channel::ChannelModel;
        // A channel whose loss is the 3D distance in metres / 10 dB.
        struct Toy;
        impl ChannelModel for Toy {
            fn name(&self) -> &str {
                "toy"
            }
            fn loss_db_batch(&self, u: &Vector3<f64>, g: &[Vector3<f64>], out: &mut [f64]) {
                for (o, x) in out.iter_mut().zip(g) {
                    *o = (u - x).norm() / 10.0;
                }
            }
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let sample = |rng: &mut rand::rngs::StdRng, noise_db: f64| {
            let uav = Vector3::new(
                rng.random::<f64>() * 500.0,
                rng.random::<f64>() * 500.0,
                250.0,
            );
            let gu = Vector3::new(
                rng.random::<f64>() * 500.0,
                rng.random::<f64>() * 500.0,
                0.0,
            );
            Sample {
                gu,
                uav,
                gain_db: -(uav - gu).norm() / 10.0 + noise_db * (rng.random::<f64>() - 0.5),
                group: 0,
                split: Split::Train,
            }
        };
        let real: Vec<Sample> = (0..400).map(|_| sample(&mut rng, 0.0)).collect();
        let twin: Vec<Sample> = (0..400).map(|_| sample(&mut rng, 0.0)).collect();
        let good = report(&real, &twin, Some(&Toy), 1);
        assert!(good.ks_complement_mean > 0.9, "{good:?}");
        assert!(good.truth_rmse_db.expect("rmse") < 1e-9, "{good:?}");
        // The same positions with the gain scrambled by ±20 dB: the physics check sees it.
        let noisy: Vec<Sample> = (0..400).map(|_| sample(&mut rng, 40.0)).collect();
        let bad = report(&real, &noisy, Some(&Toy), 1);
        assert!(bad.truth_rmse_db.expect("rmse") > 8.0, "{bad:?}");
        assert!(
            bad.correlation_similarity_mean < good.correlation_similarity_mean,
            "{bad:?}"
        );
    }

    #[test]
    fn detection_cannot_tell_one_distribution_from_itself_and_can_tell_a_shift() {
        let real = gaussian(600, 0.0, 1);
        let same = detection(&real, &gaussian(600, 0.0, 2), 7).expect("same");
        assert!(same.auc < 0.56 && same.score > 0.88, "{same:?}");
        let shifted = detection(&real, &gaussian(600, 4.0, 3), 7).expect("shifted");
        assert!(shifted.auc > 0.97 && shifted.score < 0.06, "{shifted:?}");
        assert_eq!(detection(&real[..2], &real, 1), None);
    }
}
