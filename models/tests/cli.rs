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
fn rollout_refuses_a_bad_model_error_naming_the_flag() -> Result<()> {
    let run = Command::new(env!("CARGO_BIN_EXE_ckmpilot-train"))
        .args(["rollout", "--model-error-db=NaN", "--actions", "none.json"])
        .output()
        .context("running ckmpilot-train")?;
    let stderr = String::from_utf8_lossy(&run.stderr);
    ensure!(!run.status.success(), "--model-error-db NaN must fail");
    ensure!(
        stderr.contains("--model-error-db NaN is out of range"),
        "{stderr}"
    );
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
        "Default: 3 dB with a CKM, 6 dB with a2g",
        "[default: 5]",
        "[default: ckm]",
        "[default: nearest]",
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

/// A run writes its last policy and, beside it, the one with the best validation (mean time with
/// failures at T_max), whose card records that validation.
#[test]
fn train_policy_keeps_the_best_validated_policy_beside_the_last() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let run = Command::new(env!("CARGO_BIN_EXE_ckmpilot-train"))
        .args([
            "train-policy",
            "--channel",
            "a2g",
            "--encoder",
            "flat",
            "--total-steps",
            "1536",
            "--n-envs",
            "2",
            "--n-steps",
            "256",
            "--eval-every",
            "1",
            "--eval-layouts",
            "2",
            // Cloned from a few demonstrations, this seed's first validation is its best
            // (183 s against 251 and 205.5 s when written), so picking the last would fail.
            "--demos",
            "4",
            "--seed",
            "4",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .context("running ckmpilot-train")?;
    ensure!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let read = |name: &str| -> Result<serde_json::Value> {
        let path = dir.path().join(name);
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        Ok(serde_json::from_str(&text)?)
    };
    let vals = read("validation.json")?;
    let vals = vals.as_array().context("validation.json is a list")?;
    ensure!(vals.len() == 3, "one validation per update: {vals:?}");
    let score = |v: &serde_json::Value| v["mean_time_at_t_max_s"].as_f64().unwrap_or(f64::NAN);
    let best = vals.iter().map(score).fold(f64::INFINITY, f64::min);
    ensure!(best.is_finite(), "{vals:?}");
    let card = read("policy_best.json")?;
    let picked = &card["evaluation"]["validation"];
    ensure!(score(picked) == best, "picked {picked} of {vals:?}");
    // Of equal scores the later validation wins.
    let want = vals
        .iter()
        .rposition(|v| score(v) == best)
        .context("a best")?;
    ensure!(
        picked == &vals[want],
        "picked {picked}, not validation {want} of {vals:?}"
    );
    let last = read("policy.json")?;
    ensure!(
        last["evaluation"]["validation"] == vals[2],
        "the last policy's card records the last validation"
    );
    ensure!(dir.path().join("policy_best.onnx").exists());
    Ok(())
}

/// `--target tour` trains with the tour target and its card says so (observation version 3);
/// resuming that run with the other target is refused naming the flag.
#[test]
fn the_target_rule_reaches_the_card_and_a_resume_must_keep_it() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let train = |target: &str, out: &std::path::Path, resume: Option<&std::path::Path>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_ckmpilot-train"));
        cmd.args([
            "train-policy",
            "--channel",
            "a2g",
            "--encoder",
            "flat",
            "--total-steps",
            "512",
            "--n-envs",
            "2",
            "--n-steps",
            "256",
            "--eval-layouts",
            "1",
            "--target",
            target,
            "--out",
        ])
        .arg(out);
        if let Some(r) = resume {
            cmd.arg("--resume").arg(r);
        }
        cmd.output().context("running ckmpilot-train")
    };
    let first = dir.path().join("tour");
    let run = train("tour", &first, None)?;
    ensure!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(first.join("policy.json"))?)?;
    ensure!(card["obs_spec"]["version"] == 3, "{}", card["obs_spec"]);
    let run = train(
        "nearest",
        &dir.path().join("again"),
        Some(&first.join("checkpoint")),
    )?;
    let stderr = String::from_utf8_lossy(&run.stderr);
    ensure!(
        !run.status.success(),
        "resuming with another target must fail"
    );
    ensure!(
        stderr.contains("tour target") && stderr.contains("--target tour"),
        "{stderr}"
    );
    Ok(())
}
