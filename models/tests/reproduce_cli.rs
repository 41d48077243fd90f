//! `ckmpilot-train reproduce --quick` end to end with the shipped models: the report has every
//! row, table and picture, and bad input is refused in words.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, ensure};

const BIN: &str = env!("CARGO_BIN_EXE_ckmpilot-train");

const METHODS: [&str; 9] = [
    "los-BCD",
    "los-BCD-loose",
    "los-PPO (a2g-PPO)",
    "KDCKM-PPO (ckm-PPO)",
    "heuristic (A2G)",
    "heuristic (CKM)",
    "closed-tour (A2G)",
    "closed-tour (CKM)",
    "oracle: closed-tour (truth)",
];

#[test]
fn quick_reproduction_writes_every_table_row_and_picture() -> Result<()> {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("pretrained");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("repro");
    let o = Command::new(BIN)
        .args(["reproduce", "--quick", "--models"])
        .arg(&shipped)
        .arg("--out")
        .arg(&out)
        .output()
        .context("running ckmpilot-train reproduce")?;
    let stdout = String::from_utf8_lossy(&o.stdout);
    ensure!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let md = std::fs::read_to_string(out.join("report.md"))?;
    for section in [
        "## Table I on the paper layout",
        "## Table I over 2 held-out layouts",
        "## The BCD optimiser",
        "## Does the paper's ordering hold?",
        "## Fig. 6",
        "## CKM comparison",
        "MSE reduction with augmentation",
    ] {
        ensure!(md.contains(section), "report.md lacks {section:?}");
    }
    // Every method once in each Table I, the paper's numbers beside its four.
    for m in METHODS {
        let rows = md
            .lines()
            .filter(|l| l.starts_with(&format!("| {m} |")))
            .count();
        ensure!(rows >= 2, "{m}: {rows} table rows");
    }
    for paper in [
        "| 81 | 7.16 |",
        "| 50 | 11.62 |",
        "| 45 | 14.97 |",
        "| 37 | 16.18 |",
    ] {
        ensure!(
            md.matches(paper).count() == 2,
            "the paper's {paper} not in both tables"
        );
    }
    ensure!(md.matches("faster than").count() == 3, "{md}");
    for f in [
        "fig6_trajectories.svg",
        "radar.svg",
        "report.json",
        "scenario.toml",
    ] {
        let p = out.join(f);
        ensure!(
            p.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{f} missing or empty"
        );
        ensure!(
            f == "report.json" || f == "scenario.toml" || md.contains(f),
            "{f} not linked"
        );
    }
    let svg = std::fs::read_to_string(out.join("fig6_trajectories.svg"))?;
    for m in [
        "los-BCD (",
        "los-BCD-loose (",
        "los-PPO (a2g-PPO) (",
        "KDCKM-PPO (ckm-PPO) (",
    ] {
        ensure!(svg.contains(m), "Fig. 6 lacks {m}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json"))?)?;
    ensure!(json["held_out"]["methods"].as_array().map(Vec::len) == Some(9));
    ensure!(json["paper_layout"]["rows"].as_array().map(Vec::len) == Some(9));
    ensure!(json["ordering"].as_array().map(Vec::len) == Some(3));
    // Every mission is scored under the truth; the BCD rows carry the optimiser's report.
    for r in json["held_out"]["rows"].as_array().context("rows")? {
        if r["method"]
            .as_str()
            .is_some_and(|m| m.starts_with("los-BCD"))
        {
            ensure!(
                r["planner_report"]["planned_mission_s"].as_f64().is_some(),
                "{r}"
            );
        }
    }
    ensure!(
        stdout.contains("does not hold") || stdout.contains("holds"),
        "{stdout}"
    );

    // A missing model folder is named before anything is flown.
    let o = Command::new(BIN)
        .args([
            "reproduce",
            "--quick",
            "--models",
            "/nonexistent/models",
            "--out",
        ])
        .arg(dir.path().join("bad"))
        .output()?;
    let stderr = String::from_utf8_lossy(&o.stderr);
    ensure!(
        !o.status.success() && stderr.contains("/nonexistent/models"),
        "{stderr}"
    );
    Ok(())
}
