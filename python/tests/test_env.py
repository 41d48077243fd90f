"""The gymnasium environments: the checker, the Rust trainer's environment step for step, the
vector form against N single environments, rendering and bad arguments."""

import json

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import ckmpilot
from ckmpilot import MissionEnv, MissionVectorEnv


def random_actions(n, seed):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 4))


def test_gymnasium_env_checker_passes():
    env = gymnasium.make("ckmpilot/Mission-v0", render_mode="rgb_array")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=3)
    assert obs.shape == (146,) and obs.dtype == np.float32
    assert info["obs_spec_version"] == 2, "the nearest-GU target by default"
    _, info = ckmpilot.MissionEnv(target="tour").reset(seed=3)
    assert info["obs_spec_version"] == 3
    _, info = ckmpilot.MissionEnv(target="home-last").reset(seed=3)
    assert info["obs_spec_version"] == 4
    # The stops target plans the closed tour's stops at each reset, so a step can follow them.
    stops = ckmpilot.MissionEnv(target="stops")
    _, info = stops.reset(seed=3)
    assert info["obs_spec_version"] == ckmpilot.OBS_SPEC_VERSION == 5
    stops.step(np.zeros(4, dtype=np.float32))
    assert env.action_space.shape == (4,)
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()


def test_make_vec_uses_the_rust_vector_env():
    venv = gymnasium.make_vec("ckmpilot/Mission-v0", num_envs=3,
                              vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, MissionVectorEnv)
    obs, _ = venv.reset(seed=1)
    assert obs.shape == (3, 146)


@pytest.mark.parametrize("channel,steps,target",
                         [("a2g", 700, "nearest"), ("ckm", 120, "nearest"), ("a2g", 700, "tour")])
def test_trajectory_equals_the_rust_training_env(bins, tmp_path, channel, steps, target):
    seed = 5
    actions = random_actions(steps, 42)
    path = tmp_path / "actions.json"
    path.write_text(json.dumps(actions.tolist()))
    lines = [json.loads(x) for x in bins("ckmpilot-train", "rollout", "--seed", seed, "--channel",
                                         channel, "--target", target, "--actions",
                                         path).splitlines()]
    env = MissionEnv(channel=channel, seed=seed, target=target)
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs, np.float32(lines[0]["obs"]))
    k, episodes = 1, 0
    for a in actions:
        obs, reward, term, trunc, _ = env.step(a)
        want = lines[k]
        k += 1
        np.testing.assert_array_equal(obs, np.float32(want["obs"]))
        assert reward == want["reward"]
        assert (term, trunc) == (want["terminated"], want["truncated"])
        if term or trunc:
            episodes += 1
            obs, _ = env.reset()
            np.testing.assert_array_equal(obs, np.float32(lines[k]["reset_obs"]))
            k += 1
    assert k == len(lines)
    if channel == "a2g":
        assert episodes >= 2, "the sequence must cross episode ends to check the resets"


def test_seeding_is_reproducible_and_streams_differ():
    a, b = MissionEnv(seed=9), MissionEnv()
    oa, _ = a.reset()
    ob, _ = b.reset(seed=9)
    np.testing.assert_array_equal(oa, ob)
    oc, _ = a.reset()
    assert not np.array_equal(oa, oc), "the next episode has a new layout"
    fixed = MissionEnv(layouts="fixed")
    fixed.reset(seed=1)
    g1 = fixed.gus_enu_m()
    fixed.reset(seed=2)
    np.testing.assert_array_equal(g1, fixed.gus_enu_m())
    a.reset(seed=1)
    assert not np.array_equal(a.gus_enu_m(), g1), "a random layout is not the scenario's"


def test_vector_env_matches_n_single_envs():
    n, steps = 3, 450
    venv = MissionVectorEnv(n)
    ref = SyncVectorEnv([lambda: MissionEnv() for _ in range(n)],
                        autoreset_mode=AutoresetMode.SAME_STEP)
    o1, i1 = venv.reset(seed=11)
    o2, i2 = ref.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    for key in ("t_s", "gus_finished", "obs_spec_version"):
        np.testing.assert_array_equal(i1[key], i2[key])
    ends = 0
    for a in random_actions(steps * n, 3).reshape(steps, n, 4):
        r1 = venv.step(a)
        r2 = ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        for key in ("t_s", "_t_s", "gus_finished", "_gus_finished"):
            np.testing.assert_array_equal(r1[4][key], r2[4][key], err_msg=key)
        done = r1[2] | r1[3]
        ends += int(done.sum())
        assert ("final_obs" in r1[4]) == ("final_obs" in r2[4]) == bool(done.any())
        if done.any():
            np.testing.assert_array_equal(r1[4]["_final_obs"], r2[4]["_final_obs"])
            np.testing.assert_array_equal(r1[4]["_final_info"], r2[4]["_final_info"])
            for k in np.flatnonzero(done):
                np.testing.assert_array_equal(r1[4]["final_obs"][k], r2[4]["final_obs"][k])
                for key in ("t_s", "gus_finished", "is_success"):
                    assert r1[4]["final_info"][key][k] == r2[4]["final_info"][key][k], key
    assert ends >= n, "every environment must have ended an episode and restarted"


def test_default_models_are_found_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # The command line's search path: the shipped CKM by its relative name, from anywhere.
    env = MissionEnv(channel="ckm", ckm="models/pretrained/ckm_kd_compact.onnx", seed=1)
    assert env.channel.startswith("ckm")
    assert MissionEnv(seed=2).reset()[0].shape == (146,)


def test_unseeded_environments_draw_their_own_streams():
    a, b = MissionEnv(), MissionEnv()
    assert not np.array_equal(a.reset()[0], b.reset()[0])


def test_render_draws_the_top_view():
    env = MissionEnv(render_mode="rgb_array", layouts="fixed")
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    for _ in range(20):
        env.step(np.array([1.0, 0.2, 0.0, 1.0]))
    later = env.render()
    assert (first != later).any(), "the path appears as the UAV flies"
    assert MissionEnv().render() is None


def test_bad_arguments_raise_clear_python_errors():
    with pytest.raises(ValueError, match=r"unknown channel \"radio\".*a2g, truth, ckm"):
        MissionEnv(channel="radio")
    with pytest.raises(FileNotFoundError, match="no/such.toml"):
        MissionEnv(scenario="no/such.toml")
    with pytest.raises(FileNotFoundError, match="missing.onnx not found; looked in"):
        MissionEnv(channel="ckm", ckm="missing.onnx")
    with pytest.raises(ValueError, match="only channel=\"ckm\""):
        MissionEnv(channel="a2g", ckm="x.onnx")
    with pytest.raises(ValueError, match="unknown layouts"):
        MissionEnv(layouts="grid")
    with pytest.raises(ValueError, match=r"gus=\(0, 3\)"):
        MissionEnv(gus=(0, 3))
    with pytest.raises(ValueError, match="model_error_db"):
        MissionEnv(model_error_db=float("nan"))
    with pytest.raises(ValueError, match="seed=-1"):
        MissionEnv().reset(seed=-1)
    with pytest.raises(ValueError, match="seed=18446744073709551616"):
        MissionEnv(seed=2**64)
    with pytest.raises(TypeError, match=r"gus=5: expected a \(min, max\) pair"):
        MissionEnv(gus=5)
    with pytest.raises(TypeError, match="seed must be an int"):
        MissionEnv(seed=1.5)
    env = MissionEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match=r"action\[1\] is NaN"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        MissionVectorEnv(2).step(np.zeros((3, 4)))
    venv = MissionVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 4)))
    venv.reset()
    with pytest.raises(ValueError, match=r"actions\[1\]\[0\] is inf"):
        venv.step(np.array([[0.0] * 4, [np.inf, 0, 0, 0]]))
    with pytest.raises(ValueError, match="num_envs=0"):
        MissionVectorEnv(0)
    with pytest.raises(ValueError, match="consecutive"):
        MissionVectorEnv(2).reset(seed=[1, 5])
    # The interpreter is fine and the environment still steps.
    obs, *_ = env.step(np.zeros(4))
    assert obs.shape == (146,)


def test_stepping_a_finished_episode_is_refused():
    env = MissionEnv(seed=1)
    env.reset()
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.array([1.0, 0.3, 0.0, 1.0]))
        done = term or trunc
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(np.zeros(4))


def test_every_observation_lies_in_the_declared_finite_box():
    env = ckmpilot.MissionEnv(seed=5)
    space = env.observation_space
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert (space.low < space.high).all()
    rng = np.random.default_rng(5)
    obs, _ = env.reset(seed=5)
    for _ in range(300):
        assert space.contains(obs), np.flatnonzero((obs < space.low) | (obs > space.high))
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        if terminated or truncated:
            obs, _ = env.reset()
    venv = ckmpilot.MissionVectorEnv(num_envs=2, seed=5)
    assert venv.single_observation_space == space
