"""The benchmark's figures (PNG, matplotlib's Agg backend; nothing is shown).

Contract
--------
Every function takes a sequence of :class:`~evaluation.metrics.EpisodeRecord` (any mix of
policies, sizes and seeds), writes PNG files into ``out_dir`` and returns their paths:

* :func:`plot_lambda2_coverage` -- per policy, λ2 of the tree, λ2 of the disk graph and
  coverage against time, one column per swarm size (the paper's Figs. 3-4): the mean over
  seeds as a line, the min-max spread as a band, the mean times to topology (dashed) and
  arrangement (dotted) as vertical lines. ``lambda2_coverage_<policy>.png``.
* :func:`plot_times` -- time to topology, to arrangement and to rest (seconds), and rounds to
  topology (with the operations committed and their lower bound) per size, mean ± std, one
  column per policy that has a target (Fig. 2). ``times.png``.
* :func:`plot_degrees` -- per policy, robots of degree 1 and 2 (path), 1 and >= 2 (star), or
  1, 2 and >= 3 (other) against time, per size. ``degrees_<policy>.png``.
* :func:`plot_trajectories` -- per size, one panel per policy for one episode (the lowest seed
  that recorded a trajectory): paths travelled (grey), initial positions red with the initial
  tree (faint red), final positions green with the final tree (Fig. 1).
  ``trajectories_n<N>.png``.
* :func:`make_plots` -- all of the above.

Series of different lengths (episodes end when their arrangement is done) are held at their
last value up to the longest one before averaging: an episode that has stopped keeps its
final state.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.metrics import EpisodeRecord

__all__ = [
    "make_plots",
    "plot_degrees",
    "plot_lambda2_coverage",
    "plot_times",
    "plot_trajectories",
]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "policy"


def _group(records: Sequence[EpisodeRecord]) -> dict[str, dict[int, list[EpisodeRecord]]]:
    out: dict[str, dict[int, list[EpisodeRecord]]] = {}
    for r in records:
        out.setdefault(str(r.meta["policy"]), {}).setdefault(int(r.meta["n"]), []).append(r)
    for by_n in out.values():
        for rs in by_n.values():
            rs.sort(key=lambda r: int(r.meta["seed"]))
    return {p: dict(sorted(by_n.items())) for p, by_n in out.items()}


def _stack(records: Sequence[EpisodeRecord], key: str) -> tuple[np.ndarray, np.ndarray]:
    """``(time, values)`` with ``values`` of shape ``(episodes, T)``, held at their last value."""
    length = max(len(r.series[key]) for r in records)
    dt = float(records[0].meta["step_duration"])
    vals = np.empty((len(records), length))
    for i, r in enumerate(records):
        s = r.series[key]
        vals[i, : len(s)] = s
        vals[i, len(s) :] = s[-1]
    return np.arange(length) * dt, vals


def _band(ax: Any, t: np.ndarray, v: np.ndarray, label: str, color: Any = None) -> None:
    mean = np.nanmean(v, axis=0)
    (line,) = ax.plot(t, mean, label=label, color=color, lw=1.5)
    if len(v) > 1:
        ax.fill_between(t, np.nanmin(v, 0), np.nanmax(v, 0), color=line.get_color(), alpha=0.2)


def _mean_measure(records: Sequence[EpisodeRecord], key: str) -> float:
    v = np.array([float(r.measures[key]) for r in records])
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def _event_lines(ax: Any, records: Sequence[EpisodeRecord]) -> None:
    for key, style in (("topology_time", "--"), ("arrangement_time", ":")):
        t = _mean_measure(records, key)
        if math.isfinite(t):
            ax.axvline(t, color="k", ls=style, lw=0.8)


def plot_lambda2_coverage(records: Sequence[EpisodeRecord], out_dir: str | Path) -> list[Path]:
    """λ2 tree / λ2 disk graph / coverage vs time, per policy (columns: sizes)."""
    plt = _plt()
    out = Path(out_dir)
    paths = []
    rows = (
        ("lambda2_tree", "λ2 of the tree"),
        ("lambda2_graph", "λ2 of the disk graph"),
        ("coverage", "coverage [m²]"),
    )
    for policy, by_n in _group(records).items():
        fig, axes = plt.subplots(
            len(rows), len(by_n), figsize=(4 * len(by_n), 2.6 * len(rows)), squeeze=False
        )
        for c, (n, rs) in enumerate(by_n.items()):
            for r_i, (key, label) in enumerate(rows):
                ax = axes[r_i, c]
                t, v = _stack(rs, key)
                _band(ax, t, v, f"N = {n}")
                _event_lines(ax, rs)
                if key == "lambda2_tree":
                    ax.set_yscale("log")
                ax.set_ylabel(label)
                ax.grid(alpha=0.3)
                if r_i == 0:
                    ax.set_title(f"{policy}, N = {n} ({len(rs)} seeds)")
            axes[-1, c].set_xlabel("time [s]")
        fig.suptitle("mean (line), min-max over seeds (band); topology --, arrangement :")
        fig.tight_layout()
        p = out / f"lambda2_coverage_{_slug(policy)}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths


def plot_times(records: Sequence[EpisodeRecord], out_dir: str | Path) -> list[Path]:
    """Time to topology / arrangement and rounds per size, for the policies with a target."""
    plt = _plt()
    groups = {
        p: by_n
        for p, by_n in _group(records).items()
        if any(r.meta["target"] != "none" for rs in by_n.values() for r in rs)
    }
    if not groups:
        return []
    fig, axes = plt.subplots(
        2, len(groups), figsize=(max(5.0, 4.2 * len(groups)), 6), squeeze=False
    )
    for c, (policy, by_n) in enumerate(groups.items()):
        sizes = list(by_n)
        x = np.arange(len(sizes))

        def stat(key: str, by_n: dict[int, list[EpisodeRecord]] = by_n) -> tuple[Any, Any]:
            m, s = [], []
            for rs in by_n.values():
                v = np.array([float(r.measures[key]) for r in rs])
                v = v[np.isfinite(v)]
                m.append(v.mean() if v.size else np.nan)
                s.append(v.std(ddof=1) if v.size > 1 else 0.0)
            return np.array(m), np.array(s)

        ax = axes[0, c]
        for off, key, label in (
            (-0.27, "topology_time", "topology transformed"),
            (0.0, "arrangement_time", "arrangement finished"),
            (0.27, "rest_time", "formation at rest"),
        ):
            m, s = stat(key)
            ax.bar(x + off, m, 0.27, yerr=s, capsize=3, label=label)
        ax.set_xticks(x, [str(n) for n in sizes])
        ax.set_title(policy)
        ax.set_ylabel("time [s]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")
        ax = axes[1, c]
        m, s = stat("topology_rounds")
        ax.bar(x, m, 0.5, yerr=s, capsize=3, color="tab:green", label="rounds to topology")
        mc, _ = stat("ops_committed_to_topology")
        ax.plot(x, mc, "o", color="tab:purple", label="operations committed")
        mb, _ = stat("lower_bound")
        if np.isfinite(mb).any():
            ax.plot(x, mb, "k_", ms=20, mew=2, label="operations lower bound")
        ax.set_xticks(x, [str(n) for n in sizes])
        ax.set_xlabel("swarm size N")
        ax.set_ylabel("rounds / operations (mean)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("mean ± std over the seeds that reached each event", fontsize=10)
    fig.tight_layout()
    p = Path(out_dir) / "times.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return [p]


def plot_degrees(records: Sequence[EpisodeRecord], out_dir: str | Path) -> list[Path]:
    """Degree counts vs time, per policy (columns: sizes)."""
    plt = _plt()
    paths = []
    for policy, by_n in _group(records).items():
        target = next(iter(by_n.values()))[0].meta["target"]
        keys = {
            "path": (("deg1", "deg = 1"), ("deg2", "deg = 2")),
            "star": (("deg1", "deg = 1"), ("deg_ge2", "deg ≥ 2")),
        }.get(target, (("deg1", "deg = 1"), ("deg2", "deg = 2"), ("deg_ge3", "deg ≥ 3")))
        fig, axes = plt.subplots(1, len(by_n), figsize=(4 * len(by_n), 3), squeeze=False)
        for c, (n, rs) in enumerate(by_n.items()):
            ax = axes[0, c]
            for key, label in keys:
                t, v = _stack(rs, key)
                _band(ax, t, v, label)
            _event_lines(ax, rs)
            ax.set_title(f"{policy}, N = {n}")
            ax.set_xlabel("time [s]")
            ax.set_ylabel("robots")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        fig.tight_layout()
        p = Path(out_dir) / f"degrees_{_slug(policy)}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths


def _draw_tree(ax: Any, pos: np.ndarray, edges: np.ndarray, **kw: Any) -> None:
    from matplotlib.collections import LineCollection

    if len(edges):
        ax.add_collection(LineCollection(pos[edges], **kw))


def plot_trajectories(records: Sequence[EpisodeRecord], out_dir: str | Path) -> list[Path]:
    """One trajectory picture per size: a panel per policy (lowest recorded seed)."""
    plt = _plt()
    by_n: dict[int, dict[str, EpisodeRecord]] = {}
    for r in sorted(records, key=lambda r: int(r.meta["seed"])):
        if r.trajectory is None:
            continue
        by_n.setdefault(int(r.meta["n"]), {}).setdefault(str(r.meta["policy"]), r)
    paths = []
    for n, by_p in sorted(by_n.items()):
        fig, axes = plt.subplots(1, len(by_p), figsize=(4 * len(by_p), 4), squeeze=False)
        for c, (policy, r) in enumerate(by_p.items()):
            ax = axes[0, c]
            traj = np.asarray(r.trajectory, dtype=np.float64)
            for i in range(traj.shape[1]):
                ax.plot(traj[:, i, 0], traj[:, i, 1], color="0.6", lw=0.6, zorder=1)
            _draw_tree(
                ax,
                r.initial_positions,
                r.initial_edges,
                colors="tab:red",
                alpha=0.3,
                linewidths=0.8,
                zorder=2,
            )
            _draw_tree(
                ax, r.final_positions, r.final_edges, colors="tab:green", linewidths=1.2, zorder=3
            )
            ax.scatter(*r.initial_positions.T, s=14, color="tab:red", zorder=4, label="initial")
            ax.scatter(*r.final_positions.T, s=14, color="tab:green", zorder=5, label="final")
            ax.set_aspect("equal", adjustable="datalim")
            ax.autoscale_view()
            t = r.measures["sim_time"]
            ax.set_title(f"{policy}, N = {n}, seed {r.meta['seed']} ({t:.0f} s)", fontsize=9)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.legend(fontsize=8, loc="best")
        fig.tight_layout()
        p = Path(out_dir) / f"trajectories_n{n}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths


def make_plots(records: Sequence[EpisodeRecord], out_dir: str | Path) -> list[Path]:
    """Every figure of the module, into ``out_dir`` (created if missing)."""
    if not records:
        raise ValueError("no episode records to plot")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    paths += plot_lambda2_coverage(records, out)
    paths += plot_times(records, out)
    paths += plot_degrees(records, out)
    paths += plot_trajectories(records, out)
    return paths
