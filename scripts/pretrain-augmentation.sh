#!/usr/bin/env bash
# The one command behind models/pretrained/augmentation/ (issue 15):
#   scripts/pretrain-augmentation.sh        (about 50 minutes on 2 cores)
# 1. draws the paper scenario's measurement flights (60,000 links, seed 1);
# 2. compares generator settings on a 5,000-link budget, 3 seeds each (compare/);
# 3. trains the shipped generator (the settings of models::wgan::shipped_config) on that budget
#    (generator/: ONNX, card, synthetic samples, quality report, pictures);
# 4. runs the full augmentation study (study/) and fills the "MSE reduction with augmentation"
#    column of models/pretrained/report.{json,md}.
# CKMPILOT_TRAIN=path/to/ckmpilot-train uses that binary instead of a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${CKMPILOT_TRAIN:-}
if [ -z "$bin" ]; then
  cargo build --release -p models --bin ckmpilot-train
  bin=target/release/ckmpilot-train
fi
work=out/pretrain-augmentation
dest=models/pretrained/augmentation
mkdir -p "$work" "$dest/compare"
"$bin" dataset --samples 60000 --seed 1 --out "$work/dataset.csv"
gp=(--lr 3e-4 --beta1 0.5 --beta2 0.9 --n-critic 5)
compare() { # name seed flags...
  local name=$1 seed=$2
  shift 2
  "$bin" wgan --data "$work/dataset.csv" --budget 5000 --epochs 150 --tstr-epochs 30 \
    --seed "$seed" --out "$work/compare/${name}_s$seed" "$@" > /dev/null
  cp "$work/compare/${name}_s$seed/quality.json" "$dest/compare/${name}_s$seed.json"
}
for seed in 1 2 3; do
  compare paper "$seed" &
  compare joint-physical-gp "$seed" --transform physical --lipschitz gp "${gp[@]}" &
  wait
  compare conditional-physical-gp "$seed" --mode conditional --transform physical \
    --lipschitz gp "${gp[@]}" &
  compare conditional-physical-spectral "$seed" --mode conditional --transform physical \
    --lipschitz spectral "${gp[@]}" &
  wait
done
"$bin" wgan --data "$work/dataset.csv" --budget 5000 --epochs 150 --seed 1 \
  --mode conditional --transform physical --lipschitz gp "${gp[@]}" --out "$dest/generator"
# The samples are not shipped: `ckmpilot-train generate` writes them again from the ONNX.
rm -f "$dest/generator/synthetic.csv"
"$bin" augment-study --out "$dest/study" --fill-report models/pretrained/report.json
