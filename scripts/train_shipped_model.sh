#!/usr/bin/env bash
# Regenerate the shipped transfer model (cmt_core/assets/model) and the demo templates
# (cmt_core/assets/templates) from scratch, on CPUs:
#
#   bash scripts/train_shipped_model.sh [WORK_DIR]      # default WORK_DIR: ./shipped_work
#
# 1. the `default` dataset profile for ShadowHand (24 categories x 2 tasks, 3 targets each;
#    two shards in parallel, resumable: rerun the script after an interruption);
# 2. the mug items for Inspire and MANO (the demo templates of those hands, and their pairs);
# 3. `cmt train` with configs/shipped.toml on the pairs of the 16 seen categories (validation
#    on held-out target instances);
# 4. the newest checkpoint's weights + config are copied into cmt_core/assets/model, the
#    mug templates into cmt_core/assets/templates.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-shipped_work}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
SHARDS=${CMT_SHARDS:-2}

mkdir -p "$WORK"
pids=()
for ((k = 0; k < SHARDS; k++)); do
  cmt data build --out "$WORK/default" --hands shadowhand --profile default --simulator geometry \
    --no-progress --shard "$k/$SHARDS" > "$WORK.build_$k.log" 2>&1 &
  pids+=($!)
done
cmt data build --out "$WORK/mug" --hands inspire mano shadowhand --profile default --categories mug \
  --simulator geometry --no-progress > "$WORK.build_mug.log" 2>&1
for p in "${pids[@]}"; do wait "$p"; done
cmt data merge "$WORK/default"

# seen categories only (paper A.4): the unseen ones stay out of training for the benchmark
SEEN=$(python -c "from cmt_core.data.categories import CATEGORIES as C; print(' '.join(c for c, s in C.items() if s.split == 'seen'))")
DATA=()
for c in $SEEN; do [ -d "$WORK/default/pairs/$c" ] && DATA+=("$WORK/default/pairs/$c"); done
cmt train --data "${DATA[@]}" "$WORK/mug/pairs" --out "$WORK/run" --config configs/shipped.toml \
  --no-progress --json > "$WORK/train_summary.json"
python -m cmt_core.transfer.export_model "$WORK/run" cmt_core/assets/model
python -m cmt_core.transfer.assets --build --work "$WORK/templates"
echo "shipped model and templates regenerated; validation figures in $WORK/train_summary.json"
