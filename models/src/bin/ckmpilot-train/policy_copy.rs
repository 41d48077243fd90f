//! What the `set-*` commands share: the policy they copy, where the copy goes, and what they
//! print once it is written.

use std::path::PathBuf;

use anyhow::Result;

/// The arguments of a `set-*` command that copies an exported policy under another flight rule.
#[derive(Debug, clap::Args)]
pub struct CopyArgs {
    /// The exported policy (its card beside it or inside it).
    #[arg(long)]
    pub policy: PathBuf,
    /// Where the copy goes (`.onnx`; its card is written beside it as `.json`). May be the
    /// input itself.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the new card as JSON instead of a sentence.
    #[arg(long)]
    pub json: bool,
}

impl CopyArgs {
    /// What the command prints once the copy is written under the flight rule `rule`: the new
    /// card as JSON, or a sentence.
    pub fn report(&self, card: &planner::policy_card::PolicyCard, rule: &str) -> Result<()> {
        if self.json {
            println!("{}", serde_json::to_string_pretty(card)?);
        } else {
            println!(
                "wrote {} (and its card beside it): the policy of {} flown with {rule}; its \
                 held-out evaluation was dropped (it was made under the old rules)",
                self.out.display(),
                self.policy.display()
            );
        }
        Ok(())
    }
}
