"""
Which level's change lost a solution? Evaluate the four pairings of two models' levels.

Given a model that solves the task (``--found``, e.g. the checkpoint of an evaluation that succeeded)
and a later one that no longer does (``--lost``), this evaluates, with ``learning.py``'s protocol
(deterministic, the evaluation target, success at the final step), each pairing of a high level and
a low level taken from either model. If the found high level with the lost low level fails, the low
level's change broke the solution; if the lost high level with the found low level fails, the high
level's did. ``--runs`` does it for every run of ``learning.py`` output folders whose best evaluation
held on re-evaluation: its best model against its final one; ``--after-success`` for every success
of runs that kept the model of each evaluation (``learning.py --checkpoint``), against the next
evaluation that fell below it.

Usage::

    python benchmarks/analysis/swap_levels.py --runs results/x --episodes 10 --out results/x/swap_levels.csv
    python benchmarks/analysis/swap_levels.py --after-success results/x --episodes 10 --out results/x/swap_next.csv
    python benchmarks/analysis/swap_levels.py --env PointMaze-v0 --found results/x/checkpoints/hiro_seed0_step50000.zip \\
        --lost results/x/checkpoints/hiro_seed0_step75000.zip --episodes 20 --out results/x/swap_seed0.csv
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
from pathlib import Path

from sb3_hiro import HIRO
from sb3_hiro.cli import check_env_id, check_model_file, check_positive
from sb3_hiro.evaluation import episode_seed, evaluate, make_env


def paired(high_path: str, low_path: str) -> HIRO:
    """The model of ``high_path`` with the low level (policy and its actor) of ``low_path``."""
    model = HIRO.load(high_path, device="cpu")
    model.policy.load_state_dict(HIRO.load(low_path, device="cpu").policy.state_dict())
    return model


def plot(args: argparse.Namespace, pairings: list[tuple[str, str, str]]) -> None:
    """Each pairing's first evaluation episode (the reset seed ``sb3_hiro.evaluation.evaluate`` gives it), on the maze."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_hiro.trajectories import draw_episode

    fig, axes = plt.subplots(2, 2, figsize=(8.4, 8.4))
    for ax, (title, high_path, low_path) in zip(axes.flat, pairings, strict=True):
        env = make_env(args.env, evaluation=True)
        draw_episode(ax, paired(high_path, low_path), env, episode_seed(args.seed), title)
        env.close()
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(args.plot)), exist_ok=True)
    fig.savefig(args.plot, dpi=100)
    print(f"wrote {args.plot}")


def swap(env_id: str, found: str, lost: str, episodes: int, seed: int) -> tuple[list[dict], list[tuple[str, str, str]]]:
    """The evaluation of the four pairings (rows) and their (title, high-level model, low-level model)."""
    rows, pairings = [], []
    for high_name, high_path in (("found", found), ("lost", lost)):
        for low_name, low_path in (("found", found), ("lost", lost)):
            pairings.append((f"{high_name} high level, {low_name} low level", high_path, low_path))
            result = evaluate(paired(high_path, low_path), env_id, episodes, seed)
            row = {"high_level": high_name, "low_level": low_name, **{k: round(v, 3) for k, v in result.items()}}
            print(row, flush=True)
            rows.append(row)
    return rows, pairings


def run_pairs(runs: str, min_best: float) -> list[tuple[str, int, str, str]]:
    """
    In a ``learning.py`` output folder, each HIRO run whose best evaluation re-evaluated to at least
    ``min_best``: (run, seed, its best model, its final model).
    """
    pairs = []
    for best_csv in sorted(Path(runs, "best").glob("*_seed*.csv")):
        with open(best_csv, newline="") as f:
            best = next(csv.DictReader(f))
        name, seed = best_csv.stem, int(best["seed"])
        if best["algo"].startswith("hiro") and float(best["reeval_success_rate"]) >= min_best:
            pairs.append((name, seed, str(Path(runs, "models", f"{name}_best.zip")), str(Path(runs, "models", f"{name}.zip"))))
    return pairs


def next_evaluation_pairs(out: str, min_best: float) -> list[tuple[str, int, str, str]]:
    """
    In a ``learning.py --checkpoint`` output folder, each HIRO evaluation with success of at least
    ``min_best`` followed by one below it: (run and steps, seed, the model of that evaluation, the next's).
    """
    pairs = []
    for run_csv in sorted(Path(out, "runs").glob("*_seed*.csv")):
        with open(run_csv, newline="") as f:
            rows = [row for row in csv.DictReader(f) if row["algo"].startswith("hiro")]
        for found, lost in itertools.pairwise(rows):
            if float(found["success_rate"]) >= min_best > float(lost["success_rate"]):
                model = Path(out, "checkpoints", run_csv.stem)
                pairs.append((
                    f"{run_csv.stem} {found['step']} -> {lost['step']}",
                    int(found["seed"]),
                    f"{model}_step{found['step']}.zip",
                    f"{model}_step{lost['step']}.zip",
                ))  # fmt: skip
    return pairs


def write_csv(rows: list[dict], path: str) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="PointMaze-v0")
    parser.add_argument("--found", help="a model that solved the task")
    parser.add_argument("--lost", help="a later model that no longer does")
    parser.add_argument(
        "--runs",
        nargs="+",
        help="instead of --found/--lost: learning.py output folders; each HIRO run whose best evaluation, re-evaluated, "
        "reached --min-best is paired as its best model (found) and its final one (lost)",
    )
    parser.add_argument(
        "--after-success",
        nargs="+",
        help="instead: learning.py --checkpoint output folders; each evaluation that reached --min-best is paired with "
        "the next one if that fell below it (the models of both evaluations)",
    )
    parser.add_argument(
        "--min-best", type=float, default=0.5, help="the success a best (--runs) or an evaluation (--after-success) must reach"
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0, help="the evaluation's seed (learning.py: the run's seed)")
    parser.add_argument("--out", default=None, help="CSV to write (one row per pairing)")
    parser.add_argument("--plot", default=None, help="PNG to draw: each pairing's first evaluation episode on the maze")
    args = parser.parse_args()
    import sb3_hiro_envs  # noqa: F401  registers the envs

    check_env_id(parser, "--env", args.env)
    check_model_file(parser, "--found", args.found)
    check_model_file(parser, "--lost", args.lost)
    check_positive(parser, episodes=args.episodes)
    for flag, folders in (("--runs", args.runs), ("--after-success", args.after_success)):
        for folder in folders or []:
            if not os.path.isdir(folder):
                parser.error(f"{flag} {folder}: no such folder (a learning.py --out folder)")

    if args.runs or args.after_success:
        rows = []
        folders = [(folder, run_pairs) for folder in args.runs or []]
        folders += [(folder, next_evaluation_pairs) for folder in args.after_success or []]
        for folder, pairing in folders:
            for name, seed, found, lost in pairing(folder, args.min_best):
                print(f"== {folder}: {name}", flush=True)
                rows += [{"run": name, "seed": seed, **row} for row in swap(args.env, found, lost, args.episodes, seed)[0]]
        if rows and args.out:
            write_csv(rows, args.out)
        return
    if not (args.found and args.lost):
        parser.error("give --found and --lost, --runs or --after-success")
    rows, pairings = swap(args.env, args.found, args.lost, args.episodes, args.seed)
    if args.plot:
        plot(args, pairings)
    if args.out:
        write_csv(rows, args.out)


if __name__ == "__main__":
    main()
