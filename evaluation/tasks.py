"""Benchmark of the tasks without a topology goal: ``coverage_floor``, ``switch``, ``lambda2_goal``.

Usage
-----
::

    python -m evaluation.tasks coverage_floor --policies star line noop random \\
        --sizes 15 30 --params 0.05 0.1 0.2 --seeds 200 --seed-base 10000 --max-steps 200
    python -m evaluation.tasks switch --policies switch --sizes 15 30 --seeds 200
    python -m evaluation.tasks lambda2_goal --policies planner --sizes 15 30 --seeds 200

Contract
--------
* One episode per policy × ``N`` × parameter × seed, all to the same cap (``--max-steps``;
  ``switch`` and ``lambda2_goal`` episodes stop when the env terminates). The same seed gives
  every policy the same initial tree, positions and (for ``switch`` / ``lambda2_goal``) the same
  flip step or goal, so rows pair by ``(N, param, seed)``.
* ``--params`` are the floors ``c`` of ``coverage_floor`` (the env's ``target``); the other two
  tasks have none (``param`` is then ``nan``). ``lambda2_goal`` runs with
  ``--lambda2-tol`` (default 0.05, its preset's).
* Policies: ``star``, ``line``, ``noop``, ``random``, ``ppo:PATH`` (resolved as by
  :mod:`evaluation.benchmark`, so a learned policy is refused in an env it was not trained
  for), ``switch`` (:class:`~baselines.switch.SwitchPolicy`), ``floor``
  (``coverage_floor`` only: :class:`~baselines.floor.FloorPolicy`) and ``planner`` (``lambda2_goal``
  only: :class:`~baselines.planner.PlannerPolicy` toward the task's goal tree, centralised).
* Each row (:func:`run_task_episode`): the final tree λ2 and coverage, ``above_floor`` (final
  λ2 >= c), ``success`` (``coverage_floor``: above the floor; the others: the env terminated,
  i.e. the goal was met), ``steps``, ``flip_step`` and ``steps_after_flip`` (``switch``),
  ``target_lambda2`` (``lambda2_goal``), committed operations and ``link_losses`` (tree links
  longer than ``R_range`` at the end). ``--out DIR`` writes ``DIR/tasks.csv``; the printed table
  (:func:`summarise`) gives success with Wilson 95 % intervals and the mean final coverage.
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

__all__ = ["TASKS", "main", "run_task_episode", "summarise"]

#: The tasks this benchmark runs, and the env options each fixes.
TASKS: dict[str, dict[str, Any]] = {
    "coverage_floor": {"objective": "coverage_floor"},
    "switch": {"objective": "switch", "target": "random"},
    "lambda2_goal": {"objective": "lambda2_goal", "target": "random"},
}


def _policy(name: str, env: Any, seed: int) -> Any:
    if name == "floor":
        if env.config.objective != "coverage_floor":
            raise ValueError("policy 'floor' runs on coverage_floor only (it reads its flag)")
        from baselines.floor import FloorPolicy

        return FloorPolicy.for_env(env)
    if name == "switch":
        from baselines.switch import SwitchPolicy

        return SwitchPolicy.for_env(env)
    if name == "planner":
        if env.config.objective != "lambda2_goal":
            raise ValueError("policy 'planner' runs on lambda2_goal only (toward its goal tree)")
        from baselines.planner import PlannerPolicy

        return PlannerPolicy(env, env.task.goal_tree)
    from evaluation.runner import PolicyContext, resolve_policy

    entry, arg = resolve_policy(name)
    wrong = {k: (v, getattr(env.config, k)) for k, v in entry.requires.items()}
    wrong = {k: ve for k, ve in wrong.items() if ve[0] != ve[1]}
    if wrong:
        from training.policy import mismatch_message

        raise ValueError(mismatch_message(name, wrong))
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
        "final_lambda2": lam,
        "final_coverage": coverage_area(env.positions, env.config.r_sense),
        "above_floor": float(lam >= param) if task == "coverage_floor" else math.nan,
        "terminated": float(terminated),
        "flip_step": math.nan,
        "steps_after_flip": math.nan,
        "target_lambda2": math.nan,
        "committed": int(info["ops_committed_total"]),
        "link_losses": link_losses(env.positions, env.tree.edge_array(), env.config.R_range),
    }
    if task == "switch":
        row["flip_step"] = env.task.flip_step
        row["steps_after_flip"] = steps - env.task.flip_step + 1 if terminated else math.nan
    if task == "lambda2_goal":
        row["target_lambda2"] = env.task.target_value
    ok = row["above_floor"] if task == "coverage_floor" else row["terminated"]
    row["success"] = float(ok == 1.0 and row["link_losses"] == 0)
    env.close()
    return row


def summarise(rows: Sequence[dict[str, Any]]) -> str:
    """A markdown table: per task × policy × N × param, episodes, success [Wilson 95 %], mean
    final coverage and λ2, and (``switch``) mean steps after the flip [t 95 %]."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["policy"], r["n"], r["param"]), []).append(r)
    out = [
        "| task | policy | N | param | episodes | success [95 % CI] | coverage [m²] | final λ2 "
        "| steps after flip [95 % CI] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (task, pol, n, param), rs in groups.items():
        k = int(sum(r["success"] for r in rs))
        lo, hi = wilson_interval(k, len(rs))
        after = [r["steps_after_flip"] for r in rs if not math.isnan(r["steps_after_flip"])]
        if len(after) >= 2:
            a_lo, a_hi = t_interval(after)
            after_s = f"{np.mean(after):.1f} [{a_lo:.1f}, {a_hi:.1f}]"
        else:
            after_s = "-"
        p = "-" if math.isnan(param) else f"{param:g}"
        out.append(
            f"| {task} | {pol} | {n} | {p} | {len(rs)} | {k / len(rs):.3f} [{lo:.3f}, {hi:.3f}] "
            f"| {np.mean([r['final_coverage'] for r in rs]):.2f} "
            f"| {np.mean([r['final_lambda2'] for r in rs]):.4f} | {after_s} |"
        )
    return "\n".join(out)


def _parser() -> argparse.ArgumentParser:
    doc = (__doc__ or "").split("\n")[0]
    p = argparse.ArgumentParser(prog="python -m evaluation.tasks", description=doc)
    p.add_argument("task", choices=tuple(TASKS))
    p.add_argument("--policies", nargs="+", required=True)
    p.add_argument("--sizes", nargs="+", type=int, default=[15])
    p.add_argument("--params", nargs="+", type=float, default=None)
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--seed-base", type=int, default=10000)
    p.add_argument("--max-steps", type=int, default=200)
    p.add_argument("--lambda2-tol", type=float, default=0.05)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=None)
    return p


def _run(job: tuple) -> dict[str, Any]:
    task, policy, n, seed, kw = job
    return run_task_episode(task, policy, n, seed, **kw)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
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
            if policy not in ("switch", "planner", "floor"):
                resolve_policy(policy)
            elif policy == "planner" and args.task != "lambda2_goal":
                raise ValueError("policy 'planner' runs on lambda2_goal only")
            elif policy == "floor" and args.task != "coverage_floor":
                raise ValueError("policy 'floor' runs on coverage_floor only")
    except (ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    kw = {"max_steps": args.max_steps, "lambda2_tol": args.lambda2_tol}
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
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        with open(args.out / "tasks.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    print(summarise(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
