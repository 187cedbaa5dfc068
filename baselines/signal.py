"""The signal rule of ``lambda2_goal``: climb with the star rule, descend with the line rule.

Contract
--------
:class:`SignalPolicy` is the decentralised rule reference of the ``lambda2_goal`` task
(:mod:`swarm_env.tasks.lambda2_goal`), the counterpart of the centralised planner: each robot
reads the team-level signal ``s`` of its task features (feature 3: 0 while λ2 is below the
target's tolerance band, 1 above it, 0.5 inside) and plays :class:`~baselines.star.StarPolicy`
while ``s = 0`` (its leafizations raise λ2 toward the star's), :class:`~baselines.line.LinePolicy`
while ``s = 1`` (toward the path's) and no-op inside the band. A robot whose mode changes starts
the new rule with fresh memory (:class:`~baselines.switch.RuleSwitch`). It uses nothing but a
robot's own observation; it is a bang-bang controller, so it may overshoot a narrow band and
oscillate (measured in ``docs/results.md``). A signal other than 0, 0.5 or 1 raises
``ValueError``.
"""

from __future__ import annotations

from baselines.base import Observation
from baselines.switch import RuleSwitch

__all__ = ["SignalPolicy"]

_MODES = {0.0: "star", 1.0: "line", 0.5: None}


class SignalPolicy(RuleSwitch):
    """Star rule below the band, line rule above it, no-op inside (module docstring)."""

    name = "signal"

    def mode(self, observation: Observation) -> str | None:
        s = self.task_feature(observation, 3)
        if s not in _MODES:
            raise ValueError(
                f"SignalPolicy needs the lambda2_goal signal (0, 0.5 or 1) in task feature 3, "
                f"got {s!r}: is the env's objective 'lambda2_goal'?"
            )
        return _MODES[s]
