"""Writes the policy card beside an ONNX policy trained in Python, so ``ckmpilot fly --policy``
and ``ckmpilot plan --planner policy`` fly it (the contract: docs/policy-contract.md).

    python -m ckmpilot.card policy.onnx [--scenario S.toml] [--channel a2g] [--producer NAME]
        [--seed N] [--hidden 64,64] [--params N] [--global-steps N] [--config cfg.json]

writes ``policy.json`` beside ``policy.onnx`` and checks the pair loads as the agent loads it.
"""

import argparse
import json
import sys

import numpy as np

from . import policy_action, write_policy_card
from .env import MissionEnv


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m ckmpilot.card", description=__doc__.split("\n")[0])
    p.add_argument("onnx", help="the exported policy: input 'obs' [batch, N] -> 'action' [batch, 4]")
    p.add_argument("--scenario", help="scenario TOML it was trained on (default: the paper's)")
    p.add_argument("--channel", default="a2g",
                   help="planning channel it was trained with, as the card records it "
                        "(a2g, truth, ckm:<file>)")
    p.add_argument("--producer", default="python", help="what trained it (e.g. 'sb3 2.4 PPO')")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hidden", default="", help="hidden layer widths, comma separated")
    p.add_argument("--params", type=int, default=0, help="number of parameters")
    p.add_argument("--global-steps", type=int, default=0, help="environment steps trained")
    p.add_argument("--updates", type=int, default=0)
    p.add_argument("--train-time-s", type=float, default=0.0)
    p.add_argument("--config", help="JSON file with the training settings, kept in the card")
    p.add_argument("--target", default="nearest", choices=["nearest", "tour", "home-last", "stops"],
                   help="the environment's target rule it was trained with (MissionEnv(target=...))")
    a = p.parse_args(argv)
    config = json.load(open(a.config)) if a.config else {}
    hidden = [int(h) for h in a.hidden.split(",") if h.strip()]
    path = write_policy_card(a.onnx, scenario=a.scenario, channel=a.channel,
                             producer=a.producer, seed=a.seed, hidden=hidden, params=a.params,
                             global_steps=a.global_steps, updates=a.updates,
                             train_time_s=a.train_time_s, config=config, target=a.target)
    # Load it as the agent does and run it once on a real observation.
    obs, _ = MissionEnv(scenario=a.scenario, layouts="fixed", target=a.target).reset(seed=0)
    act = policy_action(a.onnx, obs, scenario=a.scenario)
    if act.shape != (4,) or not np.all(np.isfinite(act)):
        sys.exit(f"{a.onnx}: the policy gave {act} for a valid observation")
    print(f"wrote {path}; the policy loads and acts ({', '.join(f'{x:+.3f}' for x in act)})")


if __name__ == "__main__":
    main()
