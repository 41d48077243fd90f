"""A policy made in Python (an ONNX graph written with the `onnx` package, as torch.onnx.export
would write one) flies with the agent once its card is written: the documented contract."""

import json

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

import ckmpilot  # noqa: E402
from ckmpilot import MissionEnv  # noqa: E402
from ckmpilot.card import main as card_main  # noqa: E402


def linear_tanh_policy(path, dim, seed=0):
    """obs [batch, dim] -> tanh(obs W^T + b) [batch, 4]; returns (W, b)."""
    rng = np.random.default_rng(seed)
    w = (rng.standard_normal((4, dim)) * 0.1).astype(np.float32)
    b = np.array([0.6, 0.0, 0.1, 0.9], dtype=np.float32)
    graph = helper.make_graph(
        [helper.make_node("Gemm", ["obs", "W", "b"], ["z"], transB=1),
         helper.make_node("Tanh", ["z"], ["action"])],
        "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", 4])],
        initializer=[numpy_helper.from_array(w, "W"), numpy_helper.from_array(b, "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, path)
    return w, b


def test_a_python_policy_runs_in_tract_as_in_numpy(tmp_path):
    env = MissionEnv(layouts="fixed")
    path = tmp_path / "policy.onnx"
    w, b = linear_tanh_policy(path, env.observation_space.shape[0])
    card_path = ckmpilot.write_policy_card(path, producer="pytest", hidden=[], params=w.size + 4)
    card = json.loads(card_path.read_text())
    assert card["format"] == "ckmpilot-policy" and card["obs_spec"]["version"] == 2
    tour = ckmpilot.policy_card(target="tour")
    assert tour["obs_spec"]["version"] == 3
    home_last = ckmpilot.policy_card(target="home-last")
    assert home_last["obs_spec"]["version"] == 4
    stops = ckmpilot.policy_card(target="stops")
    assert stops["obs_spec"]["version"] == ckmpilot.OBS_SPEC_VERSION == 5
    with pytest.raises(ValueError, match="target"):
        ckmpilot.policy_card(target="farthest")
    assert card["obs_names"] == list(env.obs_names)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        want = np.tanh(w.astype(np.float64) @ obs + b)
        got = ckmpilot.policy_action(path, obs)
        np.testing.assert_allclose(got, want, atol=1e-5)
        obs, *_ = env.step(got)


def test_the_card_script_writes_a_card_the_agent_accepts(tmp_path, capsys):
    path = tmp_path / "p.onnx"
    linear_tanh_policy(path, MissionEnv().observation_space.shape[0])
    card_main([str(path), "--producer", "script", "--hidden", "", "--seed", "3"])
    assert "the policy loads and acts" in capsys.readouterr().out
    assert json.loads(path.with_suffix(".json").read_text())["provenance"]["seed"] == 3


def test_the_agent_flies_a_python_policy(bins, tmp_path):
    path = tmp_path / "policy.onnx"
    linear_tanh_policy(path, MissionEnv().observation_space.shape[0])
    ckmpilot.write_policy_card(path, producer="pytest")
    want = ckmpilot.plan(planner="policy", policy=path)
    mdp = json.loads(bins("ckmpilot", "plan", "--planner", "policy", "--policy", path, "--engine",
                          "mdp", "--json", "--out", tmp_path / "mdp", ok_codes=(0, 1)))
    assert {k: v for k, v in mdp.items() if k != "plan_time_s"} == \
        {k: v for k, v in want.items() if k != "plan_time_s"}
    assert mdp["planner"].startswith("ppo-a2g")
    # `ckmpilot demo`: the onboard agent (`ckmpilot fly`'s control loop and supervisor) flies
    # it over MAVLink on UDP loopback against the simulated autopilot. Exit 5: the mission did
    # not complete in T_max, which this untrained policy may well not.
    bins("ckmpilot", "demo", "--planner", "policy", "--policy", path, "--channel", "a2g",
         "--virtual-time", "--out", tmp_path / "demo", ok_codes=(0, 5))
    flight = json.loads((tmp_path / "demo" / "flight.json").read_text())
    assert flight["planner"] == "ppo-a2g" and flight["planning_channel"] == "a2g"
    assert flight["setpoints_sent"] > 100 and flight["gus_done"] > 0, flight


def test_a_card_for_another_mission_is_refused(tmp_path):
    path = tmp_path / "policy.onnx"
    linear_tanh_policy(path, MissionEnv().observation_space.shape[0])
    other = tmp_path / "fast.toml"
    text = ckmpilot.scenario_toml().replace("v_max_mps = 50.0", "v_max_mps = 30.0")
    assert "v_max_mps = 30.0" in text
    other.write_text(text)
    ckmpilot.write_policy_card(path, scenario=other)
    obs, _ = MissionEnv().reset(seed=0)
    with pytest.raises(ValueError, match="trained for v_max_mps = 30 but the scenario has 50"):
        ckmpilot.policy_action(path, obs)
    with pytest.raises(FileNotFoundError, match="policy file"):
        ckmpilot.write_policy_card(tmp_path / "none.onnx")
    ensemble = tmp_path / "ensemble.json"
    ensemble.write_text('{"format": "ckmpilot-policy-ensemble", "members": ["p.onnx"]}')
    with pytest.raises(ValueError, match="ensemble.json: a card is written beside"):
        ckmpilot.write_policy_card(ensemble)
    assert "ckmpilot-policy-ensemble" in ensemble.read_text(), "left as it was"
    with pytest.raises(ValueError, match="obs_clip=inf"):
        ckmpilot.policy_card(obs_clip=float("inf"))
    with pytest.raises(ValueError, match=r"obs_mean\[0\] is not a finite number"):
        ckmpilot.policy_card(obs_mean=[float("nan")] * 146)
