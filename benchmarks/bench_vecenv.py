"""The env's cost per training frame in a trained state, without PPO (a script, not a test).

``bench_train.py`` gives the figure issue 5 asks for (the env's share of a training run's wall
time), but each run takes minutes and mixes in PPO's noise. This script isolates the env side
of that figure: it plays ``--steps`` vectorised steps of a ``SwarmVecEnv`` (the trainer's
``n_copies``, seeded) with actions **sampled** from ``--model``'s masked distribution -- what
the rollouts of a training run resumed from that model feed the env -- records them, and then
times ``--runs`` replays of exactly those actions from the same seed (the trajectory is the
same every replay: the env is deterministic given its seed and the actions). Reports the median
of

* ``us/frame`` -- the VecEnv's ``env_seconds`` (stepping, resetting, stacking) per frame (one
  robot's step), wall clock, and the same in this process's CPU time,
* ``us/copy-step`` -- per step of one env copy,

plus resets per step and a digest of every observation, mask, reward and done of the replay:
equal digests mean equal trajectories, so two checkouts can be compared for speed *and*
behaviour (a speed-up of the env must leave the digest unchanged).

Run with one thread, alone on the machine::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_vecenv.py
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_vecenv.py --set 'op_cost=0.05'
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import sys
import time
import tomllib
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from training.policy import training_env  # noqa: E402
from training.vec_env import SwarmVecEnv  # noqa: E402


def record(model_path: Path, env_kwargs: dict, n_copies: int, steps: int, seed: int) -> np.ndarray:
    """``(steps, n_copies * N)`` actions sampled from the model on a seeded VecEnv."""
    import torch

    from training.policy import PPOPolicy

    torch.set_num_threads(1)
    model = PPOPolicy.load(model_path).policy  # weights only: nothing in the zip is unpickled
    # Seeded after the load, so the sampled actions do not depend on how many random numbers
    # building the network drew (recordings made before this loader differ for that reason).
    torch.manual_seed(seed)
    venv = SwarmVecEnv(n_copies, env_kwargs, seed=seed)
    obs = venv.reset()
    acts = np.empty((steps, venv.num_envs), np.int64)
    for t in range(steps):
        a, _ = model.predict(obs, action_masks=venv.action_masks(), deterministic=False)
        acts[t] = a
        obs, _, _, _ = venv.step(a)
    venv.close()
    return acts


def replay(env_kwargs: dict, n_copies: int, acts: np.ndarray, seed: int) -> tuple:
    """One timed replay: ``(env wall s, env CPU s, resets, digest)``."""
    venv = SwarmVecEnv(n_copies, env_kwargs, seed=seed)
    digest = hashlib.sha256()
    obs = venv.reset()
    digest.update(obs.tobytes())
    venv.env_seconds = venv.env_cpu_seconds = 0.0
    resets = 0
    for a in acts:
        obs, rew, done, _ = venv.step(a)
        resets += int(done.sum()) // venv.n_robots
        digest.update(obs.tobytes())
        digest.update(venv.action_masks().tobytes())
        digest.update(rew.tobytes())
        digest.update(done.tobytes())
    venv.close()
    return venv.env_seconds, venv.env_cpu_seconds, resets, digest.hexdigest()[:16]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", type=Path, default=ROOT / "models/star.zip")
    p.add_argument("--steps", type=int, default=1280, help="vectorised steps per replay")
    p.add_argument("--runs", type=int, default=5, help="timed replays (default 5)")
    p.add_argument("--copies", type=int, default=0, help="env copies (0: the model's run's)")
    p.add_argument("--seed", type=int, default=123)
    p.add_argument("--actions", type=Path, default=None, metavar="NPY",
                   help="replay these recorded actions (recorded and saved there if missing), "
                        "e.g. to compare two checkouts on the same trajectory")  # fmt: skip
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="env option, TOML value (repeatable): 'op_cost=0.05'")  # fmt: skip
    args = p.parse_args(argv)
    if args.steps < 1 or args.runs < 1:
        p.error("--steps and --runs must be >= 1")
    env_kwargs = training_env(args.model)
    for item in args.sets:
        key, sep, value = item.partition("=")
        if not sep:
            p.error(f"--set {item!r}: expected KEY=VALUE")
        env_kwargs[key.strip()] = tomllib.loads(f"v = {value}")["v"]
    copies = args.copies or _model_copies(args.model)
    t = time.perf_counter()
    if args.actions is not None and args.actions.is_file():
        acts = np.load(args.actions)
        if acts.ndim != 2 or acts.shape[1] != copies * int(env_kwargs.get("n_robots", 0)):
            p.error(f"--actions {args.actions}: shape {acts.shape} does not fit {copies} copies")
        how = f"loaded from {args.actions}"
    else:
        acts = record(args.model, env_kwargs, copies, args.steps, args.seed)
        how = f"recorded in {time.perf_counter() - t:.1f} s"
        if args.actions is not None:
            np.save(args.actions, acts)
    frames = acts.size
    print(f"# {args.model.name}: {copies} copies x N = {env_kwargs.get('n_robots')}, "
          f"{len(acts)} steps ({frames} frames) {how}")  # fmt: skip
    if args.sets:
        print(f"# overrides: {' '.join(args.sets)}")
    walls, cpus, digests = [], [], set()
    for i in range(args.runs):
        wall, cpu, resets, dig = replay(env_kwargs, copies, acts, args.seed)
        walls.append(wall)
        cpus.append(cpu)
        digests.add(dig)
        per_step = resets / (len(acts) * copies)
        print(f"run {i}: {1e6 * wall / frames:6.2f} us/frame wall, {1e6 * cpu / frames:6.2f} CPU; "
              f"{per_step:.3f} resets per copy-step; digest {dig}")  # fmt: skip
    if len(digests) != 1:
        print(f"REPLAYS DIFFER: digests {sorted(digests)}")
        return 1
    w, c = statistics.median(walls), statistics.median(cpus)
    print(f"median: {1e6 * w / frames:.2f} us/frame wall ({1e6 * c / frames:.2f} CPU), "
          f"{1e6 * w / (len(acts) * copies):.0f} us/copy-step; digest {digests.pop()}")  # fmt: skip
    return 0


def _model_copies(model: Path) -> int:
    from training.model_card import card_path, read_card

    cfg = read_card(card_path(model))["config"]
    return int(cfg["vec_env"]["n_copies"])


if __name__ == "__main__":
    raise SystemExit(main())
