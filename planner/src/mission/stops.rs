//! The stops target's plan ([`super::TargetRule::Stops`]): the closed tour's stops, the credit
//! it leaves each by, and how far along them the UAV is.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::payload::{gu_finished, remaining_bits};

/// The closed tour's stops in flight order, as the stops target follows them
/// ([`super::TargetRule::Stops`]), and the next one. The closed tour flies to each stop in turn, skips
/// one whose GUs are all finished, and at a stop hovers while some GU of it is pending
/// ([`stop_pending`]); so the target's next stop is passed once all its GUs are finished, or
/// once the UAV is within `pass_radius_m` of it (in 3-D, as the tour arrives) with none pending
/// ([`StopPlan::advance`]). The radius is wider than the tour's own 1 m arrival, because a
/// policy flies through a stop rather than braking onto it: half a step's flight at V_max. Not
/// copied: the tour also gives a stop up after its stall time without data
/// ([`crate::planners::heuristic::HeuristicConfig`]); here the stall guard is the remedy.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopPlan {
    pub stops: Vec<PlannedStop>,
    pub pass_radius_m: f64,
    /// The next stop (`stops.len()` once every stop is passed).
    #[serde(default)]
    pub next: usize,
}

impl StopPlan {
    /// Where a mission resumed from acknowledged bits alone stands (the path is not known):
    /// every leading stop with no GU pending counts as passed.
    pub fn resume(&mut self, delivered_bits: &[f64], payload_bits: f64) {
        self.next = 0;
        while let Some(stop) = self.stops.get(self.next) {
            if stop.pending_gu(delivered_bits, payload_bits).is_some() {
                break;
            }
            self.next += 1;
        }
    }

    /// Passes the stops the UAV at `pos_enu_m` is done with, given each GU's acknowledged bits.
    pub fn advance(&mut self, pos_enu_m: &Vector3<f64>, delivered_bits: &[f64], payload_bits: f64) {
        while let Some(stop) = self.stops.get(self.next) {
            let finished = stop.unfinished_gu(delivered_bits, payload_bits).is_none();
            let pending = stop.pending_gu(delivered_bits, payload_bits).is_some();
            let near = (pos_enu_m - stop.pos_enu_m).norm() <= self.pass_radius_m;
            if finished || (near && !pending) {
                self.next += 1;
            } else {
                break;
            }
        }
    }
}

/// One stop of a closed tour as the stops target reads it ([`super::TargetRule::Stops`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedStop {
    pub pos_enu_m: Vector3<f64>,
    /// The GUs the stop serves.
    pub gus: Vec<usize>,
    /// For each of `gus`, the bits the tour counts on delivering to it after the stop (on the
    /// rest of the tour and the way home): the tour hovers at the stop only while some GU of it
    /// needs more than that ([`stop_pending`]).
    pub credit_bits: Vec<f64>,
}

impl PlannedStop {
    /// The stop's GUs that `delivered_bits` covers, with their credit (0 for a GU past the end
    /// of `credit_bits`, which a well-formed plan has not: [`super::Visits::fits`]).
    fn known<'a>(&'a self, delivered_bits: &'a [f64]) -> impl Iterator<Item = (usize, f64)> + 'a {
        let credit = |k: usize| self.credit_bits.get(k).copied().unwrap_or(0.0);
        (self.gus.iter().enumerate())
            .filter(|&(_, &g)| g < delivered_bits.len())
            .map(move |(k, &g)| (g, credit(k)))
    }

    /// The first of the stop's GUs still pending ([`stop_pending`]), given each GU's
    /// acknowledged bits (a GU `delivered_bits` does not cover is left out): what keeps the
    /// tour hovering at the stop, and the stops target on it.
    pub fn pending_gu(&self, delivered_bits: &[f64], payload_bits: f64) -> Option<usize> {
        self.known(delivered_bits)
            .find(|&(g, c)| stop_pending(delivered_bits[g], payload_bits, c))
            .map(|(g, _)| g)
    }

    /// The first of the stop's GUs not finished ([`gu_finished`]); `None` once the stop is done.
    pub fn unfinished_gu(&self, delivered_bits: &[f64], payload_bits: f64) -> Option<usize> {
        self.known(delivered_bits)
            .find(|&(g, _)| !gu_finished(delivered_bits[g], payload_bits))
            .map(|(g, _)| g)
    }
}

/// Whether a GU of `stop` that has acknowledged `delivered_bits` still needs the stop: it is
/// unfinished and needs more than the tour's credit for it. The closed tour's rule for leaving
/// a stop ([`crate::planners::heuristic::HeuristicPlanner::with_tour`]) and the stops target's
/// rule for passing one.
pub fn stop_pending(delivered_bits: f64, payload_bits: f64, credit_bits: f64) -> bool {
    let remaining = remaining_bits(delivered_bits, payload_bits);
    remaining > 0.0 && remaining > credit_bits
}
