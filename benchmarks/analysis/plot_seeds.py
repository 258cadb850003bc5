"""
Every seed's learning curve of an experiment of ``benchmarks/learning.py``, with the paper's value as a line.

It reads ``<out>/runs/*.csv`` (one row per evaluation) and draws, per row of the experiment (``algo``),
one line per seed: the final-step success rate, or the evaluation reward where the task has no
success (AntGather). ``--paper`` draws the paper's value (Table 1, best policy of 10M steps) as a
dashed line. The figure goes to ``<out>/seeds.png``::

    python benchmarks/analysis/plot_seeds.py --out results/antmaze_2500k --title AntMaze-v0 --paper 0.99
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path


def read_runs(out: Path) -> dict[str, dict[int, list[dict[str, str]]]]:
    """The evaluation rows of ``out/runs/*.csv``, by row name (``algo``) and seed."""
    runs: dict[str, dict[int, list[dict[str, str]]]] = {}
    for path in sorted((out / "runs").glob("*.csv")):
        with open(path) as f:
            rows = list(csv.DictReader(f))
        if rows:
            runs.setdefault(rows[0]["algo"], {})[int(rows[0]["seed"])] = rows
    return runs


def measure(runs: dict[str, dict[int, list[dict[str, str]]]]) -> str:
    """``success_rate`` where any row has one, else ``episode_return`` (a task scored by its reward)."""
    for seeds in runs.values():
        for rows in seeds.values():
            if any(math.isfinite(float(row.get("success_rate") or "nan")) for row in rows):
                return "success_rate"
    return "episode_return"


def plot_seeds(out: Path, title: str, paper: float | None = None) -> Path:
    """Draw every seed of every row of the experiment in ``out`` into ``out/seeds.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = read_runs(out)
    if not runs:
        raise FileNotFoundError(f"--out {out}: no runs/*.csv there (write them with benchmarks/learning.py)")
    key = measure(runs)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    styles = ["-", "--", ":", "-."]
    for index, (algo, seeds) in enumerate(runs.items()):
        for number, (seed, rows) in enumerate(sorted(seeds.items())):
            steps = [int(row["step"]) for row in rows]
            values = [float(row.get(key) or "nan") for row in rows]
            style = {"color": f"C{number}", "linestyle": styles[index % len(styles)], "label": f"{algo}, seed {seed}"}
            # a marker per evaluation, so that a run's first row shows before it has a line
            ax.plot(steps, values, marker=".", markersize=4, **style)
    if paper is not None:
        ax.axhline(paper, color="black", linestyle="--", linewidth=1, label=f"paper (best of 10M steps): {paper:g}")
    ax.set_xlabel("env steps")
    ax.set_xlim(left=0)
    ax.set_ylabel("success rate (final step)" if key == "success_rate" else "evaluation reward (apples minus bombs)")
    if key == "success_rate":
        ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{title}: every seed")
    fig.tight_layout()
    path = out / "seeds.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="the experiment's folder (learning.py's --out)")
    parser.add_argument("--title", default="", help="the figure's title, e.g. the env ID")
    parser.add_argument("--paper", type=float, default=None, help="the paper's value, drawn as a dashed line")
    args = parser.parse_args()
    print(plot_seeds(Path(args.out), args.title or Path(args.out).name, args.paper))


if __name__ == "__main__":
    main()
