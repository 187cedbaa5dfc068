"""TreePolicy against PlannerPolicy, paired by seed: the table of docs/baselines.md.

Usage::

    .venv/bin/python benchmarks/pair_tree_planner.py RESULTS.csv [RESULTS.csv ...]

Reads ``results.csv`` files of ``python -m evaluation.benchmark --policies tree planner
--planner-target random --stop-at topology`` (the two policies may come from separate runs
over the same seeds: the seed fixes the initial positions, the initial tree and the random
target, :func:`evaluation.runner.random_target_tree`). Prints one markdown row per (initial
tree, N): successes of each, link losses, the medians of committed operations, rounds and
simulated time to the target over each policy's successful episodes, and the median over the
seeds both reached of tree time / planner time.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from collections import defaultdict
from collections.abc import Sequence

POLICIES = ("tree", "planner")
#: How the benchmark's initial_tree column reads in the table.
FAMILY = {"random": "disk graph", "uniform": "uniform"}


def read(paths: Sequence[str]) -> dict[tuple[str, int], dict[str, dict[int, dict[str, str]]]]:
    """``{(initial_tree, n): {policy: {seed: row}}}``; a repeated (policy, seed) is an error."""
    cells: dict[tuple[str, int], dict[str, dict[int, dict[str, str]]]] = defaultdict(
        lambda: {p: {} for p in POLICIES}
    )
    for path in paths:
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                if row["policy"] not in POLICIES:
                    continue
                by_seed = cells[(row["initial_tree"], int(row["n"]))][row["policy"]]
                seed = int(row["seed"])
                if seed in by_seed:
                    raise ValueError(f"{path}: {row['policy']} seed {seed} appears twice")
                by_seed[seed] = row
    return cells


def _median(rows: Sequence[dict[str, str]], field: str) -> str:
    xs = [float(r[field]) for r in rows]
    return f"{statistics.median(xs):.1f}" if xs else "n/a"


def table(cells: dict[tuple[str, int], dict[str, dict[int, dict[str, str]]]]) -> str:
    out = [
        "| initial trees | N | tree / planner success | link losses | median ops (tree / planner)"
        " | median rounds | median time [s] | paired median time ratio (pairs) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (family, n), by in sorted(cells.items()):
        ok = {p: [r for r in by[p].values() if r["success"] == "1.0"] for p in POLICIES}
        both = [
            s
            for s in by["tree"]
            if s in by["planner"]
            and by["tree"][s]["success"] == "1.0"
            and by["planner"][s]["success"] == "1.0"
        ]
        ratios = [
            float(by["tree"][s]["topology_time"]) / float(by["planner"][s]["topology_time"])
            for s in both
        ]
        losses = sum(int(r["link_losses"]) for p in POLICIES for r in by[p].values())
        ratio = f"{statistics.median(ratios):.2f} ({len(both)})" if ratios else "n/a"
        succ = " / ".join(f"{len(ok[p])}/{len(by[p])}" for p in POLICIES)
        med = {
            f: " / ".join(_median(ok[p], f) for p in POLICIES)
            for f in ("ops_committed", "topology_rounds", "topology_time")
        }
        out.append(
            f"| {FAMILY.get(family, family)} | {n} | {succ} | {losses} | {med['ops_committed']} | "
            f"{med['topology_rounds']} | {med['topology_time']} | {ratio} |"
        )
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv", nargs="+", help="results.csv of evaluation.benchmark runs")
    print(table(read(ap.parse_args(argv).csv)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
