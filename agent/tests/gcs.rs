//! `ckmpilot sim` flown by pymavlink as a ground station would (scripts/gcs_check.py): default
//! telemetry and health, several ground stations at once with their own ACKs, the parameter
//! list against the table, `plan`'s mission.waypoints uploaded, downloaded identical and flown
//! in AUTO to its last item, GUIDED setpoints and COMMAND_INT.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, ensure};

use agent::flavour::Flavour;
use agent::sim::params::{ARDUPILOT_PARM, ParamTable, parse_param_file};

fn python() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("CKMPILOT_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    ensure!(
        venv.exists(),
        "no Python with pymavlink: set CKMPILOT_PYTHON or run scripts/check.sh, which creates {}",
        venv.display()
    );
    Ok(venv)
}

#[test]
fn pymavlink_flies_the_simulated_vehicle_as_a_ground_station() -> Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir()?;
    let plan = dir.path().join("plan");
    let out = Command::new(env!("CARGO_BIN_EXE_ckmpilot"))
        .args(["-q", "plan", "--planner", "heuristic", "--out"])
        .arg(&plan)
        .output()
        .context("running ckmpilot plan")?;
    ensure!(
        out.status.success(),
        "plan failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    // The table the simulator must list: the same airframe `ckmpilot sim` builds by default.
    let world = planner::scenario::Scenario::paper().build()?;
    let sc = agent::setup::sim_config(&world, Flavour::Ardupilot, true);
    let table = ParamTable::for_vehicle(&sc.vehicle, sc.identity.system_id);
    let limits: Vec<&str> = Flavour::Ardupilot
        .limit_params()
        .iter()
        .map(|(n, _)| *n)
        .collect();
    // Sanity of the expectation itself: the file's own values are in the table.
    let file = parse_param_file(ARDUPILOT_PARM).map_err(anyhow::Error::msg)?;
    ensure!(
        file.len() > 10,
        "the ArduPilot parameter file has {} lines",
        file.len()
    );
    let expected = serde_json::json!({
        "table": table.entries().iter().map(|(n, v)| (n.clone(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
        "file": root.join("sitl-configs/ardupilot/copter-ckmpilot.parm"),
        "airframe": limits,
    });
    let params = dir.path().join("params.json");
    std::fs::write(&params, serde_json::to_string_pretty(&expected)?)?;

    let out = Command::new(python()?)
        .arg(root.join("scripts/gcs_check.py"))
        .arg(env!("CARGO_BIN_EXE_ckmpilot"))
        .arg(plan.join("mission.waypoints"))
        .arg(&params)
        .output()
        .context("running scripts/gcs_check.py")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value = serde_json::from_str(stdout.trim())
        .with_context(|| format!("gcs_check.py printed no JSON: {stdout}\n{stderr}"))?;
    let checks = v["checks"].as_object().context("no checks")?;
    ensure!(checks.len() >= 25, "only {} checks ran: {v}", checks.len());
    let failed: Vec<String> = checks
        .iter()
        .filter(|(_, c)| c["ok"] != true)
        .map(|(k, c)| format!("{k}: {}", c["detail"]))
        .collect();
    ensure!(
        failed.is_empty() && out.status.success(),
        "failed:\n{}\n{stderr}",
        failed.join("\n")
    );
    Ok(())
}
