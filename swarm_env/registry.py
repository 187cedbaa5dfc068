"""Environment ids and presets, registered with PettingZoo and Gymnasium on ``import swarm_env``.

Contract
--------
* :func:`register_envs` registers every id of :data:`ENV_IDS` in PettingZoo 1.27's parallel
  registry (``pettingzoo.make("parallel", id, **kwargs)`` gives a
  :class:`~swarm_env.env.parallel_env.SwarmEnv`) and its AEC registry
  (``pettingzoo.make("aec", id, **kwargs)`` gives :func:`swarm_env.topology_v2.env`). It runs
  when this module is imported and is idempotent: an id already registered with the same
  entry point and preset is left alone, so re-importing or reloading never warns.
* Entry points are ``"module:function"`` strings, so registering imports nothing of the env
  (only the task classes, for their presets).
* Keyword arguments given to ``make`` set any other :class:`~swarm_env.env.config.SwarmConfig`
  field: ``pettingzoo.make("parallel", "SwarmTopo/Star-v2", n_robots=30)`` is the star task
  with 30 robots. A preset's defining options (the table below) cannot be overridden:
  ``pettingzoo.make("parallel", "SwarmTopo/Star-v2", objective="coverage")`` raises
  ``ValueError: SwarmTopo/Star-v2 fixes objective = 'lambda2'; got objective = 'coverage'
  ...`` (:func:`preset_kwargs`); passing the preset's own value is fine, and
  ``SwarmTopo/Topology-v2`` leaves everything free. Since ``pettingzoo.make`` merges its
  kwargs over the registered ones before calling the entry point, each preset id has an entry
  point of its own that knows its preset.
* Unknown ids raise PettingZoo's own errors (``NameNotFound``, ``VersionNotFound``, ...,
  subclasses of ``pettingzoo.env_registry.exceptions.PettingZooRegistryError``).

Ids
---
``SwarmTopo/Topology-v2`` leaves every option at its default, all configurable; every other id
is a preset of a task (``Task.presets`` in :mod:`swarm_env.tasks`), named
``SwarmTopo/<preset>-<VERSION>`` (:data:`VERSION` = ``"v1"``), fixing its options on top of
the :class:`SwarmConfig` defaults:

================================  ===============================================================
id                                preset, fixed
================================  ===============================================================
``SwarmTopo/Star-v2``             ``objective="lambda2", target="max"``
``SwarmTopo/Line-v2``             ``objective="lambda2", target="min"``
``SwarmTopo/StarScaled-v2``       Star-v1 with :func:`paper_preset` ``(n_robots)``
``SwarmTopo/Coverage-v2``         ``objective="coverage", target="max"``
================================  ===============================================================

``Line-v1`` and ``Star-v1`` terminate exactly on the path / the star (decided by degrees, see
:mod:`swarm_env.tasks.lambda2`); ``lambda2_tol`` matters only for float targets.

``StarScaled-v1`` is the paper's star setting for larger swarms: every distance grows with
``N / 15`` (from ``N = 15`` up) so that the hub's ``N - 1`` leaves fit around it at
``R_mission`` as in the paper, ``op_timeout`` grows alike and the robots keep their size
(:func:`paper_preset`). Those are its defining options: ``R_range``, ``R_mission``,
``R_transfer``, ``op_timeout`` and ``world_options``' ``r_collision`` / ``r_repulsion`` /
``pair_skin`` cannot differ from :func:`paper_preset` ``(n_robots)``'s (other ``world_options``
keys, such as gains, are merged in); for other distances use ``Star-v1`` with
:func:`paper_preset`'s values changed.

Gymnasium
---------
The same ids are registered with Gymnasium for the centralised single-agent view
:class:`~swarm_env.env.gym_view.SwarmGymEnv` (one ``MultiDiscrete`` action per robot,
``action_masks()`` for MaskablePPO): ``gymnasium.make("SwarmTopo/Star-v2", n_robots=30)`` after
``import swarm_env``, with the same presets and the same refusal of overridden defining
options. ``gymnasium.make`` adds its usual wrappers (passive env checker, order enforcing); the
episode limit stays the env's own ``max_steps`` (no ``TimeLimit``).
"""

from __future__ import annotations

import importlib
import operator
import re
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import gymnasium
import pettingzoo

from swarm_env.tasks import Preset, get_task, task_names

__all__ = [
    "ENV_IDS",
    "PRESETS",
    "VERSION",
    "paper_distances",
    "paper_preset",
    "preset_kwargs",
    "register_envs",
]

#: The env version: the ids' suffix and the versioned module ``swarm_env.topology_<VERSION>``.
VERSION = "v2"
_MODULE = f"swarm_env.topology_{VERSION}"
_GYM_ENTRY = "swarm_env.env.gym_view:SwarmGymEnv"
_FORMS = ("parallel_env", "env", "gym_env")

# Topology has no preset and goes straight to the versioned module; every other id goes through
# its _PresetFactory, which alone can tell a preset's value from an override (pettingzoo merges
# make's kwargs over the registered ones before calling the entry point).
_TOPOLOGY = f"SwarmTopo/Topology-{VERSION}"
# id -> (factory attribute prefix, preset): a preset "StarScaled" is SwarmTopo/StarScaled-v2,
# its factories the module attributes star_scaled_parallel_env, star_scaled_env, ...
_TASK_PRESETS: dict[str, tuple[str, Preset]] = {
    f"SwarmTopo/{name}-{VERSION}": (re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower(), p)
    for t in task_names()
    for name, p in get_task(t).presets.items()
}
#: Preset keyword arguments of every id (read-only).
PRESETS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        _TOPOLOGY: MappingProxyType({}),
        **{i: MappingProxyType(dict(p.options)) for i, (_, p) in _TASK_PRESETS.items()},
    }
)
#: Every id this package registers.
ENV_IDS: tuple[str, ...] = tuple(PRESETS)
_ENTRY_POINTS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        _TOPOLOGY: (f"{_MODULE}:parallel_env", f"{_MODULE}:env", _GYM_ENTRY),
        **{
            i: tuple(f"swarm_env.registry:{a}_{f}" for f in _FORMS)
            for i, (a, _) in _TASK_PRESETS.items()
        },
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

    This is what ``SwarmTopo/StarScaled-v2`` and the benchmark's ``--distances paper`` use.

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


def preset_kwargs(env_id: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The :class:`~swarm_env.env.config.SwarmConfig` keyword arguments of ``env_id`` given the
    caller's ``kwargs``: the preset's options plus ``kwargs``.

    A preset's defining options cannot be overridden: ``objective`` and ``target`` of every
    preset, and for ``SwarmTopo/StarScaled-v2`` also :func:`paper_preset` ``(n_robots)``'s
    distances, ``op_timeout`` and the body lengths it sets in ``world_options`` (other
    ``world_options`` keys are merged into those). Passing a preset's own value is fine.

    Raises
    ------
    ValueError
        If ``kwargs`` gives a defining option a different value; the message names the id, the
        option, the preset's value and the value given.
    KeyError
        If ``env_id`` is not one of :data:`ENV_IDS`.
    """
    fixed: dict[str, Any] = dict(PRESETS[env_id])
    source = ""
    if env_id in _TASK_PRESETS and _TASK_PRESETS[env_id][1].paper_scaled:
        n = kwargs.get("n_robots", _BASE_N)
        try:
            fixed.update(paper_preset(n))
        except ValueError:
            raise ValueError(
                f"n_robots = {n!r} is invalid: n_robots must be an integer >= 2"
            ) from None
        source = f" (paper_preset(n_robots = {n}))"
    out = {**fixed, **kwargs}
    for key, value in fixed.items():
        if key == "world_options":
            continue
        if key in kwargs and not _same(kwargs[key], value):
            raise ValueError(
                f"{env_id} fixes {key} = {value!r}{source}; got {key} = {kwargs[key]!r} "
                f"({_TOPOLOGY} leaves every option free)"
            )
    if "world_options" in fixed:
        given = kwargs.get("world_options") or {}
        if not isinstance(given, Mapping):
            raise TypeError(f"world_options must be a mapping of WorldParams fields, got {given!r}")
        for key, value in fixed["world_options"].items():
            if key in given and not _same(given[key], value):
                raise ValueError(
                    f"{env_id} fixes world_options[{key!r}] = {value!r}{source}; got "
                    f"{given[key]!r} ({_TOPOLOGY} leaves every option free)"
                )
        out["world_options"] = {**fixed["world_options"], **given}
    return out


def _same(given: Any, preset: Any) -> bool:
    try:
        return bool(given == preset)
    except (TypeError, ValueError):  # e.g. an array compared with a string
        return False


class _PresetFactory:
    """The entry point of one id: :func:`preset_kwargs`, then ``swarm_env.topology_v2``'s
    ``parallel_env`` or ``env``, or the Gymnasium view (imported on first use, so registering
    imports no env)."""

    def __init__(self, env_id: str, form: str) -> None:
        self.env_id, self.form = env_id, form
        kind = {"parallel_env": "parallel", "env": "AEC", "gym_env": "Gymnasium"}[form]
        self.__doc__ = f"``{env_id}`` ({kind}): its preset, which keyword arguments cannot change."

    def __call__(self, **kwargs: Any) -> Any:
        options = preset_kwargs(self.env_id, kwargs)
        if self.form == "gym_env":
            from swarm_env.env.gym_view import SwarmGymEnv

            return SwarmGymEnv(**options)
        return getattr(importlib.import_module(_MODULE), self.form)(**options)

    def __repr__(self) -> str:
        return f"<{self.env_id} {self.form} factory>"


for _id, (_attr, _) in _TASK_PRESETS.items():
    for _form in _FORMS:
        globals()[f"{_attr}_{_form}"] = _PresetFactory(_id, _form)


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


def _register_gym(env_id: str, entry_point: str, kwargs: Mapping[str, Any]) -> None:
    existing = gymnasium.registry.get(env_id)
    if (
        existing is not None
        and existing.entry_point == entry_point
        and existing.kwargs == dict(kwargs)
    ):
        return
    gymnasium.register(env_id, entry_point=entry_point, kwargs=dict(kwargs))


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` (parallel, AEC and Gymnasium); a no-op when
    already done."""
    for env_id in ENV_IDS:
        parallel_entry, aec_entry, gym_entry = _ENTRY_POINTS[env_id]
        _register("parallel", env_id, parallel_entry, PRESETS[env_id])
        _register("aec", env_id, aec_entry, PRESETS[env_id])
        _register_gym(env_id, gym_entry, PRESETS[env_id])


register_envs()
