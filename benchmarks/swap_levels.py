"""
Which level's change lost a solution? Evaluate the four pairings of two models' levels.

Given a model that solves the task (``--found``, e.g. the checkpoint of an evaluation that succeeded)
and a later one that no longer does (``--lost``), this evaluates, with ``learning.py``'s protocol
(deterministic, the evaluation target, success at the final step), each pairing of a high level and
a low level taken from either model. If the found high level with the lost low level fails, the low
level's change broke the solution; if the lost high level with the found low level fails, the high
level's did.

Usage::

    python benchmarks/swap_levels.py --env PointMaze-v0 --found results/x/checkpoints/hiro_seed0_step50000.zip \\
        --lost results/x/checkpoints/hiro_seed0_step75000.zip --episodes 20 --out results/x/swap_seed0.csv
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from learning import evaluate

from sb3_hiro import HIRO


def paired(high_path: str, low_path: str) -> HIRO:
    """The model of ``high_path`` with the low level (policy and its actor) of ``low_path``."""
    model = HIRO.load(high_path, device="cpu")
    model.policy.load_state_dict(HIRO.load(low_path, device="cpu").policy.state_dict())
    return model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="PointMaze-v0")
    parser.add_argument("--found", required=True, help="a model that solved the task")
    parser.add_argument("--lost", required=True, help="a later model that no longer does")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0, help="the evaluation's seed (learning.py: the run's seed)")
    parser.add_argument("--out", default=None, help="CSV to write (one row per pairing)")
    args = parser.parse_args()
    import sb3_hiro_envs  # noqa: F401  registers the envs

    rows = []
    for high_name, high_path in (("found", args.found), ("lost", args.lost)):
        for low_name, low_path in (("found", args.found), ("lost", args.lost)):
            result = evaluate(paired(high_path, low_path), args.env, args.episodes, args.seed)
            row = {"high_level": high_name, "low_level": low_name, **{k: round(v, 3) for k, v in result.items()}}
            print(row, flush=True)
            rows.append(row)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
