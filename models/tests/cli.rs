//! The `ckmpilot-train` binary's command line: clear failures on bad input.

use std::process::Command;

use anyhow::{Context, Result, ensure};

#[test]
fn bad_train_policy_settings_fail_naming_the_flag_and_value() -> Result<()> {
    let out_dir = tempfile::tempdir()?;
    let out = out_dir.path().to_str().context("utf-8 path")?;
    for (flag, value) in [
        ("--max-turn-deg", "200"),
        ("--model-error-db", "-1"),
        ("--stall-rescue-s", "-5"),
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_ckmpilot-train"))
            .args([
                "train-policy",
                "--channel",
                "a2g",
                "--total-steps",
                "1",
                "--out",
                out,
                &format!("{flag}={value}"),
            ])
            .output()
            .context("running ckmpilot-train")?;
        let stderr = String::from_utf8_lossy(&run.stderr);
        ensure!(!run.status.success(), "{flag} {value} must fail");
        ensure!(
            stderr.contains(flag) && stderr.contains(value) && stderr.contains("out of range"),
            "{flag} {value}: {stderr}"
        );
    }
    Ok(())
}

#[test]
fn train_policy_help_shows_the_default_values() -> Result<()> {
    let run = Command::new(env!("CARGO_BIN_EXE_ckmpilot-train"))
        .args(["train-policy", "--help"])
        .output()
        .context("running ckmpilot-train")?;
    ensure!(run.status.success(), "train-policy --help fails");
    let help = String::from_utf8_lossy(&run.stdout);
    for shown in [
        "[default: 1000000]",
        "[default: 0.0003]",
        "[default: 64,64]",
        "[default: 45]",
        "[default: 6]",
        "[default: 5]",
        "[default: ckm]",
    ] {
        ensure!(help.contains(shown), "{shown} missing from:\n{help}");
    }
    Ok(())
}
