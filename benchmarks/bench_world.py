"""Throughput of :class:`swarm_env.world.World` on random trees, one thread.

Usage::

    python benchmarks/bench_world.py [--sizes 15 60 250 1000] [--ticks 2000] [--runs 5]
    python benchmarks/bench_world.py --pairs   # brute-force vs k-d tree pair search crossover

Ticks: for each N, a random connected placement, a uniformly random spanning tree of
its ``R_mission`` disk graph, a warm-up of 50 ticks, then ``--runs`` timed runs of ``--ticks``
ticks with attraction on a tenth of the robots (as pending operations would), switched to a new
random set every 50 ticks. The table shows the median µs/tick over the runs by the wall clock and
by the process's CPU time (``time.process_time``: on a shared machine it discounts the time spent
waiting for a core), the best wall run, the share of ticks in which the safety filter (or
collision guard) slowed someone, and the share of ticks that rebuilt the repulsion candidate list.

``set_edges``: the cost of one topology change as the environment makes it (one edge of the
tree swapped for another within range at the current positions, the edge array mutated in
place), and of the tick after it, which re-derives the attraction tables for a new attraction
set; median over ``--runs`` runs of 200 changes, wall and CPU.

Each N is timed twice: ``tick`` calls ``World.tick`` once per tick, ``advance`` runs each
attraction period in one ``World.advance`` call, as the env advances a step's ticks (the same
trajectory; its filter share is not counted, ``-``).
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

HOLD = 50  # ticks (5 s) per attraction set


def _world(n: int, seed: int) -> tuple[World, np.ndarray, list[np.ndarray]]:
    p = WorldParams()
    rng = np.random.default_rng(seed)
    pos = random_connected_positions(n, rng, p)
    tree = random_spanning_tree(pos, p.R_mission, rng)
    e = np.array(tree.edge_array())
    w = World(p, pos, e)
    # Attraction sets on ~10% of the robots, each toward one of its tree neighbours, as pending
    # operations would; the benchmark switches set every HOLD ticks (operations commit or abort).
    sets = []
    for _ in range(16):
        pick = e[rng.choice(e.shape[0], size=max(1, e.shape[0] // 10), replace=False)]
        pick = pick[:, ::-1] if rng.random() < 0.5 else pick
        sets.append(pick[np.unique(pick[:, 0], return_index=True)[1]])
    return w, e, sets


def bench_ticks(sizes: list[int], ticks: int, runs: int) -> None:
    print(
        f"{'N':>6} {'calls':>8} {'us/tick':>9} {'CPU us':>9} {'min us':>9} {'filter%':>8} "
        f"{'builds%':>8}"
    )
    for n in sizes:
        for calls in ("tick", "advance"):
            w, _, sets = _world(n, n)
            for _ in range(50):
                w.tick(sets[0])
            wall, cpu = [], []
            slowed = 0
            builds = w._pairs.builds
            t_global = 0
            for _ in range(runs):
                t0 = time.perf_counter()
                c0 = time.process_time()
                if calls == "advance":
                    # Whole attraction periods per call, as the env advances a step's ticks.
                    done = 0
                    while done < ticks:
                        k = min(HOLD - t_global % HOLD, ticks - done)
                        w.advance(k, sets[(t_global // HOLD) % len(sets)])
                        done += k
                        t_global += k
                for _ in range(ticks if calls == "tick" else 0):
                    w.tick(sets[(t_global // HOLD) % len(sets)])
                    t_global += 1
                    slowed += w.last_slowed > 0
                cpu.append((time.process_time() - c0) / ticks)
                wall.append((time.perf_counter() - t0) / ticks)
            total = runs * ticks
            filt = "-" if calls == "advance" else f"{100 * slowed / total:.1f}%"
            print(
                f"{n:>6} {calls:>8} {statistics.median(wall) * 1e6:>9.1f} "
                f"{statistics.median(cpu) * 1e6:>9.1f} {min(wall) * 1e6:>9.1f} "
                f"{filt:>8} {100 * (w._pairs.builds - builds) / total:>7.1f}%",
                flush=True,
            )


def _swap(w: World, e: np.ndarray, rng: np.random.Generator, radius: float) -> bool:
    """Replace one edge row of ``e`` (in place) by a short edge across its cut; False if none."""
    pos = w.positions
    n = w.n
    r = int(rng.integers(e.shape[0]))
    adj: list[list[int]] = [[] for _ in range(n)]
    for k, (a, b) in enumerate(e.tolist()):
        if k != r:
            adj[a].append(b)
            adj[b].append(a)
    side = np.zeros(n, dtype=bool)
    stack = [int(e[r, 0])]
    side[stack[0]] = True
    while stack:
        for y in adj[stack.pop()]:
            if not side[y]:
                side[y] = True
                stack.append(y)
    a = int(rng.choice(np.flatnonzero(side)))
    other = np.flatnonzero(~side)
    ok = other[np.hypot(*(pos[other] - pos[a]).T) <= radius]
    if not ok.size:
        return False
    e[r] = (a, int(rng.choice(ok)))
    return True


def bench_set_edges(sizes: list[int], runs: int, changes: int = 200) -> None:
    print(f"{'N':>6} {'set_edges us':>13} {'CPU us':>9} {'+tick us':>9} {'CPU us':>9}")
    p = WorldParams()
    for n in sizes:
        w, e, sets = _world(n, n)
        rng = np.random.default_rng(n)
        se_w, se_c, tk_w, tk_c = [], [], [], []
        for run in range(runs):
            t_se = c_se = t_tk = c_tk = 0.0
            m = 0
            for k in range(changes):
                # The change is chosen at the current positions, outside the timing.
                if not _swap(w, e, rng, p.R_range - p.commit_margin):
                    w.tick(sets[(run + k) % len(sets)])
                    continue
                t = time.perf_counter()
                c = time.process_time()
                w.set_edges(e)
                t2 = time.perf_counter()
                c2 = time.process_time()
                w.tick(sets[(run + k) % len(sets)])  # new attraction: tables re-derived
                t_se += t2 - t
                c_se += c2 - c
                t_tk += time.perf_counter() - t2
                c_tk += time.process_time() - c2
                m += 1
            se_w.append(t_se / m)
            se_c.append(c_se / m)
            tk_w.append(t_tk / m)
            tk_c.append(c_tk / m)
        print(
            f"{n:>6} {statistics.median(se_w) * 1e6:>13.1f} "
            f"{statistics.median(se_c) * 1e6:>9.1f} {statistics.median(tk_w) * 1e6:>9.1f} "
            f"{statistics.median(tk_c) * 1e6:>9.1f}",
            flush=True,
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
        print()
        bench_set_edges(args.sizes, args.runs)


if __name__ == "__main__":
    main()
