use std::sync::Arc;

use nalgebra::Vector3;

use super::kinematic::tests::paper_problem;
use super::search::{BcdError, plan};
use super::*;
use crate::channel::ChannelModel;
use crate::env::EnvConfig;
use crate::evaluate::evaluate;
use crate::mission::MissionParams;
use crate::mission::Planner;
use crate::planners::bcd::rate::RateModel;
use crate::planners::bcd::schedule::{min_payload_mbit, rates_mbps};
use crate::scenario::Scenario;
use crate::scenario::World;

fn paper() -> (World, MissionParams, RateModel) {
    let world = Scenario::paper().build().expect("world");
    let params = MissionParams::from_world(&world);
    let model = RateModel::new(&params, world.a2g_channel());
    (world, params, model)
}

#[test]
fn bcd_never_lowers_the_min_payload_and_its_trajectory_meets_every_constraint() {
    let (_, _, model) = paper();
    let gus = [
        Vector3::new(300.0, 100.0, 1.5),
        Vector3::new(600.0, 500.0, 1.5),
        Vector3::new(150.0, 700.0, 1.5),
    ];
    let pb = paper_problem(40, true);
    // A rough loop over the GUs (too fast, so the projection must slow it down): BCD must
    // shape it and share the slots. (From a point where a GU never associates, nothing pulls
    // the trajectory towards it: the rate and its gradient are 0 there. That is why the search
    // starts from the heuristic's tour.)
    let corners =
        [pb.start_m, gus[0], gus[1], gus[2], pb.start_m].map(|p| Vector3::new(p.x, p.y, 300.0));
    let init = super::kinematic::rescale(&corners, 40);
    let run = optimise(&pb, &model, &gus, &init, None, &BcdConfig::default()).expect("BCD");
    assert!(run.iterations >= 2, "{run:?}");
    for w in run.history_mbit.windows(2) {
        assert!(w[1] >= w[0], "min-payload fell: {:?}", run.history_mbit);
    }
    assert!(
        run.min_payload_mbit() > run.history_mbit[0] + 1.0,
        "{:?}",
        run.history_mbit
    );
    let v = pb.violations(&run.positions);
    assert!(v.max() < 1e-3, "{v:?}");
    // The recorded min-payload is the true one of the returned trajectory and schedule.
    let rates = rates_mbps(&model, &run.positions, &gus);
    assert!((min_payload_mbit(&run.schedule, &rates, 1.0) - run.min_payload_mbit()).abs() < 1e-9);
    // The schedule is a TDMA schedule: at most one slot's worth per slot, only where associated.
    for n in 0..=40 {
        let used: f64 = run.schedule.alpha.iter().map(|a| a[n]).sum();
        assert!(used <= 1.0 + 1e-6, "slot {n}: {used}");
        for (k, a) in run.schedule.alpha.iter().enumerate() {
            assert!(
                a[n] <= 1e-9 || rates[k][n] > 0.0,
                "GU {k} scheduled unassociated"
            );
        }
    }
}

#[test]
fn a_planted_infeasible_mission_is_reported_as_such() {
    let (world, mut params, _) = paper();
    // 20 s cannot deliver 15 × 40 Mbit at ≤ ~18 Mbit/s, whatever the trajectory.
    params.t_max_s = 20.0;
    let init = vec![params.start_enu_m; 21];
    let err = plan(
        &params,
        &world.gus_enu_m,
        world.a2g_channel(),
        &init,
        BcdVariant::Fixed,
        &BcdConfig::default(),
    )
    .expect_err("infeasible");
    match &err {
        BcdError::Infeasible {
            best_mbit, report, ..
        } => {
            assert!(*best_mbit < 40.0, "{best_mbit}");
            assert!(report.trials.iter().all(|t| !t.feasible));
            assert!(report.slots.is_none());
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("no feasible mission"), "{err}");
}

#[test]
fn both_variants_plan_the_paper_mission_and_fly_it_to_completion_under_the_truth() {
    let (world, params, _) = paper();
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let init = heuristic_init(&world, &world.gus_enu_m).expect("init");
    for variant in [BcdVariant::Fixed, BcdVariant::Loose] {
        let (mut follower, report) =
            plan_world(&world, &world.gus_enu_m, variant, &BcdConfig::default()).expect("plan");
        let slots = report.slots.expect("feasible");
        assert!(
            slots < init.len(),
            "{variant:?}: {slots} slots vs the heuristic's {}",
            init.len()
        );
        let v = report.violations.expect("violations");
        assert!(v.max() < 1e-3, "{variant:?}: {v:?}");
        assert!(report.trials.iter().any(|t| t.feasible));
        assert!(report.stats.solves > 0 && report.iterations > 0);
        if variant == BcdVariant::Fixed {
            assert_eq!(follower.positions()[0], params.start_enu_m);
        }
        let mut env =
            crate::env::MissionEnv::new(&world, world.a2g_channel(), EnvConfig::default())
                .expect("env")
                .with_delivery_channel(truth.clone());
        let log = crate::rollout::run_mission(&mut env, &mut follower).expect("run");
        assert!(log.terminated, "{} did not complete", follower.name());
        let ev = evaluate(
            &log.trajectory,
            &params,
            &world.gus_enu_m,
            truth.as_ref(),
            25.0,
        );
        assert!(ev.success, "{ev:?}");
        assert!(
            ev.margins.speed_mps >= -1e-6 && ev.margins.accel_mps2 >= -1e-6,
            "{:?}",
            ev.margins
        );
    }
}
