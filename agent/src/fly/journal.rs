//! The mission journal: what a flight has delivered, step by step, in a file that survives the
//! agent being killed at any point, so that `ckmpilot fly --resume JOURNAL` can finish the
//! mission without re-serving finished GUs or counting any data twice.
//!
//! JSON lines, appended: a header (the mission: GUs, payload, T_max, start), then one line per
//! planner step (mission time, delivered bits per GU, phase, position), then the outcome. Each
//! line is written whole and `fsync`ed before the next step, so a kill loses at most the step
//! being written; a torn last line is ignored when reading, anything else malformed is an error
//! naming the line.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use planner::mission::MissionParams;

/// The journal format's version.
pub const JOURNAL_VERSION: u32 = 1;

/// Journal failures.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("journal {path}, line {line}: {reason}")]
    Malformed {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("journal {path} is for another mission: {what}")]
    OtherMission { path: PathBuf, what: String },
}

/// The mission a journal belongs to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JournalHeader {
    pub version: u32,
    pub gus_enu_m: Vec<[f64; 3]>,
    pub payload_bits: f64,
    pub t_max_s: f64,
    pub start_enu_m: [f64; 3],
    pub planner: String,
}

/// One planner step as journaled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JournalStep {
    /// Mission time of the step, s.
    pub t_s: f64,
    /// Bits each GU has acknowledged, cumulative.
    pub delivered_bits: Vec<f64>,
    pub phase: String,
    pub pos_enu_m: [f64; 3],
    /// When it was written, s since the Unix epoch: a resumed mission's clock counts the time
    /// the agent was down (T_max is the mission's, not the agent's).
    pub unix_s: f64,
}

/// Now, s since the Unix epoch.
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl JournalStep {
    /// The mission time to go on from now: this step's plus the time since it was written.
    pub fn resume_at_s(&self) -> f64 {
        self.t_s + (unix_now_s() - self.unix_s).max(0.0)
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Line {
    Header(JournalHeader),
    Step(JournalStep),
    End { outcome: String },
}

impl JournalHeader {
    /// The header of the mission `params` with GUs `gus` flown by `planner`.
    pub fn of(params: &MissionParams, gus: &[Vector3<f64>], planner: &str) -> Self {
        JournalHeader {
            version: JOURNAL_VERSION,
            gus_enu_m: gus.iter().map(|g| [g.x, g.y, g.z]).collect(),
            payload_bits: params.payload_bits,
            t_max_s: params.t_max_s,
            start_enu_m: [
                params.start_enu_m.x,
                params.start_enu_m.y,
                params.start_enu_m.z,
            ],
            planner: planner.to_owned(),
        }
    }

    /// Whether `other` (the mission about to be resumed) is this journal's mission: same GUs,
    /// payload, T_max and start. Says what differs.
    pub fn same_mission(&self, other: &JournalHeader) -> Result<(), String> {
        let close = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
        };
        if self.gus_enu_m.len() != other.gus_enu_m.len()
            || !self
                .gus_enu_m
                .iter()
                .zip(&other.gus_enu_m)
                .all(|(a, b)| close(a, b))
        {
            return Err("the GUs differ".into());
        }
        if !close(
            &[self.payload_bits, self.t_max_s],
            &[other.payload_bits, other.t_max_s],
        ) {
            return Err("the payload or T_max differ".into());
        }
        if !close(&self.start_enu_m, &other.start_enu_m) {
            return Err("the start point differs".into());
        }
        Ok(())
    }
}

/// What a journal says so far.
#[derive(Debug, Clone, PartialEq)]
pub struct JournalState {
    pub path: PathBuf,
    pub header: JournalHeader,
    /// The last step written whole, if any.
    pub last: Option<JournalStep>,
    /// The outcome, if the flight ended.
    pub outcome: Option<String>,
}

/// An open journal, appending.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
}

impl Journal {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: &Path, header: &JournalHeader) -> Result<Self, JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_owned(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut j = Journal {
            path: path.to_owned(),
            file,
        };
        j.write(&Line::Header(header.clone()))?;
        Ok(j)
    }

    /// Opens an existing journal to go on appending (a resumed flight), first cutting off a
    /// line a kill left torn.
    pub fn append_to(path: &Path) -> Result<Self, JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_owned(),
            source,
        };
        let bytes = std::fs::read(path).map_err(io)?;
        let whole = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io)?;
        if whole < bytes.len() {
            file.set_len(whole as u64).map_err(io)?;
        }
        Ok(Journal {
            path: path.to_owned(),
            file,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one step, durably.
    pub fn step(&mut self, step: &JournalStep) -> Result<(), JournalError> {
        self.write(&Line::Step(step.clone()))
    }

    /// Appends the outcome, durably.
    pub fn end(&mut self, outcome: &str) -> Result<(), JournalError> {
        self.write(&Line::End {
            outcome: outcome.to_owned(),
        })
    }

    fn write(&mut self, line: &Line) -> Result<(), JournalError> {
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        let mut text = serde_json::to_string(line).map_err(|e| io(std::io::Error::other(e)))?;
        text.push('\n');
        // One write of the whole line, then fsync: a kill leaves at most a torn last line.
        self.file.write_all(text.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

/// Reads `path`: its header, last whole step and outcome.
pub fn read(path: &Path) -> Result<JournalState, JournalError> {
    let text = std::fs::read_to_string(path).map_err(|source| JournalError::Io {
        path: path.to_owned(),
        source,
    })?;
    let malformed = |line: usize, reason: String| JournalError::Malformed {
        path: path.to_owned(),
        line,
        reason,
    };
    let lines: Vec<&str> = text.split('\n').collect();
    let mut header = None;
    let mut last = None;
    let mut outcome = None;
    for (i, raw) in lines.iter().enumerate() {
        if raw.trim().is_empty() {
            continue;
        }
        // The last line without its newline is one a kill cut off.
        let torn = i + 1 == lines.len();
        let line: Line = match serde_json::from_str(raw) {
            Ok(l) => l,
            Err(_) if torn => break,
            Err(e) => return Err(malformed(i + 1, e.to_string())),
        };
        match line {
            Line::Header(h) if i == 0 => header = Some(h),
            Line::Header(_) => return Err(malformed(i + 1, "a second header".into())),
            _ if header.is_none() => return Err(malformed(i + 1, "no header first".into())),
            Line::Step(s) => last = Some(s),
            Line::End { outcome: o } => outcome = Some(o),
        }
    }
    let header = header.ok_or_else(|| malformed(1, "empty journal".into()))?;
    if header.version != JOURNAL_VERSION {
        return Err(malformed(
            1,
            format!(
                "version {} (this agent reads {JOURNAL_VERSION})",
                header.version
            ),
        ));
    }
    if let Some(s) = &last
        && s.delivered_bits.len() != header.gus_enu_m.len()
    {
        return Err(malformed(
            lines.len(),
            format!(
                "{} delivered counts for {} GUs",
                s.delivered_bits.len(),
                header.gus_enu_m.len()
            ),
        ));
    }
    Ok(JournalState {
        path: path.to_owned(),
        header,
        last,
        outcome,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> JournalHeader {
        JournalHeader {
            version: JOURNAL_VERSION,
            gus_enu_m: vec![[1.0, 2.0, 0.0], [3.0, 4.0, 0.0]],
            payload_bits: 1e6,
            t_max_s: 300.0,
            start_enu_m: [0.0, 0.0, 250.0],
            planner: "heuristic".into(),
        }
    }

    fn step(t: f64) -> JournalStep {
        JournalStep {
            t_s: t,
            delivered_bits: vec![t * 1e4, 0.0],
            phase: "serving".into(),
            pos_enu_m: [t, 0.0, 250.0],
            unix_s: 1.8e9 + t,
        }
    }

    #[test]
    fn a_journal_reads_back_its_last_whole_step_even_after_a_torn_write() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("j.jsonl");
        let mut j = Journal::create(&p, &header()).expect("create");
        j.step(&step(1.0)).expect("step");
        j.step(&step(2.0)).expect("step");
        let s = read(&p).expect("read");
        assert_eq!(s.header, header());
        assert_eq!(s.last, Some(step(2.0)));
        // A kill in the middle of the next write.
        let full = std::fs::read_to_string(&p).expect("text");
        std::fs::write(&p, format!("{full}{{\"kind\":\"step\",\"t_s\":3.0,\"deliv")).expect("w");
        assert_eq!(read(&p).expect("torn").last, Some(step(2.0)));
        // Appending after a resume cuts the torn line off and goes on from there.
        let mut j = Journal::append_to(&p).expect("append");
        j.step(&step(3.0)).expect("step");
        j.end("completed").expect("end");
        let s = read(&p).expect("read");
        assert_eq!(
            (s.last, s.outcome),
            (Some(step(3.0)), Some("completed".into()))
        );
        // A malformed line that is not the last one is an error naming it.
        let text =
            std::fs::read_to_string(&p)
                .expect("text")
                .replacen("\"t_s\":2.0", "\"t_s\":", 1);
        std::fs::write(&p, text).expect("w");
        let e = read(&p).expect_err("malformed").to_string();
        assert!(e.contains("j.jsonl") && e.contains("line 3"), "{e}");
    }

    #[test]
    fn bad_journals_are_named_and_other_missions_told_apart() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("bad.jsonl");
        std::fs::write(&p, "{\"kind\":\"step\"}\n").expect("w");
        assert!(
            read(&p)
                .expect_err("no header")
                .to_string()
                .contains("bad.jsonl")
        );
        let mut other = header();
        other.gus_enu_m[1][0] += 5.0;
        assert_eq!(header().same_mission(&other), Err("the GUs differ".into()));
        assert_eq!(header().same_mission(&header()), Ok(()));
    }
}
