"""``lambda2_goal``: reach a λ2 drawn per episode, goal-conditioned, with a team-level λ2 signal.

Contract
--------
At :meth:`reset` the task draws a uniformly random labelled tree on the env's ``N`` robots (a
uniform Prüfer sequence from the env's generator, so each episode's seed fixes it), keeps it as
:attr:`Lambda2GoalTask.goal_tree` (for centralised references such as the planner; robots never
see it) and takes its λ2 as the target ``t`` -- so every target is reachable. A goal the
initial tree already meets is drawn again (up to 100 draws), so episodes do not end at once.
The only ``target`` is ``"random"``. ``Φ = -|log λ2 - log t|``; the target is met when
``|λ2 - t| <= lambda2_tol * t`` (preset ``Lambda2Goal`` sets ``lambda2_tol = 0.05``).

Task features ``[1, 0, t / λ2_star(N), s]``. The robots cannot compute λ2 from their 2-hop view,
so ``s`` is the one team-level signal: 1 while λ2 is above the tolerance band, 0 while below, 0.5
inside it -- the sign a decentralised λ2 estimator would broadcast (e.g. a consensus power
iteration), idealised here as exact and immediate; the global state (``env.state()``) carries λ2
itself for centralised critics. No goal of its own.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm_env.tasks.base import Preset, Task, TaskState, features, register
from swarm_env.tasks.lambda2 import star_lambda2

if TYPE_CHECKING:
    from swarm_env.topology.tree import Tree

__all__ = ["Lambda2GoalTask", "lambda2_signal"]

#: Draws of a goal tree before one whose λ2 the initial tree does not already meet is given up.
_REDRAWS = 100


def lambda2_signal(lam: float, target: float, tol: float) -> float:
    """``s`` of the module docstring: 1 above ``target (1 + tol)``, 0 below ``target (1 - tol)``,
    else 0.5."""
    if lam > target * (1.0 + tol):
        return 1.0
    if lam < target * (1.0 - tol):
        return 0.0
    return 0.5


@register
class Lambda2GoalTask(Task):
    """The goal-conditioned λ2 task of a ``SwarmConfig`` (reads ``n_robots``, ``lambda2_tol``)."""

    name = "lambda2_goal"
    targets = ("random",)
    presets = {
        "Lambda2Goal": Preset(
            {"objective": "lambda2_goal", "target": "random", "lambda2_tol": 0.05}
        )
    }
    dynamic = True
    goal_conditioned = True

    def __init__(self, config: Any) -> None:
        from swarm_env.topology.tree import Tree

        self.n = config.n_robots
        self.tol = config.lambda2_tol
        self.goal_tree: Tree = Tree.star(self.n) if self.n > 2 else Tree.path(self.n)
        self.target_value = star_lambda2(self.n)
        self._features = features(1.0, 0.0, 1.0, 0.5)

    def reset(self, rng: np.random.Generator, tree: Tree) -> None:
        from swarm_env.topology.prufer import tree_from_prufer
        from swarm_env.topology.spectral import algebraic_connectivity
        from swarm_env.topology.tree import Tree

        n = self.n
        if n <= 2:
            self.goal_tree, self.target_value = Tree.path(n), star_lambda2(n)
        else:
            start = float(algebraic_connectivity(tree))
            for _ in range(_REDRAWS):
                self.goal_tree = tree_from_prufer(rng.integers(0, n, size=n - 2).tolist(), n)
                self.target_value = float(algebraic_connectivity(self.goal_tree))
                if lambda2_signal(start, self.target_value, self.tol) != 0.5:
                    break
        self._features = features(1.0, 0.0, self.target_value / star_lambda2(n), 0.5)

    def potential(self, state: TaskState) -> float:
        return -abs(math.log(state.lambda2) - math.log(self.target_value))

    def target_met(self, state: TaskState) -> bool:
        return abs(state.lambda2 - self.target_value) <= self.tol * self.target_value

    def task_features(self) -> np.ndarray:
        return self._features

    def observe(self, state: TaskState) -> np.ndarray:
        s = lambda2_signal(state.lambda2, self.target_value, self.tol)
        return features(*self._features[:3], s)
