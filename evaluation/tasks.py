"""Benchmark of the tasks without a topology goal: ``coverage_floor``, ``switch``, ``lambda2_goal``.

Usage
-----
::

    python -m evaluation.tasks coverage_floor --policies star line noop random \\
        --sizes 15 30 --params 0.05 0.1 0.2 --seeds 200 --seed-base 10000 --max-steps 200
    python -m evaluation.tasks switch --policies switch --sizes 15 30 --seeds 200
    python -m evaluation.tasks lambda2_goal --policies planner --sizes 15 30 --seeds 200
    python -m evaluation.tasks coverage_floor --from-csv a/tasks.csv b/tasks.csv \
        --reference floor --out combined        # summarise saved rows, paired, Pareto plot

Contract
--------
* One episode per policy × ``N`` × parameter × seed, all to the same cap (``--max-steps``;
  ``switch`` and ``lambda2_goal`` episodes stop when the env terminates). The same seed gives
  every policy the same initial tree, positions and (for ``switch`` / ``lambda2_goal``) the same
  flip step or goal, so rows pair by ``(N, param, seed)``.
* ``--env KEY=VALUE`` sets another ``SwarmConfig`` field for every episode (as in
  :mod:`evaluation.benchmark`; recorded in the ``env_options`` column), e.g. the
  ``degree_encoding`` a learned policy was trained with.
* ``--params`` are the floors ``c`` of ``coverage_floor`` (the env's ``target``); the other two
  tasks have none (``param`` is then ``nan``). ``lambda2_goal`` runs with
  ``--lambda2-tol`` (default 0.05, its preset's).
* Policies: ``star``, ``line``, ``noop``, ``random``, ``ppo:PATH`` (resolved as by
  :mod:`evaluation.benchmark`, so a learned policy is refused in an env it was not trained
  for), ``switch`` (:class:`~baselines.switch.SwitchPolicy`), ``floor``
  (``coverage_floor`` only: :class:`~baselines.floor.FloorPolicy`), ``signal``
  (``lambda2_goal`` only: :class:`~baselines.signal.SignalPolicy`) and ``planner`` (``lambda2_goal``
  only: :class:`~baselines.planner.PlannerPolicy` toward the task's goal tree, centralised).
* Each row (:func:`run_task_episode`): the final tree λ2 and coverage, ``above_floor`` (final
  λ2 >= c), ``success`` (``coverage_floor``: above the floor; the others: the env terminated,
  i.e. the goal was met), ``steps``, ``flip_step`` and ``steps_after_flip`` (``switch``),
  ``target_lambda2`` (``lambda2_goal``), ``steps_to_goal`` (``switch``: steps after the flip;
  ``lambda2_goal``: steps; ``nan`` where the goal was not reached), committed operations,
  ``link_losses`` (tree links longer than ``R_range`` at the end), ``initial_lambda2`` and
  ``initial_tree`` (the edge array, hex: what pairs check).
* Outputs. ``--out DIR`` writes ``DIR/tasks.csv`` (and for ``coverage_floor``
  ``DIR/pareto.png``, :func:`plot_pareto`). The printed table (:func:`summarise`) gives success
  with Wilson 95 % intervals and the mean final coverage; ``--reference P`` adds every policy
  paired against ``P`` (:func:`paired`). ``--from-csv`` re-reads saved rows instead of running.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.metrics import link_losses
from evaluation.paired import t_interval, wilson_interval

__all__ = [
    "PAIRED_METRIC",
    "TASKS",
    "TASK_RULES",
    "main",
    "paired",
    "plot_pareto",
    "read_rows",
    "run_task_episode",
    "summarise",
]

#: The tasks this benchmark runs, and the env options each fixes.
TASKS: dict[str, dict[str, Any]] = {
    "coverage_floor": {"objective": "coverage_floor"},
    "switch": {"objective": "switch", "target": "random"},
    "lambda2_goal": {"objective": "lambda2_goal", "target": "random"},
}


#: The task references built here (not in the runner's registry), and the one task each runs on
#: (``None``: any task whose features they read).
TASK_RULES: dict[str, str | None] = {
    "floor": "coverage_floor",
    "signal": "lambda2_goal",
    "planner": "lambda2_goal",
    "switch": None,
}


def _check_rule(name: str, task: str) -> None:
    only = TASK_RULES[name]
    if only is not None and task != only:
        raise ValueError(f"policy {name!r} runs on {only} only")


def _policy(name: str, env: Any, seed: int) -> Any:
    if name in TASK_RULES:
        _check_rule(name, env.config.objective)
        if name == "planner":  # centralised, toward the episode's goal tree
            from baselines.planner import PlannerPolicy

            return PlannerPolicy(env, env.task.goal_tree)
        from baselines import FloorPolicy, SignalPolicy, SwitchPolicy

        cls = {"floor": FloorPolicy, "signal": SignalPolicy, "switch": SwitchPolicy}[name]
        return cls.for_env(env)
    from evaluation.runner import PolicyContext, check_requires, resolve_policy

    entry, arg = resolve_policy(name)
    check_requires(name, entry, env.config)
    return entry.make(PolicyContext(env, None, seed, arg))


def run_task_episode(
    task: str,
    policy: str,
    n: int,
    seed: int,
    *,
    param: float = math.nan,
    max_steps: int = 200,
    lambda2_tol: float = 0.05,
    env_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One episode of ``policy`` on ``task`` (module docstring); returns its row."""
    from swarm_env.topology_v2 import parallel_env

    if task not in TASKS:
        raise ValueError(f"task = {task!r} is invalid: must be one of {tuple(TASKS)}")
    kwargs: dict[str, Any] = {"n_robots": n, "max_steps": max_steps, **TASKS[task]}
    if task == "coverage_floor":
        kwargs["target"] = float(param)
    if task == "lambda2_goal":
        kwargs["lambda2_tol"] = lambda2_tol
    kwargs.update(env_options or {})
    env = parallel_env(**kwargs)
    obs, infos = env.reset(seed=seed)
    start = infos[env.possible_agents[0]]
    initial = (float(start["lambda2_tree"]), env.tree.edge_array().tobytes())
    pol = _policy(policy, env, seed)
    pol.reset(seed)
    steps, terminated = 0, False
    while env.agents:
        obs, _, terms, _, infos = env.step(pol.act(obs))
        steps += 1
        terminated = any(terms.values())
    info = infos[env.possible_agents[0]]
    lam = float(info["lambda2_tree"])
    from swarm_env.tasks.coverage import coverage_area

    row: dict[str, Any] = {
        "task": task,
        "policy": policy,
        "n": n,
        "param": float(param),
        "seed": seed,
        "max_steps": max_steps,
        "steps": steps,
        "initial_lambda2": initial[0],
        "initial_tree": initial[1].hex(),
        "final_lambda2": lam,
        "final_coverage": coverage_area(env.positions, env.config.r_sense),
        "above_floor": float(lam >= param) if task == "coverage_floor" else math.nan,
        "terminated": float(terminated),
        "flip_step": math.nan,
        "steps_after_flip": math.nan,
        "steps_to_goal": math.nan,
        "target_lambda2": math.nan,
        "committed": int(info["ops_committed_total"]),
        "link_losses": link_losses(env.positions, env.tree.edge_array(), env.config.R_range),
        "env_options": repr(dict(sorted((env_options or {}).items()))),
    }
    if task == "switch":
        row["flip_step"] = env.task.flip_step
        row["steps_after_flip"] = steps - env.task.flip_step + 1 if terminated else math.nan
    if task == "lambda2_goal":
        row["target_lambda2"] = env.task.target_value
        row["steps_to_goal"] = float(steps) if terminated else math.nan
    if task == "switch":
        row["steps_to_goal"] = row["steps_after_flip"]
    ok = row["above_floor"] if task == "coverage_floor" else row["terminated"]
    row["success"] = float(ok == 1.0 and row["link_losses"] == 0)
    env.close()
    return row


def _param_key(row: dict[str, Any]) -> float | None:
    """``param`` as a grouping key: ``None`` for the tasks without one (``nan`` is not equal to
    itself, so rows read back from a CSV would never group)."""
    return None if math.isnan(row["param"]) else row["param"]


def summarise(rows: Sequence[dict[str, Any]]) -> str:
    """A markdown table: per task × policy × N × param, episodes, success [Wilson 95 %], mean
    final coverage and λ2, and the mean ``steps_to_goal`` [t 95 %] of the episodes that reached
    their goal (``switch``: steps after the flip; ``lambda2_goal``: steps)."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["policy"], r["n"], _param_key(r)), []).append(r)
    out = [
        "| task | policy | N | param | episodes | success [95 % CI] | coverage [m²] | final λ2 "
        "| steps to goal [95 % CI] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (task, pol, n, param), rs in groups.items():
        k = int(sum(r["success"] for r in rs))
        lo, hi = wilson_interval(k, len(rs))
        after = [r["steps_to_goal"] for r in rs if not math.isnan(r["steps_to_goal"])]
        if len(after) >= 2:
            a_lo, a_hi = t_interval(after)
            after_s = f"{np.mean(after):.1f} [{a_lo:.1f}, {a_hi:.1f}]"
        else:
            after_s = "-"
        p = "-" if param is None else f"{param:g}"
        out.append(
            f"| {task} | {pol} | {n} | {p} | {len(rs)} | {k / len(rs):.3f} [{lo:.3f}, {hi:.3f}] "
            f"| {np.mean([r['final_coverage'] for r in rs]):.2f} "
            f"| {np.mean([r['final_lambda2'] for r in rs]):.4f} | {after_s} |"
        )
    return "\n".join(out)


#: The metric each task's paired comparison reads, and whether larger is better.
PAIRED_METRIC = {
    "coverage_floor": "final_coverage",
    "switch": "steps_to_goal",
    "lambda2_goal": "steps_to_goal",
}


def paired(rows: Sequence[dict[str, Any]], reference: str) -> str:
    """A markdown table of every other policy against ``reference``, paired by ``(N, param,
    seed)``: success of each side, and the mean paired difference (policy − reference) of
    :data:`PAIRED_METRIC` with its t 95 % interval. For ``coverage_floor`` the difference is
    over the pairs where **both** end above the floor (a policy that breaks the floor earns no
    coverage credit) and the count of those pairs is given; for the others over the pairs where
    both reached the goal. Rows of a pair must start from the same tree (``initial_tree``), else
    ``ValueError`` names the seed."""
    by: dict[tuple, dict[str, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["task"], r["n"], _param_key(r), r["seed"]), {})[r["policy"]] = r
    policies = sorted({r["policy"] for r in rows} - {reference})
    out = [
        f"| task | policy − {reference} | N | param | pairs | success (policy / ref) "
        "| both ok | mean diff [95 % CI] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple, list[tuple[dict[str, Any], dict[str, Any]]]] = {}
    for (task, n, param, seed), pols in by.items():
        ref = pols.get(reference)
        if ref is None:
            continue
        for pol in policies:
            r = pols.get(pol)
            if r is None:
                continue
            if r["initial_tree"] != ref["initial_tree"]:
                raise ValueError(
                    f"seed {seed} (N = {n}): {pol} and {reference} did not start from the same "
                    "tree; their rows are not a pair"
                )
            groups.setdefault((task, pol, n, param), []).append((r, ref))
    for (task, pol, n, param), pairs in sorted(groups.items(), key=lambda kv: str(kv[0])):
        metric = PAIRED_METRIC[task]
        ok = [(a, b) for a, b in pairs if a["success"] == 1.0 and b["success"] == 1.0]
        diffs = [a[metric] - b[metric] for a, b in ok]
        if len(diffs) >= 2:
            lo, hi = t_interval(diffs)
            d = f"{np.mean(diffs):+.2f} [{lo:+.2f}, {hi:+.2f}]"
        else:
            d = "-"
        sa = np.mean([a["success"] for a, _ in pairs])
        sb = np.mean([b["success"] for _, b in pairs])
        p = "-" if param is None else f"{param:g}"
        out.append(
            f"| {task} | {pol} | {n} | {p} | {len(pairs)} | {sa:.3f} / {sb:.3f} | {len(ok)} | {d} |"
        )
    return "\n".join(out)


def _short(policy: str) -> str:
    """A plot label: ``ppo:DIR/model.zip`` as ``ppo:DIR``, ``ppo:PATH/NAME.zip`` as
    ``ppo:NAME``, a rule as itself."""
    kind, sep, path = policy.partition(":")
    if not sep:
        return policy
    p = Path(path)
    return f"{kind}:{p.parent.name if p.name == 'model.zip' else p.stem}"


def plot_pareto(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """The (final λ2, final coverage) picture of ``coverage_floor`` rows: the mean of each policy
    (colour) × floor (marker), one panel per N, the floors as dotted lines; a marker with a black
    edge ended >= 95 % of its episodes above its floor. Returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    rows = [r for r in rows if r["task"] == "coverage_floor"]
    sizes = sorted({r["n"] for r in rows})
    floors = sorted({r["param"] for r in rows})
    policies = sorted({r["policy"] for r in rows})
    colors = {p: plt.cm.tab10(i % 10) for i, p in enumerate(policies)}
    markers = {c: "osD^vP*X"[j % 8] for j, c in enumerate(floors)}
    fig, axes = plt.subplots(1, len(sizes), figsize=(5.5 * len(sizes), 4.6), squeeze=False)
    for ax, n in zip(axes[0], sizes, strict=True):
        for c in floors:
            ax.axvline(c, color="0.6", lw=0.8, ls=":")
            for pol in policies:
                rs = [r for r in rows if r["n"] == n and r["param"] == c and r["policy"] == pol]
                if not rs:
                    continue
                ok = np.mean([r["success"] for r in rs]) >= 0.95
                ax.scatter(
                    np.mean([r["final_lambda2"] for r in rs]),
                    np.mean([r["final_coverage"] for r in rs]),
                    marker=markers[c],
                    color=colors[pol],
                    s=50,
                    edgecolors="k" if ok else "none",
                    linewidths=1.2,
                )
        ax.set_xscale("log")
        ax.set_xlabel("final λ2 of the tree (mean)")
        ax.set_ylabel("final coverage [m²] (mean)")
        ax.set_title(f"coverage_floor, N = {n}")
    handles = [
        Line2D([], [], ls="", marker="o", color=colors[p], label=_short(p)) for p in policies
    ] + [Line2D([], [], ls="", marker=markers[c], color="0.4", label=f"c = {c:g}") for c in floors]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=7)
    fig.suptitle("black edge: >= 95 % of episodes end above the floor c", fontsize=8)
    fig.tight_layout(rect=(0, 0.12, 1, 0.97))
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _parser() -> argparse.ArgumentParser:
    from evaluation.benchmark import add_env_option

    doc = (__doc__ or "").split("\n")[0]
    p = argparse.ArgumentParser(prog="python -m evaluation.tasks", description=doc)
    p.add_argument("task", choices=tuple(TASKS))
    p.add_argument("--policies", nargs="+", default=None)
    p.add_argument("--sizes", nargs="+", type=int, default=[15])
    p.add_argument("--params", nargs="+", type=float, default=None)
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed-base", type=int, default=10000)
    p.add_argument("--max-steps", type=int, default=200)
    p.add_argument("--lambda2-tol", type=float, default=0.05)
    p.add_argument("--workers", type=int, default=1)
    add_env_option(p)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--reference", default=None, help="also print every policy paired against it")
    p.add_argument(
        "--from-csv",
        type=Path,
        nargs="+",
        default=None,
        help="summarise these tasks.csv files (rows of TASK; --policies filters), run nothing",
    )
    return p


def _run(job: tuple) -> dict[str, Any]:
    task, policy, n, seed, kw = job
    return run_task_episode(task, policy, n, seed, **kw)


_TEXT_COLUMNS = ("task", "policy", "initial_tree", "env_options")
_INT_COLUMNS = ("n", "seed", "max_steps", "steps", "committed", "link_losses")


def read_rows(paths: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The rows of ``tasks.csv`` files, with their numbers parsed back."""
    rows = []
    for path in paths:
        with open(path, newline="") as fh:
            for r in csv.DictReader(fh):
                rows.append(
                    {
                        k: v if k in _TEXT_COLUMNS else int(v) if k in _INT_COLUMNS else float(v)
                        for k, v in r.items()
                    }
                )
    return rows


def _report(rows: Sequence[dict[str, Any]], args: argparse.Namespace) -> int:
    if not rows:
        print(f"error: no {args.task} rows", file=sys.stderr)
        return 2
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        with open(args.out / "tasks.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        if args.task == "coverage_floor":
            plot_pareto(rows, args.out / "pareto.png")
    print(summarise(rows))
    if args.reference is not None:
        if args.reference not in {r["policy"] for r in rows}:
            print(f"error: --reference {args.reference!r} ran in none of the rows", file=sys.stderr)
            return 2
        try:
            print()
            print(paired(rows, args.reference))
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.from_csv is not None:
        try:
            rows = [r for r in read_rows(args.from_csv) if r["task"] == args.task]
        except (OSError, KeyError, ValueError) as e:
            print(f"error: cannot read {args.from_csv}: {e}", file=sys.stderr)
            return 2
        if args.policies:
            rows = [r for r in rows if r["policy"] in args.policies]
        return _report(rows, args)
    if not args.policies:
        print("--policies is required (unless --from-csv)", file=sys.stderr)
        return 2
    if args.task == "coverage_floor" and not args.params:
        print("coverage_floor needs --params (the λ2 floors c)", file=sys.stderr)
        return 2
    if args.task != "coverage_floor" and args.params:
        print(f"{args.task} takes no --params", file=sys.stderr)
        return 2
    if args.seeds < 1 or args.seed_base < 0 or args.workers < 1:
        print("--seeds and --workers must be >= 1, --seed-base >= 0", file=sys.stderr)
        return 2
    params = args.params or [math.nan]
    from evaluation.runner import resolve_policy

    try:  # every name is checked before any episode runs
        for policy in args.policies:
            if policy in TASK_RULES:
                _check_rule(policy, args.task)
            else:
                resolve_policy(policy)
    except (ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from evaluation.benchmark import _check_env_options

    try:
        extra = dict(_check_env_options(dict(args.env_options)))
        if "lambda2_tol" in extra:
            raise ValueError("set lambda2_tol with --lambda2-tol")
    except (ValueError, TypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    kw = {"max_steps": args.max_steps, "lambda2_tol": args.lambda2_tol, "env_options": extra}
    jobs = [
        (args.task, policy, n, s, {**kw, "param": c})
        for n in args.sizes
        for c in params
        for policy in args.policies
        for s in range(args.seed_base, args.seed_base + args.seeds)
    ]
    try:
        if args.workers > 1:
            import concurrent.futures as cf
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            with cf.ProcessPoolExecutor(args.workers, mp_context=ctx) as pool:
                rows = list(pool.map(_run, jobs, chunksize=4))
        else:
            rows = [_run(j) for j in jobs]
    except (ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return _report(rows, args)


if __name__ == "__main__":
    raise SystemExit(main())
