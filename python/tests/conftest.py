"""Where the tests find the project's binaries (`ckmpilot`, `ckmpilot-train`): the folder in
CKMPILOT_BIN_DIR (scripts/check.sh sets it to the test build's), else the first cargo target
folder of the checkout that holds them."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bin_dir():
    env = os.environ.get("CKMPILOT_BIN_DIR")
    if env:
        return Path(env)
    for d in ("target/check/debug", "target/debug", "target/release"):
        p = ROOT / d
        if (p / "ckmpilot").exists() and (p / "ckmpilot-train").exists():
            return p
    pytest.skip("no ckmpilot binaries built (cargo build, or set CKMPILOT_BIN_DIR)")


@pytest.fixture(scope="session")
def bins():
    d = _bin_dir()

    def run(name, *args, cwd=None, ok_codes=(0,)):
        p = subprocess.run([str(d / name), *map(str, args)], capture_output=True, text=True,
                           cwd=cwd, timeout=600)
        if p.returncode not in ok_codes:
            raise AssertionError(f"{name} {' '.join(map(str, args))} failed:\n{p.stderr}")
        return p.stdout
    return run
