#!/usr/bin/env bash
# HIRO (MultiInputPolicy, the packaged hyperparams/hiro.yml entry) beside SB3's TD3 with HerReplayBuffer
# (4 future goals) on Gymnasium-Robotics' goal-conditioned mazes, evaluated on the env's own success
# (info["success"] at the final step). docs/RESULTS.md, "Gymnasium-Robotics mazes".
#   bash benchmarks/dict_envs.sh [OUT] [GROUP]
# GROUP "point" (default): PointMaze_UMaze-v3 (sparse) and PointMaze_UMazeDense-v3, SEEDS (0 1 2), STEPS (100k);
# GROUP "ant": AntMaze_UMaze-v5, ANT_SEEDS (0), ANT_STEPS (300k).
# Other sizes from the environment: EVAL_FREQ, ANT_EVAL_FREQ, EVAL_EPISODES, BEST_EPISODES, WORKERS.
# Each env's runs go in <OUT>/<env id>.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-results/dict_envs}"
GROUP="${2:-point}"
COMMON="--algos hiro td3_her --gym-packages gymnasium_robotics --probe-trials 0"
COMMON="$COMMON --eval-episodes ${EVAL_EPISODES:-10} --best-episodes ${BEST_EPISODES:-50} --workers ${WORKERS:-1}"
case "$GROUP" in
  point)
    for ENV in PointMaze_UMaze-v3 PointMaze_UMazeDense-v3; do
      python benchmarks/learning.py --env "$ENV" $COMMON --seeds ${SEEDS:-0 1 2} --steps "${STEPS:-100000}" \
        --eval-freq "${EVAL_FREQ:-10000}" --out "$OUT/$ENV"
    done ;;
  ant)
    python benchmarks/learning.py --env AntMaze_UMaze-v5 $COMMON --seeds ${ANT_SEEDS:-0} --steps "${ANT_STEPS:-300000}" \
      --eval-freq "${ANT_EVAL_FREQ:-25000}" --checkpoint --resume --out "$OUT/AntMaze_UMaze-v5" ;;
  *)
    echo "unknown GROUP $GROUP (point, ant)" >&2; exit 2 ;;
esac
