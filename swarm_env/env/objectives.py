"""Team objectives: the potential the reward is shaped on, the termination test, the task features.

Contract
--------
An objective is a small object with one interface (:class:`Objective`), chosen by name in
:class:`~swarm_env.env.config.SwarmConfig` and built by :func:`make_objective`; the world and
the scheduler never import it (VMAS-style separation of world and task):

* ``potential(state) -> float`` -- a function of the current :class:`TaskState`. The env
  rewards the change of the potential, ``scale * (potential(s') - potential(s))`` (minus the
  operation costs); a reward that is a potential difference leaves the optimal policies
  unchanged (Ng, Harada & Russell 1999) and sums to ``potential(final) - potential(initial)``
  over an episode.
* ``target_met(state) -> bool`` -- the objective's goal holds in ``state``.
  ``done(state) -> bool`` -- ``target_met(state)`` and no operation is pending
  (``state.n_pending == 0``): the episode terminates.
* ``task_features() -> (TASK_DIM,) float32`` -- what every robot's observation says about the
  task (:data:`TASK_FEATURES`, bounds :data:`TASK_LOW` / :data:`TASK_HIGH`). It holds no global
  quantity and nothing that depends on the swarm size, so one policy can serve every ``N``.

Objectives
----------
``lambda2`` (:class:`Lambda2Objective`), on the tree's algebraic connectivity ``λ2``:

=============  ===========================  =============================================
target         potential ``Φ``              target met when
=============  ===========================  =============================================
``"max"``      ``log λ2``                   the tree is the star (``λ2 = λ2_star(N)``)
``"min"``      ``-log λ2``                  the tree is a path (``λ2 = λ2_path(N)``)
float ``t``    ``-|log λ2 - log t|``        ``|λ2 - t| <= tol t``
=============  ===========================  =============================================

``λ2_star(N) = 1`` (``2`` for ``N = 2``), ``λ2_path(N) = 2 (1 - cos(π/N))``; every tree lies in
between, so each potential is maximal exactly where its target is met. ``log`` makes one
operation's reward comparable across swarm sizes (``λ2_path`` falls like ``π²/N²``). ``tol``
is ``SwarmConfig.lambda2_tol`` (default ``1e-3``) and applies to float targets only: the star and
the path are the unique trees of extreme λ2, so ``"max"`` and ``"min"`` are tested exactly, by
degrees (a relative tolerance on ``λ2_path`` would admit the forked path from ``N = 39`` on, as
the two differ by about ``58 / N³``); ``docs/rewards.md`` explains what ``tol`` admits,
and that tree λ2 values are discrete: a float target between them is met only if some tree
lies within ``tol t`` of it (e.g. for ``5 <= N <= 15`` no tree has ``0.52 < λ2 < 1``).

``coverage`` (:class:`CoverageObjective`): ``Φ = A / (N π r²)``, the area ``A`` of the union of
the robots' sensing disks of radius ``r = r_sense`` (:func:`coverage_area`, exact) as a fraction
of its upper bound, ``N`` disjoint disks; ``Φ`` lies in ``[1/N, 1]``. It has no target and never
terminates an episode (only truncation ends it).

Task features (:data:`TASK_FEATURES`)
-------------------------------------
``[objective is lambda2, objective is coverage, target code, r_sense / R_range]`` where the
target code is ``1`` for ``"max"`` (and for coverage), ``0`` for ``"min"``, and
``t / λ2_star(N)`` for a float target (= ``t`` for ``N >= 3``; the path's value is never
encoded, since it depends on ``N``); ``r_sense / R_range`` is ``0`` for ``lambda2``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_env.env.config import star_lambda2
from swarm_env.env.coverage import convex_hull_area, coverage_area
from swarm_env.topology.spectral import path_lambda2
from swarm_env.topology.tree import Tree

__all__ = [
    "TASK_DIM",
    "TASK_FEATURES",
    "TASK_HIGH",
    "TASK_LOW",
    "CoverageObjective",
    "Lambda2Objective",
    "Objective",
    "TaskState",
    "convex_hull_area",
    "coverage_area",
    "make_objective",
]

#: Names of the task features, in order.
TASK_FEATURES: tuple[str, ...] = (
    "objective_lambda2",
    "objective_coverage",
    "target",
    "r_sense_over_R_range",
)
#: Length of :meth:`Objective.task_features`.
TASK_DIM: int = len(TASK_FEATURES)
#: Bounds of the task features (for the observation ``Box``); read-only.
TASK_LOW: np.ndarray = np.zeros(TASK_DIM, dtype=np.float32)
TASK_HIGH: np.ndarray = np.array([1.0, 1.0, 1.0, np.inf], dtype=np.float32)
TASK_LOW.setflags(write=False)
TASK_HIGH.setflags(write=False)


@dataclass(frozen=True)
class TaskState:
    """What an objective may look at: the state after a step.

    Built by the env once per step, so it does not validate (the env guarantees the fields).

    Attributes
    ----------
    tree : Tree
        The current communication tree.
    positions : (N, 2) float64 ndarray
        Robot positions (metres).
    lambda2 : float
        λ2 of ``tree`` (> 0: a tree is connected).
    n_pending : int
        Operations still pending (accepted, neither committed nor aborted).
    n : int
        Number of robots.
    coverage : float or None
        :func:`coverage_area` of ``positions`` at the objective's ``r_sense`` if the env has
        already computed it (a coverage objective then uses it instead of computing it again);
        ``None`` otherwise.
    """

    tree: Tree
    positions: np.ndarray
    lambda2: float
    n_pending: int
    n: int
    coverage: float | None = None


class Objective(ABC):
    """A team objective: potential for reward shaping, termination test, task features.

    Subclasses set :attr:`name` and implement :meth:`potential`, :meth:`target_met` and
    :meth:`task_features`; :meth:`done` adds "no operation pending" to the target test.
    """

    #: The objective's name, as given to ``SwarmConfig.objective``.
    name: str

    @abstractmethod
    def potential(self, state: TaskState) -> float:
        """Shaping potential ``Φ(state)``; larger is better, maximal where the target is met."""

    @abstractmethod
    def target_met(self, state: TaskState) -> bool:
        """Whether the objective's target holds in ``state``."""

    def done(self, state: TaskState) -> bool:
        """Terminate: the target is met and no operation is pending."""
        return state.n_pending == 0 and self.target_met(state)

    @abstractmethod
    def task_features(self) -> np.ndarray:
        """The task as seen by every robot: a ``(TASK_DIM,)`` float32 array (see module doc)."""

    def task_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` bounds of :meth:`task_features`: :data:`TASK_LOW`, :data:`TASK_HIGH`."""
        return TASK_LOW, TASK_HIGH


def _check_n(n: Any) -> int:
    if isinstance(n, bool | np.bool_) or not isinstance(n, int | np.integer):
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    if n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    return int(n)


def _positive_real(name: str, value: Any) -> float:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


class Lambda2Objective(Objective):
    """Reach a target algebraic connectivity λ2 of the tree.

    Parameters
    ----------
    target : {"max", "min"} or float
        ``"max"``: the star (λ2 = 1, or 2 for ``n = 2``); ``"min"``: the path
        (λ2 = 2(1 - cos(π/n))); a float in ``[path_lambda2(n), star_lambda2(n)]``.
    n : int
        Number of robots, ``>= 2``.
    tol : float
        Relative tolerance of the target test, ``0 < tol < 1`` (``SwarmConfig.lambda2_tol``).

    Raises
    ------
    ValueError
        If ``target`` is neither "max", "min" nor a real number in the interval, or ``n`` or
        ``tol`` is out of range. The message names the argument.

    Examples
    --------
    >>> from swarm_env.topology.tree import Tree
    >>> obj = Lambda2Objective("max", n=6, tol=1e-3)
    >>> s = TaskState(Tree.star(6), np.zeros((6, 2)), 1.0, 0, 6)
    >>> obj.potential(s), obj.done(s)
    (0.0, True)
    """

    name = "lambda2"

    def __init__(self, target: str | float, n: int, tol: float = 1e-3) -> None:
        self.n = _check_n(n)
        self.tol = _positive_real("tol", tol)
        if self.tol >= 1.0:
            raise ValueError(f"tol must be < 1, got {tol!r}")
        lo, hi = path_lambda2(self.n), star_lambda2(self.n)
        if isinstance(target, str):
            if target == "max":
                self.target_value, code = hi, 1.0
            elif target == "min":
                self.target_value, code = lo, 0.0
            else:
                raise ValueError(f"target must be 'max', 'min' or a float, got {target!r}")
            self.target: str | float = target
        else:
            t = _positive_real("target", target)
            # The interval ends are computed numbers themselves: admit them up to rounding.
            eps = 1e-12 * hi
            if not lo - eps <= t <= hi + eps:
                raise ValueError(
                    f"target = {t!r} is out of range: a tree on n = {self.n} nodes has "
                    f"λ2 in [{lo:.6g}, {hi:g}] (path .. star)"
                )
            self.target, self.target_value, code = t, t, t / hi
        self._features = np.array([1.0, 0.0, code, 0.0], dtype=np.float32)
        self._features.setflags(write=False)
        self._log_t = math.log(self.target_value)

    def __repr__(self) -> str:
        return f"Lambda2Objective(target={self.target!r}, n={self.n}, tol={self.tol!r})"

    def _lambda2(self, state: TaskState) -> float:
        lam = float(state.lambda2)
        if not lam > 0.0 or not math.isfinite(lam):
            # A tree is connected, so its λ2 is positive: anything else is an upstream bug.
            raise ValueError(f"state.lambda2 must be a positive finite number, got {lam!r}")
        return lam

    def potential(self, state: TaskState) -> float:
        """``log λ2`` (max), ``-log λ2`` (min) or ``-|log λ2 - log t|`` (float target)."""
        log_lam = math.log(self._lambda2(state))
        if self.target == "max":
            return log_lam
        if self.target == "min":
            return -log_lam
        return -abs(log_lam - self._log_t)

    def target_met(self, state: TaskState) -> bool:
        """max: the tree is a star; min: the tree is a path; float ``t``: ``|λ2 - t| <= tol t``.

        The star (max degree ``n - 1``) and the path (max degree ``<= 2``) are the unique trees of
        largest and smallest λ2, so the extreme targets are decided exactly from the degrees.
        """
        if self.target == "max":
            return int(state.tree.degrees().max()) >= state.n - 1
        if self.target == "min":
            return int(state.tree.degrees().max()) <= 2
        lam = self._lambda2(state)
        return abs(lam - self.target_value) <= self.tol * self.target_value

    def task_features(self) -> np.ndarray:
        """``[1, 0, code, 0]``; code 1 (max), 0 (min), ``t / star_lambda2(n)`` (float)."""
        return self._features


class CoverageObjective(Objective):
    """Maximise the area covered by the union of the robots' sensing disks.

    Parameters
    ----------
    r_sense : float
        Sensing radius (metres), > 0.
    n : int
        Number of robots, ``>= 2``.
    length_scale : float
        The observation's unit of length, ``R_range`` (metres); the task feature reports
        ``r_sense / length_scale``.

    Raises
    ------
    ValueError
        If an argument is out of range; the message names it.

    Examples
    --------
    >>> from swarm_env.topology.tree import Tree
    >>> obj = CoverageObjective(0.5, n=2, length_scale=2.5)
    >>> s = TaskState(Tree.path(2), np.array([[0.0, 0.0], [2.0, 0.0]]), 2.0, 0, 2)
    >>> obj.potential(s), obj.done(s)   # two disjoint disks cover their upper bound
    (1.0, False)
    """

    name = "coverage"

    def __init__(self, r_sense: float, n: int, length_scale: float) -> None:
        self.r_sense = _positive_real("r_sense", r_sense)
        self.n = _check_n(n)
        self.length_scale = _positive_real("length_scale", length_scale)
        self._norm = self.n * math.pi * self.r_sense * self.r_sense
        self._features = np.array(
            [0.0, 1.0, 1.0, self.r_sense / self.length_scale], dtype=np.float32
        )
        self._features.setflags(write=False)

    def __repr__(self) -> str:
        return (
            f"CoverageObjective(r_sense={self.r_sense!r}, n={self.n}, "
            f"length_scale={self.length_scale!r})"
        )

    def coverage(self, state: TaskState) -> float:
        """Covered area (square metres): :func:`coverage_area` of the positions."""
        if state.coverage is not None:
            return state.coverage
        return coverage_area(state.positions, self.r_sense)

    def potential(self, state: TaskState) -> float:
        """Covered area / ``(N π r_sense²)``, in ``[1/N, 1]``."""
        return self.coverage(state) / self._norm

    def target_met(self, state: TaskState) -> bool:
        """Never: coverage has no target; episodes end by truncation."""
        return False

    def task_features(self) -> np.ndarray:
        """``[0, 1, 1, r_sense / R_range]``."""
        return self._features


def make_objective(config: Any) -> Objective:
    """Build the objective a configuration names.

    Parameters
    ----------
    config : SwarmConfig
        Reads ``objective`` ("lambda2" | "coverage"), ``target``, ``lambda2_tol``,
        ``r_sense`` (``None`` means ``R_mission / 2``), ``n_robots``, ``R_mission`` and
        ``R_range``.

    Returns
    -------
    Objective

    Raises
    ------
    ValueError
        If ``config.objective`` is unknown, or the target does not suit the objective.
    """
    kind = config.objective
    if kind == "lambda2":
        return Lambda2Objective(config.target, n=config.n_robots, tol=config.lambda2_tol)
    if kind == "coverage":
        if config.target != "max":
            raise ValueError(
                f"target = {config.target!r} is invalid: objective 'coverage' only takes 'max'"
            )
        r = config.r_sense if config.r_sense is not None else config.R_mission / 2
        return CoverageObjective(r, n=config.n_robots, length_scale=config.R_range)
    raise ValueError(f"objective = {kind!r} is invalid: objective must be 'lambda2' or 'coverage'")
