"""The gymnasium environments over the Rust core.

``MissionEnv`` is the Rust trainer's environment (``ckmpilot-train train-policy``): the same
observation (``planner::obs``, its version in ``info["obs_spec_version"]``: 2 with the default
nearest-GU target, 3 with ``target="tour"``, 4 with ``target="home-last"``, 5 =
``ckmpilot.OBS_SPEC_VERSION`` with ``target="stops"``), the same action reading (4 numbers in [-1, 1]: speed, heading change,
pitch, transmit power; see docs/policy-contract.md), the same reward, termination (every payload
delivered; the way home is charged its shortest time, as the onboard controller flies it) and
truncation (T_max), the same model error on the planning channel. Seeded ``seed``, its episodes
are those of environment 0 of a Rust training run seeded ``seed``.

``MissionVectorEnv`` steps N of them in Rust in one call with the GIL released; a finished one
starts its next episode in the same step (``AutoresetMode.SAME_STEP``: the state it reached is
in ``infos["final_obs"]``), and ``reset(seed=s)`` seeds environment k with ``s + k``, as
``gymnasium.vector.SyncVectorEnv`` does.
"""

import os

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native

ENV_ID = "ckmpilot/Mission-v0"


ACTION_DIM = _native.ACTION_DIM
# The trainer's default model error (dB) with the A2G model or the truth, and with a CKM.
TRAINING_SIGMA_DB = _native.TRAINING_SIGMA_DB
TRAINING_SIGMA_CKM_DB = _native.TRAINING_SIGMA_CKM_DB


def _spaces(bounds):
    """The observation space from the core's per-feature (low, high) lists, and the action space."""
    low, high = (np.asarray(b, dtype=np.float32) for b in bounds)
    obs = spaces.Box(low, high, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
    return obs, act


def _int(x, what, lo=0, hi=2**64 - 1):
    """``x`` as an int in [lo, hi], or a ValueError/TypeError naming ``what``."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise TypeError(f"{what} must be an int, not {type(x).__name__}")
    if not lo <= x <= hi:
        raise ValueError(f"{what}={x}: expected an integer from {lo} to {hi}")
    return int(x)


def _seed(seed):
    return None if seed is None else _int(seed, "seed")


def _entropy_seed():
    """A fresh seed from the OS (gymnasium's rule for an environment not seeded)."""
    return int(np.random.SeedSequence().entropy) % 2**64


def _path_or_none(x, what):
    if x is None:
        return None
    if not isinstance(x, (str, bytes)) and not hasattr(x, "__fspath__"):
        raise TypeError(f"{what} must be a path or None, not {type(x).__name__}")
    return os.fsdecode(x)


def _gus(gus):
    if gus is None:
        return None
    try:
        lo, hi = gus
    except (TypeError, ValueError):
        raise TypeError(f"gus={gus!r}: expected a (min, max) pair of GU counts") from None
    return _int(lo, "gus[0]"), _int(hi, "gus[1]")


def _core_args(scenario, channel, ckm, layouts, seed, model_error_db, gus, target):
    if not all(isinstance(v, str) for v in (channel, layouts, target)):
        raise TypeError("channel, layouts and target are names (str)")
    seed = _entropy_seed() if seed is None else _int(seed, "seed")
    return (_path_or_none(scenario, "scenario"), channel, _path_or_none(ckm, "ckm"), layouts,
            seed, None if model_error_db is None else float(model_error_db), _gus(gus), target)


class MissionEnv(gymnasium.Env):
    """One mission: a UAV base station delivering a payload to every ground user and flying home.

    Args:
        scenario: a scenario TOML file (``ckmpilot plan`` writes one), or None for the paper's.
        channel: the planning channel the observation comes from: "a2g", "truth" or "ckm".
        ckm: the CKM ONNX file for channel "ckm" (default: the shipped KD-CKM).
        layouts: "random" (a new GU layout each episode) or "fixed" (the scenario's own).
        seed: the layout and model-error stream before any ``reset(seed=...)`` (None: from the
            OS, as gymnasium does for an unseeded environment).
        model_error_db: the planning channel's error in training, dB; 0: none; None: the
            trainer's for the channel (TRAINING_SIGMA_CKM_DB = 3 with a CKM, TRAINING_SIGMA_DB = 6
            otherwise).
        gus: (min, max) GUs per random layout (default: the scenario's count).
        target: what the observation's target features describe (and the shaping leads to):
            "nearest" (the nearest unfinished GU, observation version 2), "tour" (the first
            unfinished GU of the closed tour through the GUs planned at each reset, version 3),
            "home-last" (the nearest, and with at most 3 GUs unfinished the first of the
            shortest path through them back to the start, version 4) or "stops" (the closed
            tour's next stop, planned at each reset with the planning channel, version 5; about
            0.2 s a reset with a CKM), as ``ckmpilot-train train-policy --target``.
        render_mode: None or "rgb_array" (the top view).
    """

    # One step is dt = 1 s of mission time on the paper scenario.
    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(self, scenario=None, channel="a2g", ckm=None, layouts="random", seed=None,
                 model_error_db=None, gus=None, render_mode=None, target="nearest"):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self._core = _native.Env(*_core_args(scenario, channel, ckm, layouts, seed,
                                             model_error_db, gus, target))
        self.observation_space, self.action_space = _spaces(self._core.obs_bounds)
        self.render_mode = render_mode
        self.obs_names = tuple(self._core.obs_names)

    def reset(self, *, seed=None, options=None):
        seed = _seed(seed)
        super().reset(seed=seed)
        obs, info = self._core.reset(seed)
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action has shape {a.shape}, expected ({ACTION_DIM},): speed, "
                             "heading, pitch, tx_power in [-1, 1]")
        return self._core.step(np.ascontiguousarray(a))

    def render(self):
        if self.render_mode == "rgb_array":
            return self._core.render()
        return None

    @property
    def channel(self):
        """The planning channel's name (a2g, the ground truth's, or the CKM's)."""
        return self._core.channel

    def gus_enu_m(self):
        """This episode's GU positions, ENU m (n x 3)."""
        return self._core.gus_enu_m()

    def mission(self):
        """The mission constants (dt_s, t_max_s, v_max_mps, ...), as a policy card records them."""
        return self._core.mission()


class MissionVectorEnv(VectorEnv):
    """``num_envs`` missions stepped together in Rust (same arguments as ``MissionEnv``).

    Infos as ``SyncVectorEnv(..., autoreset_mode=SAME_STEP)`` gives them for these keys:
    ``t_s``, ``gus_finished``, ``obs_spec_version`` per environment (a restarted one's from its
    new episode), and for the environments whose episode ended this step ``final_obs`` and
    ``final_info`` (``t_s``, ``gus_finished``, ``is_success``), each with its ``_key`` mask.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs, scenario=None, channel="a2g", ckm=None, layouts="random",
                 seed=None, model_error_db=None, gus=None, target="nearest"):
        n = _int(num_envs, "num_envs", lo=1, hi=100_000)
        self._core = _native.VecEnv(n, *_core_args(scenario, channel, ckm, layouts, seed,
                                                   model_error_db, gus, target))
        self.num_envs = n
        self.single_observation_space, self.single_action_space = _spaces(self._core.obs_bounds)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def _now(self, info):
        n = self.num_envs
        every = np.ones(n, dtype=bool)
        return {"t_s": info["t_s"], "_t_s": every, "gus_finished": info["gus_finished"],
                "_gus_finished": every.copy(),
                "obs_spec_version": np.full(n, self._core.obs_spec_version),
                "_obs_spec_version": every.copy()}

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs or any(
                    _int(s, "seed") != _int(seed[0], "seed") + k for k, s in enumerate(seed)):
                raise ValueError("seed as a list must be consecutive, [s, s + 1, ...]: "
                                 "environment k is seeded s + k")
            seed = seed[0]
        seed = _seed(seed)
        super().reset(seed=seed)
        obs = self._core.reset(seed)
        return obs, self._now(self._core.info())

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"actions have shape {a.shape}, expected ({self.num_envs}, "
                             f"{ACTION_DIM}): one row per environment")
        obs, rewards, terminated, truncated, final_obs, info = self._core.step(a)
        infos = self._now(info)
        done = terminated | truncated
        if done.any():
            fin = np.full(self.num_envs, None, dtype=object)
            for k in np.flatnonzero(done):
                fin[k] = final_obs[k]
            infos["final_obs"], infos["_final_obs"] = fin, done.copy()
            infos["final_info"] = {
                "t_s": np.where(done, info["final_t_s"], 0.0), "_t_s": done.copy(),
                "gus_finished": info["final_gus_finished"], "_gus_finished": done.copy(),
                "is_success": terminated.copy(), "_is_success": done.copy()}
            infos["_final_info"] = done.copy()
        return obs, rewards, terminated, truncated, infos


def register():
    """Registers ``ckmpilot/Mission-v0`` (``gymnasium.make`` / ``make_vec``) once."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="ckmpilot.env:MissionEnv",
                           vector_entry_point="ckmpilot.env:MissionVectorEnv")
