//! The faults the simulator injects, and the text forms drills give them on the command line
//! (`--silence 25:37.5`, `--pilot-mode 70:loiter`, `--loss 0.2`, `--latency-ms 50`), each parsed
//! by `FromStr` with an error that names the value.

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

use crate::flavour::Mode;

/// Faults to inject.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Faults {
    /// Probability that any one message is lost, each way.
    pub loss: f64,
    /// Added one-way latency on everything the simulator sends, s.
    pub latency_s: f64,
    /// From `.0` to `.1` seconds after start the simulator sends nothing.
    pub silence_s: Option<(f64, f64)>,
    /// At this time the "pilot" switches to this mode.
    pub pilot_mode: Option<(f64, Mode)>,
    /// A pre-arm check fails: arming is denied with a STATUSTEXT reason.
    pub refuse_arm: bool,
    pub seed: u64,
}

impl Default for Faults {
    fn default() -> Self {
        Faults {
            loss: 0.0,
            latency_s: 0.0,
            silence_s: None,
            pilot_mode: None,
            refuse_arm: false,
            seed: 0,
        }
    }
}

/// Why a fault's text form did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FaultParseError {
    #[error("a {what} must look like {shape}, got {value:?}")]
    Shape {
        what: &'static str,
        shape: &'static str,
        value: String,
    },
    #[error("{what} {part:?} (in {value:?}) is not a number")]
    Number {
        what: &'static str,
        part: String,
        value: String,
    },
    #[error("a silence window needs 0 ≤ START < END, got {0}")]
    Window(String),
    #[error("unknown mode {mode:?} in {value:?} (loiter, manual, land, rtl)")]
    Mode { mode: String, value: String },
    #[error("a loss probability must be in [0, 1], got {0}")]
    Loss(String),
    #[error("a latency must be ≥ 0 ms, got {0}")]
    Latency(String),
}

/// "A:B" split at the colon, both sides trimmed.
fn pair<'a>(
    s: &'a str,
    what: &'static str,
    shape: &'static str,
) -> Result<(&'a str, &'a str), FaultParseError> {
    let (a, b) = s.split_once(':').ok_or_else(|| FaultParseError::Shape {
        what,
        shape,
        value: s.to_owned(),
    })?;
    Ok((a.trim(), b.trim()))
}

fn number(part: &str, what: &'static str, value: &str) -> Result<f64, FaultParseError> {
    part.parse().map_err(|_| FaultParseError::Number {
        what,
        part: part.to_owned(),
        value: value.to_owned(),
    })
}

/// The simulator sends nothing from `start_s` to `end_s` after its start: "START:END".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SilenceWindow {
    pub start_s: f64,
    pub end_s: f64,
}

impl FromStr for SilenceWindow {
    type Err = FaultParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (a, b) = pair(s, "silence window", "START:END")?;
        let start_s = number(a, "silence start", s)?;
        let end_s = number(b, "silence end", s)?;
        let ordered = end_s > start_s && start_s >= 0.0;
        if !ordered {
            return Err(FaultParseError::Window(s.to_owned()));
        }
        Ok(SilenceWindow { start_s, end_s })
    }
}

/// The "pilot" switches to `mode` at `at_s`: "T:MODE", MODE = loiter|manual|land|rtl (any case).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PilotModeChange {
    pub at_s: f64,
    pub mode: Mode,
}

impl FromStr for PilotModeChange {
    type Err = FaultParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (t, m) = pair(s, "pilot mode change", "T:MODE")?;
        let at_s = number(t, "pilot mode time", s)?;
        let mode = match m.to_ascii_lowercase().as_str() {
            "loiter" => Mode::Loiter,
            "manual" => Mode::Manual,
            "land" => Mode::Land,
            "rtl" => Mode::Rtl,
            _ => {
                return Err(FaultParseError::Mode {
                    mode: m.to_owned(),
                    value: s.to_owned(),
                });
            }
        };
        Ok(PilotModeChange { at_s, mode })
    }
}

/// A probability that a message is lost, in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossProbability(pub f64);

impl FromStr for LossProbability {
    type Err = FaultParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().parse::<f64>() {
            Ok(p) if (0.0..=1.0).contains(&p) => Ok(LossProbability(p)),
            _ => Err(FaultParseError::Loss(s.to_owned())),
        }
    }
}

impl fmt::Display for LossProbability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

/// An added latency, ms (finite, ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyMs(pub f64);

impl FromStr for LatencyMs {
    type Err = FaultParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().parse::<f64>() {
            Ok(ms) if ms.is_finite() && ms >= 0.0 => Ok(LatencyMs(ms)),
            _ => Err(FaultParseError::Latency(s.to_owned())),
        }
    }
}

impl fmt::Display for LatencyMs {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl Faults {
    /// The faults of a drill's settings: loss, latency (ms), a silence window, a pilot's mode
    /// change, a refused arming and the loss process's seed.
    pub fn new(
        loss: LossProbability,
        latency: LatencyMs,
        silence: Option<SilenceWindow>,
        pilot_mode: Option<PilotModeChange>,
        refuse_arm: bool,
        seed: u64,
    ) -> Self {
        Faults {
            loss: loss.0,
            latency_s: latency.0 / 1000.0,
            silence_s: silence.map(|w| (w.start_s, w.end_s)),
            pilot_mode: pilot_mode.map(|p| (p.at_s, p.mode)),
            refuse_arm,
            seed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_strings_parse_and_bad_ones_name_the_value() {
        assert_eq!(
            "25:37.5".parse(),
            Ok(SilenceWindow {
                start_s: 25.0,
                end_s: 37.5
            })
        );
        assert_eq!(
            " 70 : LOITER".parse(),
            Ok(PilotModeChange {
                at_s: 70.0,
                mode: Mode::Loiter
            })
        );
        assert_eq!("0.2".parse(), Ok(LossProbability(0.2)));
        assert_eq!("50".parse(), Ok(LatencyMs(50.0)));
        for (bad, names) in [
            ("25", "\"25\""),
            ("x:3", "\"x\""),
            ("5:3", "5:3"),
            ("-1:3", "-1:3"),
        ] {
            let e = bad.parse::<SilenceWindow>().expect_err(bad).to_string();
            assert!(e.contains(names), "{bad}: {e}");
        }
        let e = "70:hover"
            .parse::<PilotModeChange>()
            .expect_err("mode")
            .to_string();
        assert!(e.contains("\"hover\"") && e.contains("loiter"), "{e}");
        let e = "1.5"
            .parse::<LossProbability>()
            .expect_err("loss")
            .to_string();
        assert!(e.contains("1.5") && e.contains("[0, 1]"), "{e}");
        let e = "-3".parse::<LatencyMs>().expect_err("latency").to_string();
        assert!(e.contains("-3"), "{e}");
        assert!("inf".parse::<LatencyMs>().is_err() && "NaN".parse::<LossProbability>().is_err());
    }

    #[test]
    fn a_drill_becomes_the_simulators_faults() {
        let f = Faults::new(
            LossProbability(0.1),
            LatencyMs(50.0),
            Some(SilenceWindow {
                start_s: 1.0,
                end_s: 2.0,
            }),
            None,
            true,
            7,
        );
        assert_eq!(f.latency_s, 0.05);
        assert_eq!(f.silence_s, Some((1.0, 2.0)));
        assert!(f.refuse_arm && f.pilot_mode.is_none() && f.seed == 7);
    }
}
