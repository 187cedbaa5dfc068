"""swarmtopo's environment package: connectivity-aware topology control of robot swarms.

Importing it registers the ids of :mod:`swarm_env.registry` (``pettingzoo.make("parallel",
"SwarmTopo/Star-v2")``, ``gymnasium.make(...)``) and nothing of the env itself: never numba,
scipy, matplotlib or torch. The exports load on first use: :func:`parallel_env` (the
``ParallelEnv``, :class:`~swarm_env.env.parallel_env.SwarmEnv`), :func:`aec_env` /
:func:`raw_env` (the AEC form wrapped / unwrapped; :func:`swarm_env.topology_v2.env`, renamed
because ``swarm_env.env`` is the subpackage), :class:`SwarmConfig` (every option, validated) and
:func:`paper_distances`.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

from swarm_env.registry import ENV_IDS, paper_distances  # registers the ids

if TYPE_CHECKING:
    from swarm_env.env.config import SwarmConfig
    from swarm_env.topology_v2 import env as aec_env
    from swarm_env.topology_v2 import parallel_env, raw_env

try:
    __version__: str = version("swarmtopo")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["ENV_IDS", "SwarmConfig", "__version__", "aec_env", "paper_distances", "parallel_env"]
__all__ += ["raw_env"]

_LAZY = {
    "parallel_env": ("swarm_env.topology_v2", "parallel_env"),
    "aec_env": ("swarm_env.topology_v2", "env"),
    "raw_env": ("swarm_env.topology_v2", "raw_env"),
    "SwarmConfig": ("swarm_env.env.config", "SwarmConfig"),
}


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
