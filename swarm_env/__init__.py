"""swarmtopo's environment package: connectivity-aware topology control of robot swarms.

Importing ``swarm_env`` registers the environment ids with PettingZoo's registry
(:mod:`swarm_env.registry`), so ``pettingzoo.make("parallel", "SwarmTopo/Star-v2")`` works
after ``import swarm_env``. The entry points below are loaded on first use: importing the
package pulls in PettingZoo but not the environment, and never matplotlib or torch.

* :func:`parallel_env` -- the native PettingZoo ``ParallelEnv``
  (:class:`~swarm_env.env.parallel_env.SwarmEnv`);
* :func:`aec_env` / :func:`raw_env` -- the AEC form, wrapped / unwrapped (PettingZoo calls
  the wrapped one ``env``: it is :func:`swarm_env.topology_v2.env`; at the top level that name
  belongs to the subpackage :mod:`swarm_env.env`, so it is exported as ``aec_env``);
* :class:`SwarmConfig` -- every option, validated (:mod:`swarm_env.env.config`);
* :func:`paper_distances` -- the paper's distances for ``N`` robots.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

from swarm_env import registry as _registry  # registers the ids
from swarm_env.registry import ENV_IDS, paper_distances

if TYPE_CHECKING:
    from swarm_env.env.config import SwarmConfig
    from swarm_env.topology_v2 import env as aec_env
    from swarm_env.topology_v2 import parallel_env, raw_env

try:
    __version__: str = version("swarmtopo")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = [
    "ENV_IDS",
    "SwarmConfig",
    "__version__",
    "aec_env",
    "paper_distances",
    "parallel_env",
    "raw_env",
]

_LAZY = {
    "parallel_env": ("swarm_env.topology_v2", "parallel_env"),
    "aec_env": ("swarm_env.topology_v2", "env"),
    "raw_env": ("swarm_env.topology_v2", "raw_env"),
    "SwarmConfig": ("swarm_env.env.config", "SwarmConfig"),
}

del _registry


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'swarm_env' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
