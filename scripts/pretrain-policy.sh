#!/usr/bin/env bash
# The one command behind the shipped PPO policies in models/pretrained/:
#   CKMPILOT_JOBS=2 scripts/pretrain-policy.sh   (12 trainings of about 11 minutes each two at a
#                                                 time: about 70 minutes on 2 cores; one at a time,
#                                                 the default, takes longer)
# Trains ckm-PPO (the shipped compact KD-CKM as planning channel) with seeds 1 to 9 and a2g-PPO
# (the A2G model) with seeds 1, 2 and 3, both networks over the (default) set encoder of the GU
# blocks (a shared per-GU ReLU network 32-32, mean / max / attention pooling:
# models/src/ppo/set_encoder.rs), starting from behaviour cloning of the closed-tour planner (200
# demonstration layouts, then PPO with the decaying cloning term), with the default actions
# (relative heading, velocity changes within a_max·dt as a vector, fence braking the onboard
# supervisor's way) and the channel's default model error in training (3 dB with the CKM, 6 dB with
# A2G: model_error_experiment.md), into out/pretrain-policy/{ckm,a2g}-s<seed>.
# ckm-PPO is flown as an ensemble of three seeds trained apart (the mean of their actions each
# step: README, "policy ensemble" under eval-policy): seeds {1,2,3}, {4,5,6} and {7,8,9} make the
# three ensembles out/pretrain-policy/ckm-ens{1,2,3}.json, evaluated as three runs. Ensembles were
# shipped after a rule written in advance held on 400 fresh layouts (target_experiment.md, "The
# ensembles confirmed on 400 fresh layouts, and shipped"; the held-out record had been looked at
# once before, and is reported as such there).
# Shipped, by a fixed rule (not a pick on the evaluation layouts): ensemble 1 as
# models/pretrained/policy_ckm_ensemble.json with its members policy_ckm{,_s2,_s3}.onnx and their
# cards; seed 1 of each channel as policy_{ckm,a2g}.* with its train log, validation, learning
# curve, settings and bc.json. Then the three ckm ensembles and the three a2g seeds are evaluated
# against the heuristic, closed-tour and BCD planners on 20 held-out layouts into
# models/pretrained/eval.{json,md}, each run on its own row and mean ± std over the runs; the nine
# ckm seeds on their own go to out/pretrain-policy/eval-singles.
# Extra arguments go to every train-policy run.
# CKMPILOT_TRAIN=path/to/ckmpilot-train uses that binary instead of a release build.
# CKMPILOT_JOBS=2 runs two trainings at a time (each its own process, its own log in the work
# folder, and its share of the cores: RAYON_NUM_THREADS=cores/jobs unless set, since two runs of
# two threads each spin against each other; the results are the same as one at a time, with any
# thread count).
# CKMPILOT_REUSE_RUNS=1 keeps every run whose folder already holds its flown policies (to resume an
# interrupted run: the same binary, seed and arguments give the same files, so only use it with
# those unchanged).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs_max=${CKMPILOT_JOBS:-1}
if ! [[ $jobs_max =~ ^[1-9][0-9]*$ ]]; then
  echo "CKMPILOT_JOBS must be a whole number of at least 1, not '$jobs_max'" >&2
  exit 2
fi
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
# trained. Each run's flown policy is flight.onnx (best-validated: flight_best.onnx). The margin is
# models::ppo::export::SHIPPED_CKM_EARLY_RETURN_MARGIN_DB (reproduce --retrain uses it too).
ckm_margin_db=9
ckm_seeds="1 2 3 4 5 6 7 8 9"
a2g_seeds="1 2 3"
# A failing run stops the script; the other trainings still running are stopped with it.
trap 'running=$(jobs -rp); [ -z "$running" ] || kill $running 2>/dev/null' EXIT
train_run() { # CHANNEL SEED [train-policy arguments...]
  # Every step returns on failure itself: `set -e` does not reach into a function run under `||`.
  local ch=$1 seed=$2 run="$work/$1-s$2" kind
  shift 2
  "$bin" train-policy --channel "$ch" --demos 200 --seed "$seed" --out "$run" "$@" || return 1
  for kind in "" _best; do
    if [ "$ch" = ckm ]; then
      "$bin" set-early-return --policy "$run/policy$kind.onnx" --margin-db "$ckm_margin_db" \
        --out "$run/flight$kind.onnx" || return 1
    else
      cp "$run/policy$kind.onnx" "$run/flight$kind.onnx" || return 1
      cp "$run/policy$kind.json" "$run/flight$kind.json" || return 1
    fi
  done
}
pids=()
cores=$(nproc)
job_threads=${RAYON_NUM_THREADS:-$(( cores / jobs_max > 0 ? cores / jobs_max : 1 ))}
for ch in ckm a2g; do
  seeds=$ckm_seeds
  [ "$ch" = a2g ] && seeds=$a2g_seeds
  for seed in $seeds; do
    run="$work/$ch-s$seed"
    if [ "${CKMPILOT_REUSE_RUNS:-0}" = 1 ] && [ -f "$run/flight.onnx" ] && [ -f "$run/flight_best.json" ]; then
      echo "keeping $run (CKMPILOT_REUSE_RUNS=1)"
      continue
    fi
    if [ "$jobs_max" -le 1 ]; then
      train_run "$ch" "$seed" "$@"
    else
      mkdir -p "$work"
      echo "training $run (log: $run.log)"
      { export RAYON_NUM_THREADS=$job_threads
        train_run "$ch" "$seed" "$@" > "$run.log" 2>&1 || { echo "FAILED: $run (log: $run.log)" >&2; exit 1; }; } &
      pids+=("$!")
      while [ "$(jobs -rp | wc -l)" -ge "$jobs_max" ]; do wait -n; done
    fi
  done
done
for pid in "${pids[@]}"; do wait "$pid"; done
for ch in ckm a2g; do
  run="$work/$ch-s1"
  cp "$run/flight.onnx" "$dest/policy_$ch.onnx"
  cp "$run/flight.json" "$dest/policy_$ch.json"
  cp "$run/train_log.csv" "$dest/policy_${ch}_train_log.csv"
  cp "$run/validation.json" "$dest/policy_${ch}_validation.json"
  cp "$run/learning_curve.svg" "$dest/policy_${ch}_learning_curve.svg"
  cp "$run/settings.json" "$dest/policy_${ch}_settings.json"
  cp "$run/bc.json" "$dest/policy_${ch}_bc.json"
done
# The ckm ensembles: members beside each ensemble file (in the work folder, and in the shipped one).
ensemble() { # FILE MEMBER...
  local file=$1 sep=""
  shift
  {
    printf '{"format": "ckmpilot-policy-ensemble", "members": ['
    for m in "$@"; do printf '%s"%s"' "$sep" "$m"; sep=", "; done
    printf ']}\n'
  } > "$file"
}
ensemble "$work/ckm-ens1.json" ckm-s1/flight.onnx ckm-s2/flight.onnx ckm-s3/flight.onnx
ensemble "$work/ckm-ens2.json" ckm-s4/flight.onnx ckm-s5/flight.onnx ckm-s6/flight.onnx
ensemble "$work/ckm-ens3.json" ckm-s7/flight.onnx ckm-s8/flight.onnx ckm-s9/flight.onnx
for seed in 2 3; do
  cp "$work/ckm-s$seed/flight.onnx" "$dest/policy_ckm_s$seed.onnx"
  cp "$work/ckm-s$seed/flight.json" "$dest/policy_ckm_s$seed.json"
done
ensemble "$dest/policy_ckm_ensemble.json" policy_ckm.onnx policy_ckm_s2.onnx policy_ckm_s3.onnx
"$bin" eval-policy \
  --ckm-policy "$work/ckm-ens1.json,$work/ckm-ens2.json,$work/ckm-ens3.json" \
  --a2g-policy "$work/a2g-s1/flight.onnx,$work/a2g-s2/flight.onnx,$work/a2g-s3/flight.onnx" \
  --layouts 20 --seed 2026 --bcd --out "$dest"
# The nine ckm seeds on their own, for the comparison in models/pretrained/README.md.
singles=$(for seed in $ckm_seeds; do printf '%s' "$work/ckm-s$seed/flight.onnx,"; done)
"$bin" eval-policy --ckm-policy "${singles%,}" \
  --a2g-policy "$work/a2g-s1/flight.onnx,$work/a2g-s2/flight.onnx,$work/a2g-s3/flight.onnx" \
  --layouts 20 --seed 2026 --out "$work/eval-singles"
# The same evaluation of the best-validated policies of ckm seeds 1-3 and the a2g seeds (picked on
# the validation layouts, which the evaluation never uses), for models/pretrained/README.md.
"$bin" eval-policy \
  --ckm-policy "$work/ckm-s1/flight_best.onnx,$work/ckm-s2/flight_best.onnx,$work/ckm-s3/flight_best.onnx" \
  --a2g-policy "$work/a2g-s1/flight_best.onnx,$work/a2g-s2/flight_best.onnx,$work/a2g-s3/flight_best.onnx" \
  --layouts 20 --seed 2026 --out "$work/eval-best"
