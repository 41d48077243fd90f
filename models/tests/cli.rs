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

#[test]
fn quality_judges_one_dataset_against_another_and_names_a_missing_file() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let bin = env!("CARGO_BIN_EXE_ckmpilot-train");
    let draw = |seed: &str, name: &str| -> Result<std::path::PathBuf> {
        let out = dir.path().join(name);
        let run = Command::new(bin)
            .args(["dataset", "--samples", "600", "--seed", seed, "--out"])
            .arg(&out)
            .output()
            .context("running ckmpilot-train dataset")?;
        anyhow::ensure!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        Ok(out)
    };
    // Two draws with one seed are the same samples (other seeds fly other GUs and paths: a
    // classifier then tells them apart, AUC 0.99, as it should).
    let (a, b) = (draw("1", "a.csv")?, draw("1", "b.csv")?);
    let run = Command::new(bin)
        .args(["quality", "--json", "--real"])
        .arg(&a)
        .arg("--synthetic")
        .arg(&b)
        .output()
        .context("running ckmpilot-train quality")?;
    anyhow::ensure!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&run.stdout)?;
    // Identical marginals, a classifier at chance, and gains the truth explains up to the
    // measurement noise (σ_meas of a few dB).
    let ks = v["ks_complement_mean"].as_f64().context("ks")?;
    let auc = v["detection"]["auc"].as_f64().context("auc")?;
    let rmse = v["truth_rmse_db"].as_f64().context("rmse")?;
    anyhow::ensure!(ks == 1.0 && auc < 0.6 && rmse > 0.1 && rmse < 10.0, "{v}");
    let run = Command::new(bin)
        .args(["quality", "--real"])
        .arg(&a)
        .args(["--synthetic", "/nonexistent/synthetic.csv"])
        .output()?;
    let err = String::from_utf8_lossy(&run.stderr);
    anyhow::ensure!(
        !run.status.success() && err.contains("/nonexistent/synthetic.csv"),
        "{err}"
    );
    Ok(())
}
