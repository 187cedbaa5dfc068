"""The floor rule: the star rule while the team is below its λ2 floor, nothing once above.

Contract
--------
:class:`FloorPolicy` is the rule reference of the ``coverage_floor`` task
(:mod:`swarm_env.tasks.coverage_floor`): each robot reads the team-level flag of its task
features (``aux``: 1 while ``λ2 >= c``, 0 below) and plays :class:`~baselines.star.StarPolicy`
while it is 0 and no-op while it is 1. Leafization raises λ2 (the star is the maximum), so the
rule climbs toward the star only as far as the floor asks and then keeps the tree, and with it
the coverage the robots still have. A robot that resumes the star rule starts it with fresh
memory. It is decentralised given the broadcast flag. A flag other than 0 or 1 raises
``ValueError`` (not a ``coverage_floor`` observation).
"""

from __future__ import annotations

from typing import Any

from baselines.base import DecentralisedPolicy, Observation
from baselines.star import StarPolicy

__all__ = ["FloorPolicy"]


class FloorPolicy(DecentralisedPolicy):
    """:class:`StarPolicy` below the floor, no-op above it (module docstring); ``star_kwargs``
    go to the star rule."""

    name = "floor"

    def __init__(self, *args: Any, star_kwargs: dict[str, Any] | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.star = StarPolicy(max_neighbors=self.K, layout=self.layout, **(star_kwargs or {}))

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> FloorPolicy:
        """Build the policy from the env's space facts (``K``, layout, slot visibility)."""
        config = getattr(getattr(env, "unwrapped", env), "config", None)
        if config is not None:
            star = dict(kwargs.pop("star_kwargs", None) or {})
            star.setdefault("slot_visibility", config.slot_visibility)
            kwargs["star_kwargs"] = star
        return super().for_env(env, **kwargs)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.star.reset(seed)

    def new_memory(self, agent: str) -> dict[str, Any]:
        return {"agent": agent, "climbing": False, "rule": {}}

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        flag = float(self.layout.get(observation["observation"], "task")[3])
        if flag not in (0.0, 1.0):
            raise ValueError(
                f"FloorPolicy needs the coverage_floor flag (0 or 1) in task feature 3, got "
                f"{flag!r}: is the env's objective 'coverage_floor'?"
            )
        if flag == 1.0:
            memory["climbing"] = False
            return 0
        if not memory["climbing"]:
            memory["climbing"], memory["rule"] = True, self.star.new_memory(memory["agent"])
        return self.star.act_one(observation, memory["rule"])
