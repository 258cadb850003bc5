#!/usr/bin/env bash
# PointMaze-v0, 150k steps, 3 seeds: the packaged HIRO entry beside each setting in which HRAC's
# PyTorch HIRO differs from it, one change at a time (docs/RESULTS.md, "PointMaze: the settings of a peer HIRO, one at a time").
# Two runs at a time (one per core); the figure and summary are drawn once all have finished.
#   bash benchmarks/peer_differences.sh [OUT]   (default results/peer_differences)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-results/peer_differences}"
STEPS="${STEPS:-150000}"
SEEDS="${SEEDS:-0 1 2}"
COMMON="--env PointMaze-v0 --algos hiro --steps $STEPS --eval-freq 10000 --eval-episodes 10 --workers 1 --out $OUT"
# one line per row: TAG then its --set arguments (none: the packaged entry)
VARIANTS=(
  ""
  "_timeout_terminal handle_timeout_termination=False"
  "_critic_wd1e-4 critic_weight_decay=1e-4"
  "_12_candidates n_correction_samples=10"
  "_burst \"train_freq=(1,'episode')\" gradient_steps=-1"
)
jobs=()
for seed in $SEEDS; do
  for variant in "${VARIANTS[@]}"; do
    read -r tag sets <<<"$variant" || true
    if [ -z "$tag" ]; then
      jobs+=("python benchmarks/learning.py $COMMON --seeds $seed")
    else
      jobs+=("python benchmarks/learning.py $COMMON --seeds $seed --tag $tag --set $sets")
    fi
  done
done
printf '%s\n' "${jobs[@]}" | xargs -d '\n' -n 1 -P "${PARALLEL:-2}" bash -c
python benchmarks/learning.py --env PointMaze-v0 --out "$OUT" --plot-only
