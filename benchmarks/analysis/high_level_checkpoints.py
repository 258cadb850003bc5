"""
What a run's high level proposed from the evaluation start, at each model the run kept.

A run of ``learning.py --checkpoint`` keeps the model of every evaluation
(``checkpoints/<row>_seed<k>_step<N>.zip``). For each of them, in order of steps, one deterministic
evaluation episode (the protocol's env, on its target, with the env kwargs the run was trained with)
gives :func:`sb3_hiro.diagnostics.high_level_snapshot`: the first goal's x, y and its value
``min(Q1, Q2)``; the value of goals at the full x, y range in eight directions, the best of them, its
margin over the proposal and their spread (``q_dir_spread``); the share of the episode's goal dims at
the edge of the goal range (``edge_share``); and the low level's x, y distance ratio to its subgoals.
A high level whose goals sit at the edge of the range while its critic values every direction
alike (``q_dir_spread`` near 0) is stuck: its actor's tanh is saturated, so its gradient is nearly
0, and its critic gives it no direction to move to.

Usage::

    python benchmarks/analysis/high_level_checkpoints.py --run results/antfall_3m --env AntFall-v0 --seed 0 \\
        --out results/antfall_3m/high_level_seed0.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from pathlib import Path
from typing import Any

import sb3_hiro  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO
from sb3_hiro.cli import check_env_id
from sb3_hiro.diagnostics import high_level_snapshot
from sb3_hiro.evaluation import episode_seed


def kept_models(run: Path, row: str, seed: int) -> list[tuple[int, Path]]:
    """The models a run kept at its evaluations, ``(step, path)`` in order of steps."""
    pattern = re.compile(rf"{re.escape(row)}_seed{seed}_step(\d+)\.zip")
    found = [(int(m.group(1)), path) for path in (run / "checkpoints").glob("*.zip") if (m := pattern.fullmatch(path.name))]
    return sorted(found)


def trained_env_kwargs(run: Path, row: str, seed: int) -> dict[str, Any]:
    """The env kwargs the run was trained with (``learning.py --env-kwargs``; none recorded: the env's defaults)."""
    record = run / "checkpoints" / f"{row}_seed{seed}_env_kwargs.json"
    return json.loads(record.read_text()) if record.exists() else {}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", required=True, help="a learning.py output folder whose run kept its models (--checkpoint)")
    parser.add_argument("--env", required=True, help="the run's task")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed")
    parser.add_argument("--row", default="hiro", help="the run's row name (its algo and --tag, e.g. hiro_multi)")
    parser.add_argument("--every", type=int, default=1, help="only every N-th kept model (and the last)")
    parser.add_argument("--out", required=True, help="the CSV to write, one row per kept model")
    args = parser.parse_args()
    check_env_id(parser, "--env", args.env)
    if args.every < 1:
        parser.error(f"--every must be a positive integer, got {args.every}")
    run = Path(args.run)
    models = kept_models(run, args.row, args.seed)
    if not models:
        parser.error(
            f"--run {args.run}: no {args.row}_seed{args.seed}_step<N>.zip under {run / 'checkpoints'}; "
            "the run must have been made with learning.py --checkpoint (see --row and --seed)"
        )
    models = models[:: args.every] + ([models[-1]] if (len(models) - 1) % args.every else [])
    env_kwargs = trained_env_kwargs(run, args.row, args.seed)

    rows = []
    for step, path in models:
        model = HIRO.load(path, device="cpu", custom_objects={"buffer_size": 1, "high_buffer_size": 1})
        # the episode of learning.py --diagnose for this seed, so that the two read alike
        row = {"step": step} | high_level_snapshot(model, args.env, seed=episode_seed(args.seed), env_kwargs=env_kwargs)
        rows.append(row)
        print(
            f"step {step}: goal0 ({row['goal0_x']:.2f}, {row['goal0_y']:.2f}), edge share {row['edge_share']:.2f}, "
            f"best direction {row['best_probe_dir']:.0f} deg, direction spread {row['q_dir_spread']:.3f}, "
            f"low ratio {row['low_ratio_mean']:.2f}"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
