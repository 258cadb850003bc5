#!/usr/bin/env bash
# PointMaze-v0, 150k steps, 3 seeds: the Point tasks' earlier HIRO entry (benchmarks/hiro_point_150k.yml,
# the packaged one when these rows ran) beside the settings in which HRAC's PyTorch HIRO differs from
# it (docs/results_point.md, "What was tried on PointMaze"). Two runs at a time
# (one per core); the figure and summary are drawn once all have finished.
#   bash benchmarks/peer_differences.sh [OUT] [GROUP]
# Sizes from the environment: STEPS, SEEDS, EVAL_FREQ, EVAL_EPISODES, BEST_EPISODES, PROBE_TRIALS, PARALLEL.
# GROUP "differences" (default): the earlier entry and each remaining difference alone;
# GROUP "peer": the peer's low-level exploration on the point (noise 1.0 on its +-1 / +-0.25 actions,
# clipped), and all of the peer's settings at once; GROUP "followup": the burst row and GROUP "peer";
# GROUP "hold": changes of the high level's learning meant to keep a solution once found;
# GROUP "low": changes meant to keep the low level stationary (a found solution is a pairing of both
# levels, benchmarks/analysis/swap_levels.py); its runs keep the model of every evaluation (--checkpoint);
# GROUP "peer_nets": all of the peer's settings together with its [300, 300] networks (both levels), the
# one setting the "peer" group left out for speed; GROUP "peer_nets_split": the [300, 300] networks with the
# peer's exploration alone (both levels' noise 1.0), and with all of its other settings but that exploration.
set -euo pipefail
cd "$(dirname "$0")/.."
source benchmarks/peer_settings.sh
OUT="${1:-results/peer_differences}"
GROUP="${2:-differences}"
STEPS="${STEPS:-150000}"
SEEDS="${SEEDS:-0 1 2}"
COMMON="--env PointMaze-v0 --algos hiro --steps $STEPS --eval-freq ${EVAL_FREQ:-10000} --eval-episodes ${EVAL_EPISODES:-10}"
COMMON="$COMMON --best-episodes ${BEST_EPISODES:-50} --probe-trials ${PROBE_TRIALS:-50} --workers 1 --out $OUT"
COMMON="$COMMON --diagnose --diagnose-region 6 10 2 10 --conf-file benchmarks/hiro_point_150k.yml"
# one line per row: TAG then its --set arguments (none: the earlier entry as it is)
case "$GROUP" in
  differences)
    VARIANTS=(
      ""
      "_timeout_terminal handle_timeout_termination=False"
      "_critic_wd1e-4 critic_weight_decay=1e-4"
      "_12_candidates n_correction_samples=10"
      "_burst \"train_freq=(1,'episode')\" gradient_steps=-1"
    ) ;;
  peer | followup)
    VARIANTS=()
    if [ "$GROUP" = followup ]; then  # the burst row of "differences" too, in the same pool of runs
      VARIANTS+=("_burst \"train_freq=(1,'episode')\" gradient_steps=-1")
    fi
    VARIANTS+=(
      "_noise1 exploration_noise=1.0"
      "_peer_all $PEER_EXPLORATION $PEER_OTHERS"
    ) ;;
  hold)  # changes meant to keep a found solution: the high level's critic ranks goals by a few units in -100s
    VARIANTS=(
      "_hgamma0.95 high_gamma=0.95"
      "_hactor1e-4 high_actor_learning_rate=1e-4"
      "_hbatch256 high_batch_size=256"
    ) ;;
  low)
    VARIANTS=(
      "_lowactor1e-4 actor_learning_rate=1e-4 high_actor_learning_rate=1e-3"
      "_lowgamma0.95 gamma=0.95 high_gamma=0.99"
    ) ;;
  peer_nets)
    VARIANTS=(
      "_peer_all_300 $PEER_EXPLORATION $PEER_OTHERS $PEER_NETS"
    ) ;;
  peer_nets_split)
    VARIANTS=(
      "_300_explore $PEER_EXPLORATION $PEER_NETS"
      "_300_no_explore $PEER_OTHERS $PEER_NETS"
    ) ;;
  *) echo "unknown GROUP $GROUP (differences, peer, followup, hold, low, peer_nets or peer_nets_split)" >&2; exit 2 ;;
esac
if [ "$GROUP" = low ]; then
  COMMON="$COMMON --checkpoint"
fi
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
