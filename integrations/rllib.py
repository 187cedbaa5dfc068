"""RLlib: multi-agent PPO with action masks and one policy shared by every robot.

Usage
-----
::

    python -m integrations.rllib --n-robots 5 --iterations 20 --seed 0 --out runs/rllib \\
        [--env KEY=VALUE ...] [--ray ADDRESS] [--batch 2000] [--lr 3e-4]

Contract
--------
* :func:`make_env` ``(env_config)`` is the env RLlib samples: the swarm env
  (:func:`swarm_env.topology_v2.parallel_env` of ``env_config``) behind
  :class:`RLlibObservations`, behind RLlib's own ``ParallelPettingZooEnv``. It is registered
  with Tune as :data:`ENV_NAME`.
* :class:`RLlibObservations` gives RLlib the observation layout its action-masking RLModule
  reads: ``{"observations": float32 Box, "action_mask": float32 Box(0, 1)}`` (RLlib's names;
  the env's are ``"observation"`` and an ``int8`` mask). Everything else passes through.
* :func:`ppo_config` builds the ``PPOConfig``: every agent maps to the one policy
  :data:`POLICY` (parameter sharing), whose module is RLlib's ``ActionMaskingTorchRLModule``
  (from the installed ``ray.rllib.examples``): masked-out logits are set to the float minimum
  before sampling, in inference, exploration and training alike. The env is built with
  ``illegal_action="raise"`` unless ``env_config`` says otherwise, so a masked-out action
  ends the run with the env's message instead of being counted silently; the episodes'
  illegal-action counts are logged as ``env_runners/ops_illegal`` (:class:`IllegalActions`).
* Returns are RLlib's: ``env_runners/episode_return_mean`` sums every agent's reward, i.e. N
  times the env's team return; :func:`train` reports the team return (divided by N).
* :func:`train` runs ``iterations`` PPO iterations and returns one row per iteration
  (:data:`FIELDS`); the CLI writes them to ``<out>/progress.csv``, saves the final checkpoint
  in ``<out>/checkpoint/`` and prints the rows.
* Ray: a private local instance (2 CPUs, or ``num_cpus``) unless Ray is already initialised
  or ``address`` names a cluster.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.rllib.examples.rl_modules.classes.action_masking_rlm import (
    ActionMaskingTorchRLModule,
)
from ray.tune.registry import register_env

from swarm_env.topology_v2 import parallel_env

__all__ = [
    "ENV_NAME",
    "FIELDS",
    "POLICY",
    "IllegalActions",
    "RLlibObservations",
    "main",
    "make_env",
    "ppo_config",
    "train",
]

ENV_NAME = "swarmtopo-rllib"
POLICY = "shared"
FIELDS = (
    "iteration",
    "env_steps",
    "episodes",
    "team_return_mean",
    "episode_len_mean",
    "ops_illegal",
)


class RLlibObservations:
    """A PettingZoo parallel env with RLlib's observation keys and a float mask.

    Wraps a :class:`swarm_env.env.parallel_env.SwarmEnv` (or any parallel env with the
    ``{"observation", "action_mask"}`` dict); the spaces are built once per agent.
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.metadata = getattr(env, "metadata", {})
        self.render_mode = getattr(env, "render_mode", None)
        self._spaces = {}
        for a in self.possible_agents:
            space = env.observation_space(a)
            obs, mask = space["observation"], space["action_mask"]
            self._spaces[a] = gym.spaces.Dict(
                {
                    "observations": obs,
                    "action_mask": gym.spaces.Box(0.0, 1.0, mask.shape, dtype=np.float32),
                }
            )

    @property
    def agents(self) -> list[str]:
        return list(self.env.agents)

    @property
    def unwrapped(self) -> Any:
        return self.env.unwrapped

    def observation_space(self, agent: str) -> gym.spaces.Dict:
        return self._spaces[agent]

    def action_space(self, agent: str) -> gym.Space:
        return self.env.action_space(agent)

    @staticmethod
    def _convert(obs: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, dict[str, np.ndarray]]:
        return {
            a: {
                "observations": o["observation"],
                "action_mask": o["action_mask"].astype(np.float32),
            }
            for a, o in obs.items()
        }

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._convert(obs), infos

    def step(self, actions: Mapping[str, Any]):
        obs, rewards, terms, truncs, infos = self.env.step(
            {a: int(v) for a, v in actions.items()}
        )
        return self._convert(obs), rewards, terms, truncs, infos

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def make_env(env_config: Mapping[str, Any] | None = None) -> ParallelPettingZooEnv:
    """The swarm env of ``env_config`` (SwarmConfig fields) as an RLlib multi-agent env."""
    options = {"illegal_action": "raise", **dict(env_config or {})}
    return ParallelPettingZooEnv(RLlibObservations(parallel_env(**options)))


register_env(ENV_NAME, make_env)


class IllegalActions(RLlibCallback):
    """Logs each finished episode's illegal-action count (``ops_illegal``, summed)."""

    def on_episode_end(self, *, episode: Any, metrics_logger: Any = None, **kwargs: Any) -> None:
        infos = episode.get_infos(-1)
        totals = [int(i["ops_illegal_total"]) for i in infos.values() if "ops_illegal_total" in i]
        if metrics_logger is not None and totals:
            metrics_logger.log_value("ops_illegal", max(totals), reduce="sum")


def ppo_config(
    env_config: Mapping[str, Any] | None = None,
    *,
    seed: int = 0,
    batch: int = 2000,
    minibatch: int = 500,
    epochs: int = 5,
    lr: float = 3e-4,
    hidden: Sequence[int] = (64, 64),
) -> PPOConfig:
    """The multi-agent PPO config: one masked, shared policy (see the module doc)."""
    spec = RLModuleSpec(
        module_class=ActionMaskingTorchRLModule,
        model_config={"head_fcnet_hiddens": list(hidden), "head_fcnet_activation": "tanh"},
    )
    return (
        PPOConfig()
        # RLlib's env pre-check steps actions sampled from the whole action space, masks
        # ignored: with illegal_action="raise" that is an error by design, so it is skipped.
        .environment(ENV_NAME, env_config=dict(env_config or {}), disable_env_checking=True)
        .framework("torch")
        .multi_agent(policies={POLICY}, policy_mapping_fn=lambda agent_id, *a, **k: POLICY)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY: spec}))
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=batch,
            minibatch_size=minibatch,
            num_epochs=epochs,
            lr=lr,
        )
        .callbacks(IllegalActions)
        .debugging(seed=seed)
    )


def _get(d: Mapping[str, Any], *keys: str, default: float = math.nan) -> Any:
    for k in keys:
        if not isinstance(d, Mapping) or k not in d:
            return default
        d = d[k]
    return d


def train(
    env_config: Mapping[str, Any] | None = None,
    iterations: int = 10,
    *,
    seed: int = 0,
    address: str = "",
    num_cpus: int = 2,
    checkpoint: str | Path | None = None,
    **ppo: Any,
) -> list[dict[str, Any]]:
    """Run ``iterations`` PPO iterations; one row per iteration (:data:`FIELDS`).

    ``checkpoint``: a folder to save the final algorithm state in. ``ppo``: keywords of
    :func:`ppo_config`. Raises ``ValueError`` on ``iterations`` < 1 (before Ray starts).
    """
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    n = int(dict(env_config or {}).get("n_robots", parallel_env().config.n_robots))
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, include_dashboard=False)
        else:
            ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)
    algo = None
    try:
        algo = ppo_config(env_config, seed=seed, **ppo).build_algo()
        rows = []
        for it in range(1, iterations + 1):
            r = algo.train()
            rows.append(
                {
                    "iteration": it,
                    "env_steps": int(_get(r, "env_runners", "num_env_steps_sampled_lifetime")),
                    "episodes": int(_get(r, "env_runners", "num_episodes_lifetime")),
                    "team_return_mean": float(_get(r, "env_runners", "episode_return_mean")) / n,
                    "episode_len_mean": float(_get(r, "env_runners", "episode_len_mean")),
                    "ops_illegal": int(_get(r, "env_runners", "ops_illegal", default=0)),
                }
            )
        if checkpoint is not None:
            algo.save(str(Path(checkpoint).resolve()))
        return rows
    finally:
        if algo is not None:
            algo.stop()
        if started:
            ray.shutdown()


def _parse_env_option(text: str) -> tuple[str, Any]:
    import tomllib

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return key.strip(), value.strip()


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point: 0, or 2 on a bad argument or env option (message on stderr)."""
    p = argparse.ArgumentParser(
        prog="python -m integrations.rllib",
        description="RLlib multi-agent PPO, one masked policy shared by every robot.",
    )
    p.add_argument("--n-robots", type=int, default=5)
    p.add_argument("--max-steps", type=int, default=50, help="env steps per episode (50)")
    p.add_argument("--objective", default="lambda2", help="env objective (lambda2)")
    p.add_argument("--target", default="max", help="env target (max: the star)")
    p.add_argument(
        "--env", action="append", type=_parse_env_option, default=[], metavar="KEY=VALUE",
        help="extra SwarmConfig field (TOML value; repeatable)",
    )  # fmt: skip
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=2000, help="agent steps per iteration (2000)")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--out", default="runs/rllib", help="folder for progress.csv, checkpoint/")
    p.add_argument("--ray", default="", metavar="ADDRESS", help="Ray cluster (default: local)")
    args = p.parse_args(argv)
    env_config = {
        "n_robots": args.n_robots,
        "max_steps": args.max_steps,
        "objective": args.objective,
        "target": args.target,
        **dict(args.env),
    }
    try:
        parallel_env(**env_config)  # the env's own checks, before Ray starts
        if args.iterations < 1:
            raise ValueError(f"--iterations must be >= 1, got {args.iterations}")
    except (ValueError, TypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = train(
        env_config,
        args.iterations,
        seed=args.seed,
        address=args.ray,
        checkpoint=out / "checkpoint",
        batch=args.batch,
        minibatch=max(1, args.batch // 4),
        lr=args.lr,
    )
    with (out / "progress.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        cells = (f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items())
        print(" ".join(cells))
    print(f"progress: {out / 'progress.csv'}\ncheckpoint: {out / 'checkpoint'}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
