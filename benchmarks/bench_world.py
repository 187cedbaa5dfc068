"""Throughput of :meth:`swarm_env.world.World.tick` on random trees, one thread.

Usage::

    python benchmarks/bench_world.py [--sizes 15 60 250 1000] [--ticks 2000] [--runs 5]
    python benchmarks/bench_world.py --pairs   # brute-force vs k-d tree pair search crossover

For each N: a random connected placement, a uniformly random spanning tree of its ``R_mission``
disk graph, a warm-up of 50 ticks, then ``--runs`` timed runs of ``--ticks`` ticks with
attraction on a tenth of the robots (as pending operations would), switched to a new random set
every 50 ticks. The table shows the median and best µs/tick over the runs, ticks/s, the share of
ticks in which the safety filter (or collision guard) slowed someone, and the share of ticks that
rebuilt the repulsion candidate list. Targets: a tick at N = 60 well under 100 µs, at N = 1000
under about 1.5 ms.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from swarm_env.world.controller import close_pairs  # noqa: E402
from swarm_env.world.params import WorldParams  # noqa: E402
from swarm_env.world.placement import (  # noqa: E402
    random_connected_positions,
    random_spanning_tree,
)
from swarm_env.world.world import World  # noqa: E402


def _world(n: int, seed: int) -> tuple[World, list[np.ndarray]]:
    p = WorldParams()
    rng = np.random.default_rng(seed)
    pos = random_connected_positions(n, rng, p)
    tree = random_spanning_tree(pos, p.R_mission, rng)
    w = World(p, pos, tree.edge_array())
    # Attraction sets on ~10% of the robots, each toward one of its tree neighbours, as pending
    # operations would; the benchmark switches set every HOLD ticks (operations commit or abort).
    e = tree.edge_array()
    sets = []
    for _ in range(16):
        pick = e[rng.choice(e.shape[0], size=max(1, e.shape[0] // 10), replace=False)]
        pick = pick[:, ::-1] if rng.random() < 0.5 else pick
        sets.append(pick[np.unique(pick[:, 0], return_index=True)[1]])
    return w, sets


HOLD = 50  # ticks (5 s) per attraction set


def bench_ticks(sizes: list[int], ticks: int, runs: int) -> None:
    print(f"{'N':>6} {'us/tick':>10} {'ticks/s':>10} {'min us':>9} {'filter%':>8} {'builds%':>8}")
    for n in sizes:
        w, sets = _world(n, seed=n)
        for _ in range(50):
            w.tick(sets[0])
        times = []
        slowed = 0
        builds = w._pairs.builds
        t_global = 0
        for _ in range(runs):
            t0 = time.perf_counter()
            for _ in range(ticks):
                w.tick(sets[(t_global // HOLD) % len(sets)])
                t_global += 1
                slowed += w.last_slowed > 0
            times.append((time.perf_counter() - t0) / ticks)
        med = statistics.median(times)
        total = runs * ticks
        print(
            f"{n:>6} {med * 1e6:>10.1f} {1 / med:>10.0f} {min(times) * 1e6:>9.1f} "
            f"{100 * slowed / total:>7.1f}% {100 * (w._pairs.builds - builds) / total:>7.1f}%"
        )


def bench_pairs(sizes: list[int]) -> None:
    """Time brute-force and k-d tree pair search on world-like placements."""
    import timeit

    from scipy.spatial import cKDTree
    from scipy.spatial.distance import pdist

    p = WorldParams()
    r = p.r_repulsion + p.pair_skin
    print(f"{'N':>6} {'brute us':>10} {'kdtree us':>10}  (radius {r} m)")
    for n in sizes:
        pos = random_connected_positions(n, np.random.default_rng(n), p)
        iu, ju = np.triu_indices(n, 1)

        def brute(pos=pos, iu=iu, ju=ju) -> np.ndarray:
            k = np.flatnonzero(pdist(pos, "sqeuclidean") <= r * r)
            return np.stack((iu[k], ju[k]), axis=1)

        def kd(pos=pos) -> np.ndarray:
            return cKDTree(pos).query_pairs(r, output_type="ndarray")

        tb = min(timeit.repeat(brute, number=50, repeat=5)) / 50
        tk = min(timeit.repeat(kd, number=50, repeat=5)) / 50
        assert len(close_pairs(pos, r)) == len(brute())
        print(f"{n:>6} {tb * 1e6:>10.1f} {tk * 1e6:>10.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[15, 60, 250, 1000])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--pairs", action="store_true", help="pair-search crossover instead")
    args = ap.parse_args()
    if args.pairs:
        bench_pairs([15, 30, 60, 100, 150, 200, 250, 400, 1000])
    else:
        bench_ticks(args.sizes, args.ticks, args.runs)


if __name__ == "__main__":
    main()
