//! The simulated vehicle answers what ground software asks besides flying: PING, TIMESYNC and
//! AUTOPILOT_VERSION (by REQUEST_MESSAGE and by REQUEST_AUTOPILOT_CAPABILITIES).

use std::sync::{Arc, Mutex};

use tokio::time::{Duration, timeout};

use super::*;
use crate::flavour::Flavour;
use crate::link::{ChannelLink, VehicleLink};
use crate::link::{Identity, Msg};
use crate::mavmsg;
use planner::scenario::Scenario;

/// The first message from the simulator that `pick` accepts, within 5 s (virtual time).
async fn first<T>(link: &ChannelLink, mut pick: impl FnMut(&Msg) -> Option<T>) -> Option<T> {
    timeout(Duration::from_secs(5), async {
        loop {
            let Ok((_, m)) = link.recv().await else {
                return None;
            };
            if let Some(t) = pick(&m) {
                return Some(t);
            }
        }
    })
    .await
    .ok()
    .flatten()
}

#[tokio::test(start_paused = true)]
#[allow(deprecated)]
async fn ping_timesync_and_autopilot_version_are_answered() {
    let world = Scenario::paper().build().expect("world");
    let sc = crate::setup::sim_config(&world, Flavour::Ardupilot, true);
    let gcs = Identity {
        system_id: 255,
        component_id: 190,
    };
    let (a, s) = ChannelLink::pair(gcs, sc.identity);
    let rec = Arc::new(Mutex::new(SimRecord::default()));
    let sim = tokio::spawn(run(Arc::new(s), sc, rec));

    a.send(&Msg::PING(mavlink::dialects::ardupilotmega::PING_DATA {
        time_usec: 123_456,
        seq: 7,
        target_system: 0,
        target_component: 0,
    }))
    .await
    .expect("send");
    let ping = first(&a, |m| match m {
        Msg::PING(p) => Some(p.clone()),
        _ => None,
    })
    .await
    .expect("a PING reply");
    assert_eq!((ping.time_usec, ping.seq), (123_456, 7));
    assert_eq!((ping.target_system, ping.target_component), (255, 190));

    a.send(&Msg::TIMESYNC(
        mavlink::dialects::ardupilotmega::TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            ..Default::default()
        },
    ))
    .await
    .expect("send");
    let ts = first(&a, |m| match m {
        Msg::TIMESYNC(t) => Some(t.clone()),
        _ => None,
    })
    .await
    .expect("a TIMESYNC reply");
    assert!(ts.tc1 > 0 && ts.ts1 == 42, "{ts:?}");

    for (cmd, p1) in [
        (
            mavmsg::CMD_REQUEST_MESSAGE,
            mavmsg::ID_AUTOPILOT_VERSION as f32,
        ),
        (mavmsg::CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1.0),
    ] {
        let c = mavmsg::mav_cmd(cmd).expect("a MAVLink command");
        a.send(&mavmsg::command_long(
            (1, 1),
            c,
            [p1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
        ))
        .await
        .expect("send");
        let v = first(&a, |m| match m {
            Msg::AUTOPILOT_VERSION(v) => Some(v.clone()),
            _ => None,
        })
        .await
        .unwrap_or_else(|| panic!("no AUTOPILOT_VERSION after command {cmd}"));
        assert!(
            v.capabilities.contains(
                mavlink::dialects::ardupilotmega::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            ),
            "{v:?}"
        );
        assert_eq!(v.flight_sw_version >> 24, 4);
    }
    sim.abort();
}
