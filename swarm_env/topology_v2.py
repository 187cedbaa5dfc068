# ruff: noqa: E501
"""
# Swarm topology (v2)

| Import               | `from swarm_env import topology_v2`  or  `pettingzoo.make("parallel", "SwarmTopo/Topology-v2")` |
|----------------------|-------------------------------------------------------------------------------------------------|
| Actions              | Discrete (masked)                                                                               |
| Parallel API         | Yes (native)                                                                                    |
| Manual Control       | No                                                                                              |
| Agents               | `agents = ['robot_0', 'robot_1', ..., 'robot_{N-1}']`                                           |
| Agents               | `N = n_robots` (default 15)                                                                     |
| Action Shape         | `()` -- `Discrete(1 + K + 3 K (K - 1))`, 177 at `K = max_neighbors = 8`                         |
| Action Values        | `0 .. 176`: no-op, L(k), LT(l, k), SL(m, k), SLT(l, k) in neighbour-slot terms                  |
| Observation Shape    | `Dict(observation=(4 + 6 K + 5 K (K - 1) + 4,), action_mask=(177,))`: `(336,)` and `(177,)` at K = 8 |
| Observation Values   | `observation` float32, bounded (see `docs/spaces.md`); `action_mask` int8 in {0, 1}           |
| State Shape          | `env.state()`: global float32 vector for centralised critics                                   |

N robots hold a spanning tree of communication links that never breaks (every link at most
`R_range` long at every tick) and reshape it through the four connectivity-preserving local
operations of Khateri, Soma et al. (leafization, leaf transfer, super leafization, super leaf
transfer). Each robot sees its 2-hop neighbourhood and initiates operations; the team is
rewarded on a target algebraic connectivity λ2 of the tree (star: max, path: min, or a value in
between) or on the area its sensing disks cover. The full contract -- action segments,
observation index table, rewards, starting state, episode end, arguments, infos -- is the
docstring of :class:`swarm_env.env.parallel_env.SwarmEnv`; `docs/spaces.md` and
`docs/rewards.md` expand it.

This module is the versioned face of the environment, after PettingZoo's own env modules:

* `parallel_env(config=None, **kwargs)` -- the native :class:`~pettingzoo.ParallelEnv`
  (:class:`~swarm_env.env.parallel_env.SwarmEnv`);
* `raw_env(**kwargs)` -- the AEC form, `parallel_to_aec_wrapper(parallel_env(...))`;
* `env(**kwargs)` -- `raw_env` wrapped as PettingZoo wraps its envs:
  `OrderEnforcingWrapper(AssertOutOfBoundsWrapper(raw_env(...)))`.

Keyword arguments are the fields of :class:`~swarm_env.env.config.SwarmConfig`, and
`max_cycles`, PettingZoo's name for `max_steps` (so `pettingzoo.test.max_cycles_test(topology_v2)`
runs). The version
is bumped (`topology_v2`, ids `*-v2`) whenever dynamics, spaces or rewards change, so that
published results stay reproducible.

### Version History

v2 (this one): one physics (the compiled multi-tick tick), tasks in `swarm_env.tasks`; v1 is
reproducible from commit `66409c7`, v0 from `eb71e65`. What changed in each version is in
`docs/CHANGELOG.md`.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.env import AECEnv

from swarm_env.env.config import SwarmConfig
from swarm_env.env.parallel_env import SwarmEnv

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(config: SwarmConfig | None = None, **kwargs: Any) -> SwarmEnv:
    """The native parallel environment: a :class:`SwarmEnv` from a :class:`SwarmConfig` and/or
    its fields as keywords (``parallel_env(config=cfg, max_steps=100)`` overrides fields of
    ``cfg``). This and ``pettingzoo.make("parallel", "SwarmTopo/...-v2")`` are the documented
    ways to build the env."""
    return SwarmEnv(config, **kwargs)


def raw_env(**kwargs: Any) -> AECEnv:
    """The AEC form of :func:`parallel_env`, without PettingZoo's checking wrappers."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any) -> AECEnv:
    """The AEC environment wrapped as PettingZoo's own envs are (bounds and order checks)."""
    aec = raw_env(**kwargs)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    aec = wrappers.OrderEnforcingWrapper(aec)
    return aec
