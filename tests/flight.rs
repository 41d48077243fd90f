//! End-to-end flights: the agent (`agent::fly`) against the simulated autopilot (`agent::sim`)
//! over UDP loopback (ports from 127.0.0.1:0), on the paper scenario, with tokio's paused clock
//! so a three-minute flight takes seconds. Each test checks the flight's outcome and, from the
//! simulator's own record, what the autopilot actually received.

use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use nalgebra::Vector3;

use agent::flavour::{Flavour, Mode};
use agent::fly::{FlightEvent, FlightReport, FlyConfig, Outcome, fly};
use agent::link::{Identity, Signing, SigningKey, VehicleLink};
use agent::mavmsg;
use agent::setup::{PlannerChoice, Topology, loopback, mission, sim_config};
use agent::sim::{Faults, SimRecord};
use planner::channel::{A2gChannel, ChannelModel};
use planner::mission::{Planner, PlannerInput};
use planner::scenario::{Scenario, World};

const AGENT: Identity = Identity {
    system_id: 1,
    component_id: 191,
};
const SIM: Identity = Identity {
    system_id: 1,
    component_id: 1,
};

fn world() -> Result<World> {
    Scenario::paper().build().context("paper world")
}

struct Run {
    report: FlightReport,
    sim: SimRecord,
    world: World,
}

#[derive(Default)]
struct Opts {
    faults: Faults,
    cfg: Option<FlyConfig>,
    gps: bool,
    topology: Option<Topology>,
    signing: Option<(Signing, Signing)>,
    /// Frames another sender injects into the listening end at this time (s).
    inject: Option<(f64, Vec<agent::link::Msg>)>,
    /// Capture the agent's link to this telemetry log.
    tlog: Option<std::path::PathBuf>,
    /// Replace the heuristic planner.
    planner: Option<Box<dyn Planner>>,
}

async fn run(flavour: Flavour, o: Opts) -> Result<Run> {
    let world = world()?;
    let planning: Arc<dyn ChannelModel> = Arc::new(A2gChannel {
        params: world.a2g,
        carrier_hz: world.scenario.radio.carrier_hz,
    });
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let mut m = mission(&world, &PlannerChoice::Heuristic, planning, truth).expect("mission");
    if let Some(p) = o.planner {
        m.planner = p;
    }
    let topology = o.topology.unwrap_or(Topology::SimListens);
    let (sa, ss) = o
        .signing
        .clone()
        .map_or((None, None), |(a, s)| (Some(a), Some(s)));
    let (mut agent_link, sim_link, port) = loopback(topology, AGENT, SIM, sa, ss).await?;
    if let Some(p) = &o.tlog {
        agent_link = agent_link.with_capture(p)?;
    }
    let mut sc = sim_config(&world, flavour, o.gps);
    sc.faults = o.faults;
    let record = Arc::new(Mutex::new(SimRecord::default()));
    let sim = tokio::spawn(agent::sim::run(Arc::new(sim_link), sc, record.clone()));
    let injector = o.inject.map(|(at, msgs)| {
        tokio::spawn(async move {
            tokio::time::sleep(std::time::Duration::from_secs_f64(at)).await;
            let sock = std::net::UdpSocket::bind("127.0.0.1:0")?;
            sock.connect(("127.0.0.1", port))?;
            // Unsigned frames, claiming to come from the autopilot.
            let spoof = agent::link::MavLink::from_socket(sock, false, SIM, None).await?;
            for m in &msgs {
                spoof.send(m).await?;
            }
            anyhow::Ok(())
        })
    });
    let mut cfg = o.cfg.unwrap_or_default();
    cfg.flavour = Some(flavour);
    let report = match fly(Arc::new(agent_link), m, cfg, std::future::pending::<()>()).await {
        Ok(r) => r,
        Err(e) => {
            sim.abort();
            return Err(e.into());
        }
    };
    // Watch what the autopilot does for a while after the agent let go.
    tokio::time::sleep(std::time::Duration::from_secs(6)).await;
    sim.abort();
    if let Some(i) = injector {
        i.await??;
    }
    let sim = record
        .lock()
        .map_err(|_| anyhow::anyhow!("poisoned"))?
        .clone();
    Ok(Run { report, sim, world })
}

/// Every setpoint the autopilot received is within V_max, velocity + yaw in LOCAL_NED; every
/// planner-step setpoint the agent published changed by at most a_max·Δt (unless the fence
/// overrode it: the fence has priority); during the mission (from reaching H_min to landing) the
/// vehicle never left the geofence and never went below H_min.
fn check_limits(r: &Run) {
    let lim = r.world.limits;
    for s in r.sim.setpoints.iter().filter(|s| s.accepted) {
        let v = Vector3::from(s.vel_ned_mps);
        assert!(
            v.norm() <= lim.v_max_mps + 1e-3,
            "setpoint {v:?} over V_max"
        );
        assert_eq!(s.type_mask, mavmsg::TYPE_MASK_VELOCITY_YAW);
        assert_eq!(s.frame, mavmsg::FRAME_LOCAL_NED);
    }
    for w in r.report.steps.windows(2) {
        let dv = (w[1].setpoint.vel_enu_mps - w[0].setpoint.vel_enu_mps).norm();
        let dt = w[1].t_s - w[0].t_s;
        // Where the fence overrode the acceleration limit, by a few per cent at most.
        let allowed = if w[1].clamps.fence { 1.05 } else { 1.0 } * lim.a_max_mps2 * dt + 1e-6;
        assert!(
            dv <= allowed,
            "setpoint changed by {dv:.2} m/s in {dt:.2} s at t = {:.1} s ({:?})",
            w[1].t_s,
            w[1].clamps
        );
    }
    let h_min = r.world.fence.min_enu_m[2];
    let mission_from = r
        .sim
        .track
        .iter()
        .find(|p| -p.pos_ned_m[2] >= h_min)
        .map(|p| p.t_s)
        .expect("reached H_min");
    let land_at = r
        .sim
        .modes
        .iter()
        .filter(|(_, m)| {
            let f = r.report.flavour.expect("flavour");
            matches!(f.decode_mode(*m), Mode::Land | Mode::Rtl)
        })
        .map(|(t, _)| *t)
        .next()
        .unwrap_or(f64::INFINITY);
    let worst = r
        .sim
        .worst_fence_point(&r.world.fence, mission_from, land_at)
        .expect("track during the mission");
    // f32 telemetry: a millimetre of slack.
    assert!(
        worst.0 <= 1e-3,
        "left the geofence by {:.3} m during the mission, at t = {:.2} s at {:?} (mission from {mission_from:.2} s, landing at {land_at:.2} s)",
        worst.0,
        worst.1,
        worst.2
    );
}

fn completed(r: &Run) {
    assert_eq!(
        r.report.outcome,
        Outcome::Completed,
        "events: {:#?}",
        r.report.events
    );
    assert_eq!(r.report.gus_done, r.world.gus_enu_m.len());
    assert!(r.report.mission_time_s.is_some());
    let last = r.sim.track.last().expect("track");
    assert!(
        !last.armed && last.pos_ned_m[2] >= -0.05,
        "landed and disarmed"
    );
}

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

fn key() -> SigningKey {
    SigningKey([0x5a; 32])
}

fn spoofed_takeover() -> Vec<agent::link::Msg> {
    // A forged autopilot heartbeat showing LOITER (would make the agent yield) and a forged
    // command.
    let loiter = Flavour::Ardupilot.custom_mode(Mode::Loiter);
    vec![
        mavmsg::heartbeat_autopilot(3, 1 | 128, loiter, true),
        mavmsg::command_long(
            (AGENT.system_id, AGENT.component_id),
            mavmsg::mav_cmd(mavmsg::CMD_DO_SET_MODE).expect("cmd"),
            [1.0, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
        ),
    ]
}

#[tokio::test(start_paused = true)]
async fn signed_mode_rejects_unsigned_injected_frames() -> Result<()> {
    let signing = |link_id| Signing {
        key: key(),
        link_id,
        allow_unsigned: false,
    };
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            signing: Some((signing(1), signing(2))),
            inject: Some((60.0, spoofed_takeover())),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    assert_eq!(r.report.link.rx_rejected_unsigned, 2, "{:?}", r.report.link);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn without_signing_the_same_injection_takes_over() -> Result<()> {
    // The control for the test above: the forged heartbeat is believed and the agent yields.
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            inject: Some((60.0, spoofed_takeover())),
            ..Opts::default()
        },
    )
    .await?;
    assert!(
        matches!(r.report.outcome, Outcome::Yielded { .. }),
        "{:?}",
        r.report.outcome
    );
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn pymavlink_decodes_and_verifies_the_signed_stream() -> Result<()> {
    let python = ckmpilot_e2e::interop_python().map_err(anyhow::Error::msg)?;
    let dir = tempfile::tempdir()?;
    let tlog = dir.path().join("flight.tlog");
    let signing = |link_id| Signing {
        key: key(),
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
        .arg(key().to_hex())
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
