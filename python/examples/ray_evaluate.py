"""Evaluate planners and policies on many held-out layouts in parallel with Ray: one
``ray.remote`` task per (method, layout), each a ``ckmpilot.plan`` dry run scored under the
ground truth, gathered into one table (mean ± std of the mission time over the layouts).

    python examples/ray_evaluate.py --layouts 20 \\
        --method heuristic:ckm --method closed-tour:ckm \\
        --method policy:ckm:models/pretrained/policy_ckm_ensemble.json

On this machine Ray starts a local cluster with ``--num-cpus`` workers; to use a real cluster,
start it (``ray start --head`` on one machine, ``ray start --address HEAD:6379`` on the others)
and run this with ``RAY_ADDRESS=HEAD:6379`` (or ``--address``). Every worker needs the ckmpilot
package installed (``pip install ./python`` on each machine, or a ``runtime_env``), and the
model files at the same paths. The layouts are those of ``ckmpilot-train eval-policy`` with the
same ``--seed``, so the table can be checked against ``models/pretrained/eval.md``.
"""

import argparse
import os
import statistics
import time

import ray

import ckmpilot

# Each task is one mission on one core; the Rust core's own thread pool would otherwise start one
# thread per core in every worker.
RUNTIME_ENV = {"env_vars": {"RAYON_NUM_THREADS": "1"}}


def parse_method(text):
    """``planner:channel[:policy.onnx]`` -> dict."""
    parts = text.split(":", 2)
    if len(parts) < 2:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected PLANNER:CHANNEL or policy:CHANNEL:FILE (.onnx, or an ensemble .json)")
    return {"label": text, "planner": parts[0], "channel": parts[1],
            "policy": parts[2] if len(parts) == 3 else None}


def fly(method, layout, seed, scenario=None):
    """One mission: the fields of the summary the table needs."""
    s = ckmpilot.plan(scenario, planner=method["planner"], channel=method["channel"],
                      policy=method["policy"], layout=layout, layout_seed=seed)
    return {"method": method["label"], "planner": s["planner"], "layout": layout,
            "success": s["success"], "mission_time_s": s["mission_time_s"],
            "lower_bound_s": s["lower_bound_s"]}


fly_remote = ray.remote(num_cpus=1)(fly)


def evaluate(methods, layouts, seed, scenario=None, parallel=True):
    """Every method on layouts 0..layouts-1: a list of rows (in a fixed order)."""
    jobs = [(m, k) for m in methods for k in range(layouts)]
    if parallel:
        return ray.get([fly_remote.remote(m, k, seed, scenario) for m, k in jobs])
    return [fly(m, k, seed, scenario) for m, k in jobs]


def table(rows):
    """Markdown: per method, success rate and mission time mean ± std over the layouts."""
    out = ["| method | success | mission time (s) | time / lower bound |", "|---|---|---|---|"]
    for name in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == name]
        ok = [r for r in mine if r["success"]]
        times = [r["mission_time_s"] for r in ok]
        ratio = [r["mission_time_s"] / r["lower_bound_s"] for r in ok]
        t = f"{statistics.mean(times):.1f} ± {statistics.stdev(times):.1f}" if len(times) > 1 \
            else (f"{times[0]:.1f}" if times else "–")
        q = f"{statistics.mean(ratio):.2f}" if ratio else "–"
        out.append(f"| {name} | {len(ok)}/{len(mine)} | {t} | {q} |")
    return "\n".join(out)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--method", action="append", type=parse_method,
                   help="PLANNER:CHANNEL or policy:CHANNEL:FILE (.onnx or ensemble .json; repeatable; default "
                        "heuristic:a2g and closed-tour:a2g)")
    p.add_argument("--layouts", type=int, default=20, help="held-out layouts per method")
    p.add_argument("--seed", type=int, default=ckmpilot.EVAL_LAYOUT_SEED,
                   help="seed of the held-out layouts (eval-policy's --seed)")
    p.add_argument("--scenario", help="scenario TOML (default: the paper's)")
    p.add_argument("--address", default=os.environ.get("RAY_ADDRESS"),
                   help="Ray cluster to join (default: RAY_ADDRESS, else a local one)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local cluster")
    p.add_argument("--serial", action="store_true",
                   help="also run the serial loop, check it gives the same rows, print both times")
    a = p.parse_args()
    methods = a.method or [parse_method("heuristic:a2g"), parse_method("closed-tour:a2g")]
    ray.init(address=a.address, num_cpus=None if a.address else a.num_cpus,
             runtime_env=RUNTIME_ENV, include_dashboard=False, log_to_driver=False)
    print(f"Ray: {ray.cluster_resources().get('CPU', 0):.0f} CPUs")
    t0 = time.time()
    rows = evaluate(methods, a.layouts, a.seed, a.scenario)
    t_ray = time.time() - t0
    print(table(rows))
    print(f"\n{len(rows)} missions in {t_ray:.1f} s with Ray")
    if a.serial:
        t0 = time.time()
        serial = evaluate(methods, a.layouts, a.seed, a.scenario, parallel=False)
        t_serial = time.time() - t0
        same = serial == rows
        print(f"serial loop: {t_serial:.1f} s (speed-up {t_serial / t_ray:.2f}x); "
              f"same rows: {same}")
        if not same:
            raise SystemExit("the Ray run and the serial loop disagree")


if __name__ == "__main__":
    main()
