"""Timings of the topology core (λ2 and the Prüfer planner) and plan lengths, one thread.

Usage::

    python benchmarks/bench_topology.py [--sizes 15 60 250 1000] [--pairs 100] [--seed 0]

Three tables:

1. ``algebraic_connectivity`` on uniformly random labelled trees (random Prüfer sequences):
   median µs per call over ``--calls`` calls spread across 10 trees (the compiled kernel is
   warmed before timing).
2. ``plan(source, target)`` for a random source and a random target: median ms per call over
   ``--plan-repeats`` pairs, with the median plan length.
3. Plan lengths over ``--pairs`` random sources at N = 10, 30, 100 for random, star
   (``Tree.star(n)``, centre 0) and path (``Tree.path(n)``) targets, beside the lower bounds on
   the number of operations any sequence needs: ``internal_nodes(source) - 1`` to reach a star
   and ``excess_degree(source)`` to reach a path. "ratio" is the mean over pairs of plan/bound
   (pairs whose bound is 0 are left out of it and counted in "b=0"). Every plan in this table is
   replayed with each operation's ``check`` and must end on its target.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported

import argparse  # noqa: E402
import random  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

from swarm_env.topology.bounds import excess_degree, internal_nodes  # noqa: E402
from swarm_env.topology.prufer import plan, tree_from_prufer  # noqa: E402
from swarm_env.topology.spectral import algebraic_connectivity  # noqa: E402
from swarm_env.topology.tree import Tree  # noqa: E402


def random_tree(n: int, rng: random.Random) -> Tree:
    """A uniformly random labelled tree on ``n >= 2`` nodes."""
    return tree_from_prufer([rng.randrange(n) for _ in range(n - 2)])


def bench_lambda2(sizes: list[int], calls: int, seed: int) -> None:
    rng = random.Random(seed)
    print("algebraic_connectivity, random trees, median µs/call")
    header = f"{'N':>6} {'µs':>10}"
    print(header)
    print("-" * len(header))
    for n in sizes:
        pool = [random_tree(n, rng) for _ in range(10)]
        for t in pool:  # warm-up (numba's cache load, CPU caches)
            algebraic_connectivity(t)
        times = []
        for i in range(calls):
            t = pool[i % len(pool)]
            t0 = time.perf_counter()
            algebraic_connectivity(t)
            times.append(time.perf_counter() - t0)
        print(f"{n:>6} {statistics.median(times) * 1e6:>10.1f}")
    print()


def bench_plan(sizes: list[int], repeats: int, seed: int) -> None:
    rng = random.Random(seed)
    print("plan(random source, random target), one thread")
    header = f"{'N':>6} {'median ms':>10} {'min ms':>8} {'max ms':>8} {'median ops':>11}"
    print(header)
    print("-" * len(header))
    for n in sizes:
        times, lengths = [], []
        plan(random_tree(n, rng), random_tree(n, rng))  # warm-up
        for _ in range(repeats):
            s, t = random_tree(n, rng), random_tree(n, rng)
            t0 = time.perf_counter()
            ops = plan(s, t)
            times.append(time.perf_counter() - t0)
            lengths.append(len(ops))
        print(
            f"{n:>6} {statistics.median(times) * 1e3:>10.2f} {min(times) * 1e3:>8.2f} "
            f"{max(times) * 1e3:>8.2f} {statistics.median(lengths):>11.0f}"
        )
    print()


def _replay(source: Tree, target: Tree) -> int:
    ops = plan(source, target)
    t = source
    for op in ops:
        t = op.apply(t)  # apply runs op.check first
    if t != target:
        raise AssertionError(f"plan did not reach the target: {source} -> {target}")
    return len(ops)


def bench_lengths(sizes: list[int], pairs: int, seed: int) -> None:
    rng = random.Random(seed)
    print(f"plan lengths over {pairs} random sources (operations; bound = lower bound for target)")
    header = (
        f"{'N':>5} {'target':>7} {'mean ops':>9} {'max ops':>8} {'mean bound':>11} "
        f"{'max bound':>10} {'ratio':>6} {'max ratio':>10} {'b=0':>4}"
    )
    print(header)
    print("-" * len(header))
    for n in sizes:
        sources = [random_tree(n, rng) for _ in range(pairs)]
        rows: list[tuple[str, list[int], list[int] | None]] = [
            ("random", [_replay(s, random_tree(n, rng)) for s in sources], None),
            (
                "star",
                [_replay(s, Tree.star(n)) for s in sources],
                [internal_nodes(s) - 1 for s in sources],
            ),
            (
                "path",
                [_replay(s, Tree.path(n)) for s in sources],
                [excess_degree(s) for s in sources],
            ),
        ]
        for name, lengths, bounds in rows:
            line = f"{n:>5} {name:>7} {statistics.mean(lengths):>9.2f} {max(lengths):>8}"
            if bounds is None:
                line += f" {'-':>11} {'-':>10} {'-':>6} {'-':>10} {'-':>4}"
            else:
                for length, bound in zip(lengths, bounds, strict=True):
                    if length < bound:
                        raise AssertionError(f"plan of {length} ops beats lower bound {bound}")
                ratios = [a / b for a, b in zip(lengths, bounds, strict=True) if b > 0]
                line += (
                    f" {statistics.mean(bounds):>11.2f} {max(bounds):>10}"
                    f" {statistics.mean(ratios):>6.2f} {max(ratios):>10.2f}"
                    f" {len(bounds) - len(ratios):>4}"
                )
            print(line)
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[15, 60, 250, 1000])
    ap.add_argument("--calls", type=int, default=300, help="λ2 calls per size")
    ap.add_argument("--plan-repeats", type=int, default=21, help="plan pairs per size")
    ap.add_argument("--length-sizes", type=int, nargs="+", default=[10, 30, 100])
    ap.add_argument("--pairs", type=int, default=100, help="pairs per size in the length table")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    bench_lambda2(args.sizes, args.calls, args.seed)
    bench_plan(args.sizes, args.plan_repeats, args.seed)
    bench_lengths(args.length_sizes, args.pairs, args.seed)


if __name__ == "__main__":
    main()
