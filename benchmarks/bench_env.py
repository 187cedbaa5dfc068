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

plus the mean number of operations started per step, and the **floor ratio**: the env's
agent-steps/s divided by those of a bare numpy swarm step of the same size timed in the same
process, interleaved run by run (:class:`NumpyFloor`: single-integrator robots, five ticks of
attraction to their K nearest robots, one kNN query and a 2-hop observation of the same slot
count per step, no tree and no operations). Absolute figures differ between machines by 2-3x;
the ratio is the figure that travels. ``--profile N`` prints a cProfile of ``env.step`` for
one size instead.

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
from scipy.spatial import cKDTree  # noqa: E402

from swarm_env.env.actions import sample_masked  # noqa: E402
from swarm_env.topology_v2 import parallel_env  # noqa: E402

SIZES = (15, 30, 60, 120, 250, 1000)


def _actions(env, obs, rng, play: str = "random"):
    if play == "noop":
        return dict.fromkeys(env.agents, 0)
    masks = np.stack([obs[a]["action_mask"] for a in env.agents])
    return dict(zip(env.agents, sample_masked(rng, masks).tolist(), strict=True))


class NumpyFloor:
    """A bare numpy swarm step of ``n`` robots, the reference for the env's throughput.

    Per step: ``ticks`` single-integrator ticks in which each robot moves toward the centroid of
    the ``k`` nearest robots it saw at the last observation (speed-limited to ``v_max``), then
    one kNN query (scipy's ``cKDTree``, what a plain implementation would use) and an
    observation of the env's shape class: for every robot its ``k`` nearest robots' relative
    positions and, for each of those, their ``k`` nearest robots' relative positions (the 2-hop
    slots), in float32. No tree, no operations, no masks, no safety filter: whatever the env
    costs beyond this is the price of its topology control and its guarantees.
    """

    def __init__(
        self, n: int, seed: int, k: int = 8, ticks: int = 5, dt: float = 0.1, v_max: float = 0.5
    ) -> None:
        rng = np.random.default_rng(seed)
        self.k = min(k, n - 1)
        self.ticks, self.dt, self.v_max = ticks, dt, v_max
        self.pos = rng.uniform(0.0, 1.5 * np.sqrt(n), size=(n, 2))
        self.nbr = self._knn()

    def _knn(self) -> np.ndarray:
        return cKDTree(self.pos).query(self.pos, self.k + 1)[1][:, 1:]

    def step(self) -> np.ndarray:
        nbr = self.nbr
        for _ in range(self.ticks):
            v = self.pos[nbr].mean(axis=1) - self.pos
            speed = np.hypot(v[:, 0], v[:, 1])
            v *= np.minimum(1.0, self.v_max / np.maximum(speed, 1e-12))[:, None]
            self.pos = self.pos + self.dt * v
        self.nbr = nbr = self._knn()
        one = self.pos[nbr] - self.pos[:, None, :]
        two = self.pos[nbr[nbr]] - self.pos[nbr][:, :, None, :]
        n = len(self.pos)
        return np.concatenate([one.reshape(n, -1), two.reshape(n, -1)], axis=1).astype(np.float32)


def run_floor(n: int, steps: int, seed: int) -> float:
    """Wall seconds of ``steps`` :class:`NumpyFloor` steps (after 3 warm-up steps)."""
    floor = NumpyFloor(n, seed)
    for _ in range(3):
        floor.step()
    t = time.perf_counter()
    for _ in range(steps):
        floor.step()
    return time.perf_counter() - t


def run_once(
    n: int, mode: str, steps: int, seed: int, play: str = "random"
) -> tuple[float, float, float, float]:
    """``(wall s in env.step, CPU s in env.step, wall s of the whole loop, ops per step)``."""
    env = parallel_env(n_robots=n, info_metrics=mode)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(3):  # warm-up (numba compilation, caches)
        obs, *_ = env.step(_actions(env, obs, rng, play))
        if not env.agents:
            obs, _ = env.reset()
    # A process's first full garbage collection (over every object the imports created) costs
    # tens of ms; take it here rather than inside the timed steps. GC stays enabled.
    gc.collect()
    in_step = cpu = 0.0
    started = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        act = _actions(env, obs, rng, play)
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


def bench(sizes, modes, steps_for, runs: int, plays=("random",)) -> None:
    load = os.getloadavg()[0]
    print(
        f"# {runs} runs per row, median; one thread; load average {load:.2f} on "
        f"{os.cpu_count()} CPUs (other processes slow every figure down)"
    )
    print(
        f"{'N':>5} {'play':>6} {'mode':>6} {'env-steps/s':>12} {'agent-steps/s':>14} "
        f"{'agent-st/s CPU':>15} {'loop steps/s':>13} {'ops/step':>9} "
        f"{'floor agent-st/s':>17} {'env/floor':>10}"
    )
    for n, play, mode in ((n, p, m) for n in sizes for p in plays for m in modes):
        steps = steps_for(n, mode)
        res, floors = [], []
        for seed in range(runs):  # interleaved: env run, floor run, env run, ...
            res.append(run_once(n, mode, steps, seed, play))
            floors.append(run_floor(n, steps, seed))
        env_rate = statistics.median(steps / r[0] for r in res)
        floor_rate = statistics.median(steps / f for f in floors)
        ratio = statistics.median(f / r[0] for r, f in zip(res, floors, strict=True))
        cpu_rate = statistics.median(steps / r[1] for r in res)
        loop_rate = statistics.median(steps / r[2] for r in res)
        ops = statistics.mean(r[3] for r in res)
        print(
            f"{n:>5} {play:>6} {mode:>6} {env_rate:>12,.0f} {env_rate * n:>14,.0f} "
            f"{cpu_rate * n:>15,.0f} {loop_rate:>13,.0f} {ops:>9.1f} "
            f"{floor_rate * n:>17,.0f} {ratio:>10.2f}",
            flush=True,
        )


def profile(n: int, mode: str, steps: int, play: str) -> None:
    env = parallel_env(n_robots=n, info_metrics=mode)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    acts = []
    prof = cProfile.Profile()
    for _ in range(steps):
        act = _actions(env, obs, rng, play)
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
    ap.add_argument(
        "--play",
        nargs="+",
        default=["random"],
        choices=["random", "noop"],
        help="random masked actions and/or every robot idle",
    )
    ap.add_argument("--steps", type=int, default=0, help="steps per run (0: by size)")
    ap.add_argument("--profile", type=int, default=0, metavar="N")
    args = ap.parse_args()

    def steps_for(n: int, mode: str) -> int:
        if args.steps:
            return args.steps
        base = max(40, 60_000 // n) if n < 1000 else 60
        return base if mode == "basic" else max(20, base // 4)

    if args.profile:
        n, mode = args.profile, args.modes[0]
        profile(n, mode, steps_for(n, mode), args.play[0])
    else:
        bench(args.sizes, args.modes, steps_for, args.runs, args.play)


if __name__ == "__main__":
    main()
