//! "A GU is finished": the payload rule every planner, the environment, the evaluation and the
//! onboard controller share, below the rest of the mission.

/// Acknowledged bits this close to the payload count as the whole payload. Deliveries are sums
/// of `rate·dt` in f64, and the last one, `payload − delivered`, can leave a rounding remainder
/// (about 1e-8 bits for a 40 Mbit payload): a GU must not stay "unfinished" over it.
pub const PAYLOAD_TOLERANCE_BITS: f64 = 1e-6;

/// Whether a GU that has acknowledged `delivered_bits` has its whole payload: the one rule the
/// environment, the planners, the evaluation and the onboard controller use.
pub fn gu_finished(delivered_bits: f64, payload_bits: f64) -> bool {
    delivered_bits >= payload_bits - PAYLOAD_TOLERANCE_BITS
}

/// Bits a GU still needs: 0 once [`gu_finished`], else `payload − delivered`.
pub fn remaining_bits(delivered_bits: f64, payload_bits: f64) -> f64 {
    if gu_finished(delivered_bits, payload_bits) {
        0.0
    } else {
        payload_bits - delivered_bits
    }
}

/// Whether every GU is [`gu_finished`].
pub fn all_gus_finished(delivered_bits: &[f64], payload_bits: f64) -> bool {
    delivered_bits.iter().all(|d| gu_finished(*d, payload_bits))
}
