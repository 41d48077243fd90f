//! The hand-over to the way home: would flying home now, without hovering, deliver what every
//! GU still needs? ([`way_home_finishes`]). The closed-tour planner wins its time this way, by
//! hovering only for what the way back will not deliver
//! ([`crate::planners::closed_tour`]); a learned policy with
//! [`crate::policy_actions::PolicyActions::early_return_margin_db`] hands the mission to the
//! return leg as soon as this holds, in training, in evaluation and onboard, asked each step
//! again (so a channel that delivers less than predicted gives the mission back to the policy).

use nalgebra::Vector3;

use crate::channel::ChannelModel;
use crate::kinematics::UavState;
use crate::manoeuvre::fly_towards;
use crate::mission::{MissionParams, deliver_step, fly_action, is_home, remaining_bits};

/// The most unfinished GUs the way home is rehearsed for; with more, the answer is no. The
/// rehearsal asks the channel about every step home for these GUs only (one batched call), so
/// the check stays cheap where it can matter (the last GUs of a mission) and costs nothing
/// before.
pub const MAX_GUS: usize = 2;

/// Whether flying home from `state` by [`fly_towards`] (full power, the mission's kinematics)
/// until within `return_radius_m` of the start delivers, under `channel` with its loss raised
/// by `margin_db` and the delivery rule ([`deliver_step`]), the rest of every unfinished GU's
/// payload. True when nothing is left; false with more than [`MAX_GUS`] unfinished GUs, or at
/// the start with data left.
pub fn way_home_finishes(
    params: &MissionParams,
    state: &UavState,
    gus_enu_m: &[Vector3<f64>],
    delivered_bits: &[f64],
    channel: &dyn ChannelModel,
    margin_db: f64,
    return_radius_m: f64,
) -> bool {
    let unfinished: Vec<usize> = (0..gus_enu_m.len())
        .filter(|&i| remaining_bits(delivered_bits[i], params.payload_bits) > 0.0)
        .collect();
    if unfinished.is_empty() {
        return true;
    }
    if unfinished.len() > MAX_GUS {
        return false;
    }
    // The flight home does not depend on the channel: fly it first, then ask the channel
    // about every (position, GU) link of it in one call ([`ChannelModel::loss_db_links`]).
    let mut path = Vec::new();
    let mut s = *state;
    let max_steps = (params.t_max_s / params.dt_s).ceil() as usize;
    while path.len() < max_steps && !is_home(&s.pos_enu_m, &params.start_enu_m, return_radius_m) {
        let action = fly_towards(&s, &params.start_enu_m, params);
        let (act, out) = fly_action(&s, &action, params, 0.0);
        s = out.state;
        path.push((s.pos_enu_m, act.tx_power_dbm));
    }
    // Only the unfinished GUs: finished ones never associate, so they take no share of the band.
    let gus: Vec<Vector3<f64>> = unfinished.iter().map(|&i| gus_enu_m[i]).collect();
    let n = gus.len();
    let uavs: Vec<Vector3<f64>> = path
        .iter()
        .flat_map(|(p, _)| std::iter::repeat_n(*p, n))
        .collect();
    let ends: Vec<Vector3<f64>> = path.iter().flat_map(|_| gus.iter().copied()).collect();
    let mut loss = vec![0.0; uavs.len()];
    channel.loss_db_links(&uavs, &ends, &mut loss);
    loss.iter_mut().for_each(|l| *l += margin_db);
    let mut delivered: Vec<f64> = unfinished.iter().map(|&i| delivered_bits[i]).collect();
    for ((_, tx_power_dbm), loss) in path.iter().zip(loss.chunks(n)) {
        let (_, bits) = deliver_step(params, *tx_power_dbm, loss, &delivered);
        for (d, b) in delivered.iter_mut().zip(&bits) {
            *d += b;
        }
        if delivered
            .iter()
            .all(|d| remaining_bits(*d, params.payload_bits) <= 0.0)
        {
            return true;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::a2g::A2gParams;
    use crate::channel::A2gChannel;
    use crate::mission::{all_gus_finished, gu_finished};
    use crate::scenario::Scenario;

    fn paper() -> (MissionParams, A2gChannel) {
        let world = Scenario::paper().build().expect("world");
        (MissionParams::from_world(&world), world.a2g_channel())
    }

    /// The same flight home, stepped through the delivery rule with every GU, by hand.
    fn fly_home_all(
        p: &MissionParams,
        state: &UavState,
        gus: &[Vector3<f64>],
        delivered: &[f64],
        ch: &dyn ChannelModel,
    ) -> Vec<f64> {
        let (mut s, mut d) = (*state, delivered.to_vec());
        let mut loss = vec![0.0; gus.len()];
        while !is_home(&s.pos_enu_m, &p.start_enu_m, 25.0) {
            let (act, out) = fly_action(&s, &fly_towards(&s, &p.start_enu_m, p), p, 0.0);
            s = out.state;
            ch.loss_db_batch(&s.pos_enu_m, gus, &mut loss);
            let (_, bits) = deliver_step(p, act.tx_power_dbm, &loss, &d);
            d.iter_mut().zip(&bits).for_each(|(d, b)| *d += b);
            if all_gus_finished(&d, p.payload_bits) {
                break;
            }
        }
        d
    }

    #[test]
    fn the_answer_is_what_the_flight_home_delivers() {
        let (p, ch) = paper();
        let gus = [
            Vector3::new(300.0, 300.0, 1.5),
            Vector3::new(700.0, 100.0, 1.5),
            Vector3::new(100.0, 50.0, 1.5),
        ];
        let state = UavState::at_rest(Vector3::new(800.0, 600.0, 200.0));
        // GU 2 finished; the others missing from almost nothing to almost everything.
        let mut answers = vec![];
        for missing in [1e3, 1e5, 1e6, 1e7, 1e8, 3e8, 1e9, 3e9] {
            let delivered = [
                p.payload_bits - missing,
                p.payload_bits - 0.5 * missing,
                p.payload_bits,
            ];
            let want = fly_home_all(&p, &state, &gus, &delivered, &ch);
            let finishes = way_home_finishes(&p, &state, &gus, &delivered, &ch, 0.0, 25.0);
            assert_eq!(
                finishes,
                all_gus_finished(&want, p.payload_bits),
                "missing {missing} bits: {want:?}"
            );
            answers.push(finishes);
            // A margin makes the link worse: never a yes where there was a no.
            let worse = way_home_finishes(&p, &state, &gus, &delivered, &ch, 20.0, 25.0);
            assert!(finishes || !worse, "missing {missing} bits");
        }
        assert!(
            answers.contains(&true) && answers.contains(&false),
            "{answers:?}"
        );
        let small = [p.payload_bits - 1e3, p.payload_bits - 5e2, p.payload_bits];
        assert!(way_home_finishes(&p, &state, &gus, &small, &ch, 0.0, 25.0));
        assert!(!way_home_finishes(
            &p, &state, &gus, &small, &ch, 200.0, 25.0
        ));
        // Nothing left: yes; at the start with data left: no.
        let done = [p.payload_bits; 3];
        assert!(way_home_finishes(&p, &state, &gus, &done, &ch, 0.0, 25.0));
        let home = UavState::at_rest(p.start_enu_m);
        let left = [p.payload_bits - 1.0, p.payload_bits, p.payload_bits];
        assert!(!gu_finished(left[0], p.payload_bits));
        assert!(!way_home_finishes(&p, &home, &gus, &left, &ch, 0.0, 25.0));
    }

    #[test]
    fn more_unfinished_gus_than_the_limit_keep_the_uav_serving() {
        let world = Scenario::paper().build().expect("world");
        let p = MissionParams::from_world(&world);
        // A channel so good that any flight delivers everything.
        let ch = A2gChannel {
            params: A2gParams {
                eta_los_db: -200.0,
                eta_nlos_db: -200.0,
                ..world.a2g
            },
            carrier_hz: 2e9,
        };
        let gus: Vec<Vector3<f64>> = (0..=MAX_GUS)
            .map(|i| Vector3::new(100.0 * i as f64, 0.0, 1.5))
            .collect();
        let state = UavState::at_rest(Vector3::new(500.0, 500.0, 200.0));
        let mut delivered = vec![p.payload_bits - 1e3; gus.len()];
        assert!(!way_home_finishes(
            &p, &state, &gus, &delivered, &ch, 0.0, 25.0
        ));
        delivered[0] = p.payload_bits;
        assert!(way_home_finishes(
            &p, &state, &gus, &delivered, &ch, 0.0, 25.0
        ));
    }
}
