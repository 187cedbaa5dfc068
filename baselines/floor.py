"""The floor rule: the star rule while the team is below its λ2 floor, nothing once above.

Contract
--------
:class:`FloorPolicy` is the rule reference of the ``coverage_floor`` task
(:mod:`swarm_env.tasks.coverage_floor`): each robot reads the team-level flag of its task
features (``aux``: 1 while ``λ2 >= c``, 0 below) and plays :class:`~baselines.star.StarPolicy`
while it is 0 and no-op while it is 1. Leafization raises λ2 (the star is the maximum), so the
rule climbs toward the star only as far as the floor asks and then keeps the tree, and with it
the coverage the robots still have. A robot that resumes the star rule starts it with fresh
memory (:class:`~baselines.switch.RuleSwitch`). It is decentralised given the broadcast flag. A
flag other than 0 or 1 raises ``ValueError`` (not a ``coverage_floor`` observation).
"""

from __future__ import annotations

from baselines.base import Observation
from baselines.switch import RuleSwitch

__all__ = ["FloorPolicy"]


class FloorPolicy(RuleSwitch):
    """:class:`StarPolicy` below the floor, no-op above it (module docstring)."""

    name = "floor"

    def mode(self, observation: Observation) -> str | None:
        flag = self.task_feature(observation, 3)
        if flag not in (0.0, 1.0):
            raise ValueError(
                f"FloorPolicy needs the coverage_floor flag (0 or 1) in task feature 3, got "
                f"{flag!r}: is the env's objective 'coverage_floor'?"
            )
        return None if flag == 1.0 else "star"
