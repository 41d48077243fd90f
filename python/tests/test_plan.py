"""`ckmpilot.plan` and `ckmpilot.evaluate` against the `ckmpilot plan` command line."""

import csv
import json

import numpy as np
import pytest

import ckmpilot

# Wall time to plan: measured, so it differs between runs.
VOLATILE = {"plan_time_s"}


def cli_plan(bins, tmp_path, *args):
    out = tmp_path / "plan"
    text = bins("ckmpilot", "plan", "--engine", "mdp", "--json", "--out", out, *args)
    return json.loads(text), out


def same(a, b):
    return {k: v for k, v in a.items() if k not in VOLATILE} == \
        {k: v for k, v in b.items() if k not in VOLATILE}


@pytest.mark.parametrize("planner,channel", [("heuristic", "a2g"), ("closed-tour", "truth"),
                                             ("heuristic", "ckm")])
def test_plan_equals_the_cli_summary(bins, tmp_path, planner, channel):
    want, _ = cli_plan(bins, tmp_path, "--planner", planner, "--channel", channel)
    got = ckmpilot.plan(planner=planner, channel=channel)
    assert same(got, want), (got, want)
    assert got["success"] and got["scored_by"] == "truth"


def test_plan_of_a_scenario_file(bins, tmp_path):
    scenario = tmp_path / "small.toml"
    text = ckmpilot.scenario_toml().replace("t_max_s = 300.0", "t_max_s = 250.0")
    assert text != ckmpilot.scenario_toml(), "the edit must change the scenario"
    scenario.write_text(text)
    want, _ = cli_plan(bins, tmp_path, "--scenario", scenario)
    got = ckmpilot.plan(scenario)
    assert same(got, want)
    assert got["scenario_hash"] != ckmpilot.plan()["scenario_hash"]


def read_points(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    cols = ("t_s", "x_enu_m", "y_enu_m", "z_enu_m", "tx_power_dbm")
    return np.array([[float(r[c]) for c in cols] for r in rows])


def test_evaluate_scores_a_trajectory_as_plan_does(bins, tmp_path):
    want, out = cli_plan(bins, tmp_path, "--planner", "closed-tour")
    points = read_points(out / "trajectory.csv")
    got = ckmpilot.evaluate(points, planner=want["planner"], planning_channel="a2g")
    for k in ("success", "scenario_hash"):
        assert got[k] == want[k], k
    for k in ("mission_time_s", "payload_complete_s", "delivered_bits", "lower_bound_s",
              "mean_throughput_bps"):
        assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-9), k
    # Velocities come from the positions: the margins to the speed and acceleration limits too.
    for k, v in want["margins"].items():
        assert got["margins"][k] == pytest.approx(v, rel=1e-6, abs=1e-6), k
    # A trajectory that stops short of home is not a success.
    short = ckmpilot.evaluate(points[: len(points) // 2])
    assert not short["success"] and short["mission_time_s"] is None


def test_evaluate_refuses_bad_trajectories():
    good = np.array([[1.0, 0.0, 0.0, 100.0, 30.0], [2.0, 5.0, 0.0, 100.0, 30.0]])
    with pytest.raises(ValueError, match=r"expected \[T >= 1, 5\]"):
        ckmpilot.evaluate(good[:, :4])
    bad_t = good.copy()
    bad_t[1, 0] = 2.5
    with pytest.raises(ValueError, match=r"points\[1, 0\] \(t_s\) is 2.5, expected 2"):
        ckmpilot.evaluate(bad_t)
    nan = good.copy()
    nan[0, 3] = np.nan
    with pytest.raises(ValueError, match=r"points\[0, 3\] is NaN"):
        ckmpilot.evaluate(nan)
    with pytest.raises(ValueError, match="unknown planner"):
        ckmpilot.plan(planner="astar")
    with pytest.raises(FileNotFoundError, match="nope.onnx not found"):
        ckmpilot.plan(planner="policy", policy="nope.onnx")
    with pytest.raises(FileNotFoundError, match="nope.onnx not found"):
        ckmpilot.plan(policy="nope.onnx")
    with pytest.raises(ValueError, match="flies a policy, but --planner heuristic"):
        ckmpilot.plan(planner="heuristic", policy="nope.onnx")
    with pytest.raises(ValueError, match="layout=18446744073709551615"):
        ckmpilot.plan(layout=2**64 - 1)
    with pytest.raises(ValueError, match="n=1000000000: expected an integer from 0 to 100000"):
        ckmpilot.held_out_layouts(10**9)
    with pytest.raises(ValueError, match="los-BCD"):
        ckmpilot.plan(planner="los-BCD", channel="truth")


def test_a_held_out_layout_is_flown_and_named_in_the_summary():
    layouts = ckmpilot.held_out_layouts(3)
    assert len(layouts) == 3 and layouts[2].shape == (15, 3)
    s = ckmpilot.plan(planner="closed-tour", layout=2)
    assert s["layout"] == {"index": 2, "seed": ckmpilot.EVAL_LAYOUT_SEED}
    assert "layout" not in ckmpilot.plan(planner="closed-tour")
    assert s["mission_time_s"] != ckmpilot.plan(planner="closed-tour", layout=1)["mission_time_s"]
