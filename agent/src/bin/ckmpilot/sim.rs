//! `ckmpilot sim`: a simulated autopilot serving the agent and any ground station until Ctrl-C.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use anyhow::{Context as _, Result};
use clap::Args;

use agent::flavour::Flavour;
use agent::link::{MavLink, PeerPolicy};
use agent::sim::{Faults, LatencyMs, LossProbability, PilotModeChange, SilenceWindow, SimRecord};

use crate::args::{ScenarioArg, SigningArgs, named, runtime, write_json};

#[derive(Debug, Args)]
pub struct SimCmd {
    /// Address to listen on, HOST:PORT (the agent connects with udpout:HOST:PORT; port 0 takes
    /// a free one, printed at the start). Every address that sends to it is served: telemetry
    /// to all, each answer to its asker.
    #[arg(long)]
    listen: String,
    /// Also push telemetry to this ground-station address from the start, HOST:PORT (e.g.
    /// 127.0.0.1:14550, as SITL's and mavlink-router's --out); repeatable.
    #[arg(long = "out", value_name = "HOST:PORT")]
    outs: Vec<String>,
    /// Simulated seconds per wall-clock second (as SITL's --speedup).
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    #[arg(long, value_parser = named::<Flavour>(), default_value = "ardupilot")]
    flavour: Flavour,
    #[command(flatten)]
    scenario: ScenarioArg,
    /// Boot without an EKF origin (no GPS): the agent must set one.
    #[arg(long)]
    no_gps: bool,
    /// Not ready for this long after boot, as a real autopilot aligning its EKF and acquiring
    /// GPS: no position, GPS without a fix, pre-arm failing, arming refused, s.
    #[arg(long, default_value_t = 0.0)]
    ready_after: f64,
    #[command(flatten)]
    faults: FaultArgs,
    #[command(flatten)]
    signing: SigningArgs,
    /// Write the simulator's record (JSON) here on exit.
    #[arg(long, default_value = "out/sim/record.json")]
    record: PathBuf,
}

#[derive(Debug, Args)]
pub struct FaultArgs {
    /// Probability that a message is lost, each way (0–1).
    #[arg(long, allow_negative_numbers = true, default_value_t = LossProbability(Faults::default().loss))]
    loss: LossProbability,
    /// Added latency on everything the simulator sends, ms.
    #[arg(long, allow_negative_numbers = true, default_value_t = LatencyMs(Faults::default().latency_s * 1000.0))]
    latency_ms: LatencyMs,
    /// Send nothing from START to END seconds after start ("START:END").
    #[arg(long)]
    silence: Option<SilenceWindow>,
    /// The "pilot" switches mode at T seconds ("T:MODE", MODE = loiter|manual|land|rtl).
    #[arg(long)]
    pilot_mode: Option<PilotModeChange>,
    /// Fail the pre-arm checks: arming is denied with a STATUSTEXT reason.
    #[arg(long)]
    refuse_arm: bool,
    /// Seed of the loss process.
    #[arg(long, default_value_t = Faults::default().seed)]
    seed: u64,
}

impl FaultArgs {
    pub fn faults(&self) -> Faults {
        Faults::new(
            self.loss,
            self.latency_ms,
            self.silence,
            self.pilot_mode,
            self.refuse_arm,
            self.seed,
        )
    }
}

pub fn run(c: SimCmd) -> Result<std::process::ExitCode> {
    let signing = c.signing.signing()?;
    let world = c.scenario.world()?;
    anyhow::ensure!(
        c.ready_after.is_finite() && c.ready_after >= 0.0,
        "--ready-after must be a number of seconds ≥ 0, got {}",
        c.ready_after
    );
    anyhow::ensure!(
        c.speedup.is_finite() && (0.1..=100.0).contains(&c.speedup),
        "--speedup must be between 0.1 and 100, got {}",
        c.speedup
    );
    let mut push_to = vec![];
    for o in &c.outs {
        let addr = std::net::ToSocketAddrs::to_socket_addrs(o.as_str())
            .with_context(|| format!("--out {o}: not a HOST:PORT address"))?
            .next()
            .with_context(|| format!("--out {o}: the host name has no address"))?;
        push_to.push(addr);
    }
    let mut sc = agent::setup::sim_config(&world, c.flavour, !c.no_gps);
    sc.ready_after_s = c.ready_after;
    sc.speedup = c.speedup;
    sc.faults = c.faults.faults();
    let rt = runtime(false)?;
    let rec = Arc::new(Mutex::new(SimRecord::default()));
    let (listen, flavour) = (&c.listen, c.flavour);
    rt.block_on(async {
        let link = MavLink::connect(
            &format!("udpin:{listen}"),
            sc.identity,
            signing,
            PeerPolicy::ServeAll { push_to },
        )
        .await?;
        let outs = if c.outs.is_empty() {
            String::new()
        } else {
            format!(", sending to {}", c.outs.join(", "))
        };
        // The bound address: `--listen HOST:0` takes a free port and says which.
        let at = link.local_addr().map_or(listen.clone(), |a| a.to_string());
        eprintln!("simulated {flavour} listening on {at}{outs} (Ctrl-C to stop)");
        tokio::select! {
            r = agent::sim::run(Arc::new(link), sc, rec.clone()) => r?,
            _ = tokio::signal::ctrl_c() => {}
        }
        anyhow::Ok(())
    })?;
    let r = rec
        .lock()
        .map_err(|_| anyhow::anyhow!("simulator record poisoned"))?;
    write_json(&c.record, &*r)?;
    println!(
        "{} setpoints received; record: {}",
        r.setpoints.len(),
        c.record.display()
    );
    Ok(std::process::ExitCode::SUCCESS)
}
