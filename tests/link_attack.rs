//! Hostile traffic on the agent's link, end to end over UDP loopback (issue 14, defects 3 and 4):
//! frames injected from the autopilot's own address (only signing can refuse them) and from a
//! third address (the link answers and reads only the autopilot it pinned), and a flood of junk,
//! corrupt and forged frames during a whole flight.

use anyhow::Result;
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use nalgebra::Vector3;

use agent::flavour::{Flavour, Mode};
use agent::fly::Outcome;
use agent::link::{Msg, Signing};
use agent::mavmsg;
use agent::setup::Topology;
use ckmpilot_e2e::harness::{
    AGENT, Flood, InjectFrom, Injection, Opts, SIM, check_limits, completed, run, test_key,
};

fn spoofed_takeover() -> Vec<Msg> {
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

fn takeover_from(from: InjectFrom) -> Injection {
    Injection {
        // Between two of the real autopilot's 1 Hz heartbeats.
        at_s: 60.5,
        msgs: spoofed_takeover(),
        datagrams: vec![],
        from,
    }
}

#[tokio::test(start_paused = true)]
async fn signed_mode_rejects_unsigned_frames_from_the_autopilots_address() -> Result<()> {
    let signing = |link_id| Signing {
        key: test_key(),
        link_id,
        allow_unsigned: false,
    };
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            signing: Some((signing(1), signing(2))),
            inject: Some(takeover_from(InjectFrom::AutopilotAddress)),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    assert_eq!(r.report.link.rx_rejected_unsigned, 2, "{:?}", r.report.link);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn without_signing_frames_from_the_autopilots_address_take_over() -> Result<()> {
    // The control for the test above: what signing is for. Forged frames from the autopilot's
    // own address and port are believed, and the agent yields to the forged LOITER.
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            inject: Some(takeover_from(InjectFrom::AutopilotAddress)),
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
async fn a_third_address_is_not_read_even_without_signing() -> Result<()> {
    // The same frames from another host: the link pinned the autopilot's address at its first
    // heartbeat, so they are dropped unread and counted (before, they made the agent yield).
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            inject: Some(takeover_from(InjectFrom::ThirdAddress)),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    assert_eq!(r.report.link.rx_foreign_datagrams, 2, "{:?}", r.report.link);
    Ok(())
}

fn frame(sysid: impl Into<u32>, msg: &Msg) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    let header = MavHeader {
        system_id: sysid.into(),
        component_id: SIM.component_id,
        sequence: 0,
    };
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

/// Junk, corrupt and truncated frames, and valid frames that would each do harm if believed.
fn hostile_datagrams() -> Vec<Vec<u8>> {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut junk = |n: usize| -> Vec<u8> {
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x as u8
            })
            .collect()
    };
    let loiter = Flavour::Ardupilot.custom_mode(Mode::Loiter);
    let forged_hb = frame(
        SIM.system_id,
        &mavmsg::heartbeat_autopilot(3, 1 | 128, loiter, true),
    );
    let far = Vector3::new(11_600.0, 0.0, -250.0);
    let forged_pos = frame(
        SIM.system_id,
        &mavmsg::local_position_ned(0, far, Vector3::zeros()),
    );
    let nan_pos = frame(
        SIM.system_id,
        &mavmsg::local_position_ned(0, Vector3::repeat(f64::NAN), Vector3::zeros()),
    );
    let other_autopilot = frame(79u8, &mavmsg::heartbeat_autopilot(12, 1 | 128, 0, true));
    let mut corrupt = forged_hb.clone();
    corrupt[11] ^= 0x10;
    let truncated = forged_pos[..forged_pos.len() / 2].to_vec();
    let ack = frame(
        SIM.system_id,
        &mavmsg::command_ack(
            mavmsg::mav_cmd(mavmsg::CMD_DO_SET_MODE).expect("cmd"),
            0,
            (0, 0),
        ),
    );
    let text = frame(SIM.system_id, &mavmsg::statustext(2, "forged: land now"));
    vec![
        junk(40),
        forged_hb,
        junk(300),
        forged_pos.clone(),
        corrupt,
        nan_pos,
        truncated,
        other_autopilot,
        [junk(17), forged_pos].concat(),
        ack,
        text,
        junk(1),
    ]
}

#[tokio::test(start_paused = true)]
async fn a_flood_of_junk_and_forged_frames_from_another_host_changes_nothing() -> Result<()> {
    // 500 datagrams/s for the whole flight (the hijack: with rust-mavlink's udpin,
    // 2,612 setpoints went to such a sender and 87 to the autopilot).
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            flood: Some(Flood {
                rate_hz: 500.0,
                from_s: 1.0,
                datagrams: hostile_datagrams(),
            }),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    check_limits(&r);
    let flood = r.flood.expect("flood record");
    assert!(flood.sent > 50_000, "{flood:?}");
    assert_eq!(flood.received_back, 0, "the agent answered the flooder");
    // All were dropped unread, but for the few still queued when the flight ended.
    let dropped = r.report.link.rx_foreign_datagrams;
    assert!(
        dropped <= flood.sent && flood.sent - dropped <= 5,
        "{flood:?} {:?}",
        r.report.link
    );
    // Every setpoint the agent sent reached the autopilot.
    assert_eq!(r.sim.setpoints.len() as u64, r.report.setpoints_sent);
    assert_eq!(r.report.implausible_positions, 0);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn forged_positions_from_the_autopilots_address_are_not_believed() -> Result<()> {
    // Without signing, a forger on the autopilot's address gets its frames read; the telemetry
    // gate refuses the impossible ones, and the vehicle stays on its mission inside the fence.
    let far = Vector3::new(11_600.0, 0.0, -250.0);
    let msgs = [far, Vector3::repeat(f64::NAN)]
        .iter()
        .cycle()
        .take(6)
        .map(|p| mavmsg::local_position_ned(0, *p, Vector3::zeros()))
        .collect();
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            inject: Some(Injection {
                at_s: 70.0,
                msgs,
                datagrams: vec![],
                from: InjectFrom::AutopilotAddress,
            }),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    check_limits(&r);
    assert_eq!(r.report.implausible_positions, 6, "{:?}", r.report.events);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_32_bit_system_id_does_not_pass_for_the_autopilots() -> Result<()> {
    // MAVLink's 32-bit system ids: 257 truncated to a byte is 1, the autopilot's. Its LOITER
    // heartbeat from the autopilot's own address must not make the agent yield. (Sent between
    // two of the real autopilot's 1 Hz heartbeats, so that a believed one would be seen.)
    let loiter = Flavour::Ardupilot.custom_mode(Mode::Loiter);
    let forged = frame(
        257u32,
        &mavmsg::heartbeat_autopilot(3, 1 | 128, loiter, true),
    );
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            inject: Some(Injection {
                at_s: 60.5,
                msgs: vec![],
                datagrams: vec![forged; 3],
                from: InjectFrom::AutopilotAddress,
            }),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    Ok(())
}

#[tokio::test(start_paused = true)]
async fn a_global_position_that_disagrees_with_the_local_one_is_not_believed() -> Result<()> {
    // GLOBAL_POSITION_INT 620 m north of where LOCAL_POSITION_NED has the vehicle: one of the
    // two is forged, and the disagreement is counted like any implausible report.
    let world = ckmpilot_e2e::harness::world()?;
    let frame = planner::geodesy::LocalFrame::new(world.scenario.origin());
    let far = frame.to_geodetic(&Vector3::new(0.0, 620.0, 250.0));
    let msgs = (0..4)
        .map(|_| mavmsg::global_position_int(0, &far, 250.0, Vector3::zeros(), 0.0))
        .collect();
    let r = run(
        Flavour::Ardupilot,
        Opts {
            topology: Some(Topology::AgentListens),
            inject: Some(Injection {
                at_s: 70.5,
                msgs,
                datagrams: vec![],
                from: InjectFrom::AutopilotAddress,
            }),
            ..Opts::default()
        },
    )
    .await?;
    completed(&r);
    assert_eq!(r.report.implausible_positions, 4, "{:?}", r.report.events);
    Ok(())
}
