"""The task interface (:class:`Task`), what a task sees (:class:`TaskState`), and the registry.

Contract
--------
A task is one class holding everything that defines it; the world and the scheduler never import
it, and the env asks it rather than testing its name:

* :attr:`Task.name` is the ``SwarmConfig.objective`` that selects it; :meth:`Task.check_target`
  validates (and normalises) ``SwarmConfig.target`` for it; ``Task(config)`` is built by the env
  from a validated ``SwarmConfig``.
* ``potential(state)``: Φ; the env rewards ``potential_scale * (Φ(s') - Φ(s))`` minus the
  operation costs (a potential difference: it leaves the optimal policies unchanged).
  ``done(state)`` = ``target_met(state)`` and ``state.n_pending == 0``.
* ``task_features()``: ``(TASK_DIM,)`` float32, read-only, the task part of every robot's
  observation, laid out as :data:`TASK_FEATURES`; nothing that depends on ``N``. Each feature's
  observation bounds are ``[min(f, 0), max(f, 1)]`` of the features at construction.
* Episode hooks (defaults do nothing): ``reset(rng, tree)`` after the initial tree is drawn,
  before the first observation (a goal-conditioned task draws its goal from the env's ``rng``
  here); ``begin_step(step)`` before step ``step`` (1, 2, ...) takes effect, ``True`` if the task
  changed (a switched target): the env then re-takes ``Φ`` of the current state, so the change
  itself earns no reward. A task with :attr:`Task.dynamic` set is asked ``observe(state)`` for
  its features before every observation; they must stay within the bounds above (the env
  raises ``ValueError`` otherwise). Such a feature is a team-level broadcast, stated in the
  task's docstring.
* :attr:`Task.metrics`: env metrics the potential reads from ``state.metrics`` (names of the
  ``info_metrics="full"`` infos, e.g. ``"coverage"``), computed every step and reported in the
  infos. :attr:`Task.presets`: its registered ids (``SwarmTopo/<name>-<version>``,
  :mod:`swarm_env.registry`) and the options each fixes. :attr:`Task.goals`: the topologies it
  pursues as evaluation measures them (:class:`Goal`, :meth:`Task.goal_for`).

:func:`register` adds a task class (a decorator); :func:`get_task`, :func:`task_names` and
:func:`goals` (every task's goals by kind) read the registry.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

#: Names of the task features, in order (the same layout for every task). ``aux`` is
#: ``r_sense / R_range`` for coverage, the team-level λ2 flag or signal for ``coverage_floor`` and
#: ``lambda2_goal``, else 0.
TASK_FEATURES = ("objective_lambda2", "objective_coverage", "target", "aux")
#: Length of :meth:`Task.task_features`.
TASK_DIM: int = len(TASK_FEATURES)


@dataclass(frozen=True)
class TaskState:
    """The state after a reset or step as a task sees it (built by the env, not validated):
    ``tree``, ``positions`` ``(N, 2)`` m, the tree's ``lambda2`` (> 0), ``n_pending`` operations
    neither committed nor aborted, ``n`` robots, and the task's :attr:`Task.metrics`."""

    tree: Any
    positions: np.ndarray
    lambda2: float
    n_pending: int
    n: int
    metrics: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Preset:
    """A registered id's fixed options; ``paper_scaled``: also fix
    :func:`swarm_env.registry.paper_preset` ``(n_robots)`` (distances, timeout, robot size)."""

    options: Mapping[str, Any]
    paper_scaled: bool = False


@dataclass(frozen=True)
class Goal:
    """A topology a task pursues, as ``evaluation.metrics.Target`` measures it: ``kind``
    (``"star"``), the env ``options`` evaluation runs it under, the test ``reached(tree)``, the
    operations ``lower_bound(tree)`` any sequence needs, and the names of the formation criterion
    (``arrangement``, ``evaluation.metrics``) and of the rule policy (``baseline``)."""

    kind: str
    options: Mapping[str, Any]
    reached: Callable[[Any], bool]
    lower_bound: Callable[[Any], int]
    arrangement: str
    baseline: str


class Task(ABC):
    """A team task; see the module docstring for the contract of each member."""

    name: ClassVar[str]
    #: The string targets it accepts (``SwarmConfig.target`` defaults to ``"max"``).
    targets: ClassVar[tuple[str, ...]] = ("max",)
    metrics: ClassVar[tuple[str, ...]] = ()
    #: Whether the features change during an episode (then :meth:`observe` gives them).
    dynamic: ClassVar[bool] = False
    #: Whether ``target = "random"`` draws the task's parameter per episode and shows it in the
    #: features, so one policy trained on it serves every target of the task.
    goal_conditioned: ClassVar[bool] = False
    presets: ClassVar[Mapping[str, Preset]] = {}
    goals: ClassVar[tuple[Goal, ...]] = ()

    @classmethod
    def check_target(cls, target: str | float, n: int) -> str | float:
        """``target`` if the task accepts it for ``n`` robots, else ``ValueError`` naming it.
        The env's configuration has already checked that a non-string is a finite real."""
        if isinstance(target, str) and target in cls.targets:
            return target
        if isinstance(target, str):
            raise ValueError(
                f"target = {target!r} is invalid: for objective {cls.name!r} target must be one "
                f"of {cls.targets}"
            )
        raise ValueError(
            f"target = {target!r} is invalid: objective {cls.name!r} only takes target "
            + " or ".join(map(repr, cls.targets))
        )

    @classmethod
    def goal_for(cls, target: str | float) -> Goal | None:
        """The goal whose options have ``target``; ``None`` for a task without goals, else
        ``ValueError`` if none has it."""
        for g in cls.goals:
            if g.options.get("target") == target:
                return g
        if cls.goals:
            raise ValueError(
                f"no evaluation target for objective {cls.name!r} with target {target!r} "
                f"(only {[g.options.get('target') for g in cls.goals]})"
            )
        return None

    @abstractmethod
    def potential(self, state: TaskState) -> float:
        """Shaping potential Φ; larger is better, maximal where the target is met."""

    @abstractmethod
    def target_met(self, state: TaskState) -> bool: ...

    def done(self, state: TaskState) -> bool:
        return state.n_pending == 0 and self.target_met(state)

    @abstractmethod
    def task_features(self) -> np.ndarray: ...

    def reset(self, rng: np.random.Generator, tree: Any) -> None:
        """Start an episode from ``tree`` (a goal-conditioned task draws its goal here)."""
        return None

    def begin_step(self, step: int) -> bool:
        """Before step ``step`` takes effect: whether the task changed (module docstring)."""
        return False

    def observe(self, state: TaskState) -> np.ndarray:
        """The features of a :attr:`dynamic` task in ``state`` (others: ``task_features()``)."""
        return self.task_features()


_TASKS: dict[str, type[Task]] = {}


def features(*values: float) -> np.ndarray:
    """A read-only float32 task-feature vector of :data:`TASK_DIM` values."""
    out = np.array(values, dtype=np.float32)
    if out.shape != (TASK_DIM,):
        raise ValueError(f"task features need {TASK_DIM} values, got {len(values)}")
    out.setflags(write=False)
    return out


def register(cls: type[Task]) -> type[Task]:
    """Add a task class under its ``name``; ``ValueError`` if another class has that name."""
    other = _TASKS.setdefault(cls.name, cls)
    if other is not cls:
        raise ValueError(f"task {cls.name!r} is already registered ({other.__qualname__})")
    return cls


def get_task(name: str) -> type[Task]:
    """The task class registered as ``name``; ``ValueError`` naming the known ones."""
    try:
        return _TASKS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"objective = {name!r} is invalid: objective must be one of {task_names()}"
        ) from None


def task_names() -> tuple[str, ...]:
    """The registered task names, in registration order."""
    return tuple(_TASKS)


def goals() -> dict[str, Goal]:
    """Every registered task's goals, by kind."""
    return {g.kind: g for cls in _TASKS.values() for g in cls.goals}


def make_task(config: Any) -> Task:
    """The task ``config.objective`` names, built from ``config``."""
    return get_task(config.objective)(config)
