//! Generalised advantage estimation (Schulman et al. 2016, as in CleanRL's continuous PPO), with
//! terminations and truncations kept apart:
//!
//! `δ_t = r_t + γ·(1 − term_t)·V(s_{t+1}) − V(s_t)`,
//! `A_t = δ_t + γλ·(1 − end_t)·A_{t+1}`, `R_t = A_t + V(s_t)`,
//!
//! where `s_{t+1}` is the state the step really reached (before any reset), `term_t` says it is
//! terminal (its value is 0) and `end_t = term_t ∨ trunc_t` says the episode ended there, so the
//! recursion does not run into the next episode. A time-out is not a terminal state: its
//! `V(s_{t+1})` is bootstrapped, unlike CleanRL, which treats both alike.

/// One step of one environment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    pub reward: f32,
    /// V(s_t).
    pub value: f32,
    /// V(s_{t+1}) of the state actually reached (before a reset).
    pub next_value: f32,
    pub terminated: bool,
    pub truncated: bool,
}

/// Advantages and returns of a time-major rollout: `steps[t * n_envs + e]` is step `t` of
/// environment `e`. Returns `(advantages, returns)` in the same layout.
pub fn gae(steps: &[StepRecord], n_envs: usize, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    let n = n_envs.max(1);
    let t_len = steps.len() / n;
    let mut adv = vec![0.0f32; steps.len()];
    for e in 0..n {
        let mut next_adv = 0.0f32;
        for t in (0..t_len).rev() {
            let s = &steps[t * n + e];
            let not_term = if s.terminated { 0.0 } else { 1.0 };
            let not_end = if s.terminated || s.truncated {
                0.0
            } else {
                1.0
            };
            let delta = s.reward + gamma * not_term * s.next_value - s.value;
            next_adv = delta + gamma * lambda * not_end * next_adv;
            adv[t * n + e] = next_adv;
        }
    }
    let returns = adv.iter().zip(steps).map(|(a, s)| a + s.value).collect();
    (adv, returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(term: [bool; 3], trunc: [bool; 3]) -> Vec<StepRecord> {
        let r = [1.0, 0.0, 2.0];
        let v = [0.5, 0.4, 0.3];
        let v_next = [0.4, 0.3, 0.6];
        (0..3)
            .map(|t| StepRecord {
                reward: r[t],
                value: v[t],
                next_value: v_next[t],
                terminated: term[t],
                truncated: trunc[t],
            })
            .collect()
    }

    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    /// γ = 0.9, λ = 0.8 by hand: δ = (0.86, −0.13, 2.24);
    /// A2 = 2.24, A1 = −0.13 + 0.72·2.24 = 1.4828, A0 = 0.86 + 0.72·1.4828 = 1.927616.
    #[test]
    fn matches_the_hand_computed_example() {
        let (a, r) = gae(&steps([false; 3], [false; 3]), 1, 0.9, 0.8);
        close(&a, &[1.927616, 1.4828, 2.24]);
        close(&r, &[2.427616, 1.8828, 2.54]);
    }

    /// A termination at t = 1 zeroes V(s_2) there and cuts the recursion: δ1 = −0.4,
    /// A1 = −0.4, A0 = 0.86 − 0.72·0.4 = 0.572. A truncation there cuts the recursion but keeps
    /// the bootstrap: A1 = δ1 = −0.13, A0 = 0.86 − 0.72·0.13 = 0.7664.
    #[test]
    fn terminations_and_truncations_differ() {
        let (a, _) = gae(&steps([false, true, false], [false; 3]), 1, 0.9, 0.8);
        close(&a, &[0.572, -0.4, 2.24]);
        let (a, _) = gae(&steps([false; 3], [false, true, false]), 1, 0.9, 0.8);
        close(&a, &[0.7664, -0.13, 2.24]);
    }

    #[test]
    fn environments_are_independent_in_the_time_major_layout() {
        let one = steps([false; 3], [false; 3]);
        let other = steps([false, true, false], [false; 3]);
        let interleaved: Vec<StepRecord> = (0..3).flat_map(|t| [one[t], other[t]]).collect();
        let (a, _) = gae(&interleaved, 2, 0.9, 0.8);
        close(&[a[0], a[2], a[4]], &[1.927616, 1.4828, 2.24]);
        close(&[a[1], a[3], a[5]], &[0.572, -0.4, 2.24]);
    }
}
