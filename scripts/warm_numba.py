"""Compile and cache swarmtopo's numba kernels once for this machine (run by ``setup.sh``).

numba compiles a kernel on its first call (``cache=True`` keeps the result under
``__pycache__``), which on a fresh clone costs about half a minute the first time an env
steps. This script takes that cost at set-up, with a message on screen, by playing a few
random masked steps of every task at a small size in both ``info_metrics``
modes, one star-rule and one line-rule episode at N = 15, and one engaged pass of the
compiled safety filter (which random play rarely reaches in a few steps).
Re-running it on a warm cache takes a second or two.
"""

from __future__ import annotations

import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402


def main() -> None:
    t0 = time.perf_counter()
    print("swarmtopo: compiling numba kernels (once per machine, up to a minute)...", flush=True)
    from swarm_env.env.actions import sample_masked
    from swarm_env.topology_v2 import parallel_env

    rng = np.random.default_rng(0)
    for options in (
        {"objective": "lambda2", "target": "max"},
        {"objective": "lambda2", "target": "min"},
        {"objective": "coverage"},
    ):
        for metrics in ("basic", "full"):
            env = parallel_env(n_robots=8, info_metrics=metrics, **options)
            obs, _ = env.reset(seed=0)
            for _ in range(6):
                masks = np.stack([obs[a]["action_mask"] for a in env.agents])
                acts = dict(zip(env.agents, sample_masked(rng, masks).tolist(), strict=True))
                obs, *_ = env.step(acts)
                if not env.agents:
                    obs, _ = env.reset()
            env.close()
    from baselines import LinePolicy, StarPolicy

    for policy_cls, target in ((StarPolicy, "max"), (LinePolicy, "min")):
        env = parallel_env(n_robots=15, objective="lambda2", target=target, max_steps=60)
        policy = policy_cls.for_env(env)
        obs, _ = env.reset(seed=0)
        policy.reset(seed=0)
        while env.agents:
            obs, *_ = env.step(policy.act(obs))
        env.close()
    from swarm_env.world.safety import safety_filter

    x = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    safety_filter(x, np.array([[-10.0, 0.0], [0.0, 0.0], [0.1, 0.0]]), [[0, 1], [1, 2]], 2.5, 0.1)
    print(f"swarmtopo: numba kernels ready ({time.perf_counter() - t0:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
