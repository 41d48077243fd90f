//! `ckmpilot bench`: control-step latency and setpoint-stream jitter, printed as figures
//! (targets: p99 step ≤ 0.5 ms, stream jitter p99 ≤ 2 ms). Timing lives here, never in tests.
//!
//! - Control step: what the planner task does each step — the CKM for every GU in one batched
//!   tract call, the observation, the planner, the DCM velocity and the supervisor — timed over
//!   views and deliveries taken from a flown trajectory of the scenario, one mission per pass
//!   (so the last GUs, where a learned policy's early return rehearses the way home, and the
//!   return leg are timed in their share).
//! - Stream jitter: a real-time flight of the simulated PX4 (which streams from the start) over
//!   UDP loopback; the intervals between setpoints as the simulator received them, against the
//!   nominal period.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use planner::channel::ChannelModel;
use planner::env::{EnvError, MissionEnv};
use planner::mission::MissionParams;
use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
use planner::rollout::run_mission;
use planner::scenario::World;

use crate::controller::{DeliveryReport, MissionController, VehicleView};
use crate::flavour::Flavour;
use crate::fly::FlyConfig;
use crate::link::LinkError;
use crate::setup::{ChoiceError, PlannerChoice};
use crate::stats::Percentiles;
use crate::supervisor::{Supervisor, SupervisorConfig, keep_out_of};

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("environment")]
    Env(#[source] EnvError),
    #[error("reference flight")]
    Reference(#[source] EnvError),
    #[error("the reference flight has no steps")]
    NoSteps,
    #[error(transparent)]
    Setup(#[from] ChoiceError),
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("simulator record poisoned")]
    Poisoned,
}

/// The benchmark's figures.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub planning_channel: String,
    pub planner: String,
    pub gus: usize,
    /// Whole control step (channel + observation + planner + DCM + supervisor), µs.
    pub step_us: Percentiles,
    /// The planning channel's batched call alone, µs.
    pub channel_us: Percentiles,
    /// Setpoint intervals as received, ms.
    pub stream_interval_ms: Percentiles,
    /// |interval − nominal period|, ms.
    pub stream_jitter_ms: Percentiles,
    pub stream_nominal_ms: f64,
    /// Telemetry flood during the stream measurement, messages/s (0: none).
    pub flood_hz: f64,
    pub decoder: DecoderFuzz,
}

/// Times `steps` control steps with `planning` as the channel.
pub fn control_step(
    world: &World,
    choice: &PlannerChoice,
    planning: Arc<dyn ChannelModel>,
    steps: usize,
) -> Result<(Percentiles, Percentiles, String), BenchError> {
    // Realistic views: the heuristic's flight through the ideal environment.
    let a2g = world.a2g_channel();
    let mut env = MissionEnv::new(world, a2g, world.scenario.env).map_err(BenchError::Env)?;
    let params = MissionParams::from_world(world);
    let mut h = HeuristicPlanner::plan(&params, &world.gus_enu_m, &a2g, HeuristicConfig::default());
    let log = run_mission(&mut env, &mut h).map_err(BenchError::Reference)?;
    let views: Vec<VehicleView> = log
        .trajectory
        .points
        .iter()
        .map(|p| VehicleView {
            t_s: p.t_s,
            pos_enu_m: p.pos_enu_m,
            vel_enu_mps: p.vel_enu_mps,
        })
        .collect();
    if views.is_empty() {
        return Err(BenchError::NoSteps);
    }
    // What the radio reported at each view: the flight's deliveries of the step that ended
    // there, so the mission progresses as flown (to its last GUs, where a learned policy's
    // early return rehearses the way home, and to the return leg).
    let reports: Vec<DeliveryReport> = log
        .delivered_bits
        .iter()
        .zip(&log.associated)
        .enumerate()
        .map(|(k, (now, associated))| DeliveryReport {
            delivered_bits: match k.checked_sub(1).map(|j| &log.delivered_bits[j]) {
                Some(before) => now.iter().zip(before).map(|(n, b)| n - b).collect(),
                None => now.clone(),
            },
            associated: associated.clone(),
        })
        .collect();
    // The flight's supervisor, except that bad outputs never abort the timing run.
    let mut sup = Supervisor::new(SupervisorConfig {
        max_bad_outputs: u32::MAX,
        ..FlyConfig::default().supervisor(&params, &world.scenario.env)
    });
    // One mission per pass over the views, each with a new planner and controller (built
    // outside the timing), so every phase is timed in its share of a mission: the serving
    // steps and the early return's rehearsals of the way home, not only the return leg that a
    // finished mission would repeat.
    let mission = |sup: &Supervisor| -> Result<MissionController, BenchError> {
        Ok(MissionController::new(
            choice.build(world, planning.as_ref())?,
            planning.clone(),
            params.clone(),
            world.scenario.env,
            world.gus_enu_m.clone(),
        )
        .with_keep_out(keep_out_of(sup.config())))
    };
    let mut ctl = mission(&sup)?;
    let planner_name = ctl.planner_name().to_owned();
    let mut loss = vec![0.0; world.gus_enu_m.len()];
    let (mut step_us, mut channel_us) = (vec![], vec![]);
    for k in 0..steps + 20 {
        if k > 0 && k % views.len() == 0 {
            ctl = mission(&sup)?;
        }
        let v = views[k % views.len()];
        ctl.record_delivery(&reports[k % views.len()]);
        let t = Instant::now();
        let out = ctl.step(&v);
        std::hint::black_box(sup.check(
            &out.action,
            &out.setpoint,
            &v.pos_enu_m,
            &v.vel_enu_mps,
            params.dt_s,
        ));
        let dt = t.elapsed().as_secs_f64() * 1e6;
        let t = Instant::now();
        planning.loss_db_batch(&v.pos_enu_m, &world.gus_enu_m, &mut loss);
        let dc = t.elapsed().as_secs_f64() * 1e6;
        // The first calls warm caches and allocate; leave them out.
        if k >= 20 {
            step_us.push(dt);
            channel_us.push(dc);
        }
    }
    Ok((
        Percentiles::of(step_us),
        Percentiles::of(channel_us),
        planner_name,
    ))
}

/// Streams for `seconds` of real time against the simulated PX4 over UDP loopback; returns the
/// intervals between setpoints as received (ms) and the nominal period (ms). `flood_hz` > 0:
/// through the hostile proxy, flooding the agent with that many ATTITUDE messages per second
/// (and 50 hostile datagrams per second) from the autopilot's address.
pub async fn stream_jitter(
    world: &World,
    choice: &PlannerChoice,
    planning: Arc<dyn ChannelModel>,
    seconds: f64,
    flood_hz: f64,
) -> Result<(Vec<f64>, f64), BenchError> {
    let cfg = FlyConfig {
        flavour: Some(Flavour::Px4),
        autopilot_system_id: Some(1),
        ..FlyConfig::default()
    };
    let sc = crate::setup::sim_config(world, Flavour::Px4, true);
    let sim_id = sc.identity;
    let lb = crate::setup::start_loopback_sim(cfg.identity, sc).await?;
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let mission = crate::setup::mission(world, choice, planning, truth)?;
    // The flight is shut down after `seconds` (whatever it returns then is not the figure).
    let shutdown = tokio::time::sleep(std::time::Duration::from_secs_f64(seconds));
    let (agent, _proxy) = if flood_hz > 0.0 {
        let h = crate::sim::proxy::Hostility {
            hostile_hz: 50.0,
            flood_hz,
            seed: 1,
        };
        let vehicle = std::net::SocketAddr::from(([127, 0, 0, 1], lb.port));
        let proxy = crate::sim::proxy::start(vehicle, sim_id, Flavour::Px4, h).await?;
        let io = |source| LinkError::Open {
            address: proxy.agent_side.to_string(),
            source,
        };
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").map_err(io)?;
        sock.connect(proxy.agent_side).map_err(io)?;
        let link = crate::link::MavLink::from_socket(sock, None, cfg.identity, None).await?;
        (link, Some(proxy))
    } else {
        (lb.agent, None)
    };
    let flight = tokio::spawn(crate::fly::fly(Arc::new(agent), mission, cfg, shutdown));
    let _ = flight.await;
    lb.task.abort();
    let r = lb.record.lock().map_err(|_| BenchError::Poisoned)?;
    // Arrival times at clock resolution: the vehicle's own `t_s` moves in 20 ms ticks, which
    // would show phase drift between the stream and the tick as ±20 ms "jitter".
    let t: Vec<f64> = r.setpoints.iter().map(|s| s.received_s).collect();
    let intervals = t.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    Ok((intervals, 1e3 / cfg.stream_hz))
}

/// Both measurements.
pub async fn run(
    world: &World,
    choice: &PlannerChoice,
    planning: Arc<dyn ChannelModel>,
    steps: usize,
    stream_seconds: f64,
    flood_hz: f64,
    fuzz_datagrams: usize,
) -> Result<BenchReport, BenchError> {
    let (step_us, channel_us, planner) = control_step(world, choice, planning.clone(), steps)?;
    let (intervals, nominal) =
        stream_jitter(world, choice, planning.clone(), stream_seconds, flood_hz).await?;
    let decoder = decoder_fuzz(fuzz_datagrams, 1);
    let jitter = intervals.iter().map(|i| (i - nominal).abs()).collect();
    Ok(BenchReport {
        planning_channel: planning.name().to_owned(),
        planner,
        gus: world.gus_enu_m.len(),
        step_us,
        channel_us,
        stream_interval_ms: Percentiles::of(intervals),
        stream_jitter_ms: Percentiles::of(jitter),
        stream_nominal_ms: nominal,
        flood_hz,
        decoder,
    })
}

/// The datagram decoder over random input.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct DecoderFuzz {
    pub datagrams: usize,
    pub bytes: u64,
    /// Valid frames found (one is spliced into every tenth datagram).
    pub frames: u64,
    pub bad_checksums: u64,
    pub ns_per_datagram: f64,
}

/// Feeds `n` random datagrams (1–300 bytes; every tenth with a valid frame spliced in) to the
/// link's decoder ([`crate::link::wire::scan_datagram`]): that it returns at all is the fuzz
/// result (a panic ends the bench), the rate is the figure.
pub fn decoder_fuzz(n: usize, seed: u64) -> DecoderFuzz {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        mavlink::MavHeader::default(),
        &crate::mavmsg::heartbeat_onboard(),
    );
    let frame = raw.raw_bytes().to_vec();
    let mut out = DecoderFuzz {
        datagrams: n,
        bytes: 0,
        frames: 0,
        bad_checksums: 0,
        ns_per_datagram: 0.0,
    };
    let mut d = Vec::with_capacity(600);
    let mut elapsed = std::time::Duration::ZERO;
    for k in 0..n {
        d.clear();
        let len = rng.random_range(1..300);
        d.extend((0..len).map(|_| rng.random::<u8>()));
        if k % 10 == 0 {
            let at = rng.random_range(0..=d.len());
            d.splice(at..at, frame.iter().copied());
        }
        let t = Instant::now();
        let s = std::hint::black_box(crate::link::wire::scan_datagram(&d));
        elapsed += t.elapsed();
        out.bytes += d.len() as u64;
        out.frames += s.frames.len() as u64;
        out.bad_checksums += s.bad_checksum;
    }
    out.ns_per_datagram = elapsed.as_secs_f64() * 1e9 / n.max(1) as f64;
    out
}

/// The figures as text, with the targets.
pub fn render(r: &BenchReport) -> String {
    let verdict = |ok: bool| if ok { "meets" } else { "MISSES" };
    format!(
        "control step ({} GUs, channel {}, planner {}): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs over {} steps — {} the p99 ≤ 500 µs target\n  of which the channel's batched call: p50 {:.1} µs, p99 {:.1} µs\nsetpoint stream (nominal {:.0} ms, {} intervals as received{}): p50 {:.2} ms; jitter p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms — {} the p99 ≤ 2 ms target\ndatagram decoder: {} random datagrams ({:.1} MB) without a panic, {} valid frames found, {} bad checksums counted; {:.0} ns per datagram\n",
        r.gus,
        r.planning_channel,
        r.planner,
        r.step_us.p50,
        r.step_us.p99,
        r.step_us.max,
        r.step_us.n,
        verdict(r.step_us.p99 <= 500.0),
        r.channel_us.p50,
        r.channel_us.p99,
        r.stream_nominal_ms,
        r.stream_interval_ms.n,
        if r.flood_hz > 0.0 {
            format!(", under a {:.0} msg/s telemetry flood", r.flood_hz)
        } else {
            String::new()
        },
        r.stream_interval_ms.p50,
        r.stream_jitter_ms.p50,
        r.stream_jitter_ms.p99,
        r.stream_jitter_ms.max,
        verdict(r.stream_jitter_ms.p99 <= 2.0),
        r.decoder.datagrams,
        r.decoder.bytes as f64 / 1e6,
        r.decoder.frames,
        r.decoder.bad_checksums,
        r.decoder.ns_per_datagram,
    )
}
