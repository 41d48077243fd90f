#!/usr/bin/env bash
# The one command behind the shipped PPO policies in models/pretrained/:
#   scripts/pretrain-policy.sh            (about 15 minutes on 2 cores)
# Trains ckm-PPO (the shipped compact KD-CKM as planning channel) and a2g-PPO (the A2G model)
# with the same seed and settings into out/pretrain-policy/{ckm,a2g}, copies each policy and
# its card to models/pretrained/policy_{ckm,a2g}.{onnx,json} (with train logs, validation and
# learning curves), then evaluates both against the heuristic planner on 20 held-out layouts into
# models/pretrained/eval.{json,md}. Extra arguments go to both train-policy runs.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p models --bin ckmpilot-train
bin=target/release/ckmpilot-train
work=out/pretrain-policy
dest=models/pretrained
for ch in ckm a2g; do
  "$bin" train-policy --channel "$ch" --seed 1 --out "$work/$ch" "$@"
  cp "$work/$ch/policy.onnx" "$dest/policy_$ch.onnx"
  cp "$work/$ch/policy.json" "$dest/policy_$ch.json"
  cp "$work/$ch/train_log.csv" "$dest/policy_${ch}_train_log.csv"
  cp "$work/$ch/validation.json" "$dest/policy_${ch}_validation.json"
  cp "$work/$ch/learning_curve.svg" "$dest/policy_${ch}_learning_curve.svg"
  cp "$work/$ch/settings.json" "$dest/policy_${ch}_settings.json"
done
"$bin" eval-policy --ckm-policy "$dest/policy_ckm.onnx" --a2g-policy "$dest/policy_a2g.onnx" \
  --layouts 20 --seed 2026 --out "$dest"
