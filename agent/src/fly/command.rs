//! Commands to the autopilot: COMMAND_LONG with retries until its COMMAND_ACK, arming, and mode
//! changes confirmed by the heartbeat.

use mavlink::dialects::ardupilotmega::MavResult;

use crate::flavour::{Flavour, Mode};
use crate::link::VehicleLink;
use crate::mavmsg;

use super::error::FlyError;
use super::event::FlightEvent;
use super::flight::Flight;
use super::shared::Shared;

/// A MAV_RESULT's name in messages.
pub fn result_name(r: MavResult) -> &'static str {
    match r {
        MavResult::MAV_RESULT_ACCEPTED => "ACCEPTED",
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => "TEMPORARILY_REJECTED",
        MavResult::MAV_RESULT_DENIED => "DENIED",
        MavResult::MAV_RESULT_UNSUPPORTED => "UNSUPPORTED",
        MavResult::MAV_RESULT_FAILED => "FAILED",
        MavResult::MAV_RESULT_IN_PROGRESS => "IN_PROGRESS",
        _ => "unknown result",
    }
}

/// DO_SET_MODE requests (each with its own retries) before a mode that the heartbeat never shows
/// counts as not entered.
const MODE_REQUESTS: u32 = 2;

impl<L: VehicleLink> Flight<L> {
    /// Sends a COMMAND_LONG and waits for its ACK, retrying; a refusal carries the STATUSTEXT
    /// the autopilot sent with it.
    pub async fn command(&self, command: u32, params: [f32; 7]) -> Result<(), FlyError> {
        self.command_confirmed(command, params, |_| false).await
    }

    /// [`command`](Self::command) for a command whose effect the telemetry shows: `done` holding
    /// counts as its acceptance, so a lost ACK (a third of the attempts at 20 % loss each way)
    /// does not fail a command that took effect, and a retry is not sent after it did.
    pub async fn command_confirmed(
        &self,
        command: u32,
        params: [f32; 7],
        done: impl Fn(&Shared) -> bool,
    ) -> Result<(), FlyError> {
        let name = mavmsg::mav_cmd(command)
            .map(|c| format!("{c:?}"))
            .unwrap_or_else(|| command.to_string());
        let Some(cmd) = mavmsg::mav_cmd(command) else {
            return Err(FlyError::CommandFailed {
                command: name,
                result: "unknown to the dialect".into(),
                text: None,
            });
        };
        let mut rejected = false;
        for attempt in 0..self.cfg.command_attempts {
            if done(&self.s()) {
                return Ok(());
            }
            {
                let mut s = self.s();
                s.acks.retain(|(c, _)| *c != command);
                s.texts.clear();
            }
            let confirmation = attempt.min(255) as u8;
            let target = self.s().target();
            self.link
                .send(&mavmsg::command_long(target, cmd, params, confirmation))
                .await?;
            let sent = tokio::time::Instant::now();
            let mut result = None;
            self.wait_until(self.cfg.command_timeout_s, |s| {
                result = s
                    .acks
                    .iter()
                    .find(|(c, r)| *c == command && *r != MavResult::MAV_RESULT_IN_PROGRESS)
                    .map(|(_, r)| *r);
                result.is_some() || done(s)
            })
            .await;
            if result.is_some() {
                self.s()
                    .round_trip((tokio::time::Instant::now() - sent).as_secs_f64());
            } else if done(&self.s()) {
                return Ok(());
            }
            match result {
                Some(MavResult::MAV_RESULT_ACCEPTED) => return Ok(()),
                Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED) => {
                    // Worth another try.
                    rejected = true;
                    self.sleep(self.cfg.command_retry_delay_s).await;
                }
                Some(r) => {
                    // Give the STATUSTEXT that explains it a moment to arrive.
                    self.sleep(self.cfg.refusal_text_wait_s).await;
                    let text = self.s().texts.iter().last().cloned();
                    return Err(FlyError::CommandFailed {
                        command: name,
                        result: result_name(r).to_owned(),
                        text,
                    });
                }
                None => tracing::warn!(
                    "{name}: no ACK (attempt {} of {})",
                    attempt + 1,
                    self.cfg.command_attempts
                ),
            }
        }
        if done(&self.s()) {
            return Ok(());
        }
        if rejected {
            // It was answered: say so, with the autopilot's reason (not "no ACK").
            let text = self.s().texts.iter().last().cloned();
            return Err(FlyError::CommandFailed {
                command: name,
                result: format!(
                    "TEMPORARILY_REJECTED (still after {} attempts)",
                    self.cfg.command_attempts
                ),
                text,
            });
        }
        Err(FlyError::CommandTimeout {
            command: name,
            attempts: self.cfg.command_attempts,
            timeout_s: self.cfg.command_timeout_s,
        })
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM (arm, not forced).
    pub async fn arm(&self) -> Result<(), FlyError> {
        // From here on the vehicle may be armed before its heartbeat says so.
        self.s().arm_sent = true;
        self.command_confirmed(
            mavmsg::CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            |s| s.armed,
        )
        .await?;
        self.event(FlightEvent::Armed);
        Ok(())
    }

    /// DO_SET_MODE, then waits until the heartbeat shows the mode; an accepted change whose
    /// heartbeat does not come within `mode_timeout_s` (lost heartbeats) is asked once more.
    pub async fn set_mode(&self, mode: Mode) -> Result<(), FlyError> {
        let fl = self.s().flavour.unwrap_or(Flavour::Ardupilot);
        self.s().expected = Some(mode);
        let [p1, p2, p3] = fl.set_mode_params(mode);
        let want = fl.custom_mode(mode);
        let mut shown = false;
        for _ in 0..MODE_REQUESTS {
            self.command_confirmed(
                mavmsg::CMD_DO_SET_MODE,
                [p1, p2, p3, 0.0, 0.0, 0.0, 0.0],
                |s| s.custom_mode == want,
            )
            .await?;
            shown = self
                .wait_until(self.cfg.mode_timeout_s, |s| s.custom_mode == want)
                .await;
            if shown {
                break;
            }
        }
        if !shown {
            let shown = self.s().mode().to_string();
            return Err(FlyError::ModeNotEntered {
                wanted: mode.to_string(),
                shown,
                timeout_s: self.cfg.mode_timeout_s,
            });
        }
        self.event(FlightEvent::ModeEntered(mode));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_are_named_as_mavlink_names_them() {
        assert_eq!(result_name(MavResult::MAV_RESULT_DENIED), "DENIED");
        assert_eq!(
            result_name(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
            "TEMPORARILY_REJECTED"
        );
        assert_eq!(
            result_name(MavResult::MAV_RESULT_CANCELLED),
            "unknown result"
        );
    }
}
