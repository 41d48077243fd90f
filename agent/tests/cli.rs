//! The `ckmpilot` binary's command line: success on defaults, clear failures on bad input.

use std::process::Command;

use anyhow::{Context, Result, ensure};

fn ckmpilot(args: &[&str]) -> Result<(bool, String, String)> {
    ckmpilot_in(std::path::Path::new("."), args)
}

/// `ckmpilot args` run from the folder `dir`: (success, stdout, stderr).
fn ckmpilot_in(dir: &std::path::Path, args: &[&str]) -> Result<(bool, String, String)> {
    let out = Command::new(env!("CARGO_BIN_EXE_ckmpilot"))
        .args(args)
        .current_dir(dir)
        .output()
        .context("running ckmpilot")?;
    Ok((
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

#[test]
fn survey_runs_on_the_built_in_scenario() -> Result<()> {
    let (ok, stdout, stderr) = ckmpilot(&["survey", "--grid-m", "100"])?;
    ensure!(ok, "survey failed: {stderr}");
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
    let (ok, _, stderr) =
        ckmpilot(&["survey", "--scenario", path.to_str().context("utf-8 path")?])?;
    ensure!(!ok, "a bad scenario must fail");
    ensure!(
        stderr.contains("fast.toml") && stderr.contains("uav.v_max_mps") && stderr.contains("500"),
        "{stderr}"
    );
    let (ok, _, stderr) = ckmpilot(&["survey", "--grid-m", "0"])?;
    ensure!(!ok && stderr.contains("--grid-m"), "{stderr}");
    let (ok, _, stderr) = ckmpilot(&["survey", "--scenario", "/nonexistent.toml"])?;
    ensure!(!ok && stderr.contains("/nonexistent.toml"), "{stderr}");
    Ok(())
}

#[test]
fn plan_writes_every_output_and_reports_the_mission() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("plan");
    let out_s = out.to_str().context("utf-8 path")?;
    let (ok, stdout, stderr) = ckmpilot(&["plan", "--planner", "heuristic", "--out", out_s])?;
    ensure!(ok, "plan failed: {stderr}");
    let closed = dir.path().join("closed");
    let closed_s = closed.to_str().context("utf-8 path")?;
    let (ok, closed_out, stderr) =
        ckmpilot(&["plan", "--planner", "closed-tour", "--out", closed_s])?;
    ensure!(
        ok && closed_out.contains("closed-tour[a2g]"),
        "closed-tour failed: {stderr}"
    );
    ensure!(
        stdout.contains("mission time")
            && stdout.contains("lower bound")
            && stdout.contains("ratio"),
        "{stdout}"
    );
    for f in [
        "summary.json",
        "scenario.toml",
        "trajectory.csv",
        "mission.geojson",
        "mission.waypoints",
        "mission.plan",
        "mission.svg",
    ] {
        let p = out.join(f);
        ensure!(
            p.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{} missing or empty",
            p.display()
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    ensure!(summary["success"] == true, "{summary}");
    let t = summary["mission_time_s"].as_f64().context("mission time")?;
    let lb = summary["lower_bound_s"].as_f64().context("lower bound")?;
    ensure!(lb > 0.0 && lb <= t, "bound {lb} vs mission {t}");
    ensure!(summary["scored_by"] == "truth");
    // The saved scenario reproduces the same hash.
    let saved = planner::scenario::Scenario::from_toml_str(
        &std::fs::read_to_string(out.join("scenario.toml"))?,
        &out.join("scenario.toml"),
    )?;
    ensure!(
        planner::export::summary::scenario_hash(&saved)
            == summary["scenario_hash"].as_str().unwrap_or("")
    );
    Ok(())
}

#[test]
fn plan_with_the_bcd_baselines_flies_scores_and_reports_the_optimiser() -> Result<()> {
    let dir = tempfile::tempdir()?;
    for planner in ["bcd", "bcd-loose"] {
        let out = dir.path().join(planner);
        let out_s = out.to_str().context("utf-8 path")?;
        let (ok, stdout, stderr) = ckmpilot(&["plan", "--planner", planner, "--out", out_s])?;
        ensure!(ok, "{planner} failed: {stderr}");
        ensure!(
            stdout.contains("optimiser") && stdout.contains("BCD iterations"),
            "{stdout}"
        );
        for f in [
            "mission.waypoints",
            "mission.plan",
            "mission.svg",
            "trajectory.csv",
        ] {
            ensure!(
                out.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false),
                "{f}"
            );
        }
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
        ensure!(
            summary["success"] == true && summary["scored_by"] == "truth",
            "{summary}"
        );
        let r = &summary["planner_report"];
        ensure!(r["variant"] == planner, "{r}");
        let planned = r["planned_mission_s"].as_f64().context("planned time")?;
        ensure!(
            planned > 0.0 && summary["plan_time_s"].as_f64().is_some(),
            "{r}"
        );
        ensure!(
            r["violations"]["speed_mps"]
                .as_f64()
                .is_some_and(|v| v < 1e-3),
            "{r}"
        );
    }
    // It plans with the A2G model only: another planning channel is refused, in words.
    let (ok, _, stderr) = ckmpilot(&["plan", "--planner", "bcd", "--channel", "truth"])?;
    ensure!(
        !ok && stderr.contains("A2G model") && stderr.contains("--channel a2g"),
        "{stderr}"
    );
    Ok(())
}

#[test]
fn plan_flies_a_held_out_layout_and_names_it_in_the_summary() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("held-out");
    let out_s = out.to_str().context("utf-8 path")?;
    let args = [
        "plan",
        "--engine",
        "mdp",
        "--held-out",
        "2026:3",
        "--out",
        out_s,
    ];
    let (ok, stdout, stderr) = ckmpilot(&args)?;
    ensure!(ok, "plan failed: {stderr}");
    ensure!(
        stdout.contains("held-out layout 3 of seed 2026"),
        "{stdout}"
    );
    // The GUs flown are row 3 of the held-out layouts eval-policy --seed 2026 scores.
    let world = planner::scenario::Scenario::paper().build()?;
    let gus = &planner::layouts::held_out(&world, 4, 2026).context("layouts")?[3];
    ensure!(
        gus != &world.gus_enu_m,
        "the layout differs from the scenario's GUs"
    );
    for (i, g) in gus.iter().enumerate() {
        let row = format!("{:>3} {:>9.1} {:>8.1}", i, g.x, g.y);
        ensure!(stdout.contains(&row), "{row:?} missing from {stdout}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    ensure!(
        summary["layout"] == serde_json::json!({ "index": 3, "seed": 2026 }),
        "{summary}"
    );
    for bad in ["2026", "2026:x", "2026:100000"] {
        let (ok, _, stderr) = ckmpilot(&["plan", "--held-out", bad, "--out", out_s])?;
        ensure!(
            !ok && stderr.contains(&format!("{bad:?} is not a held-out layout")),
            "{bad}: {stderr}"
        );
    }
    Ok(())
}

#[test]
fn plan_into_an_unwritable_folder_names_it() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let file = dir.path().join("not-a-folder");
    std::fs::write(&file, "x")?;
    let out = file.join("plan");
    let (ok, _, stderr) = ckmpilot(&["plan", "--out", out.to_str().context("utf-8 path")?])?;
    ensure!(!ok && stderr.contains("not-a-folder"), "{stderr}");
    let (ok, _, stderr) = ckmpilot(&["plan", "--planner", "genius"])?;
    ensure!(!ok && stderr.contains("genius"), "{stderr}");
    Ok(())
}

#[test]
fn plan_with_the_shipped_ckm_completes_and_a_missing_model_is_named() -> Result<()> {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let ckm = repo.join(agent::setup::DEFAULT_CKM);
    let ckm_s = ckm.to_str().context("utf-8 path")?;
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("plan");
    let out_s = out.to_str().context("utf-8 path")?;
    let (ok, stdout, stderr) =
        ckmpilot(&["plan", "--channel", "ckm", "--ckm", ckm_s, "--out", out_s])?;
    ensure!(ok, "plan with the CKM failed: {stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    ensure!(
        summary.to_string().contains("ckm-kd"),
        "the summary should name the planning channel: {summary}"
    );
    ensure!(stdout.contains("mission time"), "{stdout}");

    let (ok, _, stderr) = ckmpilot(&[
        "plan",
        "--channel",
        "ckm",
        "--ckm",
        "/nonexistent/ckm.onnx",
        "--out",
        out_s,
    ])?;
    ensure!(
        !ok && stderr.contains("/nonexistent/ckm.onnx"),
        "a missing CKM must fail naming the file: {stderr}"
    );
    Ok(())
}

#[test]
fn bad_fault_strings_fail_naming_the_value() -> Result<()> {
    for (args, named) in [
        (
            &["sim", "--listen", "127.0.0.1:0", "--silence", "5:3"][..],
            "5:3",
        ),
        (
            &["sim", "--listen", "127.0.0.1:0", "--silence", "x:3"][..],
            "\"x\"",
        ),
        (&["demo", "--pilot-mode", "70:hover"][..], "\"hover\""),
        (&["demo", "--loss", "1.5"][..], "1.5"),
        (&["demo", "--latency-ms=-3"][..], "got -3"),
        // A negative number is the flag's value, not another flag (issue 14, validation holes).
        (&["demo", "--loss", "-0.5"][..], "-0.5"),
        (&["demo", "--latency-ms", "-3"][..], "got -3"),
    ] {
        let (ok, _, stderr) = ckmpilot(args)?;
        ensure!(!ok && stderr.contains(named), "{args:?}: {stderr}");
    }
    Ok(())
}

/// Issue 14, validation holes: flag combinations where one flag would be silently ignored are
/// refused before anything flies, naming both flags.
#[test]
fn contradictory_flags_are_refused_naming_them() -> Result<()> {
    for (args, named) in [
        (
            &[
                "plan",
                "--planner",
                "heuristic",
                "--policy",
                "p.onnx",
                "--out",
                "/nonexistent/x",
            ][..],
            "--planner heuristic",
        ),
        (
            &["fly", "--connect", "udpout:127.0.0.1:9", "--allow-unsigned"][..],
            "--signing-key",
        ),
        (
            &["sim", "--listen", "127.0.0.1:0", "--allow-unsigned"][..],
            "--signing-key",
        ),
        // A report that cannot be written stops the flight before it connects (issue 14, item
        // 6: it used to fly the whole mission and then fail).
        (
            &[
                "fly",
                "--connect",
                "udpout:127.0.0.1:9",
                "--report",
                "/proc/no/flight.json",
            ][..],
            "/proc/no",
        ),
        (&["demo", "--out", "/proc/no"][..], "/proc/no"),
    ] {
        let (ok, _, stderr) = ckmpilot(args)?;
        ensure!(!ok && stderr.contains(named), "{args:?}: {stderr}");
    }
    Ok(())
}

#[test]
fn sigterm_during_a_flight_holds_the_vehicle_writes_the_report_and_exits_6() -> Result<()> {
    use std::io::BufRead as _;
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("demo");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ckmpilot"))
        .args([
            "demo",
            "--planner",
            "heuristic",
            "--channel",
            "a2g",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .context("starting ckmpilot demo")?;
    let stderr = child.stderr.take().context("stderr")?;
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if line.contains("takeoff to") {
                let _ = tx.send(());
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    // Real time: the simulated ArduPilot is armed and taking off about a second in.
    let airborne = rx.recv_timeout(std::time::Duration::from_secs(60)).is_ok();
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()?;
    ensure!(kill.success(), "kill -TERM failed");
    let status = child.wait()?;
    let log = reader
        .join()
        .map_err(|_| anyhow::anyhow!("reader panicked"))?;
    ensure!(airborne, "never took off: {log}");
    ensure!(status.code() == Some(6), "exit {status:?}: {log}");
    ensure!(log.contains("SIGTERM: stopping the mission"), "{log}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("flight.json"))?)?;
    ensure!(
        report["outcome"]["kind"] == "interrupted",
        "{}",
        report["outcome"]
    );
    let action = report["outcome"]["action"].as_str().unwrap_or_default();
    ensure!(action.contains("entered"), "{action}");
    Ok(())
}

#[test]
fn resuming_with_a_journal_of_another_mission_is_refused_before_connecting() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let journal = dir.path().join("other.jsonl");
    let header = serde_json::json!({
        "kind": "header", "version": 1, "gus_enu_m": [[1.0, 2.0, 0.0]], "payload_bits": 1e6,
        "t_max_s": 300.0, "start_enu_m": [0.0, 0.0, 250.0], "planner": "heuristic"
    });
    std::fs::write(&journal, format!("{header}\n"))?;
    let j = journal.to_str().context("utf-8 path")?;
    let (ok, _, stderr) = ckmpilot(&[
        "fly",
        "--connect",
        "udpout:127.0.0.1:9",
        "--channel",
        "a2g",
        "--resume",
        j,
    ])?;
    ensure!(!ok, "must be refused");
    ensure!(
        stderr.contains("other.jsonl") && stderr.contains("the GUs differ"),
        "{stderr}"
    );
    let (ok, _, stderr) = ckmpilot(&[
        "fly",
        "--connect",
        "udpout:127.0.0.1:9",
        "--channel",
        "a2g",
        "--resume",
        "/nonexistent/j.jsonl",
    ])?;
    ensure!(!ok && stderr.contains("/nonexistent/j.jsonl"), "{stderr}");
    Ok(())
}

#[test]
fn default_models_are_found_from_another_folder_and_a_miss_says_where_it_looked() -> Result<()> {
    // Run from an empty folder: the relative default paths (models/pretrained/…) are not there.
    let dir = tempfile::tempdir()?;
    let run = |args: &[&str]| ckmpilot_in(dir.path(), args);
    let (ok, stdout, stderr) = run(&[
        "plan",
        "--channel",
        "ckm",
        "--planner",
        "policy",
        "--engine",
        "mdp",
        "--json",
        "--out",
        "p",
    ])?;
    ensure!(
        ok,
        "plan with the default CKM and policy from elsewhere failed: {stderr}"
    );
    let summary: serde_json::Value = serde_json::from_str(&stdout).context("--json on stdout")?;
    ensure!(
        summary["planner"]
            .as_str()
            .is_some_and(|p| p.starts_with("ppo")),
        "{summary}"
    );
    ensure!(
        stderr.contains("found at"),
        "the log says which file was used: {stderr}"
    );
    // No ANSI escapes when stderr is not a terminal.
    ensure!(
        !stderr.contains('\u{1b}'),
        "ANSI escapes in a piped log: {stderr:?}"
    );
    let (ok, _, stderr) = run(&["plan", "--channel", "ckm", "--ckm", "no/such/ckm.onnx"])?;
    ensure!(
        !ok && stderr.contains("no/such/ckm.onnx")
            && stderr.contains("looked in")
            && stderr.contains("CKMPILOT_DATA_DIR"),
        "{stderr}"
    );
    // -q leaves only warnings and errors in the log.
    let (ok, _, stderr) = run(&["-q", "plan", "--engine", "mdp", "--out", "q"])?;
    ensure!(ok && !stderr.contains("INFO"), "{stderr}");
    Ok(())
}

#[test]
fn demo_writes_the_flight_its_picture_and_a_json_summary() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("demo");
    let out_s = out.to_str().context("utf-8 path")?;
    let (ok, stdout, stderr) = ckmpilot(&[
        "demo",
        "--virtual-time",
        "--planner",
        "heuristic",
        "--json",
        "--out",
        out_s,
    ])?;
    ensure!(ok, "demo failed: {stderr}");
    let s: serde_json::Value = serde_json::from_str(&stdout).context("--json on stdout")?;
    ensure!(s["outcome"] == "completed" && s["exit_code"] == 0, "{s}");
    ensure!(
        s["gus_done"] == s["gus"] && s["supervisor"].is_object(),
        "{s}"
    );
    let files: Vec<&str> = s["files"]
        .as_array()
        .context("files")?
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    ensure!(
        files.iter().any(|f| f.ends_with("mission.svg")),
        "{files:?}"
    );
    let svg = std::fs::read_to_string(out.join("mission.svg"))?;
    ensure!(
        svg.contains("<svg") && svg.contains("delivered data per GU"),
        "not the mission picture"
    );
    ensure!(out.join("flight.json").exists() && out.join("sim.json").exists());
    // The telemetry log: records of an 8-byte time stamp then a MAVLink 2 frame (0xFD).
    let tlog = std::fs::read(out.join("flight.tlog"))?;
    ensure!(tlog.len() > 1000 && tlog[8] == 0xFD, "{} bytes", tlog.len());
    // pymavlink reads it back: every setpoint the agent sent is in it.
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = std::env::var_os("CKMPILOT_PYTHON")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join(".venv/bin/python"));
    let check = Command::new(&python)
        .arg(root.join("scripts/mavlink_interop.py"))
        .arg(out.join("flight.tlog"))
        .args(["-", "1", "191"])
        .output()
        .with_context(|| format!("running {} (scripts/check.sh makes it)", python.display()))?;
    let report = String::from_utf8_lossy(&check.stdout);
    ensure!(check.status.success(), "pymavlink: {report}");
    let r: serde_json::Value = serde_json::from_str(report.trim())?;
    let sent = s["setpoints_sent"]
        .as_u64()
        .context("setpoints_sent in the summary")?;
    ensure!(
        r["agent_messages"]["SET_POSITION_TARGET_LOCAL_NED"].as_u64() == Some(sent) && sent > 100,
        "{r} vs {sent} sent"
    );
    Ok(())
}
