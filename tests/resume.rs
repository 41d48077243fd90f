//! Resuming a killed flight from its journal (issue 14, defect 7): the agent is killed (its task
//! aborted: nothing of it runs after, as with SIGKILL) at several points of a flight against the
//! simulated autopilot over UDP loopback; a second agent, on a new socket, resumes from the
//! journal, takes over the airborne vehicle and finishes the mission. Nothing already delivered
//! is lost or counted twice, and finished GUs are not served again.

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::{Context, Result};

use agent::flavour::Flavour;
use agent::fly::journal::read;
use agent::fly::{FlightEvent, FlyConfig, Outcome, fly};
use agent::setup::{sim_config, start_loopback_sim};
use ckmpilot_e2e::harness::{AGENT, agent_link_to, heuristic_mission, world};
use planner::mission::gu_finished;

/// Returns how many GUs the journal had finished at the kill.
async fn kill_and_resume(flavour: Flavour, kill_at_s: f64) -> Result<usize> {
    let world = world()?;
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("journal.jsonl");
    let lb = start_loopback_sim(AGENT, sim_config(&world, flavour, true)).await?;
    let (sim, record, vehicle) = (
        lb.task,
        lb.record,
        SocketAddr::from(([127, 0, 0, 1], lb.port)),
    );
    let cfg = FlyConfig {
        flavour: Some(flavour),
        ..FlyConfig::default()
    };
    let mut first = heuristic_mission(&world)?;
    first.journal = Some(path.clone());
    let link = agent_link_to(vehicle).await?;
    let flight = tokio::spawn(fly(
        Arc::new(link),
        first,
        cfg,
        std::future::pending::<()>(),
    ));
    tokio::time::sleep(std::time::Duration::from_secs_f64(kill_at_s)).await;
    flight.abort();
    assert!(flight.await.is_err_and(|e| e.is_cancelled()), "killed");
    // The autopilot alone for a while (ArduPilot's GUID_TIMEOUT, PX4's offboard failsafe).
    tokio::time::sleep(std::time::Duration::from_secs(5)).await;
    let state = read(&path).with_context(|| format!("{kill_at_s} s"))?;
    let journaled = state
        .last
        .as_ref()
        .map_or(vec![0.0; world.gus_enu_m.len()], |s| {
            s.delivered_bits.clone()
        });
    let mut second = heuristic_mission(&world)?;
    let payload = second.params.payload_bits;
    second.resume = Some(state.clone());
    let report = fly(
        Arc::new(agent_link_to(vehicle).await?),
        second,
        cfg,
        std::future::pending::<()>(),
    )
    .await
    .with_context(|| format!("{flavour}, killed at {kill_at_s} s"))?;
    tokio::time::sleep(std::time::Duration::from_secs(3)).await;
    sim.abort();
    let ctx = format!(
        "{flavour}, killed at {kill_at_s} s: {} after {:?}",
        report.outcome,
        report
            .events
            .iter()
            .map(|(t, e)| format!("{t:.1} {e}"))
            .collect::<Vec<_>>()
    );
    assert_eq!(report.outcome, Outcome::Completed, "{ctx}");
    if let Some(last) = &state.last {
        assert!(
            report.events.iter().any(|(_, e)| matches!(
                e,
                FlightEvent::ResumedFromJournal { t_s, .. } if *t_s >= last.t_s
            )),
            "{ctx}"
        );
        // The mission clock went on from the journal (and the time the agent was down).
        assert!(
            report.steps[0].t_s >= last.t_s,
            "first step at {} ({ctx})",
            report.steps[0].t_s
        );
    }
    // Nothing journaled was lost, finished GUs got nothing more, and the first resumed step
    // added at most one step's worth to anyone.
    let first_step = &report.steps[0].delivered_bits;
    for (i, (j, d)) in journaled.iter().zip(first_step).enumerate() {
        assert!(d >= j, "GU {i}: {d} < journaled {j} ({ctx})");
        if gu_finished(*j, payload) {
            assert_eq!(d, j, "GU {i} finished before the kill got more ({ctx})");
            assert!(
                report.steps.iter().all(|s| !s.associated[i]),
                "GU {i} finished before the kill was served again ({ctx})"
            );
        }
    }
    assert!(
        report
            .delivered_bits
            .iter()
            .all(|d| gu_finished(*d, payload)),
        "{ctx}"
    );
    // The journal now ends with the outcome.
    let after = read(&path)?;
    assert_eq!(after.outcome.as_deref(), Some("completed"), "{ctx}");
    let rec = record.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
    let last = rec.track.last().context("track")?;
    assert!(!last.armed, "landed and disarmed ({ctx})");
    Ok(journaled
        .iter()
        .filter(|j| gu_finished(**j, payload))
        .count())
}

#[tokio::test(start_paused = true)]
async fn a_killed_ardupilot_flight_resumes_from_its_journal() -> Result<()> {
    // During the take-off (nothing journaled yet), early, mid and late in the mission.
    let mut finished = vec![];
    for kill_at_s in [12.0, 37.5, 61.3, 84.9] {
        finished.push(kill_and_resume(Flavour::Ardupilot, kill_at_s).await?);
    }
    // The kills fell before any GU was done and after some were.
    assert!(finished[0] == 0 && finished[3] > 0, "{finished:?}");
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_killed_px4_flight_resumes_from_its_journal() -> Result<()> {
    // PX4 falls back to HOLD when the stream stops; the resume takes it back to OFFBOARD.
    let mut finished = vec![];
    for kill_at_s in [44.2, 73.6] {
        finished.push(kill_and_resume(Flavour::Px4, kill_at_s).await?);
    }
    assert!(finished[1] > 0, "{finished:?}");
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_resume_against_a_vehicle_on_the_ground_is_refused() -> Result<()> {
    let world = world()?;
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("journal.jsonl");
    let lb = start_loopback_sim(AGENT, sim_config(&world, Flavour::Ardupilot, true)).await?;
    let (sim, record, vehicle) = (
        lb.task,
        lb.record,
        SocketAddr::from(([127, 0, 0, 1], lb.port)),
    );
    let mut m = heuristic_mission(&world)?;
    let header = agent::fly::journal::JournalHeader::of(&m.params, &m.gus_enu_m, m.planner.name());
    agent::fly::journal::Journal::create(&path, &header)?;
    m.resume = Some(read(&path)?);
    let e = fly(
        Arc::new(agent_link_to(vehicle).await?),
        m,
        FlyConfig::default(),
        std::future::pending::<()>(),
    )
    .await
    .expect_err("on the ground");
    sim.abort();
    assert!(e.to_string().contains("not flying"), "{e}");
    // Nothing was commanded: no arming, no take-off.
    let rec = record.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
    assert!(
        rec.commands.iter().all(|c| c.1 == 511 || c.1 == 512),
        "{:?}",
        rec.commands
    );
    Ok(())
}
