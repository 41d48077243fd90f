//! The reward of the mission MDP (paper section III.C), in one place: its weights
//! ([`RewardWeights`]), the shaping potential ([`potential`]) and the whole per-step reward
//! ([`step_reward`]: r1 time and fence contact, r2 data, r3 early completion, r4 time-out, the
//! low-elevation penalty and potential-based shaping).

use serde::{Deserialize, Serialize};

/// Reward weights (all per the documented unit): r1 time and fence, r2 data, r3 completion, r4
/// time-out, and the shaping and elevation terms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    /// r1: cost of each second spent (the objective is time), per s.
    pub time_per_s: f64,
    /// r1: cost of a step that hits the geofence.
    pub fence_contact: f64,
    /// r2: reward for delivering one whole payload (proportional to the bits delivered).
    pub data_per_payload: f64,
    /// r3: early-completion bonus, scaled by the unused fraction of T_max.
    pub completion_bonus: f64,
    /// r4: time-out penalty, scaled by the fraction of all payload still missing (plus the same
    /// again if the payload is complete but the UAV is not back).
    pub timeout_penalty: f64,
    /// Penalty per second while the elevation angle to the target GU is below
    /// `elevation_threshold_deg` (the paper's elevation penalty: low angles mean NLoS).
    pub low_elevation_per_s: f64,
    pub elevation_threshold_deg: f64,
    /// Potential-based shaping `γΦ(s') − Φ(s)` with
    /// `Φ = −(per_gu · unfinished GUs + distance / X)`: distance to the target GU
    /// while serving, to the start once every GU is complete (the return leg); Φ = 0 at success.
    pub shaping: f64,
    /// Φ's term per unfinished GU. It must exceed the largest jump in distance when the target
    /// switches (√2: the box's diagonal over X), or finishing a GU would *lower* Φ and a policy
    /// learns to leave the last bits of each payload undelivered.
    pub shaping_per_gu: f64,
    /// Discount used by the shaping term (match the learner's γ to keep it policy-invariant).
    pub gamma: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            time_per_s: 0.03,
            fence_contact: 0.05,
            data_per_payload: 1.0,
            completion_bonus: 5.0,
            timeout_penalty: 5.0,
            low_elevation_per_s: 0.005,
            elevation_threshold_deg: 30.0,
            shaping: 1.0,
            shaping_per_gu: 1.5,
            gamma: 0.99,
        }
    }
}

/// Φ(s) = −(per_gu · unfinished GUs + distance / X), the distance being to the shaping target
/// (the target GU, [`crate::mission::target_gu`], horizontally; the start once every GU is
/// finished).
pub fn potential(w: &RewardWeights, unfinished_gus: usize, distance_m: f64, side_m: f64) -> f64 {
    -(w.shaping_per_gu * unfinished_gus as f64 + distance_m / side_m)
}

/// Everything one step's reward depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardTerms {
    pub dt_s: f64,
    /// The step hit the geofence.
    pub fence_contact: bool,
    /// Bits delivered to all GUs this step, and the payload per GU.
    pub delivered_bits: f64,
    pub payload_bits: f64,
    /// The elevation to the target GU is below the threshold.
    pub low_elevation: bool,
    /// Φ before and after the step (0 after in the success state).
    pub phi_before: f64,
    pub phi_after: f64,
    /// Success this step, charged `return_s` of flight home still to come.
    pub terminated: bool,
    pub return_s: f64,
    /// Mission time after the step and T_max, s.
    pub t_s: f64,
    pub t_max_s: f64,
    /// T_max reached first, with the share of all payload still missing and whether the
    /// payload was complete but the UAV not back.
    pub truncated: bool,
    pub missing_share: f64,
    pub complete_but_away: bool,
}

/// The reward of one step.
pub fn step_reward(w: &RewardWeights, t: &RewardTerms) -> f64 {
    let mut reward = -w.time_per_s * t.dt_s;
    if t.fence_contact {
        reward -= w.fence_contact;
    }
    reward += w.data_per_payload * t.delivered_bits / t.payload_bits;
    if t.low_elevation {
        reward -= w.low_elevation_per_s * t.dt_s;
    }
    reward += w.shaping * (w.gamma * t.phi_after - t.phi_before);
    if t.terminated {
        // With the return left to a fixed rule, charge its shortest time now: finishing the
        // service far from the start must not look cheaper than it is.
        reward -= w.time_per_s * t.return_s;
        reward += w.completion_bonus * (1.0 - (t.t_s + t.return_s) / t.t_max_s).max(0.0);
    }
    if t.truncated {
        reward -=
            w.timeout_penalty * (t.missing_share + if t.complete_but_away { 1.0 } else { 0.0 });
    }
    reward
}

#[cfg(test)]
mod tests {
    use super::*;

    fn terms() -> RewardTerms {
        RewardTerms {
            dt_s: 1.0,
            fence_contact: false,
            delivered_bits: 0.0,
            payload_bits: 1e6,
            low_elevation: false,
            phi_before: -1.0,
            phi_after: -1.0,
            terminated: false,
            return_s: 0.0,
            t_s: 10.0,
            t_max_s: 100.0,
            truncated: false,
            missing_share: 0.0,
            complete_but_away: false,
        }
    }

    #[test]
    fn each_term_adds_its_weight_alone() {
        let w = RewardWeights::default();
        let base = step_reward(&w, &terms());
        let d = |t: RewardTerms| step_reward(&w, &t) - base;
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(
            d(RewardTerms {
                fence_contact: true,
                ..terms()
            }),
            -w.fence_contact
        ));
        assert!(close(
            d(RewardTerms {
                delivered_bits: 5e5,
                ..terms()
            }),
            0.5 * w.data_per_payload
        ));
        assert!(close(
            d(RewardTerms {
                low_elevation: true,
                ..terms()
            }),
            -w.low_elevation_per_s
        ));
        // Finishing at 10 s with 20 s of return charged: time for the return, bonus for the rest.
        assert!(close(
            d(RewardTerms {
                terminated: true,
                return_s: 20.0,
                ..terms()
            }),
            -w.time_per_s * 20.0 + w.completion_bonus * 0.7
        ));
        assert!(close(
            d(RewardTerms {
                truncated: true,
                missing_share: 0.25,
                complete_but_away: false,
                ..terms()
            }),
            -w.timeout_penalty * 0.25
        ));
        // The time cost and the shaping of a step that changes nothing: γΦ − Φ with Φ = −1.
        assert!(close(base, -w.time_per_s + w.shaping * (1.0 - w.gamma)));
    }

    #[test]
    fn the_potential_counts_unfinished_gus_and_distance_over_the_side() {
        let w = RewardWeights::default();
        assert_eq!(potential(&w, 0, 0.0, 1000.0), 0.0);
        assert!((potential(&w, 2, 500.0, 1000.0) + (2.0 * w.shaping_per_gu + 0.5)).abs() < 1e-12);
    }
}
