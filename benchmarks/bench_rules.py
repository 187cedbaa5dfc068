"""A rule sweep: one rule over tree families × distance presets × swarm sizes × seeds.

Usage::

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_rules.py \\
        --rule line --sizes 15 30 60 120 --seeds 50 --seed-base 10000 \\
        [--families disk uniform] [--distances default paper] [--max-steps M] \\
        [--workers 1] [--csv PATH]

Every episode is built and run with :mod:`evaluation.runner` (``distances_for``,
``preset_options``, ``env_options_for`` and ``run_policy`` with ``stop_at="topology"``): the
env gets the objective of the rule's target (``lambda2``/``min`` for a path, ``lambda2``/``max``
for a star), so an episode ends when the env terminates -- the target tree is reached and no
operation is pending -- or at the step cap (default ``400 + 20 N``, the benchmark's).

Tree families (the initial tree; the env places the robots from the seed):

* ``disk`` -- the env's default reset: a uniformly random spanning tree of the ``R_range`` disk
  graph of a random connected placement;
* ``uniform`` -- a uniformly random labelled tree (a uniform random Prüfer sequence drawn from
  ``(seed, N)``), passed as ``initial_tree`` and realised by the env's placement.

One row per (family, distances, N), over the seeds:

* ``succ`` -- episodes that reached the target with no link loss, of those run;
* ``ops`` -- mean operations committed up to the target, over successful episodes;
* ``bound`` -- mean lower bound over the same episodes (``excess_degree`` for a path,
  ``internal_nodes - 1`` for a star: ``Target.lower_bound``);
* ``ops/bnd`` -- ``ops / bound`` (the ratio of the two means; ``nan`` when the mean bound is 0);
* ``peel``, ``ops/peel`` -- for a path only: the mean of :func:`baselines.line.peel_bound` of the
  initial tree (a sharper lower bound: ``excess_degree`` summed over the tree and its successive
  internal subtrees) over the same episodes, and ``ops`` over it (``nan`` for a star);
* ``steps``, ``max st`` -- mean and max env steps to the target (successful episodes);
* ``time`` -- mean simulated seconds to the target;
* ``abort run`` -- the most times one operation aborted in a row, over all episodes: per
  operation *value* (``env.last_aborts`` after each step), a streak grows by one at each abort
  and restarts when that same operation commits (so an operation that aborts, is retried later
  and aborts again counts 2, whatever happened in between);
* ``aborts`` -- mean aborted operations per episode.

Rules are looked up in :data:`RULES` (name -> :class:`Rule`); :func:`register_rule` adds one
(e.g. ``tree`` once ``baselines/tree.py`` exists), and ``--rule module:Class@kind`` names a
decentralised policy class built with ``Class.for_env(env)`` pursuing target ``kind``
(``path`` or ``star``) without registering it.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy is imported

import argparse  # noqa: E402
import concurrent.futures as cf  # noqa: E402
import csv  # noqa: E402
import importlib  # noqa: E402
import math  # noqa: E402
import multiprocessing as mp  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from baselines.line import peel_bound  # noqa: E402
from evaluation.metrics import Target  # noqa: E402
from evaluation.runner import (  # noqa: E402
    DISTANCES,
    default_max_steps,
    distances_for,
    env_options_for,
    preset_options,
    run_policy,
    uniform_initial_tree,
)
from swarm_env.topology.tree import Tree  # noqa: E402
from swarm_env.topology_v2 import parallel_env  # noqa: E402

FAMILIES: tuple[str, ...] = ("disk", "uniform")
_KINDS = ("path", "star")


@dataclass(frozen=True)
class Rule:
    """A rule of the sweep: the target it pursues and where its policy class lives.

    ``spec`` is ``"module:Class"``; the policy is ``Class.for_env(env)`` (a
    :class:`~baselines.base.DecentralisedPolicy` reads only the env's space facts).
    """

    kind: str
    spec: str

    def make(self, env: Any) -> Any:
        module, _, cls = self.spec.partition(":")
        return getattr(importlib.import_module(module), cls).for_env(env)


#: Rules by name.
RULES: dict[str, Rule] = {
    "line": Rule("path", "baselines.line:LinePolicy"),
    "star": Rule("star", "baselines.star:StarPolicy"),
}


def register_rule(name: str, kind: str, spec: str) -> None:
    """Add rule ``name``: policy class ``spec`` (``"module:Class"``) pursuing ``kind``."""
    if kind not in _KINDS:
        raise ValueError(f"rule {name!r}: kind = {kind!r} is invalid: must be one of {_KINDS}")
    if spec.count(":") != 1:
        raise ValueError(f"rule {name!r}: spec = {spec!r} must be 'module:Class'")
    RULES[name] = Rule(kind, spec)


def resolve_rule(name: str) -> Rule:
    """The rule named ``name`` (a key of :data:`RULES`, or ``module:Class@kind``)."""
    if name in RULES:
        return RULES[name]
    spec, sep, kind = name.rpartition("@")
    if sep and spec.count(":") == 1 and kind in _KINDS:
        return Rule(kind, spec)
    raise KeyError(f"unknown rule {name!r}; known: {sorted(RULES)} or 'module:Class@kind'")


class _AbortWatch:
    """The env, seen by :func:`run_policy`, with the abort streaks of every step recorded."""

    def __init__(self, env: Any) -> None:
        self._env = env
        self.streak: dict[Any, int] = {}
        self.max_streak = 0
        self.aborts = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        self.streak.clear()
        self.max_streak = self.aborts = 0
        return self._env.reset(*args, **kwargs)

    def step(self, actions: Any) -> Any:
        out = self._env.step(actions)
        for op in self._env.last_commits:
            self.streak.pop(op, None)
        for op in self._env.last_aborts:
            self.aborts += 1
            s = self.streak[op] = self.streak.get(op, 0) + 1
            self.max_streak = max(self.max_streak, s)
        return out


def run_one(task: tuple[str, str, str, int, int, int | None]) -> dict[str, Any]:
    """One episode: ``(rule, family, distances, n, seed, max_steps)`` -> a result row."""
    rule_name, family, dist, n, seed, max_steps = task
    rule = resolve_rule(rule_name)
    cap = default_max_steps(n) if max_steps is None else int(max_steps)
    opts: dict[str, Any] = {
        **distances_for(n, dist),
        **preset_options(n, dist),
        **env_options_for(rule.kind),
    }
    if family == "uniform":
        opts["initial_tree"] = uniform_initial_tree(n, seed)
    elif family != "disk":
        raise ValueError(f"family = {family!r} is invalid: must be one of {FAMILIES}")
    env = _AbortWatch(parallel_env(n_robots=n, max_steps=cap, **opts))
    peel = math.nan
    try:
        rec = run_policy(
            env,
            lambda ctx: rule.make(ctx.env),
            Target(rule.kind),
            seed=seed,
            max_steps=cap,
            stop_at="topology",
            sample_geometry=False,  # none of the columns need it; O(N^3) a step at large N
        )
        if rule.kind == "path":
            peel = peel_bound(_initial_tree(rec))
    finally:
        env.close()
    m = rec.measures
    return {
        "rule": rule_name,
        "family": family,
        "distances": dist,
        "n": n,
        "seed": seed,
        "success": int(m["success"] == 1.0),
        "ops": m["ops_committed_to_topology"],
        "ops_started": m["ops_started"],
        "bound": m["lower_bound"],
        "peel": peel,
        "steps": m["topology_step"],
        "sim_time": m["topology_time"],
        "rounds": m["topology_rounds"],
        "aborts": env.aborts,
        "max_abort_streak": env.max_streak,
        "wall": m["wall_time"],
    }


def _initial_tree(rec: Any) -> Tree:
    return Tree(len(rec.initial_positions), [tuple(map(int, e)) for e in rec.initial_edges])


def run_all(
    tasks: Sequence[tuple[str, str, str, int, int, int | None]],
    workers: int,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every task (in ``workers`` spawned processes if > 1); rows in task order."""
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    if workers <= 1:
        for i, t in enumerate(tasks):
            rows[i] = run_one(t)
            if on_row:
                on_row(rows[i])
    else:
        with cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            futs = {pool.submit(run_one, t): i for i, t in enumerate(tasks)}
            for f in cf.as_completed(futs):
                rows[futs[f]] = f.result()
                if on_row:
                    on_row(rows[futs[f]])
    return [r for r in rows if r is not None]


def _mean(xs: Sequence[float]) -> float:
    return float(np.mean(xs)) if len(xs) else math.nan


def summarise(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary per (family, distances, n), sorted so (see the module doc)."""
    groups: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    for r in sorted(rows, key=lambda r: (r["family"], r["distances"], r["n"])):
        groups.setdefault((r["family"], r["distances"], r["n"]), []).append(r)
    out = []
    for (fam, dist, n), rs in groups.items():
        ok = [r for r in rs if r["success"]]
        ops, bound = _mean([r["ops"] for r in ok]), _mean([r["bound"] for r in ok])
        peel = _mean([r["peel"] for r in ok])
        out.append(
            {
                "family": fam,
                "distances": dist,
                "n": n,
                "success": len(ok),
                "episodes": len(rs),
                "ops": ops,
                "bound": bound,
                "ratio": ops / bound if bound > 0 else math.nan,
                "peel": peel,
                "peel_ratio": ops / peel if peel > 0 else math.nan,
                "steps": _mean([r["steps"] for r in ok]),
                "max_steps": max((int(r["steps"]) for r in ok), default=0),
                "sim_time": _mean([r["sim_time"] for r in ok]),
                "max_abort_streak": max(int(r["max_abort_streak"]) for r in rs),
                "aborts": _mean([r["aborts"] for r in rs]),
            }
        )
    return out


def format_table(summary: Sequence[dict[str, Any]]) -> str:
    head = (
        f"{'family':<8}{'dist':<8}{'N':>5}{'succ':>9}{'ops':>8}{'bound':>8}{'ops/bnd':>9}"
        f"{'peel':>8}{'ops/peel':>9}"
        f"{'steps':>8}{'max st':>8}{'time s':>8}{'abort run':>10}{'aborts':>8}"
    )
    lines = [head, "-" * len(head)]
    for s in summary:
        lines.append(
            f"{s['family']:<8}{s['distances']:<8}{s['n']:>5}"
            f"{str(s['success']) + '/' + str(s['episodes']):>9}{s['ops']:>8.2f}{s['bound']:>8.2f}"
            f"{s['ratio']:>9.3f}{s['peel']:>8.2f}{s['peel_ratio']:>9.3f}{s['steps']:>8.1f}{s['max_steps']:>8d}{s['sim_time']:>8.1f}"
            f"{s['max_abort_streak']:>10d}{s['aborts']:>8.2f}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rule", default="line", help=f"one of {sorted(RULES)} or module:Class@kind")
    ap.add_argument("--sizes", type=int, nargs="+", default=[15, 30, 60, 120])
    ap.add_argument("--seeds", type=int, default=50, help="seeds per (family, distances, N)")
    ap.add_argument("--seed-base", type=int, default=0, help="10000 for held-out measurement")
    ap.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES))
    ap.add_argument("--distances", nargs="+", choices=DISTANCES, default=list(DISTANCES))
    ap.add_argument("--max-steps", type=int, default=None, help="default 400 + 20 N")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--csv", default=None, help="write one row per episode here")
    ap.add_argument("--quiet", action="store_true", help="no per-episode progress on stderr")
    args = ap.parse_args(argv)
    try:
        resolve_rule(args.rule)
    except KeyError as e:
        ap.error(str(e.args[0]))
    if any(n < 2 for n in args.sizes):
        ap.error(f"--sizes must all be >= 2, got {args.sizes}")
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    if args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    if args.max_steps is not None and args.max_steps < 1:
        ap.error(f"--max-steps must be >= 1, got {args.max_steps}")
    # Smallest swarms first, so a run cut short still has complete rows for them.
    tasks = [
        (args.rule, fam, dist, n, args.seed_base + s, args.max_steps)
        for n in sorted(args.sizes)
        for fam in args.families
        for dist in args.distances
        for s in range(args.seeds)
    ]
    done = [0]

    def progress(r: dict[str, Any]) -> None:
        done[0] += 1
        if not args.quiet:
            print(
                f"[{done[0]}/{len(tasks)}] {r['family']} {r['distances']} N={r['n']} "
                f"seed={r['seed']}: success={r['success']} ops={r['ops']} bound={r['bound']} "
                f"steps={r['steps']} ({r['wall']:.1f} s)",
                file=sys.stderr,
                flush=True,
            )

    rows: list[dict[str, Any]] = []
    out = open(args.csv, "w", newline="") if args.csv else None  # noqa: SIM115
    writer: csv.DictWriter | None = None

    def on_row(r: dict[str, Any]) -> None:
        nonlocal writer
        rows.append(r)
        if out is not None:  # row by row, so a run cut short keeps what it measured
            if writer is None:
                writer = csv.DictWriter(out, fieldnames=list(r))
                writer.writeheader()
            writer.writerow(r)
            out.flush()
        progress(r)

    # SIGTERM (e.g. from `timeout`) ends the run like Ctrl-C: the table of what finished.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    t0 = time.perf_counter()
    cut = False
    try:
        run_all(tasks, args.workers, on_row)
    except KeyboardInterrupt:
        cut = True
    finally:
        if out is not None:
            out.close()
    wall = time.perf_counter() - t0
    print(
        f"rule {args.rule}; {args.seeds} seed(s) from {args.seed_base}; step cap "
        f"{args.max_steps if args.max_steps is not None else '400 + 20 N'}; "
        f"{len(rows)} of {len(tasks)} episodes in {wall:.1f} s on {args.workers} worker(s)"
        + (" (cut short: the table covers the finished episodes)" if cut else "")
    )
    if rows:
        print(format_table(summarise(rows)))
    return 1 if cut else 0


if __name__ == "__main__":
    raise SystemExit(main())
