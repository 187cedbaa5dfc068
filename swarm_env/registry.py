"""Environment ids and presets, registered with PettingZoo's registry on ``import swarm_env``.

Contract
--------
* :func:`register_envs` registers every id of :data:`ENV_IDS` in PettingZoo 1.27's parallel
  registry (``pettingzoo.make("parallel", id, **kwargs)`` gives a
  :class:`~swarm_env.env.parallel_env.SwarmEnv`) and its AEC registry
  (``pettingzoo.make("aec", id, **kwargs)`` gives :func:`swarm_env.topology_v1.env`). It runs
  when this module is imported and is idempotent: an id already registered with the same
  entry point and preset is left alone, so re-importing or reloading never warns.
* Entry points are ``"module:function"`` strings, so registering imports nothing of the env.
* Keyword arguments given to ``make`` override the preset's: ``pettingzoo.make("parallel",
  "SwarmTopo/Star-v1", n_robots=30)`` is the star task with 30 robots. Any
  :class:`~swarm_env.env.config.SwarmConfig` field may be passed.
* Unknown ids raise PettingZoo's own errors (``NameNotFound``, ``VersionNotFound``, ...,
  subclasses of ``pettingzoo.env_registry.exceptions.PettingZooRegistryError``).

Ids
---
================================  ===============================================================
id                                preset (on top of the :class:`SwarmConfig` defaults)
================================  ===============================================================
``SwarmTopo/Topology-v1``         none: every option at its default, all configurable
``SwarmTopo/Star-v1``             ``objective="lambda2", target="max"``
``SwarmTopo/Line-v1``             ``objective="lambda2", target="min"``
``SwarmTopo/Coverage-v1``         ``objective="coverage", target="max"``
``SwarmTopo/StarScaled-v1``       Star-v1 with :func:`paper_preset` ``(n_robots)``
================================  ===============================================================

``Line-v1`` and ``Star-v1`` terminate exactly on the path / the star (decided by degrees, see
:mod:`swarm_env.env.objectives`); ``lambda2_tol`` matters only for float targets.

``StarScaled-v1`` is the paper's star setting for larger swarms: every distance grows with
``N / 15`` (from ``N = 15`` up) so that the hub's ``N - 1`` leaves fit around it at
``R_mission`` as in the paper, ``op_timeout`` grows alike and the robots keep their size
(:func:`paper_preset`). Explicit ``R_range`` / ``R_mission`` / ``R_transfer`` / ``op_timeout``
/ ``world_options`` kwargs still override the preset's values.

Why not ``gymnasium.register``
------------------------------
Gymnasium's registry makes single-agent ``gymnasium.Env`` objects: ``gymnasium.make`` raises
``TypeError`` for anything else and wraps the result in single-agent wrappers (passive env
checker, order enforcing, time limit) that do not apply to a multi-agent ``ParallelEnv``.
The ids therefore live in PettingZoo's registry only; single-agent views (e.g. the training
VecEnv) are built on top of the parallel env, not registered here.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import pettingzoo

__all__ = [
    "ENV_IDS",
    "PRESETS",
    "paper_distances",
    "paper_preset",
    "register_envs",
    "star_scaled_env",
    "star_scaled_parallel_env",
]

_PARALLEL_ENTRY = "swarm_env.topology_v1:parallel_env"
_AEC_ENTRY = "swarm_env.topology_v1:env"

#: Preset keyword arguments of every id (read-only).
PRESETS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "SwarmTopo/Topology-v1": MappingProxyType({}),
        "SwarmTopo/Star-v1": MappingProxyType({"objective": "lambda2", "target": "max"}),
        "SwarmTopo/Line-v1": MappingProxyType({"objective": "lambda2", "target": "min"}),
        "SwarmTopo/Coverage-v1": MappingProxyType({"objective": "coverage", "target": "max"}),
        "SwarmTopo/StarScaled-v1": MappingProxyType({"objective": "lambda2", "target": "max"}),
    }
)

#: Every id this package registers.
ENV_IDS: tuple[str, ...] = tuple(PRESETS)

_ENTRY_POINTS: Mapping[str, tuple[str, str]] = MappingProxyType(
    {
        **{i: (_PARALLEL_ENTRY, _AEC_ENTRY) for i in ENV_IDS},
        "SwarmTopo/StarScaled-v1": (
            "swarm_env.registry:star_scaled_parallel_env",
            "swarm_env.registry:star_scaled_env",
        ),
    }
)

# The paper's 15-robot distances (metres); larger swarms scale them by N / 15.
_BASE_N = 15
_BASE_DISTANCES = {"R_range": 2.5, "R_transfer": 1.0, "R_mission": 1.5}
_BASE_OP_TIMEOUT = 10.0  # s, the SwarmConfig default
# The robots' own lengths at 15 robots (WorldParams defaults): kept when the ranges scale.
_BODY_LENGTHS = {"r_collision": 0.25, "r_repulsion": 0.4, "pair_skin": 0.5}


def paper_distances(n: int) -> dict[str, float]:
    """The paper's distances for ``n`` robots: the 15-robot ones times ``max(n, 15) / 15``.

    Parameters
    ----------
    n : int
        Swarm size, ``>= 2``.

    Returns
    -------
    dict
        ``{"R_range": 2.5 s, "R_transfer": s, "R_mission": 1.5 s}`` with
        ``s = max(n, 15) / 15`` -- 2.5 / 1 / 1.5 m at 15 robots, 5 / 2 / 3 at 30, 10 / 4 / 6
        at 60, as in the paper's star experiments. Smaller swarms keep the 15-robot distances
        (the paper's smallest swarm; shrinking them would push them below the fixed speed and
        collision scales). Ready to pass as keyword arguments to ``parallel_env`` or
        ``pettingzoo.make``.

    Raises
    ------
    ValueError
        If ``n`` is not an integer ``>= 2``.

    Examples
    --------
    >>> paper_distances(30)
    {'R_range': 5.0, 'R_transfer': 2.0, 'R_mission': 3.0}
    """
    if isinstance(n, bool):
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    try:
        n = operator.index(n)
    except TypeError:
        raise ValueError(f"n must be an integer >= 2, got {n!r}") from None
    if n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    scale = max(n, _BASE_N) / _BASE_N
    return {k: v * scale for k, v in _BASE_DISTANCES.items()}


def paper_preset(n: int) -> dict[str, Any]:
    """The keyword arguments of the paper's scaled setting for ``n`` robots.

    :func:`paper_distances`, plus:

    * ``op_timeout`` scaled alike (``10 s * max(n, 15) / 15``): the robots of an operation
      travel distances that grow with the ranges at a fixed speed ``v_max``, so a fixed timeout
      would abort every operation of a large scaled swarm;
    * ``world_options`` keeping the robots' own size at its 15-robot value (``r_collision =
      0.25``, ``r_repulsion = 0.4``, ``pair_skin = 0.5`` m). Robots do not grow with the swarm
      (the paper's are Khepera IVs throughout); left to
      :meth:`~swarm_env.world.params.WorldParams.from_ranges` these would scale with
      ``R_transfer``, and the larger ranges would give a hub's leaves no more room than at 15
      robots.

    This is what ``SwarmTopo/StarScaled-v1`` and the benchmark's ``--distances paper`` use.

    Examples
    --------
    >>> p = paper_preset(60)
    >>> p["R_range"], p["op_timeout"], dict(p["world_options"])["r_repulsion"]
    (10.0, 40.0, 0.4)
    """
    out: dict[str, Any] = dict(paper_distances(n))
    out["op_timeout"] = _BASE_OP_TIMEOUT * out["R_range"] / _BASE_DISTANCES["R_range"]
    out["world_options"] = dict(_BODY_LENGTHS)
    return out


def _scaled_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    n = kwargs.get("n_robots", _BASE_N)
    return {**paper_preset(n), **kwargs}


def star_scaled_parallel_env(**kwargs: Any) -> Any:
    """``SwarmTopo/StarScaled-v1``: the star task with distances scaled by ``n_robots / 15``."""
    from swarm_env.topology_v1 import parallel_env

    return parallel_env(**_scaled_kwargs(kwargs))


def star_scaled_env(**kwargs: Any) -> Any:
    """AEC form of :func:`star_scaled_parallel_env`, wrapped like ``topology_v1.env``."""
    from swarm_env.topology_v1 import env

    return env(**_scaled_kwargs(kwargs))


def _register(env_type: str, env_id: str, entry_point: str, kwargs: Mapping[str, Any]) -> None:
    registry = pettingzoo.aec_registry if env_type == "aec" else pettingzoo.parallel_registry
    existing = registry.get(env_id)
    if (
        existing is not None
        and existing.entry_point == entry_point
        and existing.kwargs == dict(kwargs)
        and existing.max_cycles is None
    ):
        return
    # The registry deep-copies kwargs into every make; give it a plain dict of its own.
    pettingzoo.register(env_type, env_id, entry_point=entry_point, kwargs=dict(kwargs))


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` (parallel and AEC); a no-op when already done."""
    for env_id in ENV_IDS:
        parallel_entry, aec_entry = _ENTRY_POINTS[env_id]
        _register("parallel", env_id, parallel_entry, PRESETS[env_id])
        _register("aec", env_id, aec_entry, PRESETS[env_id])


register_envs()
