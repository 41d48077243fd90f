#!/usr/bin/env python3
"""Interoperability check of an ONNX model written by ckmpilot-train.

1. `onnx.checker.check_model(full_check=True)` (structure, opset, shape inference);
2. runs the model in onnxruntime on the inputs in `--case` and compares with the outputs another
   runtime (tract, in the Rust test that calls this) produced for the same inputs.

The case file is JSON: {"inputs": {name: {"shape": [...], "data": [...]}, ...},
                        "outputs": {name: {"shape": [...], "data": [...]}}, "rtol": r, "atol": a}.
Exit code 0 when everything holds; otherwise 1, with the reason on stderr.
"""
import argparse
import json
import sys

import numpy as np
import onnx
import onnxruntime as ort


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", required=True)
    ap.add_argument("--case", required=True)
    args = ap.parse_args()

    model = onnx.load(args.model)
    onnx.checker.check_model(model, full_check=True)
    with open(args.case) as f:
        case = json.load(f)

    sess = ort.InferenceSession(args.model, providers=["CPUExecutionProvider"])
    declared = [i.name for i in sess.get_inputs()]
    if sorted(declared) != sorted(case["inputs"]):
        print(f"inputs differ: model {declared}, case {list(case['inputs'])}", file=sys.stderr)
        return 1
    feeds = {
        k: np.asarray(v["data"], dtype=np.float32).reshape(v["shape"])
        for k, v in case["inputs"].items()
    }
    names = list(case["outputs"])
    got = sess.run(names, feeds)
    worst = 0.0
    for name, g in zip(names, got):
        want = np.asarray(case["outputs"][name]["data"], dtype=np.float32).reshape(
            case["outputs"][name]["shape"]
        )
        if g.shape != want.shape:
            print(f"{name}: shape {g.shape} vs {want.shape}", file=sys.stderr)
            return 1
        err = np.abs(g.astype(np.float64) - want.astype(np.float64))
        tol = case["atol"] + case["rtol"] * np.abs(want.astype(np.float64))
        worst = max(worst, float(err.max(initial=0.0)))
        if np.any(err > tol):
            i = int(np.argmax(err - tol))
            print(
                f"{name}: onnxruntime and the other runtime differ by {err.flat[i]:.3e} at "
                f"{i} ({g.flat[i]} vs {want.flat[i]})",
                file=sys.stderr,
            )
            return 1
    meta = {p.key: p.value for p in model.metadata_props}
    print(
        json.dumps(
            {
                "check_model": "ok",
                "onnx": onnx.__version__,
                "onnxruntime": ort.__version__,
                "opset": [o.version for o in model.opset_import],
                "max_abs_diff": worst,
                "metadata_keys": sorted(meta),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
