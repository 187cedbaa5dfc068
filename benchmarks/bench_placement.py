"""Per-call cost of the env-reset placement functions, one thread.

Usage::

    python benchmarks/bench_placement.py [--sizes 15 120] [--calls 2000] [--repeats 5]
                                         [--baseline OLD_PLACEMENT.py]

For each N: ``--calls`` calls of :func:`random_connected_positions` (default separation), each on
a fresh ``default_rng(seed)``, and ``--calls`` calls of :func:`random_spanning_tree` at radius
``R_range`` (as ``SwarmEnv.reset`` uses it) on placements drawn beforehand. Each call is timed
alone with ``time.perf_counter``; the table shows the median µs/call pooled over ``--repeats``
passes (the same seeds in every pass) and the best pass's median.

``--baseline`` loads another version of ``swarm_env/world/placement.py`` from a file (e.g.
``git show REV:swarm_env/world/placement.py > /tmp/old.py``) and times it in the same process,
pass by pass alternating with the installed one, so that both see the same machine load; it also
checks that both give the same outputs and leave the generator in the same state.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from swarm_env.world import placement  # noqa: E402
from swarm_env.world.params import WorldParams  # noqa: E402


def _load(path: str):
    spec = importlib.util.spec_from_file_location("_baseline_placement", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _time_calls(fn, args_list) -> list[float]:
    out = []
    for args in args_list:
        t0 = time.perf_counter()
        fn(*args)
        out.append(time.perf_counter() - t0)
    return out


def _check_same(new, old, n: int, p: WorldParams, seeds) -> None:
    for s in seeds:
        r1, r2 = np.random.default_rng(s), np.random.default_rng(s)
        a = new.random_connected_positions(n, r1, p)
        b = old.random_connected_positions(n, r2, p)
        ta = new.random_spanning_tree(a, p.R_range, r1)
        tb = old.random_spanning_tree(b, p.R_range, r2)
        if not (
            np.array_equal(a, b) and ta == tb and r1.bit_generator.state == r2.bit_generator.state
        ):
            raise SystemExit(f"outputs differ from the baseline at N = {n}, seed {s}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[15, 120])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", help="another placement.py to time alongside")
    args = ap.parse_args()
    p = WorldParams()
    versions = {"current": placement}
    if args.baseline:
        versions = {"baseline": _load(args.baseline), **versions}
    print(f"{'N':>5} {'function':<28} {'version':<9} {'median us':>10} {'best pass':>10}")
    for n in args.sizes:
        seeds = range(args.calls)
        if args.baseline:
            _check_same(placement, versions["baseline"], n, p, range(50))
        for mod in versions.values():  # warm-up (imports, kernel loading) outside the timings
            mod.random_spanning_tree(
                mod.random_connected_positions(n, np.random.default_rng(0), p),
                p.R_range,
                np.random.default_rng(0),
            )
        pos = [
            placement.random_connected_positions(n, np.random.default_rng(10**6 + s), p)
            for s in seeds
        ]
        times = {
            (f, v): []
            for f in ("random_connected_positions", "random_spanning_tree")
            for v in versions
        }
        for _ in range(args.repeats):
            for v, mod in versions.items():
                times["random_connected_positions", v].append(
                    _time_calls(
                        mod.random_connected_positions,
                        [(n, np.random.default_rng(s), p) for s in seeds],
                    )
                )
                times["random_spanning_tree", v].append(
                    _time_calls(
                        mod.random_spanning_tree,
                        [
                            (x, p.R_range, np.random.default_rng(s))
                            for s, x in zip(seeds, pos, strict=True)
                        ],
                    )
                )
        for (f, v), passes in times.items():
            pooled = statistics.median(t for ts in passes for t in ts) * 1e6
            best = min(statistics.median(ts) for ts in passes) * 1e6
            print(f"{n:>5} {f:<28} {v:<9} {pooled:>10.1f} {best:>10.1f}")


if __name__ == "__main__":
    main()
