"""Growth with N of the rules: a markdown table, log-log slopes and a plot (docs/scale.md).

Usage::

    .venv/bin/python benchmarks/plot_scale.py ROWS.csv [ROWS.csv ...] [--out docs/scale.png]

Reads the per-episode CSVs of ``benchmarks/bench_rules.py --csv`` (any mix of rules and
sizes). Prints one row per (rule, distances, N) -- means over the successful episodes, wall
time over all finished ones -- and the slope of a least-squares fit of log(mean) on log(N)
over every N present; plots time to topology and operations (with their lower bounds).
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STYLE = {"line": ("o", "tab:blue"), "star": ("s", "tab:orange")}  # marker, colour
FIELDS = ("sim_time", "steps", "rounds", "ops", "bound", "peel")
Key = tuple[str, str, int]


def summarise(paths: Sequence[str]) -> dict[Key, dict[str, float]]:
    groups: dict[Key, list[dict[str, str]]] = defaultdict(list)
    for p in paths:
        with open(p, newline="") as f:
            for r in csv.DictReader(f):
                groups[(r["rule"], r["distances"], int(r["n"]))].append(r)
    out = {}
    for key, rs in sorted(groups.items()):
        ok = [r for r in rs if r["success"] == "1"]
        s = {f: float(np.mean([float(r[f]) for r in ok])) if ok else math.nan for f in FIELDS}
        s["success"], s["episodes"] = len(ok), len(rs)
        s["wall"] = float(np.mean([float(r["wall"]) for r in rs]))
        s["wall_max"] = max(float(r["wall"]) for r in rs)
        out[key] = s
    return out


def slope(ns: Sequence[int], ys: Sequence[float]) -> float:
    """The least-squares slope of log(y) on log(N)."""
    return float(np.polyfit(np.log(ns), np.log(ys), 1)[0])


def table(summ: dict[Key, dict[str, float]]) -> str:
    lines = [
        "| rule | N | success | time [s] | steps | rounds | ops | lower bound | ops / bound |"
        " peel_bound | ops / peel | wall / episode [s] (max) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (rule, dist, n), s in summ.items():
        peel = f"{s['peel']:.1f} | {s['ops'] / s['peel']:.2f}" if rule == "line" else "- | -"
        lines.append(
            f"| {rule} ({dist}) | {n} | {s['success']}/{s['episodes']} | {s['sim_time']:.1f} |"
            f" {s['steps']:.0f} | {s['rounds']:.1f} | {s['ops']:.1f} | {s['bound']:.1f} |"
            f" {s['ops'] / s['bound']:.2f} | {peel} | {s['wall']:.1f} ({s['wall_max']:.1f}) |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+")
    ap.add_argument("--out", default="docs/scale.png")
    args = ap.parse_args(argv)
    summ = summarise(args.csv)
    print(table(summ) + "\n")
    fig, (ax_t, ax_o) = plt.subplots(1, 2, figsize=(11, 4.4))
    rules = sorted({k[:2] for k in summ})
    for rule, dist in rules:
        mark, col = STYLE.get(rule, ("^", "tab:green"))
        ns = sorted(n for (r, d, n) in summ if (r, d) == (rule, dist))
        ok = [n for n in ns if summ[(rule, dist, n)]["success"]]

        def get(f: str, ok: list[int] = ok, key: tuple[str, str] = (rule, dist)) -> list[float]:
            return [summ[(*key, n)][f] for n in ok]

        for f in FIELDS[:5] + (("peel",) if rule == "line" else ()):
            print(f"{rule} ({dist}) {f}: slope {slope(ok, get(f)):.2f} over N = {ok[0]}..{ok[-1]}")
        lab = f"{rule} ({dist} distances)"
        ax_t.loglog(ok, get("sim_time"), mark + "-", color=col, label=lab)
        ax_o.loglog(ok, get("ops"), mark + "-", color=col, label=f"{lab}: ops")
        if rule == "line":
            ax_o.loglog(ok, get("peel"), mark + "--", color=col, mfc="none", label="peel_bound")
            ax_o.loglog(ok, get("bound"), mark + ":", color=col, mfc="none", label="excess_degree")
        else:
            ax_o.loglog(ok, get("bound"), mark + "--", color=col, mfc="none", ms=10,
                        label="internal_nodes - 1 (= ops)")  # fmt: skip
    ax_t.set(xlabel="N (robots)", ylabel="simulated time to topology [s]", title="time to topology")
    ax_o.set(xlabel="N (robots)", ylabel="operations committed", title="operations vs lower bound")
    all_ns = sorted({k[2] for k in summ})
    for ax in (ax_t, ax_o):
        ax.set_xticks(all_ns, [str(n) for n in all_ns])
        ax.minorticks_off()
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("line and star rules vs N: disk-graph initial trees, held-out seeds from 10000")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
