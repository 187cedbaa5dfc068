"""The switching rule: the star rule while the task asks for the star, the line rule after.

Contract
--------
:class:`SwitchPolicy` is the rule baseline of the ``switch`` task
(:mod:`swarm_env.tasks.switching`): each robot reads the ``target`` task feature of its own
observation (1: star, 0: path; the same encoding as the λ2 task's ``"max"`` / ``"min"``) and
acts as :class:`~baselines.star.StarPolicy` or :class:`~baselines.line.LinePolicy` would. A robot
whose target changed starts the new rule with a fresh memory, as a robot of that rule would at
an episode's start. It is decentralised: a robot's action depends on its own observations only.
"""

from __future__ import annotations

from typing import Any

from baselines.base import DecentralisedPolicy, Observation
from baselines.line import LinePolicy
from baselines.star import StarPolicy

__all__ = ["SwitchPolicy"]


class SwitchPolicy(DecentralisedPolicy):
    """:class:`StarPolicy` while a robot's ``target`` feature is 1, :class:`LinePolicy` while it
    is 0 (module docstring); ``star_kwargs`` go to the star rule (e.g. ``peel``)."""

    name = "switch"

    def __init__(self, *args: Any, star_kwargs: dict[str, Any] | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.rules = {
            "star": StarPolicy(max_neighbors=self.K, layout=self.layout, **(star_kwargs or {})),
            "line": LinePolicy(max_neighbors=self.K, layout=self.layout),
        }

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> SwitchPolicy:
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
        code = float(self.layout.get(observation["observation"], "task")[2])
        if code not in (0.0, 1.0):
            raise ValueError(
                f"SwitchPolicy needs a star (1) or path (0) target feature, got {code!r}: is the "
                "env's task 'switch' or 'lambda2' with target 'max' / 'min'?"
            )
        mode = "star" if code == 1.0 else "line"
        rule = self.rules[mode]
        if memory["mode"] != mode:
            memory["mode"], memory["rule"] = mode, rule.new_memory(memory["agent"])
        return rule.act_one(observation, memory["rule"])
