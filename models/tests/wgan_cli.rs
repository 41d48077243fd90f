//! `ckmpilot-train wgan`, `generate` and `augment-study` end to end, and their refusals of bad
//! input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use anyhow::{Context, Result, ensure};

const BIN: &str = env!("CARGO_BIN_EXE_ckmpilot-train");

fn run(args: &[&str], paths: &[&Path]) -> Result<Output> {
    let mut c = Command::new(BIN);
    c.args(args);
    for p in paths {
        c.arg(p);
    }
    c.output().context("running ckmpilot-train")
}

fn ok(out: &Output) -> Result<()> {
    ensure!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(())
}

fn dataset(dir: &Path, samples: &str) -> Result<PathBuf> {
    let p = dir.join("data.csv");
    ok(&run(&["dataset", "--samples", samples, "--out"], &[&p])?)?;
    Ok(p)
}

#[test]
fn wgan_exports_a_generator_and_its_report_and_generate_runs_it() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let data = dataset(dir.path(), "10000")?;
    let out = dir.path().join("g");
    let r = Command::new(BIN)
        .args([
            "wgan",
            "--budget",
            "800",
            "--epochs",
            "3",
            "--tstr-epochs",
            "2",
            "--mode",
            "conditional",
            "--transform",
            "physical",
            "--lipschitz",
            "gp",
            "--json",
        ])
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()?;
    ok(&r)?;
    for f in [
        "generator.onnx",
        "generator.json",
        "synthetic.csv",
        "quality.json",
        "quality.md",
        "marginals.svg",
        "gain_vs_distance.svg",
        "gain_vs_elevation.svg",
        "curves.svg",
        "curves.csv",
        "settings.json",
        "scenario.toml",
    ] {
        ensure!(out.join(f).exists(), "{f} missing");
    }
    let q: serde_json::Value = serde_json::from_slice(&r.stdout)?;
    ensure!(q["n_real"] == 800 && q["n_synthetic"] == 800, "{q}");
    for k in [
        "truth_rmse_db",
        "ks_complement_mean",
        "correlation_similarity_mean",
    ] {
        ensure!(
            q["fidelity"][k].as_f64().is_some_and(f64::is_finite),
            "{k}: {q}"
        );
    }
    ensure!(
        q["tstr"]["train_synthetic_rmse_db"].as_f64().is_some(),
        "{q}"
    );
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("generator.json"))?)?;
    ensure!(
        card["n_real"] == 800 && card["quality"].is_object(),
        "{card}"
    );
    // generate: a dataset CSV that reads back.
    let csv = dir.path().join("gen.csv");
    let g = Command::new(BIN)
        .args(["generate", "--n", "150", "--seed", "4", "--generator"])
        .arg(out.join("generator.onnx"))
        .arg("--out")
        .arg(&csv)
        .output()?;
    ok(&g)?;
    let text = std::fs::read_to_string(&csv)?;
    ensure!(
        text.lines().count() == 151,
        "{} lines",
        text.lines().count()
    );
    Ok(())
}

#[test]
fn bad_inputs_are_refused_naming_the_field() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let data = dataset(dir.path(), "10000")?;
    let expect_err = |args: &[&str], data: &Path, needle: &str| -> Result<()> {
        let r = Command::new(BIN)
            .args(args)
            .arg("--data")
            .arg(data)
            .arg("--out")
            .arg(dir.path().join("o"))
            .output()?;
        let err = String::from_utf8_lossy(&r.stderr);
        ensure!(
            !r.status.success() && err.contains(needle),
            "{args:?}: {err}"
        );
        Ok(())
    };
    // A budget larger than the data.
    expect_err(&["wgan", "--budget", "100000"], &data, "budget 100000")?;
    // Settings.
    expect_err(&["wgan", "--batch", "0"], &data, "batch")?;
    expect_err(&["wgan", "--lipschitz", "clip", "--clip=-1"], &data, "clip")?;
    // A CSV with a missing column, and one with NaN.
    let missing = dir.path().join("missing.csv");
    std::fs::write(
        &missing,
        "xG,yG,zG,xU,yU,zU,d,group,split\n1,2,1.5,3,4,300,1,0,train\n",
    )?;
    expect_err(&["wgan"], &missing, "expected `g`")?;
    let nan = dir.path().join("nan.csv");
    std::fs::write(
        &nan,
        "xG,yG,zG,xU,yU,zU,d,g,group,split\n1,2,1.5,3,4,300,1,NaN,0,train\n",
    )?;
    expect_err(&["wgan"], &nan, "column `g`")?;
    // A negative augmentation ratio.
    let r = Command::new(BIN)
        .args(["augment-study", "--quick", "--ratios=-1", "--out"])
        .arg(dir.path().join("s"))
        .output()?;
    let err = String::from_utf8_lossy(&r.stderr);
    ensure!(!r.status.success() && err.contains("ratio -1"), "{err}");
    Ok(())
}

#[test]
fn the_quick_augmentation_study_writes_its_table_plot_and_conclusion() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("study");
    // The shipped CKM report, whose augmentation column the study fills.
    let report = dir.path().join("ckm").join("report.json");
    std::fs::create_dir_all(dir.path().join("ckm"))?;
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/pretrained/report.json"),
        &report,
    )?;
    let r = Command::new(BIN)
        .args(["augment-study", "--quick", "--out"])
        .arg(&out)
        .arg("--fill-report")
        .arg(&report)
        .output()?;
    ok(&r)?;
    let filled = std::fs::read_to_string(dir.path().join("ckm").join("report.md"))?;
    ensure!(
        filled.contains("MSE reduction with augmentation")
            && filled.contains("(600 links, WGAN 1×, compact widths, 1 seeds)"),
        "{filled}"
    );
    // The quick study has no KF row: its CKM says so rather than showing a number.
    ensure!(filled.contains("not measured"), "{filled}");
    let md = std::fs::read_to_string(out.join("study.md"))?;
    for needle in [
        "| 600 | basic | none |",
        "| 600 | kd | wgan | 1× |",
        "jitter",
        "a2g",
        "## Conclusion",
    ] {
        ensure!(md.contains(needle), "{needle} missing from\n{md}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json"))?)?;
    // 1 budget × 1 seed × 2 variants × (real only + 3 augmenters × 1 ratio).
    ensure!(
        v["rows"].as_array().map(Vec::len) == Some(8),
        "{}",
        v["rows"]
    );
    ensure!(out.join("mse_vs_budget.svg").exists());
    // Same binary + seed → the same rows, although the cells run in parallel.
    let again = dir.path().join("again");
    ok(&Command::new(BIN)
        .args(["augment-study", "--quick", "--out"])
        .arg(&again)
        .output()?)?;
    let w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(again.join("study.json"))?)?;
    ensure!(v["rows"] == w["rows"], "{} vs {}", v["rows"], w["rows"]);
    Ok(())
}
