"""A centralised single-agent Gymnasium view of the swarm env: :class:`SwarmGymEnv`.

Contract
--------
* One ``gymnasium.Env`` over exactly the dynamics of
  :class:`~swarm_env.env.parallel_env.SwarmEnv`, stepped through ``step_arrays``: a step of the
  view is a step of the swarm, every robot acting at once (one controller sees every robot's
  local observation; the decentralised problem is the parallel env). Options are
  :class:`~swarm_env.env.config.SwarmConfig`'s; :mod:`swarm_env.registry` registers the ids.
* Action space ``MultiDiscrete([A] * N)``: entry ``i`` is ``robot_i``'s action in the parallel
  env's encoding (``0`` = no-op); masked-out actions are handled as ``illegal_action`` says.
* Observation space ``Box(float32, (N, D))``: row ``i`` is ``robot_i``'s observation, with the
  parallel env's bounds. :meth:`action_masks` gives the masks flat (``N * A`` booleans, robot
  after robot, as sb3-contrib's ``MaskablePPO`` reads them).
* Reward the team reward; ``terminated`` / ``truncated`` the parallel env's (``max_steps`` is the
  env's own truncation, not a ``TimeLimit``). ``info`` is a fresh copy of the parallel env's
  shared info plus ``action_mask`` (``(N, A)`` int8) and ``accepted`` (``(N,)`` bool).

Examples
--------
>>> import gymnasium, numpy as np, swarm_env
>>> env = gymnasium.make("SwarmTopo/Star-v2", n_robots=6)
>>> obs, info = env.reset(seed=0)
>>> obs.shape, env.action_space.shape, info["action_mask"].shape
((6, 336), (6,), (6, 177))
>>> obs, reward, terminated, truncated, info = env.step(np.zeros(6, dtype=np.int64))
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from swarm_env.env.config import SwarmConfig
from swarm_env.env.parallel_env import SwarmEnv

__all__ = ["SwarmGymEnv"]


class SwarmGymEnv(gymnasium.Env):
    """The swarm as one agent choosing every robot's action; ``config`` or its options as
    keywords (not both), as :class:`~swarm_env.env.parallel_env.SwarmEnv` takes them."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 2}

    def __init__(self, config: SwarmConfig | None = None, **options: Any) -> None:
        self.swarm = SwarmEnv(config, **options)
        self.render_mode = self.swarm.render_mode
        self.metadata = {**type(self).metadata, **self.swarm.metadata}
        n = self.swarm.n
        agent = self.swarm.possible_agents[0]
        box = self.swarm.observation_space(agent)["observation"]
        self.observation_space = spaces.Box(
            low=np.broadcast_to(box.low, (n, *box.shape)),
            high=np.broadcast_to(box.high, (n, *box.shape)),
            dtype=np.float32,
        )
        self.n_actions = int(self.swarm.action_space(agent).n)
        self.action_space = spaces.MultiDiscrete(np.full(n, self.n_actions, dtype=np.int64))
        self._masks: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (``seed`` and ``options`` as the parallel env's ``reset``)."""
        super().reset(seed=seed)
        out = self.swarm.reset_arrays(seed=seed, options=options)
        return self._result(out, np.zeros(self.swarm.n, bool))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance the swarm one step with ``action[i]`` for robot ``robot_i``. ``ValueError``
        for a shape other than ``(N,)`` or an entry out of range (naming the robot),
        ``TypeError`` for a non-integer array, ``RuntimeError`` before :meth:`reset` or after
        the episode ended."""
        a = np.asarray(action)
        if a.shape != (self.swarm.n,):
            raise ValueError(
                f"action must have shape ({self.swarm.n},), one entry per robot; got shape "
                f"{a.shape}"
            )
        out = self.swarm.step_arrays(a)
        obs, info = self._result(out, out.accepted)
        return obs, out.reward, out.terminated, out.truncated, info

    def _result(self, out: Any, accepted: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        self._masks = out.action_masks
        info = dict(copy.deepcopy(out.info), action_mask=out.action_masks, accepted=accepted)
        return out.observations.copy(), info

    def action_masks(self) -> np.ndarray:
        """The legal actions now, flat: ``N * A`` booleans, robot ``0``'s first (MaskablePPO)."""
        if self._masks is None:
            raise RuntimeError("action_masks() called before reset()")
        return self._masks.reshape(-1).astype(bool)

    def render(self) -> np.ndarray | None:
        """The parallel env's rendering (``render_mode`` as configured)."""
        return self.swarm.render()

    def close(self) -> None:
        self.swarm.close()
