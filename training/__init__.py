"""SB3 glue for swarmtopo: the vectorised env, the training CLI and configs, the learned policy.

* :class:`training.vec_env.SwarmVecEnv` -- k env copies of N robots as k·N SB3 envs with
  action masks, auto-reset, ``terminal_observation`` / ``TimeLimit.truncated`` and per-copy
  seeding.
* :mod:`training.config` -- TOML/JSON configs with ``section.key=value`` overrides, validated
  (:func:`~training.config.load_config`, :class:`~training.config.TrainConfig`).
* :mod:`training.train` -- ``python -m training.train --config training/configs/star.toml``.
* :mod:`training.imitation` -- behaviour cloning of a teacher policy (e.g. a rule baseline,
  named ``"module:Class"``), the optional ``[imitation]`` warm start of a run.
* :class:`training.policy.PPOPolicy` -- a trained model as a decentralised, deterministic
  policy (``ppo:PATH``) for the evaluation harness, loaded without unpickling (the network
  from the model's record, the weights with ``weights_only=True``) and checked against the env
  it records (``ppo-unsafe:PATH`` / ``trust_pickles=True``: the opt-in that unpickles).

Names are imported lazily, so ``import training`` does not load torch. (The training
function is :func:`training.train.train`; it is not re-exported, since ``training.train`` is
the CLI module's name.)
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__all__ = [
    "ConfigError",
    "PPOPolicy",
    "SwarmVecEnv",
    "TrainConfig",
    "load_config",
]

_WHERE = {
    "ConfigError": "training.config",
    "TrainConfig": "training.config",
    "load_config": "training.config",
    "PPOPolicy": "training.policy",
    "SwarmVecEnv": "training.vec_env",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'training' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
