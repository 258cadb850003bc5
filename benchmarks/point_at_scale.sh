#!/usr/bin/env bash
# The Point tasks at scale: HIRO with the best PointMaze settings at 150k steps (all of the peer's
# settings with its [300, 300] networks, benchmarks/peer_settings.sh; the "peer_nets" group of
# benchmarks/peer_differences.sh; the packaged Point entry since) beside flat TD3, 1M steps per seed,
# an evaluation every 25k steps x 10 episodes. Both rows build on the Point tasks' earlier entry
# (benchmarks/hiro_point_150k.yml), HIRO's with the peer's settings over it: the runs stay those of
# the commands in docs/results_point.md whatever the packaged entry becomes. Each run keeps a
# checkpoint at every evaluation and the same command goes on from it (--checkpoint --resume), so a
# run can span several sittings.
#   bash benchmarks/point_at_scale.sh [ENV] [OUT]
# Sizes from the environment: ALGOS ("hiro td3"), SEEDS ("0 1 2"), STEPS (1000000), EVAL_FREQ (25000),
# EVAL_EPISODES (10), BEST_EPISODES (50), PROBE_TRIALS (50), PARALLEL (2 runs at a time).
set -euo pipefail
cd "$(dirname "$0")/.."
ENV_ID="${1:-PointMaze-v0}"
OUT="${2:-results/$(echo "${ENV_ID%-v*}" | tr '[:upper:]' '[:lower:]')_1m}"
ALGOS="${ALGOS:-hiro td3}"
SEEDS="${SEEDS:-0 1 2}"
COMMON="--env $ENV_ID --steps ${STEPS:-1000000} --eval-freq ${EVAL_FREQ:-25000} --eval-episodes ${EVAL_EPISODES:-10}"
COMMON="$COMMON --best-episodes ${BEST_EPISODES:-50} --probe-trials ${PROBE_TRIALS:-50} --workers 1 --out $OUT"
COMMON="$COMMON --checkpoint --resume --conf-file benchmarks/hiro_point_150k.yml"
source benchmarks/peer_settings.sh
jobs=()
for seed in $SEEDS; do
  for algo in $ALGOS; do
    case "$algo" in
      hiro) jobs+=("python benchmarks/learning.py $COMMON --algos hiro --seeds $seed --tag _peer_all_300 --set $PEER_EXPLORATION $PEER_OTHERS $PEER_NETS") ;;
      td3) jobs+=("python benchmarks/learning.py $COMMON --algos td3 --seeds $seed") ;;
      *) echo "unknown algo $algo in ALGOS (hiro or td3)" >&2; exit 2 ;;
    esac
  done
done
printf '%s\n' "${jobs[@]}" | xargs -d '\n' -n 1 -P "${PARALLEL:-2}" bash -c
python benchmarks/learning.py --env "$ENV_ID" --out "$OUT" --plot-only
