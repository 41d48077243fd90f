#!/usr/bin/env bash
# The one command behind the shipped PPO policies in models/pretrained/:
#   scripts/pretrain-policy.sh            (about 60 minutes on 2 cores)
# Trains ckm-PPO (the shipped compact KD-CKM as planning channel) and a2g-PPO (the A2G model),
# each with seeds 1, 2 and 3, both networks over the (default) set encoder of the GU blocks (a
# shared per-GU ReLU network 32-32, mean / max / attention pooling: models/src/ppo/set_encoder.rs),
# starting from behaviour cloning of the closed-tour planner (200 demonstration layouts, then PPO
# with the decaying cloning term), with the default actions (relative heading, velocity changes
# within a_max·dt as a vector, fence braking the onboard supervisor's way) and the channel's
# default model error in training (3 dB with the CKM, 6 dB with A2G: model_error_experiment.md), into
# out/pretrain-policy/{ckm,a2g}-s{1,2,3}. Seed 1 of each channel is shipped (a fixed rule, not a
# pick on the evaluation layouts): its policy and card go to models/pretrained/policy_{ckm,a2g}.*
# with its train log, validation, learning curve, settings and bc.json. Then all six policies
# are evaluated against the heuristic and closed-tour planners on 20 held-out layouts into
# models/pretrained/eval.{json,md}, each seed on its own row and mean ± std over the seeds.
# Extra arguments go to every train-policy run.
# CKMPILOT_TRAIN=path/to/ckmpilot-train uses that binary instead of a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${CKMPILOT_TRAIN:-}
if [ -z "$bin" ]; then
  cargo build --release -p models --bin ckmpilot-train
  bin=target/release/ckmpilot-train
fi
work=out/pretrain-policy
dest=models/pretrained
# ckm-PPO is flown with the early return at a 9 dB margin: a rule the runner applies and the
# network never sees, set on each trained policy's card (`set-early-return`; the margin was chosen
# on tuning layouts, never the held-out ones: early_return_experiment.md). a2g-PPO is flown as
# trained. Each run's flown policy is flight.onnx (best-validated: flight_best.onnx).
ckm_margin_db=9
for ch in ckm a2g; do
  for seed in 1 2 3; do
    run="$work/$ch-s$seed"
    "$bin" train-policy --channel "$ch" --demos 200 --seed "$seed" --out "$run" "$@"
    for kind in "" _best; do
      if [ "$ch" = ckm ]; then
        "$bin" set-early-return --policy "$run/policy$kind.onnx" --margin-db "$ckm_margin_db" \
          --out "$run/flight$kind.onnx"
      else
        cp "$run/policy$kind.onnx" "$run/flight$kind.onnx"
        cp "$run/policy$kind.json" "$run/flight$kind.json"
      fi
    done
  done
  run="$work/$ch-s1"
  cp "$run/flight.onnx" "$dest/policy_$ch.onnx"
  cp "$run/flight.json" "$dest/policy_$ch.json"
  cp "$run/train_log.csv" "$dest/policy_${ch}_train_log.csv"
  cp "$run/validation.json" "$dest/policy_${ch}_validation.json"
  cp "$run/learning_curve.svg" "$dest/policy_${ch}_learning_curve.svg"
  cp "$run/settings.json" "$dest/policy_${ch}_settings.json"
  cp "$run/bc.json" "$dest/policy_${ch}_bc.json"
done
"$bin" eval-policy \
  --ckm-policy "$work/ckm-s1/flight.onnx,$work/ckm-s2/flight.onnx,$work/ckm-s3/flight.onnx" \
  --a2g-policy "$work/a2g-s1/flight.onnx,$work/a2g-s2/flight.onnx,$work/a2g-s3/flight.onnx" \
  --layouts 20 --seed 2026 --out "$dest"
# The same evaluation of each run's best-validated policy (picked on the validation layouts, which
# the evaluation never uses), for the comparison in models/pretrained/README.md.
"$bin" eval-policy \
  --ckm-policy "$work/ckm-s1/flight_best.onnx,$work/ckm-s2/flight_best.onnx,$work/ckm-s3/flight_best.onnx" \
  --a2g-policy "$work/a2g-s1/flight_best.onnx,$work/a2g-s2/flight_best.onnx,$work/a2g-s3/flight_best.onnx" \
  --layouts 20 --seed 2026 --out "$work/eval-best"
