#!/usr/bin/env bash
# Does HIRO's low level reach its subgoals on Gymnasium-Robotics' AntMaze_UMaze-v5, and with which goal
# range, c, goal dims and reward scale? One run per setting, seed 0, to STEPS (default 150k), evaluated
# every EVAL_FREQ (25k) x EVAL_EPISODES (5) with the low-level probe asking x, y moves of +-PROBE_MOVE
# (default 1.0, the same distance whatever the goal range); each row also holds the low level's distance
# to its own subgoals over the training windows (subgoal_distance_ratio). docs/RESULTS.md,
# "Gymnasium-Robotics mazes".
#   bash benchmarks/robotics_ant_defaults.sh [OUT] [SETTING ...]
# SETTING (default: all, in this order):
#   default   the packaged entry: goals x, y in +-10 (half the maze), c 10
#   range5    goals x, y in +-5
#   range2    goals x, y in +-2.5
#             (both with the high level's exploration and target noises at the default's share of the range)
#   c20       c 20 (1 s of this ant, as c 10 is of the paper's, whose steps are twice as long)
#   torso     goals x, y in +-10 and the torso's height (+-0.5) and orientation quaternion (+-1), the
#             paper's goal without the joints (observation[0:5])
#   reward0.1 the low level's reward x 0.1
#   gear30    the motors' gear 30 where Gymnasium's ant.xml has 150: the release's torques (+-30), at which
#             random actions leave the ant on its feet (sb3_hiro_envs.robotics; <OUT>/ant_gear30.xml as xml_file)
#   release_ant the release's whole ant (this package's ant.xml): torques +-30 and timestep 0.02, so that a step
#             lasts 0.1 s as the paper's, and the release's contacts (<OUT>/ant_release.xml as xml_file)
# Each setting's rows go in <OUT>/runs/hiro<_setting>_seed0.csv; <OUT>/curves.png draws them all.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-results/robotics_ant_defaults}"
shift || true
SETTINGS=("$@")
[ ${#SETTINGS[@]} -gt 0 ] || SETTINGS=(default range5 range2 c20 torso reward0.1 gear30 release_ant)
STEPS="${STEPS:-150000}"
MOVE="${PROBE_MOVE:-1.0}"
COMMON=(--env AntMaze_UMaze-v5 --algos hiro --gym-packages gymnasium_robotics --seeds 0 --steps "$STEPS"
  --eval-freq "${EVAL_FREQ:-25000}" --eval-episodes "${EVAL_EPISODES:-5}" --best-episodes 0 --workers 1
  --probe-trials "${PROBE_TRIALS:-50}" --checkpoint --resume --out "$OUT")
fraction() { python -c "print(min(1.0, $MOVE / $1))"; }  # the probe's share of the x, y half-range
gear_xml() {  # Gymnasium's ant.xml with every motor's gear set to $1, copied to $2
  python -c "import shutil, sys; from sb3_hiro_envs.robotics import gymnasium_ant_xml as xml; shutil.copyfile(xml(float(sys.argv[1])), sys.argv[2])" "$1" "$2"
}
for setting in "${SETTINGS[@]}"; do
  case "$setting" in
    default) extra=(--probe-fraction "$(fraction 10)") ;;
    range5) extra=(--set goal_half_range=5.0 high_exploration_noise=0.5 high_target_policy_noise=0.1
      high_target_noise_clip=0.25 --tag _range5 --probe-fraction "$(fraction 5)") ;;
    range2) extra=(--set goal_half_range=2.5 high_exploration_noise=0.25 high_target_policy_noise=0.05
      high_target_noise_clip=0.125 --tag _range2 --probe-fraction "$(fraction 2.5)") ;;
    c20) extra=(--set c=20 --tag _c20 --probe-fraction "$(fraction 10)") ;;
    torso)
      spec="{'goal_dims': {'achieved_goal': None, 'observation': (0, 1, 2, 3, 4)}, 'goal_half_range': (10, 10, 0.5, 1, 1, 1, 1)}"
      extra=(--set "goal_spec=$spec" --tag _torso --probe-fraction "$(fraction 10)") ;;
    reward0.1) extra=(--set intrinsic_reward_scale=0.1 --tag _reward0.1 --probe-fraction "$(fraction 10)") ;;
    gear30)
      mkdir -p "$OUT"
      xml="$(cd "$OUT" && pwd)/ant_gear30.xml"
      gear_xml 30 "$xml"
      extra=(--env-kwargs "xml_file=$xml" --tag _gear30 --probe-fraction "$(fraction 10)") ;;
    release_ant)
      mkdir -p "$OUT"
      xml="$(cd "$OUT" && pwd)/ant_release.xml"
      python -c "import shutil, sys; from sb3_hiro_envs.robotics import release_ant_xml; shutil.copyfile(release_ant_xml(), sys.argv[1])" "$xml"
      extra=(--env-kwargs "xml_file=$xml" --tag _release_ant --probe-fraction "$(fraction 10)") ;;
    *) echo "unknown SETTING $setting (default range5 range2 c20 torso reward0.1 gear30 release_ant)" >&2; exit 2 ;;
  esac
  python benchmarks/learning.py "${COMMON[@]}" "${extra[@]}"  # each run redraws the curves of all in OUT
done
