"""Time of :func:`swarm_env.env.observations.neighbor_slots` (a script).

For each swarm size ``N`` and tree kind (``random``: a uniformly random labelled tree, from a
random Prüfer sequence; ``star``: one hub of degree ``N - 1``, so every call takes the
``max_degree > K`` branch), one thread, ``K = 8``, ``visibility = "internal_first"`` and
positions uniform in a square of side ``sqrt(N)``: ``runs`` rounds of ``calls`` calls on
``trees`` different trees, each round's time per call, median over rounds, in µs: wall clock
and the process's CPU time (``time.process_time``; on a shared machine it discounts the time
spent waiting for a core).

Run with one thread, e.g.::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/bench_slots.py
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from swarm_env.env.observations import TreeArrays, neighbor_slots  # noqa: E402
from swarm_env.topology.prufer import tree_from_prufer  # noqa: E402

SIZES = (15, 60, 1000)
K = 8


def _cases(n: int, kind: str, count: int, seed: int) -> list[tuple[TreeArrays, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        if kind == "star":
            edges = np.array([(0, j) for j in range(1, n)], np.int64)
        else:
            edges = tree_from_prufer(rng.integers(0, n, n - 2).tolist(), n).edge_array()
        pos = rng.uniform(0.0, np.sqrt(n), (n, 2))
        out.append((TreeArrays.from_edges(n, edges), pos))
    return out


def time_per_call(cases, calls: int, runs: int) -> tuple[float, float]:
    """Medians over ``runs`` rounds of the mean wall and CPU time per call, in µs."""
    for arrays, pos in cases:  # warm-up (compilation, caches)
        neighbor_slots(arrays, pos, K)
    gc.collect()
    wall, cpu = [], []
    for _ in range(runs):
        t = time.perf_counter()
        c0 = time.process_time()
        for c in range(calls):
            arrays, pos = cases[c % len(cases)]
            neighbor_slots(arrays, pos, K)
        cpu.append((time.process_time() - c0) / calls * 1e6)
        wall.append((time.perf_counter() - t) / calls * 1e6)
    return statistics.median(wall), statistics.median(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--kinds", nargs="+", default=["random", "star"], choices=["random", "star"])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--trees", type=int, default=20)
    args = ap.parse_args()
    load = os.getloadavg()[0]
    print(
        f"# K = {K}, internal_first; median of {args.runs} rounds, µs per call; one thread; "
        f"load average {load:.2f} on {os.cpu_count()} CPUs"
    )
    print(f"{'N':>5} {'tree':>7} {'wall µs':>9} {'CPU µs':>9}")
    for n in args.sizes:
        for kind in args.kinds:
            cases = _cases(n, kind, args.trees, seed=n)
            calls = max(200, 100_000 // n)
            wall, cpu = time_per_call(cases, calls, args.runs)
            print(f"{n:>5} {kind:>7} {wall:>9.1f} {cpu:>9.1f}", flush=True)


if __name__ == "__main__":
    main()
