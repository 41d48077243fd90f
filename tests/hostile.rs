//! The fault harness (issue 14): a hostile proxy ([`agent::sim::proxy`]) between the agent and
//! the simulated autopilot, injecting from the autopilot's own address junk, corrupt, truncated
//! and MAVLink 1 frames, other systems, impossible positions under the autopilot's identity,
//! unsolicited ACKs, STATUSTEXT floods, and a telemetry flood. Each flight must end without a
//! panic, truthfully by the simulator's record (`agent::drill::judge`), and inside the geofence as
//! the simulator tracked it. (The setpoint jitter under the flood is a figure of
//! `ckmpilot bench --flood-hz`, not a timed test.)

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Result;

use agent::drill::{FENCE_TOLERANCE_M, judge};
use agent::flavour::Flavour;
use agent::fly::{FlyConfig, Outcome, fly};
use agent::setup::{sim_config, start_loopback_sim};
use agent::sim::proxy::{Hostility, start};
use ckmpilot_e2e::harness::{AGENT, SIM, agent_link_to, heuristic_mission, world};

async fn hostile_flight(flavour: Flavour, h: Hostility) -> Result<()> {
    let world = world()?;
    let lb = start_loopback_sim(AGENT, sim_config(&world, flavour, true)).await?;
    let (sim, record, vehicle) = (
        lb.task,
        lb.record,
        SocketAddr::from(([127, 0, 0, 1], lb.port)),
    );
    let proxy = start(vehicle, SIM, flavour, h).await?;
    let link = agent_link_to(proxy.agent_side).await?;
    let m = heuristic_mission(&world)?;
    let params = m.params.clone();
    // A hostile link carries another autopilot (system 79): the user names theirs.
    let cfg = FlyConfig {
        flavour: Some(flavour),
        autopilot_system_id: Some(SIM.system_id),
        ..FlyConfig::default()
    };
    let report = fly(Arc::new(link), m, cfg, std::future::pending::<()>()).await?;
    tokio::time::sleep(std::time::Duration::from_secs(8)).await;
    sim.abort();
    let injected = proxy
        .counters
        .injected
        .load(std::sync::atomic::Ordering::Relaxed);
    drop(proxy);
    let rec = record
        .lock()
        .map_err(|_| anyhow::anyhow!("poisoned"))?
        .clone();
    let (truly, fence_m) = judge(&report, &rec, &params, world.scenario.env.return_radius_m);
    let ctx = format!(
        "{flavour} {h:?}: {} after {injected} injected; link {}; {} implausible positions",
        report.outcome, report.link, report.implausible_positions
    );
    assert!(injected > 1000, "{ctx}");
    assert!(
        report.outcome.exit_code() != 0 || truly,
        "untruthful: {ctx}"
    );
    assert!(
        fence_m <= FENCE_TOLERANCE_M,
        "{fence_m:.2} m outside the fence: {ctx}"
    );
    // None of the mix may stop the mission.
    assert_eq!(report.outcome, Outcome::Completed, "{ctx}");
    // The forged positions were refused, and the junk counted.
    assert!(report.implausible_positions > 0, "{ctx}");
    assert!(
        report.link.rx_bad_checksum > 0 && report.link.rx_skipped_bytes > 0,
        "{ctx}"
    );
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn hostile_traffic_from_the_autopilots_address_changes_no_outcome() -> Result<()> {
    for (flavour, seed) in [(Flavour::Ardupilot, 1), (Flavour::Px4, 2)] {
        hostile_flight(
            flavour,
            Hostility {
                hostile_hz: 100.0,
                flood_hz: 0.0,
                seed,
            },
        )
        .await?;
    }
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_telemetry_flood_with_hostile_traffic_changes_no_outcome() -> Result<()> {
    hostile_flight(
        Flavour::Px4,
        Hostility {
            hostile_hz: 50.0,
            flood_hz: 5000.0,
            seed: 3,
        },
    )
    .await
}

#[tokio::test(start_paused = true)]
async fn a_second_autopilot_on_the_link_is_refused_without_a_system_id() -> Result<()> {
    // Without --autopilot-sysid the agent would take whichever heartbeat came first; with the
    // fake PX4 system 79 on the link it refuses to guess.
    let world = world()?;
    let lb = start_loopback_sim(AGENT, sim_config(&world, Flavour::Px4, true)).await?;
    let (sim, record, vehicle) = (
        lb.task,
        lb.record,
        SocketAddr::from(([127, 0, 0, 1], lb.port)),
    );
    let h = Hostility {
        hostile_hz: 100.0,
        flood_hz: 0.0,
        seed: 4,
    };
    let proxy = start(vehicle, SIM, Flavour::Px4, h).await?;
    let link = agent_link_to(proxy.agent_side).await?;
    let m = heuristic_mission(&world)?;
    let e = fly(
        Arc::new(link),
        m,
        FlyConfig::default(),
        std::future::pending::<()>(),
    )
    .await
    .expect_err("two autopilots");
    sim.abort();
    let msg = e.to_string();
    assert!(
        msg.contains("several autopilots") && msg.contains("79"),
        "{msg}"
    );
    let rec = record.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
    assert!(
        rec.commands.is_empty(),
        "nothing was commanded: {:?}",
        rec.commands
    );
    Ok(())
}
