//! `ckmpilot-train set-early-return`: a copy of an exported policy flown with the early return
//! at another margin (or without it), the network unchanged.

use anyhow::Result;

use crate::policy_copy::CopyArgs;

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("rule").required(true).args(["margin_db", "off"])))]
pub struct SetEarlyReturnArgs {
    #[command(flatten)]
    copy: CopyArgs,
    /// The margin, dB (≥ 0), by which the planning channel's loss is raised when the way home
    /// is rehearsed: the return leg takes over once the way home is predicted to deliver the
    /// rest of every payload even so.
    #[arg(long)]
    margin_db: Option<f64>,
    /// Switch the early return off (the return leg flies once every payload is in).
    #[arg(long)]
    off: bool,
}

pub fn run(args: SetEarlyReturnArgs) -> Result<()> {
    let SetEarlyReturnArgs {
        copy,
        margin_db,
        off,
    } = args;
    let margin_db = if off { None } else { margin_db };
    let card = models::ppo::export::set_early_return(&copy.policy, margin_db, &copy.out)?;
    let rule = match margin_db {
        Some(db) => format!("the early return at a {db} dB margin"),
        None => "no early return".to_owned(),
    };
    copy.report(&card, &rule)
}
