"""Cost of one measured rule step at large N: the batched decoding and the geometry series.

For each swarm size ``N`` and rule (``line`` at the default distances, ``star`` at the paper's):
a real mid-episode state (the rule run ``warm`` steps from the held-out seed 10000), then
``runs`` rounds, each timing, interleaved in one process:

* ``act`` -- ``policy.act(obs)``, every robot's view decoded in one batch
  (``LocalView.decode_many``); and its bare reference, ``act_one`` called robot by robot on the
  plain observation dicts (each robot decodes its own view, as before the batching). From
  copies of the same memories both must return the same actions (checked once, before timing);
* ``record`` -- one ``EpisodeRecorder.record`` of the state with the geometry series
  (``sample_geometry=True``: λ2 of the disk graph, coverage, hull) and without (``False``).

Prints the medians per call and their ratios. Run with one thread, e.g.::

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_rule_step.py
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from baselines.line import LinePolicy  # noqa: E402
from baselines.star import StarPolicy  # noqa: E402
from evaluation.metrics import EpisodeRecorder, Target  # noqa: E402
from evaluation.runner import distances_for, env_options_for, preset_options  # noqa: E402
from swarm_env.topology_v2 import parallel_env  # noqa: E402

RULES = {"line": (LinePolicy, "path", "default"), "star": (StarPolicy, "star", "paper")}


def _ms_per_call(f, calls: int) -> float:
    t = time.perf_counter()
    for _ in range(calls):
        f()
    return (time.perf_counter() - t) / calls * 1e3


def bench(rule: str, n: int, warm: int, runs: int, calls: int) -> dict[str, float]:
    cls, kind, dist = RULES[rule]
    opts = {**distances_for(n, dist), **preset_options(n, dist), **env_options_for(kind)}
    env = parallel_env(n_robots=n, max_steps=warm + 1, **opts)
    obs, _ = env.reset(seed=10000)
    policy = cls.for_env(env)
    policy.reset(10000)
    for _ in range(warm):
        obs, *_ = env.step(policy.act(obs))
    cfg = env.config
    memories = policy._memory

    def batched() -> dict[str, int]:
        return policy.act(obs)

    def robot_by_robot() -> dict[str, int]:
        return {a: int(policy.act_one(o, policy.memory(a))) for a, o in obs.items()}

    # The same memories in, the same actions out; the timed calls below then run on whatever
    # the memories became (a robot's work per call hardly depends on them).
    policy._memory = copy.deepcopy(memories)
    a = batched()
    policy._memory = copy.deepcopy(memories)
    if a != robot_by_robot():
        raise AssertionError("batched and robot-by-robot decoding chose different actions")

    def recorder(sample: bool) -> tuple[EpisodeRecorder, dict, dict]:
        rec = EpisodeRecorder(
            Target(kind), cfg.R_range, float(cfg.r_sense), cfg.step_duration,
            sample_geometry=sample,
        )  # fmt: skip
        sample0 = {"time": 0.0, "step": 0, "tree": env.tree, "positions": env.positions}
        counters = dict.fromkeys(("started", "committed", "aborted", "rejected", "illegal"), 0)
        rec.record(**sample0, counters=counters, n_pending=0)  # the first sample is always full
        return rec, sample0, counters

    rec_full, rec_light = recorder(True), recorder(False)
    out: dict[str, list[float]] = {k: [] for k in ("act", "act_ref", "rec", "rec_ref")}
    for _ in range(runs):
        out["act"].append(_ms_per_call(batched, calls))
        out["act_ref"].append(_ms_per_call(robot_by_robot, calls))
        for key, (rec, s, c) in (("rec", rec_light), ("rec_ref", rec_full)):

            def one(r=rec, s=s, c=c) -> None:
                r.record(**s, counters=c, n_pending=0)

            out[key].append(_ms_per_call(one, calls))
    env.close()
    return {k: statistics.median(v) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[120, 1000])
    ap.add_argument("--rules", nargs="+", choices=sorted(RULES), default=sorted(RULES))
    ap.add_argument("--warm", type=int, default=20, help="rule steps before timing")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--calls", type=int, default=3)
    args = ap.parse_args()
    print("rule N | act batched / robot-by-robot [ms] (ratio) | record light / full [ms] (ratio)")
    for rule in args.rules:
        for n in args.sizes:
            r = bench(rule, n, args.warm, args.runs, args.calls)
            a, ar = r["act"], r["act_ref"]
            print(
                f"{rule} {n} | {a:.2f} / {ar:.2f} ({a / ar:.2f}) | "
                f"{r['rec']:.2f} / {r['rec_ref']:.2f} ({r['rec'] / r['rec_ref']:.3f})",
                flush=True,
            )


if __name__ == "__main__":
    main()
