"""Time of :func:`baselines.tree.match_all`, TreePolicy's slot-to-beacon matching (a script).

For each swarm size ``N``: a real mid-episode state (``TreePolicy`` from a uniform labelled
tree toward a random target, ``warm`` steps in), the observations' slots and the simulated
beacon channel; then ``runs`` rounds, each timing ``calls`` calls of ``match_all`` and, right
after in the same process, of a bare reference: the per-robot loop of the rule before it was
vectorised (numpy over each robot's heard beacons). Prints the median per call of each and
their ratio, and checks that both give the same labels.

Run with one thread, e.g.::

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_tree_match.py
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from baselines.tree import _MATCH_TOL, TreePolicy, match_all  # noqa: E402
from evaluation.runner import random_target_tree, uniform_initial_tree  # noqa: E402
from swarm_env.topology_v2 import parallel_env  # noqa: E402


def reference(present, rel_obs, rel_heard, heard) -> np.ndarray:
    """The per-robot loop (timing reference only)."""
    rows = []
    for p, r, rh, h in zip(present, rel_obs, rel_heard, heard, strict=True):
        idx = np.flatnonzero(h)
        if len(idx) == 0:
            rows.append(np.full(len(p), -1, np.int64))
            continue
        close = (np.abs(rh[idx][None] - r[:, None]).max(axis=2) <= _MATCH_TOL) & p[:, None]
        rows.append(np.where(close.sum(axis=1) == 1, idx[close.argmax(axis=1)], -1))
    return np.stack(rows).astype(np.int64)


def state(n: int, seed: int, warm: int) -> tuple[np.ndarray, ...]:
    env = parallel_env(n_robots=n, objective="coverage", target="max", max_steps=warm + 1)
    obs, _ = env.reset(seed=seed, options={"initial_tree": uniform_initial_tree(n, seed)})
    policy = TreePolicy.for_env(env, target=random_target_tree(n, seed))
    policy.reset(seed)
    for _ in range(warm):
        obs, *_ = env.step(policy.act(obs))
    rel, heard = policy.channel.heard()
    vecs = np.stack([np.asarray(obs[a]["observation"]) for a in obs])
    present = policy.layout.get(vecs, "nbr_present") > 0.5
    rel_obs = policy.layout.get(vecs, "nbr_rel_pos").astype(np.float64)
    env.close()
    return present, rel_obs, rel, heard


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[30, 120, 250])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--calls", type=int, default=50)
    ap.add_argument("--warm", type=int, default=30)
    ap.add_argument("--seed", type=int, default=10001)
    args = ap.parse_args()
    print(f"{'N':>5} {'heard/robot':>11} {'match_all ms':>13} {'reference ms':>13} {'ratio':>6}")
    for n in args.sizes:
        case = state(n, args.seed, args.warm)
        if not np.array_equal(match_all(*case), reference(*case)):
            raise SystemExit(f"N = {n}: match_all and the reference disagree")
        times: dict[str, list[float]] = {"new": [], "ref": []}
        for _ in range(args.runs):
            for name, f in (("new", match_all), ("ref", reference)):  # interleaved
                t = time.perf_counter()
                for _ in range(args.calls):
                    f(*case)
                times[name].append((time.perf_counter() - t) / args.calls * 1e3)
        new, ref = statistics.median(times["new"]), statistics.median(times["ref"])
        print(f"{n:>5} {case[3].sum(1).mean():>11.1f} {new:>13.3f} {ref:>13.3f} {new / ref:>6.2f}")


if __name__ == "__main__":
    main()
