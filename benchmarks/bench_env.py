"""Throughput of the swarm environment under random masked play (a script, not a test).

For each swarm size ``N`` and ``info_metrics`` mode, one thread, the default configuration
otherwise: ``runs`` runs of ``steps`` env steps each with uniformly random legal actions
(:func:`swarm_env.env.actions.sample_masked`), episodes reset as they end. Reports the median
over runs of

* ``env-steps/s`` -- ``steps / time spent inside env.step`` (the policy and resets excluded),
* ``agent-steps/s`` -- ``N`` times that,
* ``agent-st/s CPU`` -- the same from the process's CPU time inside ``env.step``
  (``time.process_time``): on a shared machine it discounts the time the process waited for
  a core, so it tracks what an idle machine gives more closely than the wall-clock figure,
* ``loop steps/s`` -- including the random policy (mask stacking + sampling) and resets,

plus the mean number of operations started per step. ``--profile N`` prints a cProfile of
``env.step`` for one size instead.

Run with one thread, e.g.::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/bench_env.py
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import os
import pstats
import statistics
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from swarm_env.env.actions import sample_masked  # noqa: E402
from swarm_env.env.parallel_env import parallel_env  # noqa: E402

SIZES = (15, 30, 60, 120, 250, 1000)
TARGETS = {60: 60_000, 1000: 100_000}  # agent-steps/s, from the issue


def _actions(env, obs, rng):
    masks = np.stack([obs[a]["action_mask"] for a in env.agents])
    return dict(zip(env.agents, sample_masked(rng, masks).tolist(), strict=True))


def run_once(n: int, mode: str, steps: int, seed: int) -> tuple[float, float, float, float]:
    """``(wall s in env.step, CPU s in env.step, wall s of the whole loop, ops per step)``."""
    env = parallel_env(n_robots=n, info_metrics=mode)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(3):  # warm-up (numba compilation, caches)
        obs, *_ = env.step(_actions(env, obs, rng))
        if not env.agents:
            obs, _ = env.reset()
    # A process's first full garbage collection (over every object the imports created) costs
    # tens of ms; take it here rather than inside the timed steps. GC stays enabled.
    gc.collect()
    in_step = cpu = 0.0
    started = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        act = _actions(env, obs, rng)
        t = time.perf_counter()
        c = time.process_time()
        obs, _, _, _, infos = env.step(act)
        cpu += time.process_time() - c
        in_step += time.perf_counter() - t
        started += next(iter(infos.values()))["ops_started"]
        if not env.agents:
            obs, _ = env.reset()
    total = time.perf_counter() - t0
    return in_step, cpu, total, started / steps


def bench(sizes, modes, steps_for, runs: int) -> None:
    load = os.getloadavg()[0]
    print(
        f"# {runs} runs per row, median; one thread; load average {load:.2f} on "
        f"{os.cpu_count()} CPUs (other processes slow every figure down)"
    )
    print(
        f"{'N':>5} {'mode':>6} {'env-steps/s':>12} {'agent-steps/s':>14} "
        f"{'agent-st/s CPU':>15} {'loop steps/s':>13} {'ops/step':>9} {'target wall/CPU':>16}"
    )
    for n in sizes:
        for mode in modes:
            steps = steps_for(n, mode)
            res = [run_once(n, mode, steps, seed) for seed in range(runs)]
            env_rate = statistics.median(steps / r[0] for r in res)
            cpu_rate = statistics.median(steps / r[1] for r in res)
            loop_rate = statistics.median(steps / r[2] for r in res)
            ops = statistics.mean(r[3] for r in res)
            target = TARGETS.get(n) if mode == "basic" else None
            mark = ""
            if target is not None:
                mark = "/".join(
                    "met" if r * n >= target else "MISSED" for r in (env_rate, cpu_rate)
                )
            print(
                f"{n:>5} {mode:>6} {env_rate:>12,.0f} {env_rate * n:>14,.0f} "
                f"{cpu_rate * n:>15,.0f} {loop_rate:>13,.0f} {ops:>9.1f} {mark:>16}",
                flush=True,
            )


def profile(n: int, mode: str, steps: int) -> None:
    env = parallel_env(n_robots=n, info_metrics=mode)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    acts = []
    prof = cProfile.Profile()
    for _ in range(steps):
        act = _actions(env, obs, rng)
        acts.append(act)
        prof.enable()
        obs, *_ = env.step(act)
        prof.disable()
        if not env.agents:
            obs, _ = env.reset()
    pstats.Stats(prof).sort_stats("tottime").print_stats(25)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--modes", nargs="+", default=["basic", "full"], choices=["basic", "full"])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--steps", type=int, default=0, help="steps per run (0: by size)")
    ap.add_argument("--profile", type=int, default=0, metavar="N")
    args = ap.parse_args()

    def steps_for(n: int, mode: str) -> int:
        if args.steps:
            return args.steps
        base = max(40, 60_000 // n) if n < 1000 else 60
        return base if mode == "basic" else max(20, base // 4)

    if args.profile:
        profile(args.profile, args.modes[0], steps_for(args.profile, args.modes[0]))
    else:
        bench(args.sizes, args.modes, steps_for, args.runs)


if __name__ == "__main__":
    main()
