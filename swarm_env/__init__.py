"""swarmtopo's environment package: connectivity-aware topology control of robot swarms.

Importing it registers the ids of :mod:`swarm_env.registry` and nothing of the env itself (never
numba, scipy, matplotlib or torch). Build the env with ``pettingzoo.make("parallel",
"SwarmTopo/Star-v2")`` (or ``"aec"``) or, as PettingZoo's own envs, with the versioned module:
``from swarm_env import topology_v2; env = topology_v2.parallel_env(n_robots=15)`` (``.env`` /
``.raw_env``: the AEC form). Loaded on first use: :class:`SwarmConfig` (every option,
validated), :func:`paper_distances`. Deprecated (a ``DeprecationWarning`` on each use, as they
do not name a version): ``swarm_env.parallel_env``, ``aec_env``, ``raw_env``.
"""

from __future__ import annotations

import importlib
import warnings
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

from swarm_env.registry import ENV_IDS, paper_distances  # registers the ids

if TYPE_CHECKING:
    from swarm_env import topology_v2
    from swarm_env.env.config import SwarmConfig

try:
    __version__: str = version("swarmtopo")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["ENV_IDS", "SwarmConfig", "__version__", "paper_distances", "topology_v2"]

_LAZY = {
    "SwarmConfig": ("swarm_env.env.config", "SwarmConfig"),
    "topology_v2": ("swarm_env.topology_v2", None),
}
# Unversioned names of the current constructors: never cached, so every use warns.
_DEPRECATED = {"parallel_env": "parallel_env", "aec_env": "env", "raw_env": "raw_env"}


def __getattr__(name: str) -> Any:
    if name in _DEPRECATED:
        attr = _DEPRECATED[name]
        warnings.warn(
            f"swarm_env.{name} is deprecated: build the env with "
            f"swarm_env.topology_v2.{attr}(...) or pettingzoo.make(...), which name its version",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module("swarm_env.topology_v2"), attr)
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'swarm_env' has no attribute {name!r}") from None
    mod = importlib.import_module(module)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
