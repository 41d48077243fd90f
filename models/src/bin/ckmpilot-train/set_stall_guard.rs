//! `ckmpilot-train set-stall-guard`: a copy of an exported policy flown with another stall
//! guard (or without it), the network unchanged.

use std::path::PathBuf;

use anyhow::{Result, bail};

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("rule").required(true).args(["after_s", "off"])))]
pub struct SetStallGuardArgs {
    /// The exported policy (its card beside it or inside it).
    #[arg(long)]
    policy: PathBuf,
    /// Seconds slower than V_max/5 without data to the target GU after which the guard flies
    /// to the point above the GU at H_min until data flows again.
    #[arg(long, allow_negative_numbers = true)]
    after_s: Option<f64>,
    /// Seconds without data to the target and without coming nearer to it than ever (at any
    /// speed: fast wandering) after which the guard flies as well.
    #[arg(long, requires = "after_s", allow_negative_numbers = true)]
    wander_after_s: Option<f64>,
    /// Switch the stall guard off.
    #[arg(long)]
    off: bool,
    /// Where the copy goes (`.onnx`; its card is written beside it as `.json`). May be the
    /// input itself.
    #[arg(long)]
    out: PathBuf,
    /// Print the new card as JSON instead of a sentence.
    #[arg(long)]
    json: bool,
}

pub fn run(args: SetStallGuardArgs) -> Result<()> {
    let SetStallGuardArgs {
        policy,
        after_s,
        wander_after_s,
        off,
        out,
        json,
    } = args;
    let (after_s, wander_s) = if off {
        (None, None)
    } else {
        (after_s, wander_after_s)
    };
    for (flag, s) in [("--after-s", after_s), ("--wander-after-s", wander_s)] {
        if let Some(s) = s
            && !(s > 0.0 && s.is_finite())
        {
            bail!("{flag} {s} is out of range: use a positive number of seconds");
        }
    }
    let card = models::ppo::export::set_stall_guard(&policy, after_s, wander_s, &out)?;
    let rule = match (after_s, wander_s) {
        (Some(s), Some(w)) => format!(
            "the stall guard after {s} s slow without data, or {w} s without data and without \
             coming nearer"
        ),
        (Some(s), None) => format!("the stall guard after {s} s slow without data"),
        _ => "no stall guard".to_owned(),
    };
    crate::set_early_return::report_copy(&card, json, &policy, &out, &rule)
}
