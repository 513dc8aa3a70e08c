#!/usr/bin/env bash
# Regenerate the shipped transfer model (cmt_core/assets/model) from scratch, on CPUs (the
# demo templates in cmt_core/assets/templates do not depend on it; `python -m
# cmt_core.transfer.assets --build` regenerates them):
#
#   bash scripts/train_shipped_model.sh [WORK_DIR]      # default WORK_DIR: ./shipped_work
#
# 1. the `transfer` dataset profile for ShadowHand (24 categories x 2 tasks, 8 targets each,
#    all ordered pairs of the carried versions of each template grasp), and for Inspire and
#    MANO on the mug, bottle and hammer; two shards each, one per core, resumable: rerun the
#    script after an interruption;
# 2. `cmt train` with configs/shipped.toml and, beside it with the same recipe, the paper's
#    design (configs/paper.toml), on the pairs of the 16 seen categories (instances 7 and 8
#    held out for validation);
# 3. the shipped run's newest checkpoint is exported into cmt_core/assets/model (the paper
#    run stays in WORK_DIR/ablations/paper for `cmt eval-model` and the benchmark's ablation row);
# 4. `cmt eval-model` on the seen and the unseen split, into WORK_DIR/eval_*.json.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-shipped_work}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
SHARDS=${CMT_SHARDS:-2}
HAND_CATEGORIES="mug bottle hammer"

mkdir -p "$WORK"
pids=()
for ((k = 0; k < SHARDS; k++)); do
  (
    cmt data build --out "$WORK/transfer" --hands shadowhand --profile transfer --simulator geometry \
      --no-progress --shard "$k/$SHARDS"
    cmt data build --out "$WORK/hands" --hands inspire mano --profile transfer --categories $HAND_CATEGORIES \
      --simulator geometry --no-progress --shard "$k/$SHARDS"
  ) > "$WORK/build_$k.log" 2>&1 &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
cmt data merge "$WORK/transfer"
cmt data merge "$WORK/hands"

# seen categories only (paper A.4): the unseen ones stay out of training for the benchmark
DATA=$(python benchmarks/run_benchmark.py seen-pairs "$WORK")
cmt train --data $DATA --out "$WORK/run" --config configs/shipped.toml --no-progress --json \
  > "$WORK/train_summary.json" 2> "$WORK/train.log" &
shipped=$!
cmt train --data $DATA --out "$WORK/ablations/paper" --config configs/paper.toml --no-progress --json \
  > "$WORK/paper_summary.json" 2> "$WORK/paper.log" &
paper=$!
wait "$shipped" "$paper"
python -m cmt_core.transfer.export_model "$WORK/run" cmt_core/assets/model
for split in seen unseen; do
  for run in run ablations/paper; do
    cmt eval-model --checkpoint "$WORK/$run" --data "$WORK/transfer/pairs" "$WORK/hands/pairs" --split "$split" \
      --no-progress --json > "$WORK/eval_${split}_${run//\//_}.json"
  done
done
echo "shipped model regenerated; validation figures in $WORK/eval_*.json"
