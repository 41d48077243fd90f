//! End-to-end flights: the agent (`agent::fly`) against the simulated autopilot (`agent::sim`)
//! over UDP loopback (ports from 127.0.0.1:0), on the paper scenario, with tokio's paused clock
//! so a three-minute flight takes seconds. Each test checks the flight's outcome and, from the
//! simulator's own record, what the autopilot actually received (the harness:
//! `ckmpilot_e2e::harness`).

use anyhow::{Context, Result};
use nalgebra::Vector3;

use agent::flavour::{Flavour, Mode};
use agent::fly::{FlightEvent, FlyConfig, Outcome};
use agent::link::Signing;
use agent::mavmsg;
use agent::setup::Topology;
use agent::sim::Faults;
use ckmpilot_e2e::harness::{AGENT, Opts, check_limits, completed, run, test_key};
use planner::mission::{Planner, PlannerInput};

#[tokio::test(start_paused = true)]
async fn ardupilot_flies_the_mission_and_lands() -> Result<()> {
    let r = run(Flavour::Ardupilot, Opts::default()).await?;
    completed(&r);
    check_limits(&r);
    // ArduPilot took off by NAV_TAKEOFF and the agent set the EKF origin (no GPS in this run).
    assert!(
        r.sim
            .commands
            .iter()
            .any(|c| c.1 == mavmsg::CMD_NAV_TAKEOFF && c.2 == 0)
    );
    assert!(
        r.report
            .events
            .iter()
            .any(|e| e.1 == FlightEvent::NoEkfOrigin)
    );
    assert_eq!(r.sim.events.guided_timeouts, 0, "the stream never lapsed");
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn px4_flies_the_mission_and_lands() -> Result<()> {
    let r = run(
        Flavour::Px4,
        Opts {
            gps: true,
            topology: Some(Topology::AgentListens),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    check_limits(&r);
    assert_eq!(r.sim.events.offboard_losses, 0);
    // OFFBOARD was entered only after the stream had run (the simulator refuses otherwise).
    assert!(
        r.report
            .events
            .iter()
            .any(|e| e.1 == FlightEvent::ModeEntered(Mode::Guided))
    );
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn twenty_percent_packet_loss_and_latency_still_complete() -> Result<()> {
    let r = run(
        Flavour::Ardupilot,
        Opts {
            faults: Faults {
                loss: 0.2,
                latency_s: 0.05,
                seed: 7,
                ..Faults::default()
            },
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    check_limits(&r);
    assert!(
        r.sim.dropped_in > 100 && r.sim.dropped_out > 100,
        "loss was injected"
    );
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn both_flavours_complete_at_20_percent_loss_and_200_ms_latency() -> Result<()> {
    // Issue 14's target: ≥ 95 % of seeds (before: PX4 0 of 6 — a lost ACK stopped the
    // OFFBOARD stream, three lost heartbeats stopped it too; ArduPilot lost 1 of 8 to five lost
    // NAV_TAKEOFF ACKs). Ten seeds each here; the fault matrix runs more.
    for flavour in [Flavour::Px4, Flavour::Ardupilot] {
        let mut failed = vec![];
        for seed in 1..=10 {
            let r = run(
                flavour,
                Opts {
                    gps: true,
                    faults: Faults {
                        loss: 0.2,
                        latency_s: 0.2,
                        seed,
                        ..Faults::default()
                    },
                    ..Opts::default()
                },
            )
            .await;
            match r {
                Ok(r) if r.report.outcome == Outcome::Completed => check_limits(&r),
                Ok(r) => failed.push(format!("seed {seed}: {}", r.report.outcome)),
                Err(e) => failed.push(format!("seed {seed}: {e:#}")),
            }
        }
        assert!(failed.len() <= 1, "{flavour}: {failed:?}");
    }
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn heartbeat_silence_stops_commanding_and_resumes() -> Result<()> {
    let (a, b) = (60.0, 66.0);
    let r = run(
        Flavour::Ardupilot,
        Opts {
            faults: Faults {
                silence_s: Some((a, b)),
                ..Faults::default()
            },
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    assert_eq!(r.report.suspensions, 1, "events: {:#?}", r.report.events);
    // Nothing arrived from the agent between (last heartbeat + timeout + a stream period) and
    // the end of the silence; setpoints came again after it.
    let quiet_from = a + 3.0 + 0.2;
    let during: Vec<f64> = r
        .sim
        .setpoints
        .iter()
        .map(|s| s.t_s)
        .filter(|t| *t > quiet_from && *t < b)
        .collect();
    assert!(
        during.is_empty(),
        "setpoints during the silence at {during:?}"
    );
    assert!(r.sim.setpoints.iter().any(|s| s.t_s > b && s.accepted));
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_pilot_mode_change_makes_the_agent_yield() -> Result<()> {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let at = 70.0;
        let r = run(
            flavour,
            Opts {
                gps: true,
                faults: Faults {
                    pilot_mode: Some((at, Mode::Loiter)),
                    ..Faults::default()
                },
                ..Opts::default()
            },
        )
        .await?;
        assert!(
            matches!(r.report.outcome, Outcome::Yielded { .. }),
            "{flavour}: {:?}",
            r.report.outcome
        );
        // Within a heartbeat (1 s) plus a stream period the stream stopped, and no command
        // (mode change, arming) was sent to fight the pilot.
        let late: Vec<f64> = r
            .sim
            .setpoints
            .iter()
            .map(|s| s.t_s)
            .filter(|t| *t > at + 1.2)
            .collect();
        assert!(
            late.is_empty(),
            "{flavour}: setpoints after the pilot took over: {late:?}"
        );
        assert!(
            r.sim.commands.iter().all(|c| c.0 < at),
            "{flavour}: {:?}",
            r.sim.commands
        );
        let last = r.sim.track.last().expect("track");
        assert_eq!(flavour.decode_mode(last.custom_mode), Mode::Loiter);
    }
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_stalled_planner_stops_the_stream() -> Result<()> {
    let stall = 20.0;
    let r = run(
        Flavour::Ardupilot,
        Opts {
            cfg: Some(FlyConfig {
                stall_planner_after_s: Some(stall),
                ..FlyConfig::default()
            }),
            ..Opts::default()
        },
    )
    .await?;
    let Outcome::Stalled { at_s } = r.report.outcome else {
        panic!("{:?}", r.report.outcome);
    };
    assert!(
        at_s > stall && at_s < stall + 3.0,
        "stopped {at_s:.1} s into the mission"
    );
    // The last setpoint is followed by silence, and ArduPilot's GUID_TIMEOUT stopped the vehicle.
    let last = r.sim.setpoints.last().expect("setpoints").t_s;
    let end = r.sim.track.last().expect("track").t_s;
    assert!(
        end - last > 3.0,
        "stream went on until {last:.1} s (sim ran to {end:.1} s)"
    );
    assert_eq!(r.sim.events.guided_timeouts, 1);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn pymavlink_decodes_and_verifies_the_signed_stream() -> Result<()> {
    let python = ckmpilot_e2e::interop_python().map_err(anyhow::Error::msg)?;
    let dir = tempfile::tempdir()?;
    let tlog = dir.path().join("flight.tlog");
    let signing = |link_id| Signing {
        key: test_key(),
        link_id,
        allow_unsigned: false,
    };
    let r = run(
        Flavour::Ardupilot,
        Opts {
            signing: Some((signing(1), signing(2))),
            tlog: Some(tlog.clone()),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    let out = std::process::Command::new(&python)
        .arg(ckmpilot_e2e::scripts_dir().join("mavlink_interop.py"))
        .arg(&tlog)
        .arg(test_key().to_hex())
        .arg(AGENT.system_id.to_string())
        .arg(AGENT.component_id.to_string())
        .output()
        .with_context(|| format!("running {}", python.display()))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    anyhow::ensure!(
        out.status.success(),
        "pymavlink check failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(stdout.trim())?;
    let n = |k: &str| v["agent_messages"][k].as_u64().unwrap_or(0);
    // Every setpoint the agent sent is in the log, decoded by pymavlink.
    assert_eq!(
        n("SET_POSITION_TARGET_LOCAL_NED"),
        r.report.setpoints_sent,
        "{v}"
    );
    assert!(n("HEARTBEAT") > 100 && n("COMMAND_LONG") >= 8, "{v}");
    assert_eq!(v["type_masks"], serde_json::json!([2503]));
    assert_eq!(v["frames"], serde_json::json!([1]));
    assert_eq!(v["wrong_key_verified"], 0);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn rtl_finish_brings_it_home_and_lands() -> Result<()> {
    let r = run(
        Flavour::Px4,
        Opts {
            gps: true,
            cfg: Some(FlyConfig {
                finish: agent::fly::Finish::Rtl,
                ..FlyConfig::default()
            }),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    assert!(
        r.sim
            .modes
            .iter()
            .any(|(_, m)| Flavour::Px4.decode_mode(*m) == Mode::Rtl)
    );
    Ok(())
}

/// A planner that works for a while and then emits NaN.
struct BreaksAfter(u32);

impl Planner for BreaksAfter {
    fn name(&self) -> &str {
        "breaks"
    }
    fn act(&mut self, i: &PlannerInput<'_>) -> [f64; 4] {
        if self.0 == 0 {
            return [f64::NAN; 4];
        }
        self.0 -= 1;
        planner::manoeuvre::fly_towards(i.state, &Vector3::new(500.0, 500.0, 400.0), i.params)
    }
}

#[tokio::test(start_paused = true)]
async fn repeated_nan_outputs_hold_then_abort_to_rtl() -> Result<()> {
    let r = run(
        Flavour::Ardupilot,
        Opts {
            planner: Some(Box::new(BreaksAfter(10))),
            ..Opts::default()
        },
    )
    .await?;
    assert!(
        matches!(r.report.outcome, Outcome::Aborted { .. }),
        "{:?}",
        r.report.outcome
    );
    // Two holds (zero velocity), then the third bad output in a row aborted.
    assert_eq!(r.report.supervisor.holds, 3, "{:?}", r.report.supervisor);
    let held: Vec<_> = r.report.steps.iter().skip(10).collect();
    assert_eq!(held.len(), 2);
    assert!(
        held.iter()
            .all(|s| s.setpoint.vel_enu_mps == Vector3::zeros())
    );
    // RTL brought it back and landed it at home.
    assert!(
        r.sim
            .modes
            .iter()
            .any(|(_, m)| Flavour::Ardupilot.decode_mode(*m) == Mode::Rtl)
    );
    let last = r.sim.track.last().expect("track");
    assert!(
        !last.armed && Vector3::from(last.pos_ned_m).norm() < 2.0,
        "{last:?}"
    );
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_refused_command_reports_the_autopilots_reason() -> Result<()> {
    let e = run(
        Flavour::Ardupilot,
        Opts {
            faults: Faults {
                refuse_arm: true,
                ..Faults::default()
            },
            ..Opts::default()
        },
    )
    .await
    .err()
    .context("arming should fail")?;
    let msg = format!("{e:#}");
    assert!(
        msg.contains("DENIED") && msg.contains("PreArm: Battery below minimum arming voltage"),
        "{msg}"
    );
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn an_interrupt_holds_the_vehicle_where_it_is_and_reports() -> Result<()> {
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let at = 75.0;
        let r = run(
            flavour,
            Opts {
                gps: true,
                interrupt_at_s: Some(at),
                ..Opts::default()
            },
        )
        .await?;
        let Outcome::Interrupted { at_s, action } = &r.report.outcome else {
            panic!("{flavour}: {:?}", r.report.outcome)
        };
        assert!((*at_s - at).abs() < 0.1, "{flavour}: {at_s}");
        assert!(action.contains("entered"), "{flavour}: {action}");
        // The steps flown so far are in the report.
        assert!(
            r.report.steps.len() > 10 && r.report.gus_done > 0,
            "{flavour}: {} steps, {} GUs done",
            r.report.steps.len(),
            r.report.gus_done
        );
        // Nothing streamed once the hold mode was in (a mode change takes ~1 s here), and the
        // vehicle hovers armed where it was, in the hold mode, inside the fence.
        let late = r.sim.setpoints.iter().filter(|s| s.t_s > at + 3.0).count();
        assert_eq!(late, 0, "{flavour}: setpoints after the interrupt");
        let last = r.sim.track.last().expect("track");
        assert_eq!(
            flavour.decode_mode(last.custom_mode),
            Mode::Loiter,
            "{flavour}"
        );
        assert!(
            last.armed && -last.pos_ned_m[2] > 50.0,
            "{flavour}: {last:?}"
        );
        assert!(
            Vector3::from(last.vel_ned_mps).norm() < 0.5,
            "{flavour}: {last:?}"
        );
        check_limits(&r);
    }
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn an_interrupt_with_rtl_brings_it_home_and_one_before_arming_commands_nothing() -> Result<()>
{
    let r = run(
        Flavour::Ardupilot,
        Opts {
            interrupt_at_s: Some(40.0),
            cfg: Some(FlyConfig {
                on_interrupt: agent::fly::OnInterrupt::Rtl,
                ..FlyConfig::default()
            }),
            ..Opts::default()
        },
    )
    .await?;
    assert!(matches!(r.report.outcome, Outcome::Interrupted { .. }));
    assert!(
        r.sim
            .modes
            .iter()
            .any(|(t, m)| *t > 40.0 && Flavour::Ardupilot.decode_mode(*m) == Mode::Rtl),
        "{:?}",
        r.sim.modes
    );
    // Before arming: nothing is commanded after the interrupt, and the vehicle stays disarmed.
    let r = run(
        Flavour::Ardupilot,
        Opts {
            interrupt_at_s: Some(0.5),
            ..Opts::default()
        },
    )
    .await?;
    let Outcome::Interrupted { action, .. } = &r.report.outcome else {
        panic!("{:?}", r.report.outcome)
    };
    assert!(action.contains("not armed"), "{action}");
    assert!(
        r.sim.commands.iter().all(|c| c.0 < 0.5),
        "{:?}",
        r.sim.commands
    );
    assert!(!r.sim.track.last().expect("track").armed);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_pilot_taking_over_the_landing_is_a_yield_not_a_landing_timeout() -> Result<()> {
    // When does LAND begin? A plain flight says; the pilot then switches to LOITER 3 s into it.
    let plain = run(Flavour::Ardupilot, Opts::default()).await?;
    let land_at = plain
        .report
        .events
        .iter()
        .find(|(_, e)| *e == FlightEvent::ModeEntered(Mode::Land))
        .map(|(t, _)| *t)
        .context("a plain flight lands")?;
    let at = land_at + 3.0;
    let r = run(
        Flavour::Ardupilot,
        Opts {
            faults: Faults {
                pilot_mode: Some((at, Mode::Loiter)),
                ..Faults::default()
            },
            ..Opts::default()
        },
    )
    .await?;
    let Outcome::Yielded { mode, at_s } = &r.report.outcome else {
        panic!("{:?}", r.report.outcome)
    };
    assert_eq!(mode, "Loiter");
    // Within a heartbeat of the switch, not after the 240 s landing timeout.
    assert!(*at_s > at && *at_s < at + 2.0, "{at_s} vs {at}");
    assert!(
        r.report.mission_time_s.is_some(),
        "the mission itself was flown"
    );
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_slower_airframe_is_warned_about_and_kept_inside_the_fence() -> Result<()> {
    // The real-SITL case: an 18 m/s airframe under the scenario's 50 m/s and 20 m/s² (there it
    // left the flight box by 21–23 m). Both flavours name their limits in parameters.
    for flavour in [Flavour::Ardupilot, Flavour::Px4] {
        let r = run(
            flavour,
            Opts {
                gps: true,
                airframe: Some((18.0, 5.0, 2.5)),
                ..Opts::default()
            },
        )
        .await?;
        completed(&r);
        check_limits(&r);
        let warned: Vec<String> = r
            .report
            .events
            .iter()
            .filter_map(|(_, e)| match e {
                FlightEvent::AirframeSlower { param, .. } => Some(param.clone()),
                _ => None,
            })
            .collect();
        let want: Vec<String> = flavour
            .limit_params()
            .iter()
            .map(|(n, _)| (*n).to_owned())
            .collect();
        assert_eq!(warned, want, "{flavour}");
    }
    Ok(())
}
