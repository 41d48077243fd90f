use std::sync::{Arc, Mutex};

use tokio::time::Duration;

use super::*;
use crate::flavour::Flavour;
use crate::link::{ChannelLink, LinkError};
use crate::setup::PlannerChoice;
use crate::sim::SimRecord;
use planner::channel::{A2gChannel, ChannelModel};
use planner::scenario::{Scenario, World};

fn heuristic_mission(world: &World) -> anyhow::Result<Mission> {
    let a2g: Arc<dyn ChannelModel> = Arc::new(A2gChannel {
        params: world.a2g,
        carrier_hz: world.scenario.radio.carrier_hz,
    });
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    Ok(crate::setup::mission(
        world,
        &PlannerChoice::Heuristic,
        a2g,
        truth,
    )?)
}

/// The dry-run path: the same loop over the in-process link, no sockets.
#[tokio::test(start_paused = true)]
async fn the_loop_flies_the_simulator_in_process() -> anyhow::Result<()> {
    let world = Scenario::paper().build()?;
    let mission = heuristic_mission(&world)?;
    let cfg = FlyConfig::default();
    let sc = crate::setup::sim_config(&world, Flavour::Px4, true);
    let (a, s) = ChannelLink::pair(cfg.identity, sc.identity);
    let rec = Arc::new(Mutex::new(SimRecord::default()));
    let sim = tokio::spawn(crate::sim::run(Arc::new(s), sc, rec.clone()));
    let r = fly(Arc::new(a), mission, cfg, std::future::pending::<()>()).await?;
    sim.abort();
    assert_eq!(r.outcome, Outcome::Completed, "{:#?}", r.events);
    assert_eq!(r.gus_done, world.gus_enu_m.len());
    assert_eq!(r.flavour, Some(Flavour::Px4), "detected from the heartbeat");
    // Streamed at 10 Hz: on the paused clock every interval is exactly the period.
    let p50 = crate::stats::Percentiles::of(r.stream_intervals_s.clone()).p50;
    assert!((p50 - 0.1).abs() < 1e-6, "median interval {p50}");
    let received = rec
        .lock()
        .map_err(|_| anyhow::anyhow!("poisoned"))?
        .setpoints
        .len() as u64;
    assert_eq!(
        received, r.setpoints_sent,
        "the in-process link loses nothing"
    );
    Ok(())
}

/// Reads `peer` (the autopilot's end, with no autopilot behind it) until the agent's end is
/// gone: `Ok(frames)` once every task holding the agent's link has ended, `Err` if frames still
/// come after `patience`.
async fn frames_until_closed(peer: &ChannelLink, patience: Duration) -> Result<u32, String> {
    let mut frames = 0;
    loop {
        match tokio::time::timeout(patience, crate::link::VehicleLink::recv(peer)).await {
            Ok(Ok(_)) => frames += 1,
            Ok(Err(LinkError::Closed)) => return Ok(frames),
            Ok(Err(e)) => return Err(e.to_string()),
            Err(_) => return Err(format!("the agent's link still open after {frames} frames")),
        }
        if frames > 1000 {
            return Err("the agent's tasks still send".into());
        }
    }
}

/// Dropping the fly future (here: a timeout around it, while it waits for a heartbeat that never
/// comes) stops the heartbeat, the streamer and the receiver: the peer sees the link close.
#[tokio::test(start_paused = true)]
async fn dropping_the_flight_stops_its_tasks() -> anyhow::Result<()> {
    let world = Scenario::paper().build()?;
    let cfg = FlyConfig::default();
    let (agent, peer) = ChannelLink::pair(cfg.identity, cfg.identity);
    let flight = fly(
        Arc::new(agent),
        heuristic_mission(&world)?,
        cfg,
        std::future::pending::<()>(),
    );
    let cut = tokio::time::timeout(Duration::from_secs(5), flight).await;
    assert!(cut.is_err(), "no autopilot: the flight cannot have ended");
    let frames = frames_until_closed(&peer, Duration::from_secs(10))
        .await
        .map_err(anyhow::Error::msg)?;
    // Our heartbeat went out while the flight ran (at 0, 1, …, 5 s).
    assert!((5..=6).contains(&frames), "{frames} frames");
    Ok(())
}

/// The shutdown future ends the flight (no autopilot: nothing armed, nothing commanded) with
/// `Interrupted`, and its tasks with it.
#[tokio::test(start_paused = true)]
async fn shutdown_ends_the_flight_and_its_tasks() -> anyhow::Result<()> {
    let world = Scenario::paper().build()?;
    let cfg = FlyConfig::default();
    let (agent, peer) = ChannelLink::pair(cfg.identity, cfg.identity);
    let shutdown = tokio::time::sleep(Duration::from_secs(3));
    let r = fly(Arc::new(agent), heuristic_mission(&world)?, cfg, shutdown).await;
    let r = r?;
    let Outcome::Interrupted { at_s, action } = &r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(
        (*at_s - 3.0).abs() < 1e-6 && action.contains("not armed"),
        "{action}"
    );
    let frames = frames_until_closed(&peer, Duration::from_secs(10))
        .await
        .map_err(anyhow::Error::msg)?;
    assert!((3..=4).contains(&frames), "{frames} frames");
    Ok(())
}

/// Flies `world`'s heuristic mission in process against the simulator `sc` with `cfg` (and a
/// progress callback); returns the flight's result and what the simulator recorded.
async fn fly_against(
    world: &World,
    sc: crate::sim::SimConfig,
    cfg: FlyConfig,
    progress: Option<ProgressFn>,
) -> anyhow::Result<(Result<FlightReport, FlyError>, Arc<Mutex<SimRecord>>)> {
    let mission = heuristic_mission(world)?;
    let (a, s) = ChannelLink::pair(cfg.identity, sc.identity);
    let rec = Arc::new(Mutex::new(SimRecord::default()));
    let sim = tokio::spawn(crate::sim::run(Arc::new(s), sc, rec.clone()));
    let r = fly_with_progress(
        Arc::new(a),
        mission,
        cfg,
        progress,
        std::future::pending::<()>(),
    )
    .await;
    sim.abort();
    Ok((r, rec))
}

/// Flies `world`'s heuristic mission in process on `flavour` with the simulator's `faults`.
async fn fly_in_process(
    world: &World,
    flavour: Flavour,
    faults: crate::sim::Faults,
) -> anyhow::Result<FlightReport> {
    let mut sc = crate::setup::sim_config(world, flavour, false);
    sc.faults = faults;
    Ok(fly_against(world, sc, FlyConfig::default(), None)
        .await?
        .0?)
}

/// Issue 14, defect 2: T_max running out with GUs unserved is not a completed mission, even
/// though the UAV flew home and landed.
#[tokio::test(start_paused = true)]
async fn t_max_with_gus_unserved_is_not_completed() -> anyhow::Result<()> {
    let mut s = Scenario::paper();
    s.mission.t_max_s = 30.0;
    let world = s.build()?;
    let r = fly_in_process(&world, Flavour::Ardupilot, crate::sim::Faults::default()).await?;
    assert!(
        r.gus_done < world.gus_enu_m.len(),
        "{} GUs done",
        r.gus_done
    );
    match &r.outcome {
        Outcome::Incomplete { reason } => assert!(
            reason.contains(&format!("of {} GUs", world.gus_enu_m.len())),
            "{reason}"
        ),
        other => panic!("expected Incomplete, got {other:?}: {:#?}", r.events),
    }
    Ok(())
}

/// Issue 14, defect 1: a heartbeat gap during the take-off used to leave the agent idle for the
/// whole mission (no setpoint sent, reported as completed); now it commands once the
/// heartbeat is back and completes the mission.
#[tokio::test(start_paused = true)]
async fn a_heartbeat_gap_during_take_off_does_not_leave_the_agent_idle() -> anyhow::Result<()> {
    let world = Scenario::paper().build()?;
    let faults = crate::sim::Faults {
        silence_s: Some((25.0, 37.5)),
        ..crate::sim::Faults::default()
    };
    let r = fly_in_process(&world, Flavour::Ardupilot, faults).await?;
    assert!(
        r.events.iter().any(|e| e.1 == FlightEvent::Resumed),
        "the gap was noticed: {:#?}",
        r.events
    );
    assert!(r.setpoints_sent > 100, "{} setpoints", r.setpoints_sent);
    assert_eq!(r.outcome, Outcome::Completed, "{:#?}", r.events);
    assert_eq!(r.gus_done, world.gus_enu_m.len());
    Ok(())
}

/// Issue 18: the progress shows the takeoff climb (it sat at "t 0.0 s at (0, 0, 0)") and where
/// the landing starts, on both flavours.
#[tokio::test(start_paused = true)]
async fn progress_follows_the_takeoff_climb_and_the_landing_position() -> anyhow::Result<()> {
    let world = Scenario::paper().build()?;
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let seen: Arc<Mutex<Vec<Progress>>> = Arc::new(Mutex::new(vec![]));
        let s2 = seen.clone();
        let progress: ProgressFn = Arc::new(move |p: &Progress| {
            s2.lock().unwrap_or_else(|e| e.into_inner()).push(p.clone());
        });
        let sc = crate::setup::sim_config(&world, flavour, true);
        fly_against(&world, sc, FlyConfig::default(), Some(progress))
            .await?
            .0?;
        let seen = seen.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let climb: Vec<f64> = seen
            .iter()
            .filter(|p| p.stage == "taking off")
            .map(|p| p.pos_enu_m.z)
            .collect();
        let top = climb.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(
            climb.len() >= 3 && top > 200.0,
            "{flavour}: takeoff progress {climb:?}"
        );
        let landing = seen
            .iter()
            .find(|p| p.stage == "landing")
            .expect("landing shown");
        assert!(
            landing.pos_enu_m.z > 200.0,
            "{flavour}: {:?}",
            landing.pos_enu_m
        );
    }
    Ok(())
}

/// Issue 18: started before the autopilot is ready (EKF aligning, no GPS fix, pre-arm failing
/// for 45 s), `fly` waits — arming only after — and then flies; with a shorter ready timeout it
/// gives up naming what it was still waiting for.
#[tokio::test(start_paused = true)]
async fn fly_waits_for_a_booting_autopilot_and_names_what_is_missing() -> anyhow::Result<()> {
    let world = Scenario::paper().build()?;
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let mut sc = crate::setup::sim_config(&world, flavour, true);
        sc.ready_after_s = 45.0;
        let (r, rec) = fly_against(&world, sc, FlyConfig::default(), None).await?;
        let r = r?;
        assert_eq!(r.outcome, Outcome::Completed, "{flavour}");
        let waited = r.events.iter().find_map(|(_, e)| match e {
            FlightEvent::Ready { waited_s } => Some(*waited_s),
            _ => None,
        });
        assert!(waited.is_some_and(|w| w > 40.0), "{flavour}: {waited:?}");
        let first_armed = {
            let rec = rec.lock().unwrap_or_else(|e| e.into_inner());
            rec.track.iter().find(|p| p.armed).map(|p| p.t_s)
        };
        assert!(
            first_armed.is_some_and(|t| t >= 45.0),
            "{flavour}: armed at {first_armed:?}"
        );

        let cfg = FlyConfig {
            ready_timeout_s: 10.0,
            ..FlyConfig::default()
        };
        let (r, _) = fly_against(&world, sc, cfg, None).await?;
        let e = match r {
            Ok(r) => panic!("{flavour}: flew without being ready: {}", r.outcome),
            Err(e) => e.to_string(),
        };
        assert!(
            e.contains("not ready within 10 s")
                && e.contains("GPS 3-D fix")
                && e.contains("pre-arm"),
            "{flavour}: {e}"
        );
    }
    Ok(())
}
