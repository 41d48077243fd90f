#!/usr/bin/env bash
# The project's checks, in the order CI runs them: formatting, lints, the README's test command.
# Needs a Rust toolchain with rustfmt and clippy (added with rustup if missing) and python3 with
# venv; the interoperability tests' Python packages (scripts/requirements-interop.txt, pinned) are
# installed into .venv here, and the tests find it through CKMPILOT_PYTHON.
set -euo pipefail
cd "$(dirname "$0")/.."
t0=$(date +%s)
# Elapsed seconds since the start, printed at each phase so CI logs show where the time goes.
phase() { echo "== [$(( $(date +%s) - t0 )) s] $*"; }

for comp in rustfmt clippy; do
  if ! cargo "${comp/rustfmt/fmt}" --version >/dev/null 2>&1; then
    echo "== installing the $comp component"
    rustup component add "$comp"
  fi
done

phase "python venv for the interop tests (.venv, scripts/requirements-interop.txt)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r scripts/requirements-interop.txt \
  -r python/requirements-test.txt
export CKMPILOT_PYTHON="$PWD/.venv/bin/python"

phase "cargo fmt --check"
cargo fmt --all --check

phase "module layering: no import cycle, no non-test source file over 600 lines (scripts/module-deps.py)"
python3 scripts/module-deps.py

# Lint while building: clippy-driver is rustc plus clippy's lint passes, so making it the
# compiler of the workspace crates lints every target (what `cargo clippy --all-targets` checks)
# in the same build the tests use, and the dependencies are compiled once instead of once in
# check mode for clippy and again for the tests. `-D warnings` reaches only our crates: cargo caps
# the lints of dependencies. A target dir of its own keeps these artifacts (built with these
# flags) apart from plain `cargo build` ones.
export RUSTC_WORKSPACE_WRAPPER="$(command -v clippy-driver)"
export RUSTFLAGS="-D warnings"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target/check}"
# The Python extension module (python/) is built as maturin builds it: not linked to a libpython
# (the interpreter that loads it provides the symbols), so the tests below can load it.
export PYO3_BUILD_EXTENSION_MODULE=1
phase "clippy -D warnings + build of every target (cargo test --workspace --all-targets --no-run)"
cargo test --workspace --all-targets --no-run

# The same target set built as a build, not a test: it reuses every artifact above and adds what
# only a build makes, the Python extension module (python/, a cdylib), in seconds.
cargo build --workspace --all-targets

phase "cargo test --workspace (the README's test command)"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
set +e
cargo test --workspace 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e
# One closing line over every test binary (cargo prints one per binary, the last often a doc-test
# run with 0 tests).
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($i ~ /^passed;?$/) p += $(i-1); if ($i ~ /^failed;?$/) f += $(i-1) } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
if [ "$status" -ne 0 ]; then
  phase "done"
  exit "$status"
fi

# The Python package (python/). Its extension module is the one the workspace build above made
# (target/check/debug/lib_native.so, same flags and features): building it through maturin
# (`pip install ./python`) would resolve the dependencies' features for that one package and
# rebuild tract and the rest (~7 min here; so would `cargo build -p ckmpilot-py`). The package's metadata is checked by pip without a
# build; the module and python/python/ckmpilot go into a folder .venv sees through a .pth file.
phase "python package: metadata (pip --dry-run) and this build's extension module into .venv"
PATH="$PWD/.venv/bin:$PATH" .venv/bin/python -m pip install --quiet --disable-pip-version-check \
  --no-build-isolation --no-deps --dry-run ./python
.venv/bin/python -m pip uninstall --quiet --yes ckmpilot 2>/dev/null || true
pkg="$CARGO_TARGET_DIR/python-package"
rm -rf "$pkg" && mkdir -p "$pkg/ckmpilot"
cp python/python/ckmpilot/*.py "$pkg/ckmpilot/"
cp "$CARGO_TARGET_DIR/debug/lib_native.so" "$pkg/ckmpilot/_native.abi3.so"
site=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
echo "$pkg" > "$site/ckmpilot-check.pth"
phase "pytest python/tests"
set +e
CKMPILOT_BIN_DIR="$CARGO_TARGET_DIR/debug" .venv/bin/python -m pytest -q python/tests
status=$?
set -e
phase "done"
exit "$status"
