"""``lambda2``: reach a target algebraic connectivity λ2 of the tree.

Contract
--------
=============  ===========================  ==============================  ==========
target         potential ``Φ``              target met when                 feature
=============  ===========================  ==============================  ==========
``"max"``      ``log λ2``                   the tree is a star              ``1``
``"min"``      ``-log λ2``                  the tree is a path              ``0``
float ``t``    ``-|log λ2 - log t|``        ``|λ2 - t| <= tol t``           ``t / λ2_star(N)``
=============  ===========================  ==============================  ==========

``λ2_star(N) = 1`` (``2`` for ``N = 2``) and ``λ2_path(N) = 2 (1 - cos(π/N))`` bound every tree,
so each potential is maximal exactly where its target is met; a float target must lie in
``[λ2_path(N), λ2_star(N)]``. The star (max degree ``N - 1``) and the path (max degree ``<= 2``)
are the unique trees of extreme λ2, so ``"max"`` and ``"min"`` are decided exactly by degrees;
``tol`` is ``SwarmConfig.lambda2_tol`` and applies to float targets only (``docs/rewards.md``).
Task features: ``[1, 0, feature, 0]`` (the path's λ2 is never encoded: it depends on ``N``).

Goals: ``"star"`` (target ``"max"``, rule ``"star"``, at least ``internal_nodes - 1``
operations, formation ``"evenness"``) and ``"path"`` (target ``"min"``, rule ``"line"``, at
least ``excess_degree`` operations, formation ``"straightness"``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from swarm_env.tasks.base import Goal, Preset, Task, TaskState, features, register

if TYPE_CHECKING:
    from swarm_env.topology.tree import Tree

# swarm_env.topology is imported inside the functions: its package pulls numba and scipy, and
# the registry imports this module on ``import swarm_env``.

__all__ = ["Lambda2Task", "is_path", "is_star", "star_lambda2"]
__all__ += ["path_lower_bound", "star_lower_bound"]


def star_lambda2(n: int) -> float:
    """λ2 of the star on ``n >= 2`` nodes: 1, except the single edge (``n = 2``), where it is 2."""
    return 2.0 if n == 2 else 1.0


def is_star(tree: Tree) -> bool:
    """Whether ``tree`` is a star (every tree on ``<= 3`` nodes is)."""
    return int(tree.degrees().max()) >= tree.n - 1


def is_path(tree: Tree) -> bool:
    """Whether ``tree`` is a path (every tree on ``<= 3`` nodes is)."""
    return int(tree.degrees().max()) <= 2


def star_lower_bound(tree: Tree) -> int:
    """``max(internal_nodes(tree) - 1, 0)``: one leafization turns at most one internal robot
    into a leaf, and a star keeps one internal robot (none for ``N = 2``, hence the 0)."""
    from swarm_env.topology.bounds import internal_nodes

    return max(internal_nodes(tree) - 1, 0)


def path_lower_bound(tree: Tree) -> int:
    """``excess_degree(tree)`` = ``sum_i max(deg(i) - 2, 0)``: a (super) leaf transfer lowers
    one robot's degree by one."""
    from swarm_env.topology.bounds import excess_degree

    return int(excess_degree(tree))


@register
class Lambda2Task(Task):
    """The λ2 task of a ``SwarmConfig`` (reads ``target``, ``n_robots``, ``lambda2_tol``)."""

    name = "lambda2"
    targets = ("max", "min")
    presets = {
        "Star": Preset({"objective": "lambda2", "target": "max"}),
        "Line": Preset({"objective": "lambda2", "target": "min"}),
        "StarScaled": Preset({"objective": "lambda2", "target": "max"}, paper_scaled=True),
    }
    goals = (
        Goal("star", {"objective": "lambda2", "target": "max"}, is_star, star_lower_bound,
             "evenness", "star"),
        # lambda2_tol has no effect on "min"; 1e-9 is what the shipped line model recorded.
        Goal("path", {"objective": "lambda2", "target": "min", "lambda2_tol": 1e-9}, is_path,
             path_lower_bound, "straightness", "line"),
    )  # fmt: skip

    @classmethod
    def check_target(cls, target: str | float, n: int) -> str | float:
        from swarm_env.topology.spectral import path_lambda2

        if isinstance(target, str):
            if target in cls.targets:
                return target
            raise ValueError(
                f"target = {target!r} is invalid: for objective 'lambda2' target must be one of "
                f"{cls.targets} or a float"
            )
        lo, hi = path_lambda2(n), star_lambda2(n)
        # The interval ends are themselves computed, so admit them up to rounding.
        if not lo - 1e-12 * hi <= target <= hi + 1e-12 * hi:
            raise ValueError(
                f"target = {target!r} is invalid: a λ2 target for N = {n} must lie in "
                f"[2(1 - cos(pi/N)), {hi:g}] = [{lo:.6g}, {hi:g}] (path .. star)"
            )
        return target

    def __init__(self, config: Any) -> None:
        self.target: str | float = config.target
        self.n = config.n_robots
        self.tol = config.lambda2_tol
        if self.target == "max":
            self.target_value, code = star_lambda2(self.n), 1.0
        elif self.target == "min":
            from swarm_env.topology.spectral import path_lambda2

            self.target_value, code = path_lambda2(self.n), 0.0
        else:
            self.target_value = float(self.target)
            code = self.target_value / star_lambda2(self.n)
        self._features = features(1.0, 0.0, code, 0.0)
        self._log_t = math.log(self.target_value)

    def _lambda2(self, state: TaskState) -> float:
        lam = float(state.lambda2)
        if not lam > 0.0 or not math.isfinite(lam):
            # A tree is connected, so its λ2 is positive: anything else is an upstream bug.
            raise ValueError(f"state.lambda2 must be a positive finite number, got {lam!r}")
        return lam

    def potential(self, state: TaskState) -> float:
        log_lam = math.log(self._lambda2(state))
        if self.target == "max":
            return log_lam
        if self.target == "min":
            return -log_lam
        return -abs(log_lam - self._log_t)

    def target_met(self, state: TaskState) -> bool:
        if self.target == "max":
            return is_star(state.tree)
        if self.target == "min":
            return is_path(state.tree)
        return abs(self._lambda2(state) - self.target_value) <= self.tol * self.target_value

    def task_features(self):
        return self._features
