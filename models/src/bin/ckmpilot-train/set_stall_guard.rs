//! `ckmpilot-train set-stall-guard`: a copy of an exported policy flown with another stall
//! guard (or without it), the network unchanged.

use anyhow::{Result, bail};

use crate::policy_copy::CopyArgs;

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("rule").required(true).args(["after_s", "off"])))]
pub struct SetStallGuardArgs {
    #[command(flatten)]
    copy: CopyArgs,
    /// Seconds slower than V_max/5 without data to the target GU after which the guard flies
    /// to the point above the GU at H_min until data flows again.
    #[arg(long, allow_negative_numbers = true)]
    after_s: Option<f64>,
    /// Seconds without data to the target and without coming nearer to it than ever (at any
    /// speed: fast wandering) after which the guard flies as well, and holds until that GU is
    /// finished.
    #[arg(long, requires = "after_s", allow_negative_numbers = true)]
    wander_after_s: Option<f64>,
    /// Switch the stall guard off.
    #[arg(long)]
    off: bool,
}

pub fn run(args: SetStallGuardArgs) -> Result<()> {
    let SetStallGuardArgs {
        copy,
        after_s,
        wander_after_s,
        off,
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
    let card = models::ppo::export::set_stall_guard(&copy.policy, after_s, wander_s, &copy.out)?;
    let rule = match (after_s, wander_s) {
        (Some(s), Some(w)) => format!(
            "the stall guard after {s} s slow without data, or {w} s without data and without \
             coming nearer"
        ),
        (Some(s), None) => format!("the stall guard after {s} s slow without data"),
        _ => "no stall guard".to_owned(),
    };
    copy.report(&card, &rule)
}
