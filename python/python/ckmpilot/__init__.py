"""ckmpilot from Python: the UAV mission environment for air-to-ground communication with a
channel knowledge map, its planners and its ground-truth scoring, from the Rust core.

- ``MissionEnv`` / ``MissionVectorEnv``: the gymnasium environments (registered as
  ``ckmpilot/Mission-v0``), the Rust trainer's environment step for step.
- ``plan``: a planner's dry run, scored as ``ckmpilot plan --engine mdp`` scores it.
- ``evaluate``: any trajectory (a Python planner's) scored the same way.
- ``policy_card`` / ``write_policy_card``: the card an ONNX policy trained in Python needs to fly
  with ``ckmpilot fly --policy`` (the contract: docs/policy-contract.md).
"""

import json
import os
from pathlib import Path

import numpy as np

from . import _native
from .env import MissionEnv, MissionVectorEnv, _int, register

OBS_SPEC_VERSION = _native.OBS_SPEC_VERSION
ACTION_NAMES = tuple(_native.ACTION_NAMES)

__all__ = ["MissionEnv", "MissionVectorEnv", "plan", "evaluate", "held_out_layouts", "policy_card",
           "write_policy_card", "policy_action", "scenario_toml", "OBS_SPEC_VERSION",
           "ACTION_NAMES", "EVAL_LAYOUT_SEED"]


def _path(p):
    return None if p is None else os.fsdecode(p)


EVAL_LAYOUT_SEED = _native.EVAL_LAYOUT_SEED


def _layout(layout):
    if layout is None:
        return None
    return _int(layout, "layout", hi=_native.MAX_LAYOUTS - 1)


def plan(scenario=None, planner=None, channel="a2g", ckm=None, policy=None, layout=None,
         layout_seed=EVAL_LAYOUT_SEED):
    """Plans ``scenario``'s mission (a scenario TOML file; None: the paper's) with ``planner``
    (heuristic, closed-tour, los-BCD, los-BCD-loose, policy; None: the policy if ``policy`` is
    given, else the heuristic, as on the command line) planning over ``channel`` (a2g,
    truth, ckm; ``ckm``: the CKM file, default the shipped one; ``policy``: the ONNX policy),
    flies it with the ground truth deciding delivery and returns the summary dict that
    ``ckmpilot plan --engine mdp --json`` prints. ``layout=k``: the GUs of held-out layout k
    (seeded ``layout_seed``; ``ckmpilot-train eval-policy`` flies the same ones) instead of the
    scenario's."""
    return json.loads(_native.plan(_path(scenario), planner, channel, _path(ckm), _path(policy),
                                   _layout(layout), _int(layout_seed, "layout_seed")))


def evaluate(points, scenario=None, planner="python", planning_channel="unknown", layout=None,
             layout_seed=EVAL_LAYOUT_SEED):
    """Scores a trajectory under the ground truth and returns the summary dict ``ckmpilot plan``
    writes. ``points``: T x 5, one row per step of the mission's dt starting at t = dt:
    t_s, x_enu_m, y_enu_m, z_enu_m, tx_power_dbm (ENU metres from the scenario's origin).
    ``layout``: as in ``plan``."""
    a = np.ascontiguousarray(points, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"points have {a.ndim} dimensions, expected T x 5")
    return json.loads(_native.evaluate(a, _path(scenario), planner, planning_channel,
                                       _layout(layout), _int(layout_seed, "layout_seed")))


def held_out_layouts(n, scenario=None, seed=EVAL_LAYOUT_SEED):
    """The GU positions (ENU m) of held-out evaluation layouts 0..n-1, an n_gus x 3 array each."""
    n = _int(n, "n", hi=_native.MAX_LAYOUTS)
    return [np.array(g) for g in _native.held_out_layouts(n, _path(scenario), _int(seed, "seed"))]


def policy_card(scenario=None, channel="a2g", producer="python", seed=0, hidden=(), params=0,
                global_steps=0, updates=0, train_time_s=0.0, config=None, obs_mean=None,
                obs_var=None, obs_eps=0.0, obs_clip=None, target="nearest"):
    """The policy card (a dict) for a policy trained on ``scenario``'s mission with this
    package's environment: observation layout, action reading and mission constants from the
    Rust core; the rest (producer, seed, sizes, the training config, the normalisation the graph
    holds) is your record. ``target``: the environment's target rule the policy was trained
    with ("nearest", "tour", "home-last" or "stops"), which fixes the observation version the card records."""
    return json.loads(_native.policy_card(
        _path(scenario), channel, producer, _int(seed, "seed"),
        [_int(h, "hidden[]", lo=1, hi=2**32) for h in hidden], _int(params, "params"),
        _int(global_steps, "global_steps"), _int(updates, "updates"), float(train_time_s),
        json.dumps(config or {}),
        None if obs_mean is None else [float(x) for x in obs_mean],
        None if obs_var is None else [float(x) for x in obs_var], float(obs_eps),
        None if obs_clip is None else float(obs_clip), str(target)))


def write_policy_card(onnx, **kwargs):
    """Writes ``policy_card(**kwargs)`` beside the ONNX file (``model.onnx`` -> ``model.json``,
    where ``ckmpilot fly --policy`` looks for it); returns the card's path."""
    onnx = Path(onnx)
    if onnx.suffix != ".onnx":
        # A .json policy is an ensemble (or a card): its card path is itself, which this would
        # overwrite.
        raise ValueError(f"policy file {onnx}: a card is written beside an exported .onnx policy")
    if not onnx.exists():
        raise FileNotFoundError(f"policy file {onnx} not found")
    card = Path(_native.card_path(str(onnx)))
    card.write_text(json.dumps(policy_card(**kwargs), indent=2) + "\n")
    return card


def policy_action(onnx, obs, scenario=None):
    """The action the exported policy gives for the raw observation ``obs``, run by tract exactly
    as ``ckmpilot fly`` runs it (the card is checked against the scenario first). ``onnx`` may
    also be an ensemble ``.json`` of exported policies (their mean action)."""
    o = np.ascontiguousarray(obs, dtype=np.float32)
    if o.ndim != 1:
        raise ValueError(f"obs has shape {o.shape}, expected one observation (a 1-D array)")
    return np.array(_native.policy_action(os.fsdecode(onnx), o, _path(scenario)))


def scenario_toml(scenario=None):
    """The resolved scenario (the paper's if None) as TOML text."""
    return _native.scenario_toml(_path(scenario))


register()
