#!/usr/bin/env bash
# The project's checks, in the order CI runs them: formatting, lints, the README's test command.
# Needs only a Rust toolchain with rustfmt and clippy (added with rustup if missing).
set -euo pipefail
cd "$(dirname "$0")/.."

for comp in rustfmt clippy; do
  if ! cargo "${comp/rustfmt/fmt}" --version >/dev/null 2>&1; then
    echo "== installing the $comp component"
    rustup component add "$comp"
  fi
done

echo "== cargo fmt --check"
cargo fmt --all --check

echo "== cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets -- -D warnings

echo "== cargo test --workspace (the README's test command)"
cargo test --workspace
