"""The two trivial baselines: uniform random over legal actions, and always no-op.

* :class:`RandomPolicy` -- each robot draws uniformly among its unmasked actions (the no-op
  included), from its own generator. ``reset(seed)`` derives the robots' generators from
  ``seed`` (robot ``robot_i`` gets child ``i`` of ``numpy.random.SeedSequence(seed)``; other
  agent names get a child keyed by a stable hash of the name), so an episode is reproducible
  whatever order the agents are listed in.
* :class:`NoOpPolicy` -- never requests an operation: the fixed initial topology under the world's
  plain connectivity maintenance (the paper's reference behaviour without manipulation).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.base import DecentralisedPolicy, Observation

__all__ = ["NoOpPolicy", "RandomPolicy"]


class RandomPolicy(DecentralisedPolicy):
    """Uniformly random legal action per robot (decentralised, seeded by ``reset``).

    Parameters
    ----------
    max_neighbors : int
        ``K`` of the env.
    layout : ObservationLayout, optional
        Unused (the rule reads only the mask); accepted for a uniform constructor.
    """

    name = "random"

    def new_memory(self, agent: str) -> dict[str, Any]:
        return {"rng": self.robot_rng(agent)}

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        mask = np.asarray(observation["action_mask"])
        if mask.shape != (self.codec.n_actions,):
            raise ValueError(
                f"action mask has shape {mask.shape}, expected ({self.codec.n_actions},)"
            )
        legal = np.flatnonzero(mask)
        return int(legal[memory["rng"].integers(len(legal))])


class NoOpPolicy(DecentralisedPolicy):
    """Every robot always plays the no-op (action 0)."""

    name = "noop"

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        return 0
