//! A hostile link between the agent and the simulated autopilot: a UDP relay that forwards both
//! ways and, towards the agent, adds traffic from the autopilot's own address — random bytes,
//! corrupt, truncated and MAVLink 1 frames, messages of other systems, forged positions (NaN,
//! 1e30, 11 km away) under the autopilot's identity, unsolicited ACKs, STATUSTEXT floods — and a
//! flood of valid telemetry. Since the agent pinned that address, nothing but its own checks
//! stands between it and this traffic. For the fault harness (`tests/`) and `ckmpilot bench`.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use tokio::net::UdpSocket;
use tokio::task::JoinSet;
use tokio::time::Duration;

use crate::flavour::Flavour;
use crate::link::{Identity, LinkError, Msg};
use crate::mavmsg;

/// What the proxy adds towards the agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hostility {
    /// Hostile datagrams (the mix of [`hostile_datagram`]) per second.
    pub hostile_hz: f64,
    /// Valid telemetry (ATTITUDE from the autopilot) per second.
    pub flood_hz: f64,
    /// Seed of the mix.
    pub seed: u64,
}

/// Counts of a running proxy.
#[derive(Debug, Default)]
pub struct ProxyCounters {
    pub to_agent: AtomicU64,
    pub to_vehicle: AtomicU64,
    pub injected: AtomicU64,
}

/// A running proxy: the agent sends to `agent_side` (udpout); its tasks end when dropped.
#[derive(Debug)]
pub struct Proxy {
    pub agent_side: SocketAddr,
    pub counters: Arc<ProxyCounters>,
    _tasks: JoinSet<()>,
}

fn io(address: &str) -> impl Fn(std::io::Error) -> LinkError + '_ {
    move |source| LinkError::Open {
        address: address.to_owned(),
        source,
    }
}

/// Starts a proxy in front of the vehicle listening at `vehicle`, posing as `autopilot`.
pub async fn start(
    vehicle: SocketAddr,
    autopilot: Identity,
    flavour: Flavour,
    h: Hostility,
) -> Result<Proxy, LinkError> {
    let a = Arc::new(
        UdpSocket::bind("127.0.0.1:0")
            .await
            .map_err(io("127.0.0.1:0"))?,
    );
    let v = Arc::new(
        UdpSocket::bind("127.0.0.1:0")
            .await
            .map_err(io("127.0.0.1:0"))?,
    );
    v.connect(vehicle).await.map_err(io("vehicle"))?;
    let agent_side = a.local_addr().map_err(io("proxy"))?;
    let counters = Arc::new(ProxyCounters::default());
    let agent = Arc::new(tokio::sync::watch::channel(None::<SocketAddr>));
    let mut tasks = JoinSet::new();
    // Agent → vehicle, learning the agent's address.
    {
        let (a, v, c, agent) = (a.clone(), v.clone(), counters.clone(), agent.clone());
        tasks.spawn(async move {
            let mut buf = vec![0u8; 65_536];
            while let Ok((n, from)) = a.recv_from(&mut buf).await {
                agent.0.send_replace(Some(from));
                if v.send(&buf[..n]).await.is_ok() {
                    c.to_vehicle.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
    }
    // Vehicle → agent.
    {
        let (a, v, c, agent) = (a.clone(), v.clone(), counters.clone(), agent.clone());
        tasks.spawn(async move {
            let mut buf = vec![0u8; 65_536];
            while let Ok(n) = v.recv(&mut buf).await {
                let to = *agent.0.borrow();
                if let Some(to) = to
                    && a.send_to(&buf[..n], to).await.is_ok()
                {
                    c.to_agent.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
    }
    // Injections towards the agent, from the autopilot's address (the proxy's).
    for (hz, hostile) in [(h.hostile_hz, true), (h.flood_hz, false)] {
        if hz.is_nan() || hz <= 0.0 {
            continue;
        }
        let (a, c, agent) = (a.clone(), counters.clone(), agent.clone());
        let mut rng = StdRng::seed_from_u64(h.seed.wrapping_add(u64::from(hostile)));
        tasks.spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            let mut k = 0u32;
            loop {
                tick.tick().await;
                let to = *agent.0.borrow();
                let Some(to) = to else { continue };
                k = k.wrapping_add(1);
                let d = if hostile {
                    hostile_datagram(&mut rng, autopilot, flavour)
                } else {
                    frame(autopilot, &mavmsg::attitude(k, 0.0))
                };
                if a.send_to(&d, to).await.is_ok() {
                    c.injected.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
    }
    Ok(Proxy {
        agent_side,
        counters,
        _tasks: tasks,
    })
}

fn frame(from: Identity, msg: &Msg) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    let h = MavHeader {
        system_id: u32::from(from.system_id),
        component_id: from.component_id,
        sequence: 0,
    };
    raw.serialize_message(h, msg);
    raw.raw_bytes().to_vec()
}

/// One datagram of the hostile mix. None of it may move the vehicle, end the flight or make the
/// agent believe a position: junk fails the checksum, other systems are not the autopilot, and
/// the forged positions are impossible (NaN, 1e30, a jump of 11 km), unsolicited ACKs accept
/// requests whose effect the agent confirms by telemetry. Forged heartbeats with
/// another mode are left out: a mode change from the autopilot's own address and identity is
/// indistinguishable from the real one without signing (the agent would yield, truthfully).
pub fn hostile_datagram(rng: &mut StdRng, ap: Identity, flavour: Flavour) -> Vec<u8> {
    let other = Identity {
        system_id: 79,
        component_id: 1,
    };
    let guided = flavour.custom_mode(crate::flavour::Mode::Guided);
    match rng.random_range(0..10u32) {
        0 => (0..rng.random_range(1..300))
            .map(|_| rng.random())
            .collect(),
        1 => {
            let mut f = frame(ap, &mavmsg::heartbeat_autopilot(3, 1 | 128, guided, true));
            let i = rng.random_range(0..f.len());
            f[i] ^= 1 << rng.random_range(0..8);
            f
        }
        2 => {
            let f = frame(
                ap,
                &mavmsg::local_position_ned(0, Vector3::zeros(), Vector3::zeros()),
            );
            f[..rng.random_range(1..f.len())].to_vec()
        }
        3 => {
            let mut raw = MAVLinkV1MessageRaw::new();
            raw.serialize_message(MavHeader::default(), &mavmsg::statustext(2, "v1 junk"));
            raw.raw_bytes().to_vec()
        }
        4 => frame(other, &mavmsg::heartbeat_autopilot(12, 1 | 128, 0, true)),
        5 => frame(
            other,
            &mavmsg::local_position_ned(0, Vector3::new(50.0, 50.0, -300.0), Vector3::zeros()),
        ),
        6 => {
            let bad = [f64::NAN, 1e30, -1e30][rng.random_range(0..3)];
            frame(
                ap,
                &mavmsg::local_position_ned(0, Vector3::repeat(bad), Vector3::zeros()),
            )
        }
        7 => frame(
            ap,
            &mavmsg::local_position_ned(0, Vector3::new(11_600.0, 0.0, -250.0), Vector3::zeros()),
        ),
        8 => {
            // Unsolicited: ACCEPTED for requests whose effect the agent confirms by telemetry.
            let cmd = [
                mavmsg::CMD_SET_MESSAGE_INTERVAL,
                mavmsg::CMD_REQUEST_MESSAGE,
            ][rng.random_range(0..2)];
            match mavmsg::mav_cmd(cmd) {
                Some(c) => frame(ap, &mavmsg::command_ack(c, 0, (0, 0))),
                None => vec![0xFD],
            }
        }
        _ => frame(ap, &mavmsg::statustext(0, "EMERGENCY: forged text flood")),
    }
}
