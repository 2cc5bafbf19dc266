#!/usr/bin/env bash
# The runs behind docs/results.md (issue 12): train, evaluate each run's best checkpoint in the fixed
# scenarios of its training world and of the test world (200 episodes each), then `cuprl report`.
# Each training command runs on one torch thread; on the project's 2-core CPU two run side by side.
# Usage: bash scripts/results.sh [OUT]   (default out/results; takes hours on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
OUT=${1:-out/results}
CUPRL=.venv/bin/cuprl
EVERY=(--set schedule.eval_every_steps=16000 --set schedule.log_every_steps=1600
       --set schedule.checkpoint_every_steps=16000)

train() {  # algo world name seed steps [--set ...]
    local algo=$1 world=$2 name=$3 seed=$4 steps=$5
    shift 5
    [ -f "$OUT/$name/seed$seed/checkpoint.pt" ] && return 0
    "$CUPRL" train --algo "$algo" --world "$world" --preset cpu --steps "$steps" --seed "$seed" \
        --device cpu --threads 1 --no-progress --out "$OUT/$name/seed$seed" "$@"
}

evaluate() {  # run_dir world
    "$CUPRL" evaluate --run "$1" --world "$2" --episodes 200 --checkpoint best --device cpu --threads 1
}

# State sac on pool4 (pose + 20 range beams): 160 000 steps, three seeds.
for seed in 0 1 2; do train sac pool4 sac_pool4 "$seed" 160000 "${EVERY[@]}"; done
# CUPRL (RGB + pose at test time) on pool4: 64 000 steps.
train cuprl pool4 cuprl_pool4 0 64000 --set schedule.eval_every_steps=8000 \
    --set schedule.checkpoint_every_steps=8000
# The demo's recipe: CUPRL on empty, 12 000 steps, three seeds.
for seed in 0 1 2; do
    train cuprl empty cuprl_empty "$seed" 12000 --set schedule.eval_every_steps=4000 \
        --set schedule.checkpoint_every_steps=4000
done

for run in "$OUT"/sac_pool4/seed* "$OUT"/cuprl_pool4/seed*; do
    evaluate "$run" pool4
    evaluate "$run" pool4-test
done
for run in "$OUT"/cuprl_empty/seed*; do evaluate "$run" empty; done
"$CUPRL" report "$OUT"/*/seed* --out "$OUT/report"
