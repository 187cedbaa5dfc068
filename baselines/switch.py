"""Rules chosen per robot by a task feature: the base :class:`RuleSwitch`, and the switching rule.

Contract
--------
:class:`RuleSwitch` holds the star and line rules built for the same env and, each step, asks
:meth:`RuleSwitch.mode` which one a robot plays from its own observation (``"star"``, ``"line"``,
or ``None`` for no-op). A robot whose mode changed starts the rule with a fresh memory, as a robot
of that rule would at an episode's start; it is decentralised: a robot's action depends on its
own observations only. :class:`~baselines.floor.FloorPolicy` and
:class:`~baselines.signal.SignalPolicy` are the other two.

:class:`SwitchPolicy` is the rule baseline of the ``switch`` task
(:mod:`swarm_env.tasks.switching`): each robot reads the ``target`` task feature (1: star, 0:
path; the same encoding as the λ2 task's ``"max"`` / ``"min"``) and acts as
:class:`~baselines.star.StarPolicy` or :class:`~baselines.line.LinePolicy` would.
"""

from __future__ import annotations

from typing import Any

from baselines.base import DecentralisedPolicy, Observation
from baselines.line import LinePolicy
from baselines.star import StarPolicy

__all__ = ["RuleSwitch", "SwitchPolicy"]


class RuleSwitch(DecentralisedPolicy):
    """The star or line rule, or no-op, per robot by :meth:`mode` (module docstring);
    ``star_kwargs`` go to the star rule (e.g. ``peel``)."""

    def __init__(self, *args: Any, star_kwargs: dict[str, Any] | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.rules = {
            "star": StarPolicy(max_neighbors=self.K, layout=self.layout, **(star_kwargs or {})),
            "line": LinePolicy(max_neighbors=self.K, layout=self.layout),
        }

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> RuleSwitch:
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

    def task_feature(self, observation: Observation, index: int) -> float:
        """Task feature ``index`` of a robot's own observation."""
        return float(self.layout.get(observation["observation"], "task")[index])

    def mode(self, observation: Observation) -> str | None:
        """``"star"``, ``"line"`` or ``None`` (no-op) for this observation."""
        raise NotImplementedError

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        mode = self.mode(observation)
        if mode is None:
            memory["mode"] = None
            return 0
        if memory["mode"] != mode:
            memory["mode"], memory["rule"] = mode, self.rules[mode].new_memory(memory["agent"])
        return self.rules[mode].act_one(observation, memory["rule"])


class SwitchPolicy(RuleSwitch):
    """:class:`StarPolicy` while a robot's ``target`` feature is 1, :class:`LinePolicy` while it
    is 0 (module docstring)."""

    name = "switch"

    def mode(self, observation: Observation) -> str:
        code = self.task_feature(observation, 2)
        if code not in (0.0, 1.0):
            raise ValueError(
                f"SwitchPolicy needs a star (1) or path (0) target feature, got {code!r}: is the "
                "env's task 'switch' or 'lambda2' with target 'max' / 'min'?"
            )
        return "star" if code == 1.0 else "line"
