"""
Top-down map of a maze task (this package's, or Gymnasium-Robotics' with ``--gym-packages
gymnasium_robotics``; or Gather's arena, with its apples and bombs) with the agent's path in an
evaluation episode and the subgoals the high level proposed (the picture of the paper's Figure 4).

Usage::

    python benchmarks/analysis/plot_trajectories.py --model results/pointmaze/models/hiro_seed0.zip \\
        --env PointMaze-v0 --episodes 1 --out results/pointmaze/trajectory.png

The subgoals are drawn where the high level placed them (``s_t + g_t`` on x, y, the absolute
position that the goal transition h keeps fixed), numbered in the order proposed.
"""

from __future__ import annotations

import argparse

import sb3_hiro  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO
from sb3_hiro.cli import check_env_id, check_model_file, check_positive
from sb3_hiro.evaluation import make_env
from sb3_hiro.trajectories import draw_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", required=True, help="a saved HIRO model (.zip)")
    parser.add_argument("--env", default="PointMaze-v0")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="trajectory.png")
    parser.add_argument(
        "--gym-packages",
        nargs="+",
        default=[],
        help="modules to import first, to register their envs (e.g. gymnasium_robotics for its mazes)",
    )
    args = parser.parse_args()
    check_model_file(parser, "--model", args.model)
    check_env_id(parser, "--env", args.env, args.gym_packages)
    check_positive(parser, episodes=args.episodes)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model = HIRO.load(args.model, custom_objects={"buffer_size": 1, "high_buffer_size": 1})
    env = make_env(args.env, evaluation=True)  # the evaluation's target, on a task that has one
    fig, axes = plt.subplots(1, args.episodes, figsize=(4.2 * args.episodes, 4.2), squeeze=False)
    for k, ax in enumerate(axes[0]):
        draw_episode(ax, model, env, args.seed + k, f"{args.env} episode {k}")
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
