//! Tests of the mission environment.
use super::*;
use crate::a2g::{A2gParams, fspl_db};
use crate::channel::A2gChannel;
use crate::mission::map_action;
use crate::reward::RewardWeights;
use crate::scenario::Scenario;
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};

/// The paper scenario with one GU at `gu` (1.5 m high) and an A2G channel that is exactly FSPL.
fn fspl_env(gu: [f64; 2], payload_bits: f64) -> MissionEnv<A2gChannel> {
    let mut s = Scenario::paper();
    s.mission.payload_bits = payload_bits;
    s.gus.count = None;
    s.gus.positions_enu_m = Some(vec![gu]);
    let world = s.build().expect("world");
    let fspl_only = A2gChannel {
        params: A2gParams {
            a: 9.61,
            b: 0.16,
            eta_los_db: 0.0,
            eta_nlos_db: 0.0,
        },
        carrier_hz: 2.0e9,
    };
    MissionEnv::new(&world, fspl_only, EnvConfig::default()).expect("env")
}

#[test]
fn scripted_flight_matches_hand_computation() {
    // A payload too large to complete, so no step is capped by what remains.
    let mut env = fspl_env([300.0, 0.0], 1e9);
    // Full speed east, level, full power: speed 20, 40, 50 m/s (a_max 20 m/s², dt 1 s).
    let east = [1.0, 0.0, 0.0, 1.0];
    let mut xs = vec![];
    let mut bits = vec![];
    for _ in 0..3 {
        let tr = env.step(&east).expect("step");
        xs.push(env.state().pos_enu_m.x);
        bits.push(tr.info.delivered_bits[0]);
        assert!(tr.info.associated[0]);
        assert!(!tr.terminated && !tr.truncated);
    }
    assert_eq!(xs, vec![20.0, 60.0, 110.0]);
    assert_eq!(env.state().pos_enu_m.z, 250.0);
    // Step 3 ends at (110, 0, 250): d = √(190² + 248.5²) = 312.81 m, FSPL 88.37 dB,
    // P_r = 33 − 88.37 = −55.37 dBm; alone on 1 MHz, noise −107 dBm, SNR 51.63 dB,
    // rate = 1e6·log2(1 + 10^5.163) = 17.15 Mbit/s, over 1 s.
    let d = (190.0f64.powi(2) + 248.5f64.powi(2)).sqrt();
    assert!((d - 312.81).abs() < 0.01);
    let rx = 33.0 - fspl_db(2.0e9, d);
    assert!((rx + 55.37).abs() < 0.01, "{rx}");
    let expected = 1e6 * (1.0 + 10f64.powf((rx + 107.0) / 10.0)).log2();
    assert!(
        (bits[2] - expected).abs() < 1e-6,
        "{} vs {expected}",
        bits[2]
    );
    assert!((expected - 17.15e6).abs() < 0.01e6);
    let total: f64 = bits.iter().sum();
    assert!((env.delivered_bits()[0] - total).abs() < 1e-6);
}

#[test]
fn low_power_does_not_associate_and_completion_terminates_at_home() {
    let mut env = fspl_env([20.0, 0.0], 40e6);
    // Minimum power P_max − 30 = 3 dBm at ~250 m: FSPL 86.4 dB → −83 dBm < −70: silent.
    let tr = env.step(&[-1.0, 0.0, 0.0, -1.0]).expect("step");
    assert!(!tr.info.associated[0]);
    assert_eq!(tr.info.delivered_bits[0], 0.0);
    // Hover at the start with full power until the payload is in: then the episode ends there.
    let mut steps = 1;
    loop {
        let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
        steps += 1;
        if tr.terminated {
            assert!(tr.reward > 0.0);
            break;
        }
        assert!(
            !tr.truncated && steps < 10,
            "should finish in a few seconds"
        );
    }
    assert!((env.delivered_bits()[0] - 40e6).abs() < 1e-3);
    assert_eq!(env.step(&[0.0; 4]), Err(EnvError::Finished));
}

#[test]
fn time_out_truncates_with_a_penalty() {
    let mut s = Scenario::paper();
    s.mission.t_max_s = 3.0;
    s.gus.count = None;
    s.gus.positions_enu_m = Some(vec![[900.0, 900.0]]);
    let world = s.build().expect("world");
    let ch = A2gChannel {
        params: world.a2g,
        carrier_hz: 2.0e9,
    };
    let mut env = MissionEnv::new(&world, ch, EnvConfig::default()).expect("env");
    let mut last = None;
    for _ in 0..3 {
        last = Some(env.step(&[-1.0, 0.0, 0.0, -1.0]).expect("step"));
    }
    let last = last.expect("stepped");
    assert!(last.truncated && !last.terminated && env.is_done());
    assert!(last.reward < -4.0, "{}", last.reward);
}

#[test]
fn observation_layout_matches_its_documentation() {
    let env = fspl_env([300.0, 0.0], 40e6);
    let spec = env.spec();
    assert_eq!(spec.layout().len(), spec.dim());
    let mut obs = vec![f32::NAN; spec.dim()];
    env.observe(&mut obs);
    assert!(obs.iter().all(|v| v.is_finite()));
    let gu0 = ObsSpec::UAV_FEATURES;
    assert!((obs[gu0] - 0.3).abs() < 1e-6); // dx / X
    assert_eq!(obs[gu0 + 7], 1.0); // mask
    assert_eq!(obs[gu0 + ObsSpec::GU_FEATURES + 7], 0.0); // absent GU
    assert_eq!(obs[gu0 + 5], 1.0); // full payload remaining
}

#[test]
fn a_delivery_channel_decides_what_arrives_while_the_planning_channel_fills_the_observation() {
    // The planning channel is FSPL only (optimistic); delivery is a channel 60 dB worse.
    #[derive(Debug)]
    struct Worse(A2gChannel);
    impl ChannelModel for Worse {
        fn name(&self) -> &str {
            "worse"
        }
        fn loss_db_batch(&self, u: &Vector3<f64>, g: &[Vector3<f64>], l: &mut [f64]) {
            self.0.loss_db_batch(u, g, l);
            l.iter_mut().for_each(|x| *x += 60.0);
        }
    }
    let optimistic = fspl_env([20.0, 0.0], 40e6);
    let worse = Worse(*optimistic.channel());
    let mut env = optimistic.with_delivery_channel(std::sync::Arc::new(worse));
    assert_eq!(env.delivery_channel_name(), "worse");
    let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
    assert!(!tr.info.associated[0]);
    assert_eq!(env.delivered_bits()[0], 0.0);
    // The observation still shows the optimistic received power: margin > 0.
    let mut obs = vec![0.0f32; env.spec().dim()];
    env.observe(&mut obs);
    assert!(obs[ObsSpec::UAV_FEATURES + 3] > 0.0);
}

/// The paper scenario with GUs at `gus` and a channel in which only GUs within 100 m
/// (horizontally) of the UAV hear it, at 80 dB (others 200 dB).
fn near_only_env(gus: Vec<[f64; 2]>, cfg: EnvConfig) -> MissionEnv<NearOnly> {
    let mut s = Scenario::paper();
    s.gus.count = None;
    s.gus.positions_enu_m = Some(gus);
    let world = s.build().expect("world");
    MissionEnv::new(&world, NearOnly, cfg).expect("env")
}

#[derive(Debug, Clone, Copy)]
struct NearOnly;
impl ChannelModel for NearOnly {
    fn name(&self) -> &str {
        "near-only"
    }
    fn loss_db_batch(&self, u: &Vector3<f64>, g: &[Vector3<f64>], l: &mut [f64]) {
        for (l, g) in l.iter_mut().zip(g) {
            *l = if (g - u).xy().norm() < 100.0 {
                80.0
            } else {
                200.0
            };
        }
    }
}

/// Hovers at the start (full power) until GU 0 completes; returns that step's reward.
fn reward_when_the_near_gu_completes(per_gu: f64) -> f64 {
    let mut cfg = EnvConfig::default();
    cfg.reward.shaping_per_gu = per_gu;
    let mut env = near_only_env(vec![[20.0, 0.0], [1000.0, 1000.0]], cfg);
    for _ in 0..20 {
        let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
        if env.delivered_bits()[0] >= env.params().payload_bits {
            return tr.reward;
        }
    }
    panic!("GU 0 never completed");
}

#[test]
fn finishing_a_gu_is_rewarded_even_when_the_next_one_is_far() {
    // The shaping target jumps from GU 0 (20 m) to GU 1 (1.41 km): without the per-GU term
    // of Φ that jump makes the completing step a loss, the trap of leaving payloads at 99 %.
    assert!(reward_when_the_near_gu_completes(0.0) < -1.0);
    let r = reward_when_the_near_gu_completes(EnvConfig::default().reward.shaping_per_gu);
    assert!(r > 0.0, "{r}");
}

#[test]
fn auto_return_ends_training_episodes_at_service_completion_and_charges_the_way_home() {
    let run = |pa: Option<PolicyActions>, w: RewardWeights| {
        let cfg = EnvConfig {
            reward: w,
            ..EnvConfig::default()
        };
        let mut env = near_only_env(vec![[300.0, 0.0]], cfg);
        if let Some(pa) = pa {
            env = env.with_policy_actions(pa);
        }
        // East at full speed for 7 steps (20, 40, 50, ... m/s → 310 m), then hover.
        let mut last = None;
        for k in 0..40 {
            let a = if k < 7 {
                [1.0, 0.0, 0.0, 1.0]
            } else {
                [-1.0, 0.0, 0.0, 1.0]
            };
            let tr = env.step(&a).expect("step");
            let done = tr.terminated || tr.truncated;
            last = Some(tr);
            if done {
                break;
            }
        }
        let tr = last.expect("stepped");
        (
            env.time_s(),
            env.state().pos_enu_m - env.params().start_enu_m,
            tr,
        )
    };
    let w = RewardWeights::default();
    let pa = Some(PolicyActions::default());
    let (t, pos, tr) = run(pa, w);
    assert!(tr.terminated, "served: success without flying back");
    // The charged return: from `pos` to the 25 m sphere around the start, at best.
    let return_s = min_travel_time_s(pos.norm() - 25.0, 50.0, 20.0);
    assert!(return_s > 7.0, "{pos} {return_s}");
    // The last reward's bonus and time terms, isolated by changing one weight at a time.
    let (_, _, no_bonus) = run(
        pa,
        RewardWeights {
            completion_bonus: 0.0,
            ..w
        },
    );
    let bonus = tr.reward - no_bonus.reward;
    assert!(
        (bonus - 5.0 * (1.0 - (t + return_s) / 300.0)).abs() < 1e-9,
        "{bonus}"
    );
    let (_, _, dearer) = run(
        pa,
        RewardWeights {
            time_per_s: 2.0 * w.time_per_s,
            ..w
        },
    );
    let time_cost = tr.reward - dearer.reward;
    assert!(
        (time_cost - w.time_per_s * (1.0 + return_s)).abs() < 1e-9,
        "{time_cost}"
    );
    // Read the planner way, the same flight has not succeeded: the UAV is 300 m out.
    let (_, _, tr) = run(None, w);
    assert!(!tr.terminated);
}

#[test]
fn a_model_error_makes_some_promised_links_fail_reproducibly() {
    // GU 20 m away: planning loss 80 dB, margin 23 dB over P_min at full power.
    let links = |sigma_db: f64, seed: u64| {
        let err = ModelError {
            sigma_db,
            decorrelation_gu_m: 40.0,
            decorrelation_uav_m: 120.0,
            seed,
        };
        let mut env = near_only_env(vec![[20.0, 0.0]], EnvConfig::default()).with_model_error(err);
        (0..200)
            .map(|_| {
                env.reset(vec![Vector3::new(20.0, 0.0, 1.5)])
                    .expect("reset");
                let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
                tr.info.associated[0]
            })
            .collect::<Vec<_>>()
    };
    assert!(links(0.0, 1).iter().all(|a| *a));
    // σ = 20 dB: the link fails where the error exceeds 23 dB, P(N > 1.15) ≈ 12 %.
    let a = links(20.0, 1);
    let failed = a.iter().filter(|x| !**x).count();
    assert!((8..=45).contains(&failed), "{failed} of 200 failed");
    assert_eq!(a, links(20.0, 1));
    assert_ne!(a, links(20.0, 2));
}

#[test]
fn the_stall_guard_flies_over_a_gu_the_policy_waits_for_in_vain() {
    // A policy that only ever hovers, 150 m from a GU it cannot reach from there.
    let run = |stall_rescue_s: Option<f64>| {
        let pa = PolicyActions {
            stall_rescue_s,
            ..PolicyActions::default()
        };
        let mut env =
            near_only_env(vec![[150.0, 0.0]], EnvConfig::default()).with_policy_actions(pa);
        let mut first_move = None;
        for k in 1..=40 {
            let tr = env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
            if first_move.is_none() && env.state().speed_mps > 0.0 {
                first_move = Some(k);
            }
            if tr.terminated || tr.truncated {
                return (first_move, tr.terminated, env.delivered_bits()[0]);
            }
        }
        (first_move, false, env.delivered_bits()[0])
    };
    let (moved, served, _) = run(Some(5.0));
    assert_eq!(moved, Some(6), "the guard takes over after 5 idle seconds");
    assert!(served, "and flies over the GU until it is served");
    let (moved, served, bits) = run(None);
    assert_eq!((moved, served, bits), (None, false, 0.0));
}

#[test]
fn the_stall_guard_s_wander_clock_breaks_fast_laps_without_data_and_spares_transit() {
    // A policy that laps a square at full speed, never within reach of the GU;
    // and one that flies straight at it from afar, without data until it arrives. Returns the
    // step the mission ended at, if it did, and the UAV's track.
    let run = |wander_s: Option<f64>, waypoints: &[[f64; 2]], gu: [f64; 2]| {
        let pa = PolicyActions {
            stall_wander_s: wander_s,
            ..PolicyActions::default()
        };
        let mut env = near_only_env(vec![gu], EnvConfig::default()).with_policy_actions(pa);
        let (mut track, mut next) = (vec![], 0);
        for k in 1..=150 {
            let pos = env.state().pos_enu_m;
            let to = |w: [f64; 2]| Vector3::new(w[0], w[1], pos.z) - pos;
            if to(waypoints[next]).norm() < 40.0 {
                next = (next + 1) % waypoints.len();
            }
            let d = to(waypoints[next]);
            let heading = [1.0, d.y.atan2(d.x) / PI, 0.0, 1.0];
            let (raw, _) = pa.raw_for_planner_action(&heading, env.state());
            let tr = env.step(&raw).expect("step");
            track.push(env.state().pos_enu_m);
            if tr.terminated || tr.truncated {
                return (tr.terminated.then_some(k), track);
            }
        }
        (None, track)
    };
    // (The paper's fence is the square 0–1000 m from the start.)
    let square = [
        [500.0, 100.0],
        [500.0, 500.0],
        [100.0, 500.0],
        [100.0, 100.0],
    ];
    let gu = [900.0, 900.0];
    let (served, track) = run(Some(5.0), &square, gu);
    assert!(
        served.is_some(),
        "the guard breaks the laps and the GU is served"
    );
    let (unserved, lapping) = run(None, &square, gu);
    assert_eq!(unserved, None, "when only slow time counts, the laps go on");
    let common = |track: &[Vector3<f64>]| {
        track
            .iter()
            .zip(&lapping)
            .take_while(|(a, b)| a == b)
            .count()
    };
    let after_5 = common(&track);
    assert!(
        (10..60).contains(&after_5),
        "the guard took over after {after_5} steps, 5 s past the nearest point of the first lap"
    );
    // The rescue holds until the GU is finished: the policy, which would fly back to its
    // square at the first data, never gets the UAV farther from the GU again.
    let gu_m = Vector3::new(gu[0], gu[1], 0.0);
    let from_gu: Vec<f64> = track[after_5..]
        .iter()
        .map(|p| (p - gu_m).xy().norm())
        .collect();
    assert!(
        from_gu.windows(2).all(|w| w[1] <= w[0] + 1.0),
        "the UAV left the GU before it was served: {from_gu:?}"
    );
    let (_, later) = run(Some(20.0), &square, gu);
    assert_eq!(common(&later), after_5 + 15, "the delay is the card's");
    // Straight at the GU: nearer every step, so the guard never flies.
    assert_eq!(run(Some(5.0), &[gu], gu), run(None, &[gu], gu));
}

#[test]
fn relative_heading_turns_from_the_current_heading_across_the_seam() {
    let pa = PolicyActions {
        max_turn_rad: Some(FRAC_PI_2),
        auto_return: false,
        fence_braking: true,
        fence_keep_out: PolicyActions::default().fence_keep_out,
        feasible_accel: false,
        stall_rescue_s: None,
        stall_wander_s: None,
        early_return_margin_db: None,
    };
    let p = MissionParams::from_world(&Scenario::paper().build().expect("world"));
    let at = |yaw_rad: f64| UavState {
        yaw_rad,
        ..UavState::at_rest(Vector3::new(500.0, 500.0, 500.0))
    };
    // Heading 170°, turn left by 45° → 215° = −145°.
    let a = pa.to_planner_action(&[0.3, 0.5, -0.2, 1.0], &at(170f64.to_radians()), &p);
    assert!(
        (a[1] * PI - (-145f64).to_radians()).abs() < 1e-12,
        "{}",
        a[1]
    );
    assert_eq!([a[0], a[2], a[3]], [0.3, -0.2, 1.0], "far from the walls");
    // Out-of-range and NaN turns are clamped / ignored; absolute mode passes a1 through.
    let a = pa.to_planner_action(&[0.0, 7.0, 0.0, 0.0], &at(0.0), &p);
    assert!((a[1] - 0.5).abs() < 1e-12);
    let a = pa.to_planner_action(&[0.0, f64::NAN, 0.0, 0.0], &at(1.0), &p);
    assert!((a[1] * PI - 1.0).abs() < 1e-12);
    assert_eq!(
        PolicyActions::PLANNER.to_planner_action(&[0.1, 0.9, 0.0, 0.0], &at(1.0), &p)[1],
        0.9
    );
}

#[test]
fn fence_braking_slides_along_the_floor_instead_of_stopping_at_it() {
    let p = MissionParams::from_world(&Scenario::paper().build().expect("world"));
    // The fence braking alone (the feasible mapping goes straight to 20 m/s level east).
    let pa = PolicyActions {
        feasible_accel: false,
        ..PolicyActions::default()
    };
    // At the start (on the floor, H_min): full speed east, 30° nose down.
    let s = UavState::at_rest(p.start_enu_m);
    let a = pa.to_planner_action(&[1.0, 0.0, 1.0 / 3.0, 1.0], &s, &p);
    let act = map_action(&a, 50.0, 33.0, 30.0);
    assert!(act.pitch_rad.abs() < 1e-12, "level: {}", act.pitch_rad);
    // From rest the UAV reaches a_max·dt = 20 m/s this step; the floor keeps its level part.
    assert!((act.speed_mps - 20.0 * (PI / 6.0).cos()).abs() < 1e-9);
    assert!(act.heading_rad.abs() < 1e-12);
}

#[test]
fn the_target_features_point_at_the_nearest_unfinished_gu_in_the_heading_frame() {
    let mut env = near_only_env(vec![[600.0, 0.0], [0.0, 50.0]], EnvConfig::default());
    let mut obs = vec![0.0f32; env.spec().dim()];
    env.observe(&mut obs);
    let t = 10; // first target feature
    // Heading east: GU 1 (50 m north) is nearest, 0 ahead and 0.05 X to the left.
    assert!(
        obs[t].abs() < 1e-6 && (obs[t + 1] - 0.05).abs() < 1e-6,
        "{obs:?}"
    );
    assert_eq!(obs[t + 4], 1.0);
    // Turn to face north: it is now ahead.
    env.step(&[-1.0, 0.5, 0.0, -1.0]).expect("step");
    env.observe(&mut obs);
    assert!(
        (obs[t] - 0.05).abs() < 1e-6 && obs[t + 1].abs() < 1e-6,
        "{obs:?}"
    );
    // At minimum power (3 dBm − 80 dB < P_min) it got nothing for 1 s: idle 1/10.
    assert!((obs[t + 5] - 0.1).abs() < 1e-6, "{obs:?}");
    assert!(obs[t + 6].abs() < 1e-6, "at the start: start_fwd 0");
    // Served at full power, it is no longer idle.
    env.step(&[-1.0, 0.0, 0.0, 1.0]).expect("step");
    env.observe(&mut obs);
    assert_eq!(obs[t + 5], 0.0);
}

#[test]
fn too_many_gus_is_an_error() {
    let mut env = fspl_env([300.0, 0.0], 40e6);
    let e = env
        .reset(vec![Vector3::new(1.0, 1.0, 1.5); 17])
        .expect_err("17 > 16");
    assert_eq!(e, EnvError::GuCount { got: 17, max: 16 });
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn policy_actions_never_hit_the_fence(
        actions in prop::collection::vec(prop::array::uniform4(-1.0f64..1.0), 1..120),
    ) {
        let mut env = fspl_env([500.0, 500.0], 1e12)
            .with_policy_actions(PolicyActions::default());
        for a in actions {
            let Ok(tr) = env.step(&a) else { break };
            prop_assert!(!tr.info.fence_contact, "at {:?}", env.state().pos_enu_m);
            if tr.terminated || tr.truncated { break; }
        }
    }
}

proptest! {
    #[test]
    fn random_actions_keep_the_geofence_and_limits(
        actions in prop::collection::vec(prop::array::uniform4(-3.0f64..3.0), 1..80),
    ) {
        let mut env = fspl_env([500.0, 500.0], 40e6);
        let fence = env.params().fence;
        let limits = env.params().limits;
        for a in actions {
            let before = env.state().speed_mps;
            let Ok(tr) = env.step(&a) else { break };
            let s = env.state();
            prop_assert!(fence.contains(&s.pos_enu_m));
            prop_assert!((0.0..=limits.v_max_mps).contains(&s.speed_mps));
            prop_assert!((s.speed_mps - before).abs() <= limits.a_max_mps2 * env.params().dt_s + 1e-9);
            prop_assert!(tr.info.action.tx_power_dbm <= 33.0 && tr.info.action.tx_power_dbm >= 3.0);
            prop_assert!(env.delivered_bits()[0] <= 40e6 + 1e-6);
            if tr.terminated || tr.truncated { break; }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// With `feasible_accel` the flown velocity (speed and direction together) changes by at most
    /// a_max·dt per step, fence braking included, and the fence is never touched; the one
    /// exception is a step where even the nearest fence-safe velocity is beyond that reach
    /// (heading fast into a corner): then the fence wins.
    #[test]
    fn feasible_policy_actions_fly_within_a_max_as_a_vector(
        actions in prop::collection::vec(prop::array::uniform4(-1.0f64..1.0), 1..120),
    ) {
        let pa = PolicyActions {
            feasible_accel: true,
            auto_return: false,
            stall_rescue_s: None,
            ..PolicyActions::default()
        };
        let mut env = fspl_env([500.0, 500.0], 1e12).with_policy_actions(pa);
        let p = env.params().clone();
        let reach = p.limits.a_max_mps2 * p.dt_s;
        let mut before = Vector3::zeros();
        for a in actions {
            let s = *env.state();
            let rule = pa.fence_rule().expect("fence braking");
            let (lo, hi) = crate::policy_actions::fence_velocity_box(&s, &p, rule);
            let now = s.vel_enu_mps();
            let safe = Vector3::from_fn(|k, _| now[k].clamp(lo[k], hi[k]));
            let fence_first = (safe - now).norm() >= reach;
            let Ok(tr) = env.step(&a) else { break };
            let dv = (tr.info.flown_vel_enu_mps - before).norm();
            prop_assert!(
                fence_first || dv <= reach * (1.0 + 1e-9) + 1e-9,
                "Δv {dv} at {:?}", env.state().pos_enu_m
            );
            prop_assert!(!tr.info.fence_contact, "at {:?}", env.state().pos_enu_m);
            before = tr.info.flown_vel_enu_mps;
            if tr.terminated || tr.truncated { break; }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// With the supervisor's keep-out (the default), a UAV that is more than the margin inside
    /// a wall never comes nearer to it than the margin, with or without `feasible_accel`: the
    /// supervisor, which keeps the same margin, has nothing to clamp for the fence.
    #[test]
    fn the_keep_out_holds_the_supervisors_margin(
        actions in prop::collection::vec(prop::array::uniform4(-1.0f64..1.0), 1..120),
        feasible in any::<bool>(),
    ) {
        let pa = PolicyActions {
            feasible_accel: feasible,
            auto_return: false,
            stall_rescue_s: None,
            ..PolicyActions::default()
        };
        let margin = pa.fence_keep_out.expect("default keep-out").margin_m;
        let mut env = fspl_env([500.0, 500.0], 1e12).with_policy_actions(pa);
        let f = env.params().fence;
        let room = |q: &Vector3<f64>| {
            [0, 1, 2].map(|k| (q[k] - f.min_enu_m[k], f.max_enu_m[k] - q[k]))
        };
        // Per wall: whether the UAV has been more than the margin inside it.
        let mut clear = [(false, false); 3];
        for a in actions {
            let Ok(tr) = env.step(&a) else { break };
            for (k, (lo, hi)) in room(&env.state().pos_enu_m).into_iter().enumerate() {
                prop_assert!(!clear[k].0 || lo >= margin - 1e-6, "axis {k}: {lo} m from the low wall");
                prop_assert!(!clear[k].1 || hi >= margin - 1e-6, "axis {k}: {hi} m from the high wall");
                clear[k].0 |= lo > margin;
                clear[k].1 |= hi > margin;
            }
            if tr.terminated || tr.truncated { break; }
        }
    }
}

#[test]
fn the_tour_target_is_planned_at_reset_and_is_what_the_target_features_point_at() {
    let world = Scenario::paper().build().expect("world");
    let mut env = MissionEnv::new(&world, world.truth.clone(), EnvConfig::default())
        .expect("env")
        .with_target_rule(TargetRule::Tour);
    assert_eq!(env.spec().target_rule(), Some(TargetRule::Tour));
    let payload = env.params().payload_bits;
    let q = env.state().pos_enu_m;
    let params = env.params().clone();
    // A layout on which the tour does not start at the nearest GU (2-opt turned it round).
    let targets = |gus: &[Vector3<f64>]| {
        let rank = Visits::Ranked(crate::tour::visit_ranks(&params, gus));
        let none = vec![0.0; gus.len()];
        let first = target_gu(&q, gus, &none, payload, &rank).map(|t| t.gu);
        let nearest = target_gu(&q, gus, &none, payload, &Visits::Nearest).map(|t| t.gu);
        (first, nearest)
    };
    let layout = crate::layouts::held_out(&world, 50, 1)
        .expect("layouts")
        .into_iter()
        .find(|g| {
            let (a, b) = targets(g);
            a != b
        })
        .expect("a layout that tells the rules apart");
    env.reset(layout.clone()).expect("reset");
    let rank = crate::tour::visit_ranks(env.params(), &layout);
    assert_eq!(env.visits(), &Visits::Ranked(rank));
    let first = targets(&layout).0.expect("a target");
    let mut obs = vec![0.0f32; env.spec().dim()];
    env.observe(&mut obs);
    // At rest heading east: target_fwd, target_left are the GU's (dx, dy) / X.
    let x_m = env.params().side_m();
    let d = env.gus()[first] - q;
    assert!(
        (f64::from(obs[10]) - d.x / x_m).abs() < 1e-6
            && (f64::from(obs[11]) - d.y / x_m).abs() < 1e-6,
        "{:?} against {d:?}",
        &obs[10..12]
    );
    // A new layout is planned anew.
    let mut moved: Vec<Vector3<f64>> = env.gus().to_vec();
    moved.reverse();
    moved.truncate(5);
    env.reset(moved.clone()).expect("reset");
    let again = crate::tour::visit_ranks(env.params(), &moved);
    assert_eq!(env.visits(), &Visits::Ranked(again));
    // The home-last rule keeps the start; the nearest rule plans nothing.
    env.set_target_rule(TargetRule::HomeLast);
    let home_enu_m = env.params().start_enu_m;
    assert_eq!(env.visits(), &Visits::HomeLast { home_enu_m });
    assert_eq!(env.spec().target_rule(), Some(TargetRule::HomeLast));
    env.set_target_rule(TargetRule::Nearest);
    assert_eq!(env.visits(), &Visits::Nearest);
    assert_eq!(env.spec().target_rule(), Some(TargetRule::Nearest));
}

#[test]
fn the_home_last_target_leaves_the_gu_on_the_way_home_for_last_and_the_features_point_at_it() {
    let world = Scenario::paper().build().expect("world");
    let mut env = MissionEnv::new(&world, world.truth.clone(), EnvConfig::default())
        .expect("env")
        .with_target_rule(TargetRule::HomeLast);
    let home = env.params().start_enu_m;
    // The UAV 250 m east of the start; GU 0 nearest it on the way home (west), GU 1 a little
    // farther east, GU 2 farther east still.
    let uav = home + Vector3::new(250.0, 0.0, 0.0);
    let ground = |x: f64, y: f64| Vector3::new(uav.x + x, uav.y + y, 0.0);
    let gus = vec![ground(-30.0, 0.0), ground(45.0, 0.0), ground(150.0, 25.0)];
    env.reset(gus.clone()).expect("reset");
    env.state = UavState::at_rest(uav);
    let q = env.state.pos_enu_m;
    let payload = env.params().payload_bits;
    let mut obs = vec![0.0f32; env.spec().dim()];
    let x_m = env.params().side_m();
    for delivered in [[0.0, 0.0, 0.0], [0.0, 0.0, payload]] {
        env.delivered = delivered.to_vec();
        let nearest = target_gu(&q, &gus, &delivered, payload, &Visits::Nearest).expect("one");
        // The environment's target (the shaping's and the stall guard's): east first, GU 1
        // (with three left, the path from GU 2 is 0.3 m longer), not GU 0 on the way home.
        let i = env.target().expect("a target").gu;
        assert_eq!(nearest.gu, 0);
        assert_eq!(
            i, 1,
            "the GU on the way home is left for last ({delivered:?})"
        );
        env.observe(&mut obs);
        // At rest heading east: target_fwd, target_left are the GU's (dx, dy) / X.
        let dq = gus[i] - q;
        assert!(
            (f64::from(obs[10]) - dq.x / x_m).abs() < 1e-6
                && (f64::from(obs[11]) - dq.y / x_m).abs() < 1e-6,
            "{:?} against {dq:?}",
            &obs[10..12]
        );
    }
}

#[test]
fn the_early_return_ends_the_episode_where_the_way_home_delivers_the_rest_and_credits_it() {
    use crate::homeward::way_home_finishes;
    let payload = 100e6;
    let pa = PolicyActions {
        early_return_margin_db: Some(3.0),
        stall_rescue_s: None,
        ..PolicyActions::default()
    };
    // Out east at full speed over a GU 100 m from the start (a1 = 0 keeps the heading).
    let east = [1.0, 0.0, 0.0, 1.0];
    let env_with = |early: Option<f64>, data_per_payload: f64| {
        let mut env = fspl_env([100.0, 0.0], payload).with_policy_actions(PolicyActions {
            early_return_margin_db: early,
            ..pa
        });
        env.cfg.reward.data_per_payload = data_per_payload;
        env
    };
    let (mut early, mut doubled, mut late) = (
        env_with(Some(3.0), 1.0),
        env_with(Some(3.0), 2.0),
        env_with(None, 1.0),
    );
    let mut ended = false;
    for _ in 0..60 {
        let (te, td, tl) = (
            early.step(&east).expect("step"),
            doubled.step(&east).expect("step"),
            late.step(&east).expect("step"),
        );
        assert_eq!(early.delivered_bits(), late.delivered_bits());
        let p = early.params().clone();
        let finishes = way_home_finishes(
            &p,
            early.state(),
            early.gus(),
            early.delivered_bits(),
            early.channel(),
            3.0,
            early.config().return_radius_m,
        );
        assert_eq!(te.terminated, finishes, "at {:?}", early.state().pos_enu_m);
        if te.terminated {
            let rest = remaining_bits(early.delivered_bits()[0], payload);
            assert!(rest > 1e6, "ended with {rest} bits left to the way home");
            assert!(!tl.terminated, "without the early return it flies on");
            // The data term of the last step counts this step's bits and the credited rest.
            let data = te.info.delivered_bits[0] + rest;
            assert!(((td.reward - te.reward) - data / payload).abs() < 1e-9);
            ended = true;
            break;
        }
    }
    assert!(ended, "the way home never sufficed");
}

#[test]
fn the_stops_target_needs_its_plan_and_then_observes_the_stop_not_the_gu() {
    use crate::mission::{PlannedStop, StopPlan};
    let world = Scenario::paper().build().expect("world");
    let a2g = world.a2g_channel();
    let mut env = MissionEnv::new(&world, a2g, EnvConfig::default())
        .expect("env")
        .with_target_rule(TargetRule::Stops);
    assert_eq!(env.spec().version, crate::obs::STOPS_TARGET_VERSION);
    // Without a plan: no reset, no step.
    let gus = vec![Vector3::new(600.0, 0.0, 1.5), Vector3::new(0.0, 700.0, 1.5)];
    assert!(matches!(env.reset(gus.clone()), Err(EnvError::Unplanned)));
    assert!(matches!(env.step(&[0.0; 4]), Err(EnvError::Unplanned)));
    // A plan that names a GU the layout does not have is refused.
    let stop = |pos: Vector3<f64>, g: usize| PlannedStop {
        pos_enu_m: pos,
        gus: vec![g],
        credit_bits: vec![0.0],
    };
    let bad = PlannedLayout {
        gus_enu_m: gus.clone(),
        visits: Some(Visits::Stops(StopPlan::new(
            vec![stop(Vector3::new(0.0, 0.0, 250.0), 2)],
            env.params(),
        ))),
    };
    assert!(matches!(
        env.reset_planned(bad),
        Err(EnvError::Visits { .. })
    ));
    // With the plan: the target features point at the stop (a stop 300 m short of GU 0).
    let a = Vector3::new(300.0, 0.0, 400.0);
    let plan = Visits::Stops(StopPlan::new(
        vec![stop(a, 0), stop(Vector3::new(0.0, 500.0, 250.0), 1)],
        env.params(),
    ));
    env.reset_planned(PlannedLayout {
        gus_enu_m: gus.clone(),
        visits: Some(plan.clone()),
    })
    .expect("planned reset");
    assert_eq!(env.visits(), &plan);
    let mut obs = vec![0.0f32; env.spec().dim()];
    env.observe(&mut obs);
    let q = env.state().pos_enu_m;
    let p = env.params().clone();
    let x_m = p.side_m();
    // At rest heading east: target_fwd, target_left, target_dz are the stop's.
    let want = [
        (a.x - q.x) / x_m,
        (a.y - q.y) / x_m,
        (a.z - q.z) / p.fence.max_enu_m[2],
    ];
    for (k, w) in want.into_iter().enumerate() {
        assert!(
            (f64::from(obs[10 + k]) - w).abs() < 1e-6,
            "{k}: {:?}",
            &obs[10..13]
        );
    }
    env.step(&[0.0; 4]).expect("a planned env steps");
    // A plain reset of a nearest-GU layout afterwards is refused as before: the rule stays.
    assert!(matches!(env.reset(gus), Err(EnvError::Unplanned)));
}
