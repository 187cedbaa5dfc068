"""Environment ids and presets, registered with PettingZoo and Gymnasium on ``import swarm_env``.

Contract
--------
* :func:`register_envs` (run on import, idempotent: an id already registered with the same
  entry point and preset is left alone, so reloading never warns) registers every id of
  :data:`ENV_IDS` with PettingZoo's parallel registry (``pettingzoo.make("parallel", id,
  **kwargs)`` gives a :class:`~swarm_env.env.parallel_env.SwarmEnv`), its AEC registry
  (:func:`swarm_env.topology_v2.env`) and Gymnasium's (the centralised view
  :class:`~swarm_env.env.gym_view.SwarmGymEnv`; ``gymnasium.make`` adds its usual wrappers, the
  episode limit stays the env's ``max_steps``). Entry points are ``"module:function"`` strings:
  registering imports no env, only the task classes for their presets.
* ``SwarmTopo/Topology-<VERSION>`` leaves every option at its default; every other id is a
  task's preset (``Task.presets``), ``SwarmTopo/<preset>-<VERSION>`` (:data:`VERSION`), fixing
  :data:`PRESETS` ``[id]`` (``StarScaled`` also :func:`paper_preset` ``(n_robots)``). ``make``'s
  keyword arguments set any other :class:`~swarm_env.env.config.SwarmConfig` field; a defining
  option given a different value raises ``ValueError`` (:func:`preset_kwargs`), the preset's
  own value is accepted. The ids and presets are tabled in ``docs/rewards.md``.
* Unknown ids raise PettingZoo's own errors (``NameNotFound``, ``VersionNotFound``, ...).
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

__all__ = ["ENV_IDS", "PRESETS", "VERSION", "paper_distances", "paper_preset", "preset_kwargs"]
__all__ += ["register_envs"]

#: The env version: the ids' suffix and the versioned module ``swarm_env.topology_<VERSION>``.
VERSION = "v2"
_MODULE = f"swarm_env.topology_{VERSION}"
_GYM_ENTRY = "swarm_env.env.gym_view:SwarmGymEnv"
_FORMS = ("parallel_env", "env", "gym_env")

_TOPOLOGY = f"SwarmTopo/Topology-{VERSION}"
# id -> (factory prefix, preset): StarScaled's factories are star_scaled_parallel_env, ...
_TASK_PRESETS: dict[str, tuple[str, Preset]] = {
    f"SwarmTopo/{name}-{VERSION}": (re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower(), p)
    for t in task_names()
    for name, p in get_task(t).presets.items()
}
#: Preset keyword arguments of every id (read-only).
PRESETS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {_TOPOLOGY: MappingProxyType({})}
    | {i: MappingProxyType(dict(p.options)) for i, (_, p) in _TASK_PRESETS.items()}
)
#: Every id this package registers.
ENV_IDS: tuple[str, ...] = tuple(PRESETS)
_ENTRY_POINTS = {_TOPOLOGY: (f"{_MODULE}:parallel_env", f"{_MODULE}:env", _GYM_ENTRY)} | {
    i: tuple(f"swarm_env.registry:{a}_{f}" for f in _FORMS) for i, (a, _) in _TASK_PRESETS.items()
}

# The paper's 15-robot distances (metres); larger swarms scale them by N / 15.
_BASE_N = 15
_BASE_DISTANCES = {"R_range": 2.5, "R_transfer": 1.0, "R_mission": 1.5}
_BASE_OP_TIMEOUT = 10.0  # s, the SwarmConfig default
# The robots' own lengths at 15 robots (WorldParams defaults): kept when the ranges scale.
_BODY_LENGTHS = {"r_collision": 0.25, "r_repulsion": 0.4, "pair_skin": 0.5}


def paper_distances(n: int) -> dict[str, float]:
    """The paper's distances for ``n >= 2`` robots: ``{"R_range": 2.5 s, "R_transfer": s,
    "R_mission": 1.5 s}`` with ``s = max(n, 15) / 15`` (smaller swarms keep the 15-robot ones);
    ``ValueError`` if ``n`` is not an integer ``>= 2``.

    >>> paper_distances(30)
    {'R_range': 5.0, 'R_transfer': 2.0, 'R_mission': 3.0}
    """
    try:
        ok = not isinstance(n, bool) and operator.index(n) >= 2
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    scale = max(operator.index(n), _BASE_N) / _BASE_N
    return {k: v * scale for k, v in _BASE_DISTANCES.items()}


def paper_preset(n: int) -> dict[str, Any]:
    """The options of the paper's scaled setting for ``n`` robots (``SwarmTopo/StarScaled-v2``,
    the benchmark's ``--distances paper``): :func:`paper_distances`, ``op_timeout`` scaled alike
    (``10 s * max(n, 15) / 15``) and ``world_options`` keeping the robots' size at its 15-robot
    value (``r_collision = 0.25``, ``r_repulsion = 0.4``, ``pair_skin = 0.5`` m); why, in
    ``docs/rewards.md``.

    >>> p = paper_preset(60)
    >>> p["R_range"], p["op_timeout"], dict(p["world_options"])["r_repulsion"]
    (10.0, 40.0, 0.4)
    """
    out: dict[str, Any] = dict(paper_distances(n))
    out["op_timeout"] = _BASE_OP_TIMEOUT * out["R_range"] / _BASE_DISTANCES["R_range"]
    out["world_options"] = dict(_BODY_LENGTHS)
    return out


def preset_kwargs(env_id: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The :class:`~swarm_env.env.config.SwarmConfig` options of ``env_id``: its preset's (for a
    ``paper_scaled`` preset also :func:`paper_preset` ``(n_robots)``'s) plus ``kwargs``, whose
    other ``world_options`` keys are merged into the preset's.

    ``ValueError`` naming the id, the option, the preset's value and the value given if
    ``kwargs`` changes a preset's option; ``KeyError`` if ``env_id`` is not in :data:`ENV_IDS`.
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
    world = fixed.pop("world_options", None)
    given = kwargs.get("world_options") or {}
    if world is not None and not isinstance(given, Mapping):
        raise TypeError(f"world_options must be a mapping of WorldParams fields, got {given!r}")
    checks = [(k, v, kwargs, k) for k, v in fixed.items()]
    checks += [(k, v, given, f"world_options[{k!r}]") for k, v in (world or {}).items()]
    for key, value, passed, label in checks:
        if key in passed and not _same(passed[key], value):
            got = f"{key} = {passed[key]!r}" if passed is kwargs else repr(passed[key])
            raise ValueError(
                f"{env_id} fixes {label} = {value!r}{source}; got {got} "
                f"({_TOPOLOGY} leaves every option free)"
            )
    out = {**fixed, **kwargs}
    if world is not None:
        out["world_options"] = {**world, **given}
    return out


def _same(given: Any, preset: Any) -> bool:
    try:
        return bool(given == preset)
    except (TypeError, ValueError):  # e.g. an array compared with a string
        return False


class _PresetFactory:
    """The entry point of one id: :func:`preset_kwargs`, then the versioned module's
    ``parallel_env`` / ``env`` or the Gymnasium view (imported on first use). The registries merge
    make's kwargs over the registered ones, so only the entry point can spot an override."""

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


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` (parallel, AEC and Gymnasium); a no-op when
    already done."""
    for env_id in ENV_IDS:
        kwargs = dict(PRESETS[env_id])
        for kind, entry in zip(("parallel", "aec", "gym"), _ENTRY_POINTS[env_id], strict=True):
            reg = gymnasium.registry if kind == "gym" else getattr(pettingzoo, f"{kind}_registry")
            old = reg.get(env_id)
            if old is not None and (old.entry_point, old.kwargs) == (entry, kwargs):
                if getattr(old, "max_cycles", None) is None:
                    continue
            # The registries deep-copy kwargs into every make: each gets a plain dict of its own.
            if kind == "gym":
                gymnasium.register(env_id, entry_point=entry, kwargs=dict(kwargs))
            else:
                pettingzoo.register(kind, env_id, entry_point=entry, kwargs=dict(kwargs))


register_envs()
