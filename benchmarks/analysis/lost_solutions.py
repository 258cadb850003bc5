"""
What changes when a found solution is lost: the ``--diagnose`` rows of ``benchmarks/learning.py``
around each evaluation that succeeded and was followed by one that did not.

For every such pair (evaluation k with final-step success >= ``--threshold``, evaluation k + 1 below
it) it prints, before and after: the first goal the high level proposes from the evaluation start
(x, y), its value, the best of the probe directions and its margin over the proposal, the low level's
distance ratio to its subgoals, and how the correction relabels the latest windows (all of them and
those that start in the ``--diagnose-region``). It also writes them to ``<out>/lost_solutions.csv``.

Usage::

    python benchmarks/analysis/lost_solutions.py --out results/peer_differences
"""

from __future__ import annotations

import argparse
import csv
import itertools
from pathlib import Path

#: the columns shown, with a short name each
COLUMNS = {
    "goal0_x": "g0 x",
    "goal0_y": "g0 y",
    "q_goal0": "Q(g0)",
    "best_probe_dir": "best dir",
    "q_best_probe_minus_goal0": "Q margin",
    "low_ratio_mean": "low ratio",
    "original_goal_rate": "orig. kept",
    "mean_shift": "shift",
    "score_original": "score orig.",
    "region_windows": "region n",
    "region_original_goal_rate": "region kept",
    "region_score_original": "region score",
}


def lost_pairs(out: str, threshold: float) -> list[dict[str, str]]:
    """The (before, after) diagnostic rows of each success followed by a failure, in every run of ``out``."""
    pairs = []
    for path in sorted((Path(out) / "diagnostics").glob("*.csv")):
        with open(path) as f:
            rows = list(csv.DictReader(f))
        for before, after in itertools.pairwise(rows):
            if float(before["success_rate"]) >= threshold > float(after["success_rate"]):
                for when, row in (("before", before), ("after", after)):
                    pairs.append({"run": f"{row['algo']} seed {row['seed']}", "when": when, **row})
    return pairs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="the --out folder of benchmarks/learning.py --diagnose runs")
    parser.add_argument("--threshold", type=float, default=0.5, help="the success that counts as found")
    args = parser.parse_args()
    pairs = lost_pairs(args.out, args.threshold)
    if not pairs:
        print(f"no evaluation at success >= {args.threshold} followed by a lower one in {args.out}/diagnostics")
        return
    header = ["run", "when", "step", "success_rate", *COLUMNS]
    print(" | ".join(["run", "when", "step", "success", *COLUMNS.values()]))
    for pair in pairs:
        cells = [pair["run"], pair["when"], pair["step"], pair["success_rate"]]
        cells += [f"{float(pair[key]):.2f}" if pair.get(key) not in (None, "") else "" for key in COLUMNS]
        print(" | ".join(cells))
    with open(Path(args.out) / "lost_solutions.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=header, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(pairs)


if __name__ == "__main__":
    main()
