"""``coverage_floor``: maximise coverage while the tree's λ2 stays at or above a floor ``c``.

Contract
--------
``target`` is the floor ``c``, a float in ``(0, λ2_star(N)]``, or ``"random"``: ``c`` drawn per
episode at :meth:`reset`, uniform in :data:`FLOOR_RANGE` (clipped to ``λ2_star(N)``) from the
env's generator -- the training set-up of one goal-conditioned policy for a range of floors. A
floor at or below the path's ``λ2_path(N) = 2(1 - cos(π/N))`` constrains nothing (every tree's
λ2 is at least that). The star rule keeps any floor with little coverage, the line rule covers
the most and breaks every floor above the path's λ2; the best trees lie in between.

``Φ = A / (N π r²) - FLOOR_WEIGHT * max(0, log(c / λ2))``: the coverage fraction of
:class:`~swarm_env.tasks.coverage.CoverageTask` (``r = r_sense``) minus a penalty that grows
with the log-ratio by which λ2 falls short of the floor (``FLOOR_WEIGHT = 10``: a shortfall of
1 % costs about what a tenth of the maximal coverage gains, so breaking the floor never pays
for coverage in the potential's ordering of trees down to about that margin). No target: like
coverage, it never terminates an episode (only truncation does); evaluation reads the final λ2
and coverage at a common cap.

Task features ``[1, 1, c / λ2_star(N), s]``: ``c`` is a task parameter, so one policy serves a
range of floors. The robots cannot compute λ2 from their 2-hop view; ``s`` is the team-level
signal, 1 while ``λ2 >= c`` and 0 below -- the comparison a decentralised λ2 estimator would
broadcast, idealised as exact and immediate (as in ``lambda2_goal``); ``env.state()`` carries
λ2 itself for centralised critics. Metric ``"coverage"``. Preset ``CoverageFloor``
(``c = 0.1``: between the path and the star for ``N >= 9``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarm_env.tasks.base import Preset, Task, TaskState, features, register
from swarm_env.tasks.lambda2 import star_lambda2

__all__ = ["FLOOR_RANGE", "FLOOR_WEIGHT", "CoverageFloorTask"]

#: Weight of the floor's log-shortfall in the potential (module docstring).
FLOOR_WEIGHT = 10.0
#: The range of the floors ``target = "random"`` draws from (uniform).
FLOOR_RANGE = (0.05, 0.5)


@register
class CoverageFloorTask(Task):
    """The floor-constrained coverage task (reads ``target``, ``r_sense``, ``n_robots``,
    ``R_range``)."""

    name = "coverage_floor"
    targets = ("random",)
    metrics = ("coverage",)
    presets = {"CoverageFloor": Preset({"objective": "coverage_floor", "target": 0.1})}
    dynamic = True
    goal_conditioned = True

    @classmethod
    def check_target(cls, target: str | float, n: int) -> str | float:
        hi = star_lambda2(n)
        if target == "random":
            return target
        if isinstance(target, str) or not 0.0 < target <= hi + 1e-12 * hi:
            raise ValueError(
                f"target = {target!r} is invalid: objective 'coverage_floor' takes the λ2 floor "
                f"c as a float target in (0, {hi:g}] (the star's λ2 for N = {n}) or 'random'"
            )
        return target

    def __init__(self, config: Any) -> None:
        self.random = config.target == "random"
        self.n = config.n_robots
        self.r_sense = float(config.r_sense)
        self._norm = self.n * math.pi * self.r_sense * self.r_sense
        self._set_floor(sum(FLOOR_RANGE) / 2 if self.random else float(config.target))

    def _set_floor(self, c: float) -> None:
        self.floor = min(c, star_lambda2(self.n))
        self._log_c = math.log(self.floor)
        self._features = features(1.0, 1.0, self.floor / star_lambda2(self.n), 0.0)

    def reset(self, rng: np.random.Generator, tree: Any) -> None:
        if self.random:
            self._set_floor(float(rng.uniform(*FLOOR_RANGE)))

    def above_floor(self, lambda2: float) -> bool:
        """Whether ``lambda2`` meets the floor (``>= c``)."""
        return lambda2 >= self.floor

    def potential(self, state: TaskState) -> float:
        shortfall = max(0.0, self._log_c - math.log(state.lambda2))
        return state.metrics["coverage"] / self._norm - FLOOR_WEIGHT * shortfall

    def target_met(self, state: TaskState) -> bool:
        return False  # no target: episodes end by truncation

    def task_features(self) -> np.ndarray:
        return self._features

    def observe(self, state: TaskState) -> np.ndarray:
        return features(*self._features[:3], float(self.above_floor(state.lambda2)))
