//! One flight in progress: the link, the settings, the shared state and the tasks, with the
//! small steps every stage of the sequence uses (wait for a condition, watch authority,
//! publish a setpoint, read the vehicle).

use std::sync::{Arc, Mutex, MutexGuard};

use nalgebra::Vector3;
use tokio::task::JoinSet;
use tokio::time::{Duration, Instant};

use crate::controller::VehicleView;
use crate::link::VehicleLink;
use crate::supervisor::Setpoint;

use super::authority::{Authority, AuthorityChange, AuthorityLimits, link_age_s};
use super::config::FlyConfig;
use super::event::FlightEvent;
use super::journal::{Journal, JournalStep};
use super::plausibility::TelemetryLimits;
use super::report::{Progress, ProgressFn, ReportMeta};
use super::shared::{Shared, lock};

/// One line for the journal.
pub(super) enum JournalLine {
    Step(JournalStep),
    End(String),
}

/// How often a wait checks its condition, s.
pub(super) const POLL_S: f64 = 0.01;

pub(super) struct Flight<L> {
    pub link: Arc<L>,
    pub cfg: FlyConfig,
    pub shared: Arc<Mutex<Shared>>,
    /// The I/O tasks: aborted when the flight is dropped.
    pub tasks: JoinSet<()>,
    progress: Option<ProgressFn>,
    /// The mission's names and size, for the progress and the report.
    pub meta: ReportMeta,
    /// The mission journal, if one is kept (taken out while a write is under way).
    pub journal: Mutex<Option<Journal>>,
}

impl<L: VehicleLink> Flight<L> {
    pub fn new(
        link: Arc<L>,
        cfg: FlyConfig,
        progress: Option<ProgressFn>,
        meta: ReportMeta,
        max_range_m: f64,
    ) -> Self {
        Flight {
            link,
            cfg,
            shared: Arc::new(Mutex::new(Shared::new(
                Instant::now(),
                TelemetryLimits {
                    max_speed_mps: cfg.implausible_speed_mps,
                    jump_slack_m: cfg.implausible_jump_slack_m,
                    max_range_m,
                    max_disagreement_m: cfg.position_disagreement_m,
                },
                meta.gus,
            ))),
            tasks: JoinSet::new(),
            progress,
            meta,
            journal: Mutex::new(None),
        }
    }

    pub fn s(&self) -> MutexGuard<'_, Shared> {
        lock(&self.shared)
    }

    pub fn event(&self, what: FlightEvent) {
        self.s().event(what);
    }

    pub async fn sleep(&self, secs: f64) {
        tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    }

    /// Polls until `pred` holds or `timeout_s` passes.
    pub async fn wait_until(&self, timeout_s: f64, mut pred: impl FnMut(&Shared) -> bool) -> bool {
        let end = Instant::now() + Duration::from_secs_f64(timeout_s);
        loop {
            if pred(&self.s()) {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            self.sleep(POLL_S).await;
        }
    }

    /// Publishes a setpoint for the streamer.
    pub fn publish(&self, sp: Setpoint) {
        self.s().publish(sp);
    }

    /// The vehicle in scenario ENU, if telemetry is fresh.
    pub fn view(&self, mission_start: Instant) -> Option<VehicleView> {
        self.s().view(mission_start, self.cfg.telemetry_stale_s)
    }

    /// One step of the authority watch on the latest heartbeat; returns the new authority.
    pub fn watch_authority(&self) -> Authority {
        let mut s = self.s();
        let age =
            |t: Option<Instant>| t.map_or(f64::INFINITY, |t| (Instant::now() - t).as_secs_f64());
        let hb_age = link_age_s(age(s.last_hb), age(s.last_rx), self.cfg.max_heartbeat_gap_s);
        let t = (Instant::now() - s.start).as_secs_f64();
        let mode = s.mode();
        let expected = s.expected;
        let limits = AuthorityLimits {
            heartbeat_timeout_s: self.cfg.heartbeat_timeout_s,
            heartbeat_back_s: self.cfg.heartbeat_back_s,
        };
        match s.authority.next(hb_age, mode, expected, &limits) {
            Some(AuthorityChange::Lost {
                for_s,
                was_commanding,
            }) => {
                if was_commanding {
                    s.suspensions += 1;
                }
                // Whatever was planned before the loss is stale by the time the link returns.
                s.fresh = None;
                s.event(FlightEvent::HeartbeatLost { for_s });
            }
            Some(AuthorityChange::Taken) => {
                s.yielded = Some((mode.to_string(), t));
                s.event(FlightEvent::ModeTaken { mode });
            }
            Some(AuthorityChange::BackNotOurs) => {
                s.yielded = Some((mode.to_string(), t));
                s.event(FlightEvent::BackNotOurs { mode });
            }
            Some(AuthorityChange::Resumed) => s.event(FlightEvent::Resumed),
            None => {}
        }
        s.authority.authority()
    }

    /// Journals `line` durably off the async workers (an fsync can take tens of ms on an SD
    /// card; the streamer must not wait for it). A failing journal is an event, then no more
    /// journal: the flight itself goes on.
    pub async fn journal(&self, line: JournalLine) {
        let Some(mut j) = self
            .journal
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        else {
            return;
        };
        let done = tokio::task::spawn_blocking(move || {
            let r = match &line {
                JournalLine::Step(s) => j.step(s),
                JournalLine::End(o) => j.end(o),
            };
            (j, r)
        })
        .await;
        match done {
            Ok((j, Ok(()))) => *self.journal.lock().unwrap_or_else(|e| e.into_inner()) = Some(j),
            Ok((_, Err(e))) => self.event(FlightEvent::JournalFailed { why: e.to_string() }),
            Err(e) => self.event(FlightEvent::JournalFailed { why: e.to_string() }),
        }
    }

    /// Tells the caller where the flight is.
    pub fn show(&self, stage: &str, t_s: f64, gus_done: usize, pos: Vector3<f64>, tx_dbm: f64) {
        if let Some(p) = &self.progress {
            p(&Progress {
                stage: stage.to_owned(),
                mission_t_s: t_s,
                gus_done,
                gus: self.meta.gus,
                pos_enu_m: pos,
                tx_power_dbm: tx_dbm,
            });
        }
    }
}
