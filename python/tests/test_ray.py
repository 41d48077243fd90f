"""The Ray evaluation example on a local cluster gives exactly the serial loop's numbers."""

import sys
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import ray_evaluate  # noqa: E402

# The workers cannot import the example by name: send its functions by value, as when it runs
# as a script.
ray.cloudpickle.register_pickle_by_value(ray_evaluate)


def test_ray_local_cluster_evaluation_equals_the_serial_loop():
    methods = [ray_evaluate.parse_method("heuristic:a2g"),
               ray_evaluate.parse_method("closed-tour:truth")]
    ray.init(num_cpus=2, runtime_env=ray_evaluate.RUNTIME_ENV, include_dashboard=False,
             log_to_driver=False)
    try:
        parallel = ray_evaluate.evaluate(methods, 3, seed=2026)
    finally:
        ray.shutdown()
    serial = ray_evaluate.evaluate(methods, 3, seed=2026, parallel=False)
    assert parallel == serial
    assert len(serial) == 6 and all(r["success"] for r in serial)
    assert len({r["mission_time_s"] for r in serial}) > 1, "different layouts, different missions"
    assert "| heuristic:a2g | 3/3 |" in ray_evaluate.table(serial)
