//! `ckmpilot sim` flown by pymavlink as a ground station would (scripts/gcs_check.py): default
//! telemetry and health, several ground stations at once with their own ACKs, the parameter
//! list against the table, `plan`'s mission.waypoints uploaded, downloaded identical and flown
//! in AUTO to its last item, GUIDED setpoints and COMMAND_INT; and MAVSDK (scripts/mavsdk_check.py)
//! on the PX4 flavour: health, parameters, mission upload and download, takeoff, offboard.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, ensure};

use agent::flavour::Flavour;
use agent::sim::params::{ARDUPILOT_PARM, PX4_PARAMS, ParamTable, parse_param_file};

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

/// `plan`'s mission.waypoints in `dir`, and the parameter table `ckmpilot sim --flavour f` must
/// list, as JSON for the scripts (the table; the `sitl-configs` file; the names the airframe
/// sets itself).
fn plan_and_params(dir: &std::path::Path, f: Flavour) -> Result<(PathBuf, PathBuf)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let plan = dir.join("plan");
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
    // The same airframe `ckmpilot sim` builds by default.
    let world = planner::scenario::Scenario::paper().build()?;
    let sc = agent::setup::sim_config(&world, f, true);
    let table = ParamTable::for_vehicle(&sc.vehicle, sc.identity.system_id);
    let (file, text) = match f {
        Flavour::Ardupilot => (
            "sitl-configs/ardupilot/copter-ckmpilot.parm",
            ARDUPILOT_PARM,
        ),
        Flavour::Px4 => ("sitl-configs/px4/ckmpilot.params", PX4_PARAMS),
    };
    let lines = parse_param_file(text).map_err(anyhow::Error::msg)?;
    ensure!(lines.len() > 5, "{file} has {} parameters", lines.len());
    let limits: Vec<&str> = f.limit_params().iter().map(|(n, _)| *n).collect();
    let expected = serde_json::json!({
        "table": table
            .entries()
            .iter()
            .map(|(n, v)| (n.clone(), serde_json::json!(v)))
            .collect::<serde_json::Map<_, _>>(),
        "file": root.join(file),
        "airframe": limits,
    });
    let params = dir.join("params.json");
    std::fs::write(&params, serde_json::to_string_pretty(&expected)?)?;
    Ok((plan.join("mission.waypoints"), params))
}

/// Runs `scripts/<script>` on the binary, the waypoints and the table; every check must pass
/// and at least `min_checks` must have run.
fn run_check(
    script: &str,
    waypoints: &std::path::Path,
    params: &std::path::Path,
    min_checks: usize,
) -> Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(python()?)
        .arg(root.join("scripts").join(script))
        .arg(env!("CARGO_BIN_EXE_ckmpilot"))
        .arg(waypoints)
        .arg(params)
        .output()
        .with_context(|| format!("running scripts/{script}"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // The report is the last line (MAVSDK logs on stdout before it).
    let last = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("");
    let v: serde_json::Value = serde_json::from_str(last)
        .with_context(|| format!("{script} printed no JSON report: {stdout}\n{stderr}"))?;
    let checks = v["checks"].as_object().context("no checks")?;
    ensure!(
        checks.len() >= min_checks,
        "only {} checks ran: {v}",
        checks.len()
    );
    let failed: Vec<String> = checks
        .iter()
        .filter(|(_, c)| c["ok"] != true)
        .map(|(k, c)| format!("{k}: {}", c["detail"]))
        .collect();
    ensure!(
        failed.is_empty() && out.status.success(),
        "{script} failed:\n{}\n{stderr}",
        failed.join("\n")
    );
    Ok(())
}

#[test]
fn pymavlink_flies_the_simulated_vehicle_as_a_ground_station() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let (waypoints, params) = plan_and_params(dir.path(), Flavour::Ardupilot)?;
    run_check("gcs_check.py", &waypoints, &params, 27)
}

#[test]
fn mavsdk_connects_checks_health_downloads_parameters_and_flies_the_px4_vehicle() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let (waypoints, params) = plan_and_params(dir.path(), Flavour::Px4)?;
    run_check("mavsdk_check.py", &waypoints, &params, 7)
}
