"""Environment steps per second from Python: ``MissionEnv.step`` one at a time and
``MissionVectorEnv.step`` over N environments per call, with the A2G and the CKM planning
channels; compare with ``ckmpilot-train bench`` (the same environment stepped from Rust).

    python examples/bench_env.py [--seconds 3] [--envs 16] [--channels a2g,ckm]

Build the package in release (``pip install ./python``) before measuring.
"""

import argparse
import time

import numpy as np

import ckmpilot


def single(channel, seconds):
    env = ckmpilot.MissionEnv(channel=channel, seed=1)
    env.reset()
    acts = np.random.default_rng(0).uniform(-1, 1, (4096, 4))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in acts[:256]:
            _, _, term, trunc, _ = env.step(a)
            n += 1
            if term or trunc:
                env.reset()
    return n / (time.perf_counter() - t0)


def vector(channel, envs, seconds):
    venv = ckmpilot.MissionVectorEnv(envs, channel=channel, seed=1)
    venv.reset()
    acts = np.random.default_rng(0).uniform(-1, 1, (64, envs, 4))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in acts:
            venv.step(a)
            n += envs
    return n / (time.perf_counter() - t0)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--channels", default="a2g,ckm")
    a = p.parse_args()
    print("| channel | MissionEnv.step (steps/s) | MissionVectorEnv.step, "
          f"{a.envs} envs (steps/s) |")
    print("|---|---|---|")
    for ch in a.channels.split(","):
        print(f"| {ch} | {single(ch, a.seconds):,.0f} | {vector(ch, a.envs, a.seconds):,.0f} |")


if __name__ == "__main__":
    main()
