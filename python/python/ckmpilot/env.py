"""The gymnasium environments over the Rust core.

``MissionEnv`` is the Rust trainer's environment (``ckmpilot-train train-policy``): the same
observation (``planner::obs``, its version in ``info["obs_spec_version"]`` and
``ckmpilot.OBS_SPEC_VERSION``), the same action reading (4 numbers in [-1, 1]: speed, heading change,
pitch, transmit power; see docs/policy-contract.md), the same reward, termination (every payload
delivered; the way home is charged its shortest time, as the onboard controller flies it) and
truncation (T_max), the same model error on the planning channel. Seeded ``seed``, its episodes
are those of environment 0 of a Rust training run seeded ``seed``.

``MissionVectorEnv`` steps N of them in Rust in one call with the GIL released; a finished one
starts its next episode in the same step (``AutoresetMode.SAME_STEP``: the state it reached is
in ``infos["final_obs"]``), and ``reset(seed=s)`` seeds environment k with ``s + k``, as
``gymnasium.vector.SyncVectorEnv`` does.
"""

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native

ENV_ID = "ckmpilot/Mission-v0"


def _spaces(dim):
    obs = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
    return obs, act


def _seed(seed):
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int or None, not {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed {seed} is negative: seeds are integers >= 0")
    return int(seed)


def _str_or_none(x, what):
    if x is None:
        return None
    if not isinstance(x, (str, bytes)) and not hasattr(x, "__fspath__"):
        raise TypeError(f"{what} must be a path or None, not {type(x).__name__}")
    return str(x)


def _gus(gus):
    if gus is None:
        return None
    lo, hi = gus
    return int(lo), int(hi)


class MissionEnv(gymnasium.Env):
    """One mission: a UAV base station delivering a payload to every ground user and flying home.

    Args:
        scenario: a scenario TOML file (``ckmpilot plan`` writes one), or None for the paper's.
        channel: the planning channel the observation comes from: "a2g", "truth" or "ckm".
        ckm: the CKM ONNX file for channel "ckm" (default: the shipped KD-CKM).
        layouts: "random" (a new GU layout each episode) or "fixed" (the scenario's own).
        seed: the layout and model-error stream before any ``reset(seed=...)``.
        model_error_db: the planning channel's error in training (the trainer's 6 dB); 0: none.
        gus: (min, max) GUs per random layout (default: the scenario's count).
        render_mode: None or "rgb_array" (the top view).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, scenario=None, channel="a2g", ckm=None, layouts="random", seed=0,
                 model_error_db=6.0, gus=None, render_mode=None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self._core = _native.Env(_str_or_none(scenario, "scenario"), channel,
                                 _str_or_none(ckm, "ckm"), layouts, _seed(seed) or 0,
                                 float(model_error_db), _gus(gus))
        self.observation_space, self.action_space = _spaces(self._core.obs_dim)
        self.render_mode = render_mode
        self.obs_names = tuple(self._core.obs_names)

    def reset(self, *, seed=None, options=None):
        seed = _seed(seed)
        super().reset(seed=seed)
        obs, info = self._core.reset(seed)
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"action has shape {a.shape}, expected (4,): speed, heading, pitch, "
                             "tx_power in [-1, 1]")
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
    """``num_envs`` missions stepped together in Rust (same arguments as ``MissionEnv``)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs, scenario=None, channel="a2g", ckm=None, layouts="random",
                 seed=0, model_error_db=6.0, gus=None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, not {type(num_envs).__name__}")
        self._core = _native.VecEnv(int(num_envs), _str_or_none(scenario, "scenario"), channel,
                                    _str_or_none(ckm, "ckm"), layouts, _seed(seed) or 0,
                                    float(model_error_db), _gus(gus))
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self._core.obs_dim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed=None, options=None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise TypeError("seed must be an int (environment k gets seed + k) or None")
        obs = self._core.reset(_seed(seed))
        return obs, {}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 4):
            raise ValueError(f"actions have shape {a.shape}, expected ({self.num_envs}, 4): one "
                             "row per environment")
        obs, rewards, terminated, truncated, final_obs = self._core.step(a)
        infos = {}
        done = terminated | truncated
        if done.any():
            fin = np.full(self.num_envs, None, dtype=object)
            for k in np.flatnonzero(done):
                fin[k] = final_obs[k]
            infos = {"final_obs": fin, "_final_obs": done.copy()}
        return obs, rewards, terminated, truncated, infos


def register():
    """Registers ``ckmpilot/Mission-v0`` (``gymnasium.make`` / ``make_vec``) once."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="ckmpilot.env:MissionEnv",
                           vector_entry_point="ckmpilot.env:MissionVectorEnv")
