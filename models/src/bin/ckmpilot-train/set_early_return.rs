//! `ckmpilot-train set-early-return`: a copy of an exported policy flown with the early return
//! at another margin (or without it), the network unchanged.

use std::path::{Path, PathBuf};

use anyhow::Result;

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("rule").required(true).args(["margin_db", "off"])))]
pub struct SetEarlyReturnArgs {
    /// The exported policy (its card beside it or inside it).
    #[arg(long)]
    policy: PathBuf,
    /// The margin, dB (≥ 0), by which the planning channel's loss is raised when the way home
    /// is rehearsed: the return leg takes over once the way home is predicted to deliver the
    /// rest of every payload even so.
    #[arg(long)]
    margin_db: Option<f64>,
    /// Switch the early return off (the return leg flies once every payload is in).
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

pub fn run(args: SetEarlyReturnArgs) -> Result<()> {
    let SetEarlyReturnArgs {
        policy,
        margin_db,
        off,
        out,
        json,
    } = args;
    let margin_db = if off { None } else { margin_db };
    let card = models::ppo::export::set_early_return(&policy, margin_db, &out)?;
    let rule = match margin_db {
        Some(db) => format!("the early return at a {db} dB margin"),
        None => "no early return".to_owned(),
    };
    report_copy(&card, json, &policy, &out, &rule)
}

/// What a `set-*` command that copied `policy` to `out` under the flight rule `rule` prints:
/// the new card as JSON, or a sentence.
pub fn report_copy(
    card: &planner::policy_card::PolicyCard,
    json: bool,
    policy: &Path,
    out: &Path,
    rule: &str,
) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(card)?);
    } else {
        println!(
            "wrote {} (and its card beside it): the policy of {} flown with {rule}; its \
             held-out evaluation was dropped (it was made under the old rules)",
            out.display(),
            policy.display()
        );
    }
    Ok(())
}
