#!/usr/bin/env bash
# The shipped policies on a site they were not trained on, in one command:
#   scripts/second-site.sh [SCENARIO]   (default sitl-configs/scenarios/dense-urban.toml; about
#                                        5 minutes on 2 cores)
# The scenario keeps the paper's box, UAV, radio and mission (a policy flies any site of those),
# on another city. The script draws that site's measurement flights and trains its CKMs
# (`pretrain`, into out/second-site/models: the compact KD-CKM the policy observes among them),
# then evaluates on 20 held-out layouts of that site, scored under its ground truth:
#   eval-own-ckm    the shipped ckm-PPO ensemble and a2g-PPO, the heuristic, the closed tour and
#                   BCD, with the site's own CKM as the CKM planners' channel;
#   eval-paper-ckm  the same with the paper site's CKM (the shipped ckm_kd_compact.onnx) run on
#                   this site's buildings: what a user without measurements of the site would fly.
# CKMPILOT_SITE_TRAIN=1 also trains ckm-PPO on the site itself (seeds 1-3, the shipped recipe of
# scripts/pretrain-policy.sh with the site's CKM and the 9 dB early return; about 9 minutes a seed),
# the reference for what the shipped policy loses by not having seen the site, and evaluates the
# three seeds and their ensemble into eval-site-trained.
# Results: models/pretrained/second_site.md (written from these folders by hand, with the numbers).
# CKMPILOT_TRAIN=path/to/ckmpilot-train uses that binary instead of a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
scenario=${1:-sitl-configs/scenarios/dense-urban.toml}
bin=${CKMPILOT_TRAIN:-}
if [ -z "$bin" ]; then
  cargo build --release -p models --bin ckmpilot-train
  bin=target/release/ckmpilot-train
fi
work=out/second-site
mkdir -p "$work"
"$bin" pretrain --scenario "$scenario" --out "$work/models" --work "$work/work"
"$bin" eval-policy --scenario "$scenario" --ckm "$work/models/ckm_kd_compact.onnx" --bcd \
  --out "$work/eval-own-ckm"
"$bin" eval-policy --scenario "$scenario" --bcd --out "$work/eval-paper-ckm"
if [ "${CKMPILOT_SITE_TRAIN:-0}" = 1 ]; then
  # The shipped margin, models::ppo::export::SHIPPED_CKM_EARLY_RETURN_MARGIN_DB.
  ckm_margin_db=9
  for seed in 1 2 3; do
    "$bin" train-policy --scenario "$scenario" --channel "ckm:$work/models/ckm_kd_compact.onnx" \
      --demos 200 --seed "$seed" --out "$work/ckm-s$seed"
    "$bin" set-early-return --policy "$work/ckm-s$seed/policy.onnx" --margin-db "$ckm_margin_db" \
      --out "$work/ckm-s$seed/flight.onnx"
  done
  echo '{"format": "ckmpilot-policy-ensemble", "members": ["ckm-s1/flight.onnx", "ckm-s2/flight.onnx", "ckm-s3/flight.onnx"]}' \
    > "$work/site-ensemble.json"
  "$bin" eval-policy --scenario "$scenario" --ckm "$work/models/ckm_kd_compact.onnx" \
    --ckm-policy "$work/ckm-s1/flight.onnx,$work/ckm-s2/flight.onnx,$work/ckm-s3/flight.onnx,$work/site-ensemble.json" \
    --out "$work/eval-site-trained"
fi
echo "second site: $work/eval-own-ckm/eval.md and $work/eval-paper-ckm/eval.md"
