//! The `ckmpilot` binary's command line: success on defaults, clear failures on bad input.

use std::process::Command;

use anyhow::{Context, Result, ensure};

fn ckmpilot(args: &[&str]) -> Result<(bool, String, String)> {
    let out = Command::new(env!("CARGO_BIN_EXE_ckmpilot"))
        .args(args)
        .output()
        .context("running ckmpilot")?;
    Ok((
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

#[test]
fn demo_runs_on_the_built_in_scenario() -> Result<()> {
    let (ok, stdout, stderr) = ckmpilot(&["demo", "--grid-m", "100"])?;
    ensure!(ok, "demo failed: {stderr}");
    ensure!(
        stdout.contains("scenario `paper`") && stdout.contains("RMSE"),
        "{stdout}"
    );
    Ok(())
}

#[test]
fn bad_scenario_fails_naming_file_and_field() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("fast.toml");
    let text = planner::scenario::PAPER_TOML.replace("v_max_mps = 50.0", "v_max_mps = 500.0");
    std::fs::write(&path, text)?;
    let (ok, _, stderr) = ckmpilot(&["demo", "--scenario", path.to_str().context("utf-8 path")?])?;
    ensure!(!ok, "a bad scenario must fail");
    ensure!(
        stderr.contains("fast.toml") && stderr.contains("uav.v_max_mps") && stderr.contains("500"),
        "{stderr}"
    );
    let (ok, _, stderr) = ckmpilot(&["demo", "--grid-m", "0"])?;
    ensure!(!ok && stderr.contains("--grid-m"), "{stderr}");
    let (ok, _, stderr) = ckmpilot(&["demo", "--scenario", "/nonexistent.toml"])?;
    ensure!(!ok && stderr.contains("/nonexistent.toml"), "{stderr}");
    Ok(())
}
