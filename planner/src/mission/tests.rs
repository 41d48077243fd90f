use super::*;
use proptest::prelude::*;

/// [`target_gu`]'s GU and distance.
fn picked(
    q: &Vector3<f64>,
    gus: &[Vector3<f64>],
    delivered: &[f64],
    payload: f64,
    visits: &Visits,
) -> Option<(usize, f64)> {
    target_gu(q, gus, delivered, payload, visits).map(|t| (t.gu, t.horizontal_m))
}

#[test]
fn the_stops_target_follows_the_plan_stop_by_stop_then_the_nearest_gu() {
    let gus = [
        Vector3::new(100.0, 0.0, 1.5),
        Vector3::new(130.0, 0.0, 1.5),
        Vector3::new(0.0, 400.0, 1.5),
        Vector3::new(0.0, 40.0, 1.5),
    ];
    let p = 1e6;
    let stop = |x: f64, y: f64, gus: Vec<usize>, credit: Vec<f64>| PlannedStop {
        pos_enu_m: Vector3::new(x, y, 250.0),
        gus,
        credit_bits: credit,
    };
    let a = Vector3::new(115.0, 0.0, 250.0);
    let b = Vector3::new(0.0, 380.0, 250.0);
    // Stop A serves GUs 0 and 1 (GU 1 credited half its payload), stop B serves GU 2; GU 3 is
    // on no stop (finished on the way, the plan says).
    let mut visits = Visits::Stops(StopPlan {
        stops: vec![
            stop(a.x, a.y, vec![0, 1], vec![0.0, 0.5e6]),
            stop(b.x, b.y, vec![2], vec![0.0]),
        ],
        pass_radius_m: 25.0,
        next: 0,
    });
    assert!(visits.fits(4) && !visits.fits(2));
    assert_eq!(visits.rule(), TargetRule::Stops);
    let q = Vector3::new(0.0, 0.0, 300.0);
    let at = |v: &Visits, d: &[f64]| target_gu(&q, &gus, d, p, v).map(|t| (t.gu, t.point_enu_m));
    // The next stop's first pending GU; the point is the stop, not the GU.
    assert_eq!(at(&visits, &[0.0; 4]), Some((0, a)));
    let t = target_gu(&q, &gus, &[0.0; 4], p, &visits).expect("a target");
    assert!((t.horizontal_m - 115.0).abs() < 1e-9, "{t:?}");
    // GU 0 finished: GU 1 still needs more than its credit.
    let d = [p, 0.4e6, 0.0, 0.0];
    assert_eq!(at(&visits, &d), Some((1, a)));
    // GU 1 within its credit: the stop is still the target until the UAV gets there ...
    let d = [p, 0.6e6, 0.0, 0.0];
    visits.advance(&q, &d, p);
    assert_eq!(at(&visits, &d), Some((1, a)));
    // ... a little short of it it is passed (within the radius, nothing pending), on to B.
    visits.advance(&(a + Vector3::new(-20.0, 0.0, 0.0)), &d, p);
    assert_eq!(at(&visits, &d), Some((2, b)));
    // A stop whose GUs are all finished is passed from anywhere: then the nearest GU, at it.
    let d = [p, 0.6e6, p, 0.0];
    visits.advance(&q, &d, p);
    assert_eq!(at(&visits, &d), Some((3, gus[3])));
    assert_eq!(at(&visits, &[p, 0.6e6, p, p]), Some((1, gus[1])));
    assert_eq!(at(&visits, &[p; 4]), None);
    let Visits::Stops(plan) = &visits else {
        unreachable!()
    };
    assert_eq!(plan.next, 2);
    // A pending stop is not passed, even at it.
    let mut held = Visits::Stops(StopPlan {
        next: 0,
        ..plan.clone()
    });
    held.advance(&a, &[p, 0.4e6, 0.0, 0.0], p);
    assert_eq!(at(&held, &[p, 0.4e6, 0.0, 0.0]), Some((1, a)));
    // A resumed mission (bits known, path not): the leading stops with nothing pending pass.
    let mut resumed = held.clone();
    resumed.resume(&[p, 0.6e6, 0.0, 0.0], p);
    assert_eq!(at(&resumed, &[p, 0.6e6, 0.0, 0.0]), Some((2, b)));
    resumed.resume(&[0.0; 4], p);
    assert_eq!(at(&resumed, &[0.0; 4]), Some((0, a)));
    // An empty plan is the nearest GU.
    assert_eq!(
        picked(&q, &gus, &[0.0; 4], p, &Visits::Stops(StopPlan::default())),
        picked(&q, &gus, &[0.0; 4], p, &Visits::Nearest)
    );
}

#[test]
fn a_stop_is_pending_while_a_gu_needs_more_than_its_credit() {
    let p = 1e6;
    assert!(stop_pending(0.0, p, 0.0));
    assert!(stop_pending(0.5e6, p, 0.4e6));
    assert!(!stop_pending(0.6e6, p, 0.4e6));
    // Exactly the credit: no more hovering (the closed tour's `remaining ≤ credit`).
    assert!(!stop_pending(0.6e6, p, 0.4e6 + 1e-9));
    // A finished GU never holds a stop, whatever the credit.
    assert!(!stop_pending(p - 1e-8, p, 0.0));
}

#[test]
fn a_gu_is_finished_within_the_payload_tolerance_and_not_before() {
    let p = 40e6;
    assert!(gu_finished(p, p) && gu_finished(p + 1.0, p));
    // A rounding remainder of the last delivery counts as finished ...
    assert!(gu_finished(p - 1e-8, p) && gu_finished(p - PAYLOAD_TOLERANCE_BITS, p));
    assert_eq!(remaining_bits(p - 1e-8, p), 0.0);
    // ... a bit more is still missing.
    assert!(!gu_finished(p - 1e-5, p) && !gu_finished(p - 1.0, p));
    assert_eq!(remaining_bits(p - 1.0, p), 1.0);
    assert!(!gu_finished(f64::NAN, p));
    assert!(all_gus_finished(&[p, p - 1e-9], p) && !all_gus_finished(&[p, 0.0], p));
}

#[test]
fn home_is_within_the_return_radius_inclusive_and_complete_needs_both() {
    let start = Vector3::new(0.0, 0.0, 250.0);
    assert!(is_home(&Vector3::new(25.0, 0.0, 250.0), &start, 25.0));
    assert!(!is_home(&Vector3::new(25.0, 0.1, 250.0), &start, 25.0));
    let p = 1e6;
    let home = Vector3::new(3.0, 4.0, 250.0);
    let away = Vector3::new(300.0, 4.0, 250.0);
    assert!(mission_complete(&[p, p], p, &home, &start, 25.0));
    assert!(!mission_complete(&[p, p], p, &away, &start, 25.0));
    assert!(!mission_complete(&[p, 0.5 * p], p, &home, &start, 25.0));
}

#[test]
fn the_target_is_the_nearest_unfinished_gu_horizontally() {
    let gus = [
        Vector3::new(10.0, 0.0, 0.0),
        Vector3::new(20.0, 0.0, 0.0),
        Vector3::new(0.0, 30.0, 0.0),
    ];
    let q = Vector3::new(0.0, 0.0, 500.0);
    let p = 1e6;
    assert_eq!(
        picked(&q, &gus, &[0.0; 3], p, &Visits::Nearest),
        Some((0, 10.0))
    );
    assert_eq!(
        picked(&q, &gus, &[p, 0.0, 0.0], p, &Visits::Nearest),
        Some((1, 20.0))
    );
    assert_eq!(picked(&q, &gus, &[p; 3], p, &Visits::Nearest), None);
}

#[test]
fn the_tour_target_follows_the_visit_rank_then_the_distance() {
    let gus = [
        Vector3::new(10.0, 0.0, 0.0),
        Vector3::new(20.0, 0.0, 0.0),
        Vector3::new(0.0, 30.0, 0.0),
        Vector3::new(0.0, 25.0, 0.0),
    ];
    let q = Vector3::new(0.0, 0.0, 500.0);
    let p = 1e6;
    let rank = Visits::Ranked(vec![1, 1, 0, 0]);
    assert_eq!(picked(&q, &gus, &[0.0; 4], p, &rank), Some((3, 25.0)));
    assert_eq!(
        picked(&q, &gus, &[0.0, 0.0, 0.0, p], p, &rank),
        Some((2, 30.0))
    );
    assert_eq!(
        picked(&q, &gus, &[0.0, 0.0, p, p], p, &rank),
        Some((0, 10.0))
    );
    assert_eq!(picked(&q, &gus, &[p; 4], p, &rank), None);
}

#[test]
fn the_home_last_target_takes_the_last_gus_towards_home() {
    // Home is east; GU 0 is nearest but on the way home, GU 1 is west.
    let home = Vector3::new(50.0, 0.0, 100.0);
    let visits = Visits::HomeLast { home_enu_m: home };
    let gus = [
        Vector3::new(20.0, 0.0, 0.0),
        Vector3::new(-30.0, 0.0, 0.0),
        Vector3::new(0.0, 500.0, 0.0),
        Vector3::new(0.0, -500.0, 0.0),
    ];
    let q = Vector3::new(0.0, 0.0, 300.0);
    let p = 1e6;
    let near = |d: &[f64]| picked(&q, &gus, d, p, &Visits::Nearest);
    let home_last = |d: &[f64]| picked(&q, &gus, d, p, &visits);
    // More than HOME_LAST_GUS unfinished: the nearest.
    assert_eq!(home_last(&[0.0; 4]), Some((0, 20.0)));
    assert_eq!(home_last(&[0.0; 4]), near(&[0.0; 4]));
    // Two left: west first (30 + 50 + 30 m), not east (20 + 50 + 80 m).
    assert_eq!(near(&[0.0, 0.0, p, p]), Some((0, 20.0)));
    assert_eq!(home_last(&[0.0, 0.0, p, p]), Some((1, 30.0)));
    // Three left: the far north GU fits best between west and east.
    assert_eq!(home_last(&[0.0, 0.0, 0.0, p]), Some((1, 30.0)));
    // One left, or none: the same as the nearest.
    assert_eq!(home_last(&[p, 0.0, p, p]), Some((1, 30.0)));
    assert_eq!(home_last(&[p; 4]), None);
    assert_eq!(
        Visits::HomeLast { home_enu_m: home }.rule(),
        TargetRule::HomeLast
    );
}

#[test]
fn target_rules_read_back_by_name() {
    for rule in TargetRule::ALL {
        assert_eq!(rule.name().parse::<TargetRule>(), Ok(rule));
    }
    let err = "greedy".parse::<TargetRule>().expect_err("not a rule");
    assert!(
        err.contains("\"greedy\"") && err.contains("home-last"),
        "{err}"
    );
}

proptest! {
    #[test]
    fn the_home_last_target_starts_the_shortest_way_home_through_the_last_gus(
        xy in proptest::collection::vec((-500.0..500.0f64, -500.0..500.0f64), 2..=HOME_LAST_GUS),
        home in (-500.0..500.0f64, -500.0..500.0f64),
    ) {
        let gus: Vec<_> = xy.iter().map(|&(x, y)| Vector3::new(x, y, 0.0)).collect();
        let home = Vector3::new(home.0, home.1, 100.0);
        let q = Vector3::new(0.0, 0.0, 200.0);
        let visits = Visits::HomeLast { home_enu_m: home };
        let (first, _) = picked(&q, &gus, &vec![0.0; gus.len()], 1.0, &visits).expect("a target");
        // Every order, by brute force over index permutations (n ≤ 3).
        let d = |a: &Vector3<f64>, b: &Vector3<f64>| (a - b).xy().norm();
        let len = |order: &[usize]| {
            let mut at = q;
            let mut sum = 0.0;
            for &i in order {
                sum += d(&at, &gus[i]);
                at = gus[i];
            }
            sum + d(&at, &home)
        };
        let n = gus.len();
        let orders: Vec<Vec<usize>> = (0..n.pow(n as u32))
            .map(|c| (0..n).map(|k| c / n.pow(k as u32) % n).collect::<Vec<_>>())
            .filter(|o| (0..n).all(|i| o.contains(&i)))
            .collect();
        let best = orders.iter().map(|o| len(o)).fold(f64::INFINITY, f64::min);
        let via_first = orders
            .iter()
            .filter(|o| o[0] == first)
            .map(|o| len(o))
            .fold(f64::INFINITY, f64::min);
        prop_assert!(via_first <= best + 1e-9, "{via_first} > {best}");
    }

    #[test]
    fn the_inverse_action_maps_back_to_the_same_physical_command(
        speed in 0.0..50.0f64, heading in -3.0..3.0f64, pitch in -1.5..1.5f64,
        a3 in -1.0..1.0f64,
    ) {
        let a = action_from_physical(speed, heading, pitch, a3, 50.0);
        let m = map_action(&a, 50.0, 30.0, 30.0);
        prop_assert!((m.speed_mps - speed).abs() < 1e-9);
        prop_assert!((m.heading_rad - heading).abs() < 1e-12);
        prop_assert!((m.pitch_rad - pitch).abs() < 1e-12);
        prop_assert!((m.tx_power_dbm - (30.0 - (1.0 - a3) / 2.0 * 30.0)).abs() < 1e-12);
    }
}
