"""Train PPO on ``ckmpilot/Mission-v0`` with Ray RLlib (new API stack, torch), then export the
deterministic policy to ONNX with its card, so ``ckmpilot fly --policy`` flies it.

    pip install "ray[rllib]" torch onnx
    python examples/rllib_ppo.py --channel a2g --iterations 200 --out out/rllib
    python examples/rllib_ppo.py --tune --seeds 1 2 3        # a seed sweep with Ray Tune

The settings follow the Rust trainer's defaults (``ckmpilot-train train-policy``: CleanRL's
continuous PPO, 2048 steps per update, minibatches of 64, 10 epochs, tanh 64-64 networks), so the
two can be compared. On a cluster, start Ray there and set ``RAY_ADDRESS`` (see ray_evaluate.py);
``--env-runners`` sets how many processes collect experience.

This example is documented but not run by the test suite: it needs torch, which the project's CI
does not install.
"""

import argparse
import itertools
import json
from pathlib import Path

import gymnasium

import ray
from ray import tune
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
from ray.tune.registry import register_env

import ckmpilot

ENV = "ckmpilot-mission"


class SpreadSeeds(gymnasium.Wrapper):
    """RLlib resets sub-environment i of env runner w with ``seed + w + i``, so runners (and
    the trials of a seed sweep) would share streams: mix the runner, the environment's number in
    this process and the trial's seed into one seed per environment instead."""

    def __init__(self, env, offset):
        super().__init__(env)
        self.offset = offset

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            seed = (seed * 1_000_003 + self.offset) % 2**63
        return self.env.reset(seed=seed, options=options)


_made = itertools.count()


def make_env(cfg):
    offset = 10_007 * cfg.worker_index + next(_made)
    env = ckmpilot.MissionEnv(channel=cfg.get("channel", "a2g"), ckm=cfg.get("ckm"),
                              seed=int(cfg.get("seed", 0)) * 1_000_003 + offset)
    return SpreadSeeds(env, offset)


def config(channel, ckm, seed, env_runners):
    return (
        PPOConfig()
        .environment(ENV, env_config={"channel": channel, "ckm": ckm, "seed": seed})
        .env_runners(num_env_runners=env_runners, num_envs_per_env_runner=8,
                     rollout_fragment_length=128)
        .training(lr=3e-4, gamma=0.99, lambda_=0.95, clip_param=0.2, vf_clip_param=10.0,
                  entropy_coeff=0.0, vf_loss_coeff=0.5, grad_clip=0.5,
                  train_batch_size_per_learner=2048, minibatch_size=64, num_epochs=10)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[64, 64],
                                                   fcnet_activation="tanh"))
        .debugging(seed=seed)
    )


def export(algo, out, channel, seed, steps, settings):
    """The deterministic policy (the Gaussian's mean, clipped to [-1, 1]) as ONNX + its card."""
    import torch

    module = algo.get_module()

    class Deterministic(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, obs):
            mean = self.m.forward_inference({"obs": obs})["action_dist_inputs"][:, :4]
            return torch.clamp(mean, -1.0, 1.0)

    dim = ckmpilot.MissionEnv().observation_space.shape[0]
    out.mkdir(parents=True, exist_ok=True)
    path = out / "policy.onnx"
    # The TorchScript exporter (no onnxscript needed), opset 17: what tract runs.
    torch.onnx.export(Deterministic(module).eval(), torch.zeros(1, dim), str(path),
                      input_names=["obs"], output_names=["action"], opset_version=17,
                      dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}}, dynamo=False)
    n_params = sum(p.numel() for p in module.parameters())
    ckmpilot.write_policy_card(path, channel=channel, producer=f"ray-rllib {ray.__version__} PPO",
                               seed=seed, hidden=[64, 64], params=n_params, global_steps=int(steps),
                               config=settings)
    return path


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--channel", default="a2g", choices=["a2g", "truth", "ckm"])
    p.add_argument("--ckm", help="CKM ONNX for --channel ckm (default: the shipped one)")
    p.add_argument("--iterations", type=int, default=200, help="PPO updates of 2048 steps")
    p.add_argument("--env-runners", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--tune", action="store_true", help="a Ray Tune grid over --seeds")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--out", type=Path, default=Path("out/rllib"))
    a = p.parse_args()
    ray.init(runtime_env={"env_vars": {"RAYON_NUM_THREADS": "1"}})
    register_env(ENV, make_env)
    if a.tune:
        cfg = config(a.channel, a.ckm, a.seeds[0], a.env_runners)
        cfg = cfg.debugging(seed=tune.grid_search(a.seeds))
        results = tune.Tuner("PPO", param_space=cfg, run_config=tune.RunConfig(
            stop={"training_iteration": a.iterations}, storage_path=str(a.out.resolve()))).fit()
        for r in results:
            print(r.config["seed"], r.metrics["env_runners"]["episode_return_mean"])
        return
    algo = config(a.channel, a.ckm, a.seed, a.env_runners).build_algo()
    steps = 0
    for i in range(a.iterations):
        r = algo.train()
        runners = r.get("env_runners", {})
        steps = r.get("num_env_steps_sampled_lifetime",
                      runners.get("num_env_steps_sampled_lifetime", steps))
        print(f"update {i + 1}: {steps} steps, mean return "
              f"{runners.get('episode_return_mean', float('nan')):.2f}")
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()}
    path = export(algo, a.out, a.channel, a.seed, steps, settings)
    summary = ckmpilot.plan(planner="policy", policy=path, channel=a.channel)
    print(json.dumps({k: summary[k] for k in ("success", "mission_time_s")}))
    print(f"wrote {path}; fly it: ckmpilot plan --planner policy --policy {path}")


if __name__ == "__main__":
    main()
