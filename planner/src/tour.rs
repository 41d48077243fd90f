//! Service points and the tour through them: the geometry the hover-and-fly planners
//! ([`crate::planners::heuristic`], [`crate::planners::closed_tour`]) plan with, and the visit
//! order ([`visit_ranks`], a closed tour through the GUs) a policy trained with the tour target
//! ([`TargetRule::Tour`]) is told.
//!
//! 1. **Service points** ([`cover`]): candidates on a grid over the flight box (several
//!    altitudes) plus the point straight above each GU at H_min. A candidate covers a GU when
//!    the planning channel predicts `P_max − L ≥ P_min + margin`. Greedy set cover: repeatedly
//!    take the candidate that covers the most uncovered GUs, ties broken by the shortest shared
//!    service time for them.
//! 2. **Order** ([`order_stops`]): nearest neighbour from the start by rest-to-rest flight time,
//!    then 2-opt on the path back to the start.

use nalgebra::Vector3;
use serde::Serialize;

use crate::a2g::received_power_dbm;
use crate::channel::ChannelModel;
use crate::kinematics::min_travel_time_s;
use crate::mission::{MissionParams, TargetRule, Visits};
use crate::service::shared_service_time_s;

/// The candidate service points of [`cover`] and when one covers a GU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverGrid {
    /// Horizontal spacing of candidate service points, m.
    pub grid_m: f64,
    /// Number of candidate altitudes from H_min to H_max.
    pub altitude_levels: usize,
    /// Received-power margin over P_min a candidate needs to count as covering a GU, dB.
    pub margin_db: f64,
}

impl Default for CoverGrid {
    fn default() -> Self {
        CoverGrid {
            grid_m: 50.0,
            altitude_levels: 5,
            margin_db: 3.0,
        }
    }
}

/// One planned stop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stop {
    pub pos_enu_m: Vector3<f64>,
    /// GUs this stop is meant to serve.
    pub gus: Vec<usize>,
}

/// The point straight above `gu` at altitude `h_m`, inside the fence.
pub fn overhead(gu: &Vector3<f64>, h_m: f64, fence: &crate::kinematics::FlightBox) -> Vector3<f64> {
    fence.clamp(&Vector3::new(gu.x, gu.y, h_m))
}

/// Greedy set cover over the candidate service points.
pub fn cover(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
    cfg: &CoverGrid,
) -> Vec<Stop> {
    let f = &params.fence;
    let n_xy = ((f.max_enu_m[0] - f.min_enu_m[0]) / cfg.grid_m).floor() as usize + 1;
    let levels = cfg.altitude_levels.max(1);
    let mut candidates: Vec<Vector3<f64>> = vec![];
    for l in 0..levels {
        let z = if levels == 1 {
            f.min_enu_m[2]
        } else {
            f.min_enu_m[2] + (f.max_enu_m[2] - f.min_enu_m[2]) * l as f64 / (levels - 1) as f64
        };
        for j in 0..n_xy {
            for k in 0..n_xy {
                candidates.push(Vector3::new(
                    f.min_enu_m[0] + k as f64 * cfg.grid_m,
                    f.min_enu_m[1] + j as f64 * cfg.grid_m,
                    z,
                ));
            }
        }
    }
    candidates.extend(gus.iter().map(|g| overhead(g, f.min_enu_m[2], f)));
    // Predicted received power at P_max from every candidate to every GU.
    let mut loss = vec![0.0; gus.len()];
    let rx: Vec<Vec<f64>> = candidates
        .iter()
        .map(|c| {
            channel.loss_db_batch(c, gus, &mut loss);
            loss.iter()
                .map(|l| received_power_dbm(params.p_max_dbm, *l))
                .collect()
        })
        .collect();
    let threshold = params.p_min_dbm + cfg.margin_db;
    let mut uncovered: Vec<bool> = vec![true; gus.len()];
    let mut stops = vec![];
    while uncovered.iter().any(|u| *u) {
        let mut best: Option<(usize, f64, usize)> = None; // (count, -service, candidate)
        for (c, row) in rx.iter().enumerate() {
            let served: Vec<f64> = (0..gus.len())
                .filter(|&g| uncovered[g] && row[g] >= threshold)
                .map(|g| row[g])
                .collect();
            if served.is_empty() {
                continue;
            }
            let service = shared_service_time_s(
                &served,
                params.p_min_dbm,
                params.bandwidth_hz,
                params.noise_figure_db,
                params.payload_bits,
            )
            .unwrap_or(f64::INFINITY);
            if best.is_none_or(|(n, s, _)| (served.len(), -service) > (n, s)) {
                best = Some((served.len(), -service, c));
            }
        }
        let Some((_, _, c)) = best else {
            // The planning channel predicts no point serves these GUs: send the UAV above each.
            for (g, u) in uncovered.iter_mut().enumerate() {
                if *u {
                    stops.push(Stop {
                        pos_enu_m: overhead(&gus[g], f.min_enu_m[2], f),
                        gus: vec![g],
                    });
                    *u = false;
                }
            }
            break;
        };
        let served: Vec<usize> = (0..gus.len())
            .filter(|&g| uncovered[g] && rx[c][g] >= threshold)
            .collect();
        for &g in &served {
            uncovered[g] = false;
        }
        stops.push(Stop {
            pos_enu_m: candidates[c],
            gus: served,
        });
    }
    stops
}

/// Nearest neighbour from `from`, then 2-opt, on the path `from` → stops → start (the mission
/// always ends at the start), with rest-to-rest flight time as the metric.
pub fn order_stops(params: &MissionParams, from: &Vector3<f64>, stops: Vec<Stop>) -> Vec<Stop> {
    let t = |a: &Vector3<f64>, b: &Vector3<f64>| {
        min_travel_time_s(
            (a - b).norm(),
            params.limits.v_max_mps,
            params.limits.a_max_mps2,
        )
    };
    let (start, end) = (*from, params.start_enu_m);
    let mut pending = stops;
    let mut tour: Vec<Stop> = vec![];
    let mut here = start;
    while !pending.is_empty() {
        let (k, _) = pending
            .iter()
            .enumerate()
            .map(|(k, s)| (k, t(&here, &s.pos_enu_m)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        let s = pending.swap_remove(k);
        here = s.pos_enu_m;
        tour.push(s);
    }
    // 2-opt over the path [from, tour..., start].
    let pos = |tour: &[Stop], k: usize| {
        if k == 0 {
            start
        } else if k == tour.len() + 1 {
            end
        } else {
            tour[k - 1].pos_enu_m
        }
    };
    let mut improved = true;
    while improved {
        improved = false;
        let m = tour.len();
        for a in 0..m {
            for b in a + 1..m {
                // Reverse tour[a..=b]: edges (a, a+1) and (b+1, b+2) in path indices.
                let (p0, p1, p2, p3) = (
                    pos(&tour, a),
                    pos(&tour, a + 1),
                    pos(&tour, b + 1),
                    pos(&tour, b + 2),
                );
                let delta = t(&p0, &p2) + t(&p1, &p3) - t(&p0, &p1) - t(&p2, &p3);
                if delta < -1e-9 {
                    tour[a..=b].reverse();
                    improved = true;
                }
            }
        }
    }
    tour
}

/// What `rule` picks its target by ([`crate::mission::target_gu`]), planned at the mission's
/// start: [`visit_ranks`] for the tour target, the start for the home-last target, nothing for
/// the nearest GU. `None` for the stops target, whose plan needs the planning channel and the
/// closed tour ([`crate::planners::closed_tour::visits_for`] plans every rule).
pub fn visits_for(
    rule: TargetRule,
    params: &MissionParams,
    gus: &[Vector3<f64>],
) -> Option<Visits> {
    match rule {
        TargetRule::Nearest => Some(Visits::Nearest),
        TargetRule::Tour => Some(Visits::Ranked(visit_ranks(params, gus))),
        TargetRule::HomeLast => Some(Visits::HomeLast {
            home_enu_m: params.start_enu_m,
        }),
        TargetRule::Stops => None,
    }
}

/// For every GU, its place in the closed tour through the GUs themselves: a stop straight
/// above each GU at H_min, ordered by [`order_stops`] from the start back to the start (0 for the
/// first). The visit order the tour target ([`TargetRule::Tour`]) follows.
///
/// Why the GUs and not [`cover`]'s service points: the cover asks the planning channel about
/// every candidate point (about 2,200 on the paper site), which with a CKM costs ~0.2 s a
/// layout, more than a whole training episode; the tour through the GUs costs microseconds and
/// needs no channel, so onboard it cannot disagree with training. A policy serves on the move
/// anyway: a GU finished on the way to an earlier one is skipped.
pub fn visit_ranks(params: &MissionParams, gus: &[Vector3<f64>]) -> Vec<usize> {
    let f = &params.fence;
    let stops = gus
        .iter()
        .enumerate()
        .map(|(g, gu)| Stop {
            pos_enu_m: overhead(gu, f.min_enu_m[2], f),
            gus: vec![g],
        })
        .collect();
    let tour = order_stops(params, &params.start_enu_m, stops);
    let mut rank = vec![0; gus.len()];
    for (k, stop) in tour.iter().enumerate() {
        for &g in &stop.gus {
            rank[g] = k;
        }
    }
    rank
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn two_opt_untangles_a_crossed_tour() {
        let world = Scenario::paper().build().expect("world");
        let p = &MissionParams::from_world(&world);
        let stop = |x: f64, y: f64| Stop {
            pos_enu_m: Vector3::new(x, y, 250.0),
            gus: vec![],
        };
        // Corners of a square: any crossing order is longer than the perimeter.
        let tour = order_stops(
            p,
            &p.start_enu_m,
            vec![stop(0.0, 800.0), stop(800.0, 0.0), stop(800.0, 800.0)],
        );
        let order: Vec<(f64, f64)> = tour
            .iter()
            .map(|s| (s.pos_enu_m.x, s.pos_enu_m.y))
            .collect();
        assert!(
            order == vec![(0.0, 800.0), (800.0, 800.0), (800.0, 0.0)]
                || order == vec![(800.0, 0.0), (800.0, 800.0), (0.0, 800.0)],
            "{order:?}"
        );
    }

    #[test]
    fn visit_ranks_follow_a_closed_tour_through_the_gus() {
        let world = Scenario::paper().build().expect("world");
        let p = &MissionParams::from_world(&world);
        // Three GUs on a square's corners from the start at the origin; and the start's.
        let gus = [
            Vector3::new(800.0, 0.0, 1.5),
            Vector3::new(0.0, 800.0, 1.5),
            Vector3::new(800.0, 800.0, 1.5),
        ];
        let rank = visit_ranks(p, &gus);
        // Round the square one way or the other: the far corner is always second.
        assert!(rank == vec![0, 2, 1] || rank == vec![2, 0, 1], "{rank:?}");
        // Every GU has its own place.
        let mut sorted = visit_ranks(p, &world.gus_enu_m);
        sorted.sort_unstable();
        assert_eq!(sorted, (0..world.gus_enu_m.len()).collect::<Vec<_>>());
    }
}
