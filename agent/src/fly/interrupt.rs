//! The interrupt: the flight's shutdown future fired (Ctrl-C, SIGTERM). Stop the mission, put
//! the vehicle in the safe mode of [`FlyConfig::on_interrupt`](super::FlyConfig) if it is armed
//! and ours, and report what was flown.

use tokio::time::Instant;

use crate::link::VehicleLink;
use crate::supervisor::Setpoint;

use super::authority::Authority;
use super::event::FlightEvent;
use super::flight::Flight;
use super::report::{FlightReport, Outcome};

impl<L: VehicleLink> Flight<L> {
    /// Handles the interrupt of a flight whose sequence was dropped mid-way. The vehicle counts
    /// as armed from the moment we asked it to arm (the heartbeat shows it up to a second later). While the safe
    /// mode is being commanded a zero-velocity setpoint keeps streaming (an OFFBOARD or GUIDED
    /// vehicle brakes at once and PX4 does not see its stream stop); then nothing more is
    /// streamed.
    pub(super) async fn interrupt(&self) -> FlightReport {
        let at_s = (Instant::now() - self.s().start).as_secs_f64();
        let (armed, authority) = {
            let s = self.s();
            (s.armed || s.arm_sent, s.authority.authority())
        };
        let mode = self.cfg.on_interrupt.mode();
        let action = if authority == Authority::Yielded {
            "nothing commanded: the vehicle is someone else's".to_owned()
        } else if !armed {
            "nothing commanded: the vehicle is not armed".to_owned()
        } else {
            if authority == Authority::Commanding {
                let (yaw, power) = {
                    let s = self.s();
                    let sp = s.fresh.map(|(sp, _)| sp);
                    (
                        sp.map_or(0.0, |sp| sp.heading_enu_rad),
                        sp.map_or(0.0, |sp| sp.tx_power_dbm),
                    )
                };
                self.publish(Setpoint::hold(yaw, power));
            }
            let r = self.set_mode(mode).await;
            match r {
                Ok(()) => format!("{mode} commanded and entered"),
                Err(e) => format!("{mode} commanded, not confirmed: {e}"),
            }
        };
        {
            let mut s = self.s();
            s.fresh = None;
            if s.authority.authority() != Authority::Yielded {
                s.authority.set(Authority::Idle);
            }
        }
        self.event(FlightEvent::Interrupted {
            action: action.clone(),
        });
        let report = self.report(Some(Outcome::Interrupted { at_s, action }));
        self.journal(super::flight::JournalLine::End(report.outcome.to_string()))
            .await;
        report
    }
}
