"""The signal rule of ``lambda2_goal``: climb with the star rule, descend with the line rule.

Contract
--------
:class:`SignalPolicy` is the decentralised rule reference of the ``lambda2_goal`` task
(:mod:`swarm_env.tasks.lambda2_goal`), the counterpart of the centralised planner: each robot
reads the team-level signal ``s`` of its task features (feature 3: 0 while λ2 is below the
target's tolerance band, 1 above it, 0.5 inside) and plays :class:`~baselines.star.StarPolicy`
while ``s = 0`` (its leafizations raise λ2 toward the star's), :class:`~baselines.line.LinePolicy`
while ``s = 1`` (toward the path's) and no-op inside the band. A robot whose mode changes starts
the new rule with fresh memory. It uses nothing but a robot's own observation; it is a
bang-bang controller, so it may overshoot a narrow band and oscillate (measured in
``docs/results.md``). A signal other than 0, 0.5 or 1 raises ``ValueError``.
"""

from __future__ import annotations

from typing import Any

from baselines.base import DecentralisedPolicy, Observation
from baselines.line import LinePolicy
from baselines.star import StarPolicy

__all__ = ["SignalPolicy"]

_MODES = {0.0: "star", 1.0: "line", 0.5: None}


class SignalPolicy(DecentralisedPolicy):
    """Star rule below the band, line rule above it, no-op inside (module docstring)."""

    name = "signal"

    def __init__(self, *args: Any, star_kwargs: dict[str, Any] | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.rules = {
            "star": StarPolicy(max_neighbors=self.K, layout=self.layout, **(star_kwargs or {})),
            "line": LinePolicy(max_neighbors=self.K, layout=self.layout),
        }

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> SignalPolicy:
        """Build the policy from the env's space facts (``K``, layout, slot visibility)."""
        config = getattr(getattr(env, "unwrapped", env), "config", None)
        if config is not None:
            star = dict(kwargs.pop("star_kwargs", None) or {})
            star.setdefault("slot_visibility", config.slot_visibility)
            kwargs["star_kwargs"] = star
        return super().for_env(env, **kwargs)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        for rule in self.rules.values():
            rule.reset(seed)

    def new_memory(self, agent: str) -> dict[str, Any]:
        return {"agent": agent, "mode": None, "rule": {}}

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        s = float(self.layout.get(observation["observation"], "task")[3])
        if s not in _MODES:
            raise ValueError(
                f"SignalPolicy needs the lambda2_goal signal (0, 0.5 or 1) in task feature 3, "
                f"got {s!r}: is the env's objective 'lambda2_goal'?"
            )
        mode = _MODES[s]
        if mode is None:
            memory["mode"] = None
            return 0
        if memory["mode"] != mode:
            memory["mode"], memory["rule"] = mode, self.rules[mode].new_memory(memory["agent"])
        return self.rules[mode].act_one(observation, memory["rule"])
