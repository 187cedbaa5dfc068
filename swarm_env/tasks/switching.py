"""``switch``: the target flips between the star and the path once, at a random step.

Contract
--------
The paper's motivation in one episode: a star for fast consensus, then a path for coverage (or
the reverse). ``target`` is ``"star_path"`` (star first), ``"path_star"`` or ``"random"`` (the
order drawn per episode). At :meth:`reset` the task draws, from the env's generator, the flip
step ``t`` uniform in ``[max_steps // 10, 2 max_steps // 5]`` (at least 1); the second target
holds from the start of step ``t``, and robots see it in the observation that step returns.

Before the flip the task is the λ2 task of the first target (``Φ = ± log λ2``), after it that of
the second; the env re-takes ``Φ`` at the flip, so the flip earns no reward. The episode ends
(``done``) only when the *second* target is met and nothing is pending; meeting the first one
ends nothing. Task features ``[1, 0, code, 0]`` with ``code`` 1 while the target is the star and
0 while it is the path -- the encoding of :class:`~swarm_env.tasks.lambda2.Lambda2Task`'s
``"max"`` / ``"min"``, so a λ2 policy reads it unchanged (a broadcast command: every robot
learns the switch in the same step). :attr:`SwitchTask.flip_step` and :attr:`SwitchTask.phase`
(0 before the flip, 1 after) are for evaluation. Preset ``Switch`` (``"star_path"``); goals:
none of its own (evaluation measures the star and the path goals of ``lambda2``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarm_env.tasks.base import Preset, Task, TaskState, features, register
from swarm_env.tasks.lambda2 import is_path, is_star

__all__ = ["SwitchTask", "flip_window"]

_ORDERS = {"star_path": ("star", "path"), "path_star": ("path", "star")}


def flip_window(max_steps: int) -> tuple[int, int]:
    """The inclusive range of flip steps for an episode cap of ``max_steps``."""
    lo = max(max_steps // 10, 1)
    return lo, max(2 * max_steps // 5, lo)


@register
class SwitchTask(Task):
    """The switching task of a ``SwarmConfig`` (reads ``target`` and ``max_steps``)."""

    name = "switch"
    targets = ("star_path", "path_star", "random")
    presets = {"Switch": Preset({"objective": "switch", "target": "star_path"})}
    dynamic = True

    def __init__(self, config: Any) -> None:
        self.target: str = config.target
        self.window = flip_window(config.max_steps)
        self.order: tuple[str, str] = _ORDERS.get(self.target, ("star", "path"))
        self.flip_step = self.window[0]
        self.phase = 0
        self._codes = {"star": features(1.0, 0.0, 1.0, 0.0), "path": features(1.0, 0.0, 0.0, 0.0)}

    @property
    def current(self) -> str:
        """The target now: ``"star"`` or ``"path"``."""
        return self.order[self.phase]

    def reset(self, rng: np.random.Generator, tree: Any) -> None:
        if self.target == "random":
            self.order = ("star", "path") if rng.random() < 0.5 else ("path", "star")
        lo, hi = self.window
        self.flip_step = int(rng.integers(lo, hi + 1))
        self.phase = 0

    def begin_step(self, step: int) -> bool:
        if self.phase == 0 and step >= self.flip_step:
            self.phase = 1
            return True
        return False

    def potential(self, state: TaskState) -> float:
        log_lam = math.log(state.lambda2)
        return log_lam if self.current == "star" else -log_lam

    def target_met(self, state: TaskState) -> bool:
        reached = is_star(state.tree) if self.current == "star" else is_path(state.tree)
        return self.phase == 1 and reached

    def task_features(self) -> np.ndarray:
        return self._codes[self.current]

    def observe(self, state: TaskState) -> np.ndarray:
        return self._codes[self.current]
