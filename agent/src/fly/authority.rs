//! Who commands the vehicle: a plain state machine stepped with the autopilot heartbeat's age and
//! mode (no clock, no I/O; the flight's main task feeds it and acts on what it returns).
//!
//! Link lost for `heartbeat_timeout_s` → stop commanding (`Suspended`); back (at most
//! `heartbeat_back_s` old) in our mode → resume; any mode we did not ask for → yield for good
//! (never fight the pilot or a failsafe). The age fed in is [`link_age_s`]: a dropped heartbeat
//! while the autopilot's telemetry keeps arriving is a lossy link, not a lost one.

use crate::flavour::Mode;

/// Who commands the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Authority {
    /// Not yet streaming (before takeoff control).
    Idle,
    Commanding,
    /// Autopilot heartbeat lost: silent until it returns.
    Suspended,
    /// Someone else changed the mode: silent for good.
    Yielded,
}

/// What a step of the watch changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AuthorityChange {
    /// The heartbeat is `for_s` old: stop commanding. `was_commanding`: a suspension of the
    /// stream (not of an idle agent).
    Lost { for_s: f64, was_commanding: bool },
    /// The mode is someone else's: yielded.
    Taken,
    /// The heartbeat is back and the mode still ours: resumed.
    Resumed,
    /// The heartbeat is back in a mode that is not ours: yielded.
    BackNotOurs,
}

/// The heartbeat ages that decide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuthorityLimits {
    /// Older than this: lost, s.
    pub heartbeat_timeout_s: f64,
    /// At most this old after a loss: back, s.
    pub heartbeat_back_s: f64,
}

/// How long the autopilot has been silent, for the watch: the age of its latest message of any
/// kind while its latest heartbeat is at most `max_heartbeat_gap_s` old, else the heartbeat's
/// age. At 20 % loss three heartbeats in a row go missing every couple of minutes while the 20 Hz
/// telemetry never pauses; stopping the stream then makes PX4 fail safe out of OFFBOARD. The
/// mode (which only the heartbeat carries) is never older than `max_heartbeat_gap_s`.
pub fn link_age_s(heartbeat_age_s: f64, any_message_age_s: f64, max_heartbeat_gap_s: f64) -> f64 {
    if heartbeat_age_s > max_heartbeat_gap_s {
        heartbeat_age_s
    } else {
        any_message_age_s.min(heartbeat_age_s)
    }
}

/// The authority and the one to return to when a lost heartbeat comes back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AuthorityWatch {
    now: Authority,
    before_suspend: Authority,
}

impl Default for AuthorityWatch {
    fn default() -> Self {
        AuthorityWatch {
            now: Authority::Idle,
            before_suspend: Authority::Idle,
        }
    }
}

impl AuthorityWatch {
    pub fn authority(&self) -> Authority {
        self.now
    }

    /// Sets the authority directly (letting go to land).
    pub fn set(&mut self, a: Authority) {
        self.now = a;
    }

    /// The agent starts commanding (the stream begins): an idle agent commands now; a suspended
    /// one commands once the heartbeat is back (a gap during take-off must not leave it idle for
    /// the whole mission); a yielded one stays yielded.
    pub fn take_control(&mut self) {
        match self.now {
            Authority::Idle => self.now = Authority::Commanding,
            Authority::Suspended => self.before_suspend = Authority::Commanding,
            Authority::Commanding | Authority::Yielded => {}
        }
    }

    /// One step: the heartbeat is `heartbeat_age_s` old (∞ if none came yet) and shows `mode`;
    /// `expected` is the mode we are in or asked for (`None`: any mode is ours).
    pub fn next(
        &mut self,
        heartbeat_age_s: f64,
        mode: Mode,
        expected: Option<Mode>,
        limits: &AuthorityLimits,
    ) -> Option<AuthorityChange> {
        let ours = expected.is_none_or(|m| mode == m);
        match self.now {
            Authority::Commanding | Authority::Idle
                if heartbeat_age_s > limits.heartbeat_timeout_s =>
            {
                let was_commanding = self.now == Authority::Commanding;
                self.before_suspend = self.now;
                self.now = Authority::Suspended;
                Some(AuthorityChange::Lost {
                    for_s: heartbeat_age_s,
                    was_commanding,
                })
            }
            Authority::Commanding | Authority::Idle if !ours => {
                self.now = Authority::Yielded;
                Some(AuthorityChange::Taken)
            }
            Authority::Suspended if heartbeat_age_s <= limits.heartbeat_back_s => {
                if ours {
                    self.now = self.before_suspend;
                    Some(AuthorityChange::Resumed)
                } else {
                    self.now = Authority::Yielded;
                    Some(AuthorityChange::BackNotOurs)
                }
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: AuthorityLimits = AuthorityLimits {
        heartbeat_timeout_s: 3.0,
        heartbeat_back_s: 1.5,
    };

    #[test]
    fn telemetry_keeps_the_link_alive_through_a_short_heartbeat_gap_only() {
        // Heartbeat 4 s old, telemetry 50 ms: alive (up to the 10 s gap).
        assert_eq!(link_age_s(4.0, 0.05, 10.0), 0.05);
        // Nothing at all for 4 s: lost, as before.
        assert_eq!(link_age_s(4.0, 4.0, 10.0), 4.0);
        // A heartbeat older than the gap counts, however fresh the telemetry.
        assert_eq!(link_age_s(10.5, 0.05, 10.0), 10.5);
        // Never younger than the heartbeat's own age says nothing older arrived.
        assert_eq!(link_age_s(0.2, 0.5, 10.0), 0.2);
    }

    fn commanding() -> AuthorityWatch {
        let mut w = AuthorityWatch::default();
        w.set(Authority::Commanding);
        w
    }

    #[test]
    fn a_fresh_heartbeat_in_our_mode_changes_nothing() {
        let mut w = commanding();
        assert_eq!(w.next(0.2, Mode::Guided, Some(Mode::Guided), &LIMITS), None);
        assert_eq!(w.next(3.0, Mode::Guided, Some(Mode::Guided), &LIMITS), None);
        assert_eq!(w.authority(), Authority::Commanding);
    }

    #[test]
    fn a_lost_heartbeat_suspends_and_its_return_resumes() {
        let mut w = commanding();
        assert_eq!(
            w.next(3.1, Mode::Guided, Some(Mode::Guided), &LIMITS),
            Some(AuthorityChange::Lost {
                for_s: 3.1,
                was_commanding: true
            })
        );
        assert_eq!(w.authority(), Authority::Suspended);
        // Not back until the heartbeat is fresh again; a stale mode is not judged meanwhile.
        assert_eq!(w.next(2.0, Mode::Loiter, Some(Mode::Guided), &LIMITS), None);
        assert_eq!(
            w.next(1.5, Mode::Guided, Some(Mode::Guided), &LIMITS),
            Some(AuthorityChange::Resumed)
        );
        assert_eq!(w.authority(), Authority::Commanding);
    }

    #[test]
    fn an_idle_agent_that_loses_the_heartbeat_returns_to_idle() {
        let mut w = AuthorityWatch::default();
        assert_eq!(
            w.next(f64::INFINITY, Mode::Other(0), None, &LIMITS),
            Some(AuthorityChange::Lost {
                for_s: f64::INFINITY,
                was_commanding: false
            })
        );
        assert_eq!(
            w.next(0.0, Mode::Other(0), None, &LIMITS),
            Some(AuthorityChange::Resumed)
        );
        assert_eq!(w.authority(), Authority::Idle);
    }

    #[test]
    fn someone_elses_mode_yields_for_good() {
        let mut w = commanding();
        assert_eq!(
            w.next(0.5, Mode::Loiter, Some(Mode::Guided), &LIMITS),
            Some(AuthorityChange::Taken)
        );
        assert_eq!(w.authority(), Authority::Yielded);
        // Nothing brings it back, not even our mode.
        assert_eq!(w.next(0.5, Mode::Guided, Some(Mode::Guided), &LIMITS), None);
        assert_eq!(w.next(9.0, Mode::Guided, Some(Mode::Guided), &LIMITS), None);
        assert_eq!(w.authority(), Authority::Yielded);
    }

    #[test]
    fn a_heartbeat_back_in_another_mode_yields() {
        let mut w = commanding();
        w.next(4.0, Mode::Guided, Some(Mode::Guided), &LIMITS);
        assert_eq!(
            w.next(1.0, Mode::Rtl, Some(Mode::Guided), &LIMITS),
            Some(AuthorityChange::BackNotOurs)
        );
        assert_eq!(w.authority(), Authority::Yielded);
    }

    #[test]
    fn control_taken_during_a_suspension_commands_once_the_heartbeat_is_back() {
        // Heartbeat lost during take-off, while the agent was still idle.
        let mut w = AuthorityWatch::default();
        assert!(matches!(
            w.next(4.0, Mode::Guided, Some(Mode::Guided), &LIMITS),
            Some(AuthorityChange::Lost {
                was_commanding: false,
                ..
            })
        ));
        // The mission starts meanwhile.
        w.take_control();
        assert_eq!(w.authority(), Authority::Suspended);
        assert_eq!(
            w.next(0.5, Mode::Guided, Some(Mode::Guided), &LIMITS),
            Some(AuthorityChange::Resumed)
        );
        assert_eq!(w.authority(), Authority::Commanding);
        // Taking control never overrides a yield.
        let mut y = AuthorityWatch::default();
        y.set(Authority::Yielded);
        y.take_control();
        assert_eq!(y.authority(), Authority::Yielded);
    }
}
