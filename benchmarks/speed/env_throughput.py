"""Single-env step throughput of the HIRO envs, side by side with Gymnasium's Ant-v5.

Random actions (drawn beforehand, so the timing is the env's), one env made with ``gymnasium.make``
(so with its TimeLimit and checker wrappers), reset at the episode's end. Rounds alternate the envs to
even out the noise of a shared machine; the best round of each env is kept.

    python benchmarks/speed/env_throughput.py [--steps 5000] [--point-steps 50000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time

import gymnasium as gym
import numpy as np

import sb3_hiro_envs  # noqa: F401  (registers the envs)
from sb3_hiro.cli import check_positive

ANT_IDS = ("Ant-v5", "AntMaze-v0", "AntPush-v0", "AntFall-v0", "AntGather-v0")
POINT_IDS = ("PointMaze-v0", "PointPush-v0", "PointFall-v0")


def steps_per_second(env_id: str, n_steps: int, seed: int = 0) -> float:
    """Env steps per second of ``env_id`` under random actions.

    :param env_id: A registered env ID.
    :param n_steps: Number of steps to time.
    :param seed: Seed of the env and of the actions.
    """
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return n_steps / elapsed


def construction_seconds(env_id: str, repeats: int = 5) -> float:
    """Worst time of ``gymnasium.make(env_id)`` plus a reset, over ``repeats`` tries.

    :param env_id: A registered env ID.
    :param repeats: Number of tries.
    """
    worst = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        env = gym.make(env_id)
        env.reset(seed=0)
        worst = max(worst, time.perf_counter() - start)
        env.close()
    return worst


def _git_commit() -> str:
    try:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        return subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True).strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000, help="steps per round for the ant envs")
    parser.add_argument("--point-steps", type=int, default=50000, help="steps per round for the point envs")
    parser.add_argument("--rounds", type=int, default=3, help="rounds; the best of each env is kept")
    args = parser.parse_args()
    check_positive(parser, steps=args.steps, point_steps=args.point_steps, rounds=args.rounds)

    best: dict[str, float] = {}
    for _ in range(args.rounds):
        for env_id in ANT_IDS + POINT_IDS:
            n = args.point_steps if env_id in POINT_IDS else args.steps
            best[env_id] = max(best.get(env_id, 0.0), steps_per_second(env_id, n))
    build = {env_id: construction_seconds(env_id) for env_id in ANT_IDS[1:] + POINT_IDS}

    print(
        f"commit {_git_commit()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}, gymnasium {gym.__version__}, numpy {np.__version__}"
    )
    reference = best["Ant-v5"]
    print("| env | steps/s | vs Ant-v5 | construction (make + reset, worst of 5) |")
    print("|---|---|---|---|")
    for env_id in ANT_IDS + POINT_IDS:
        ratio = best[env_id] / reference
        built = f"{build[env_id] * 1000:.0f} ms" if env_id in build else "-"
        print(f"| {env_id} | {best[env_id]:,.0f} | {ratio:.2f}x | {built} |")


if __name__ == "__main__":
    main()
