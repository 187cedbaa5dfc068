"""A centralised single-agent Gymnasium view of the swarm env: :class:`SwarmGymEnv`.

Contract
--------
* One ``gymnasium.Env`` over exactly the dynamics of
  :class:`~swarm_env.env.parallel_env.SwarmEnv` (it holds one and steps it through
  :meth:`~swarm_env.env.parallel_env.SwarmEnv.step_arrays`): a step of the view is a step of
  the swarm, every robot acting at once. It is a *centralised* view (one controller sees every
  robot's local observation); the decentralised problem is the parallel env.
* **Action space** ``MultiDiscrete([A] * N)``: entry ``i`` is robot ``robot_i``'s action in the
  parallel env's encoding (``A = 1 + K + 3 K (K - 1)``, ``0`` = no-op). One operation per robot
  per step, as in the parallel env; the scheduler resolves conflicts the same way.
* **Observation space** ``Box(float32, (N, D))``: row ``i`` is ``robot_i``'s observation vector,
  with the parallel env's per-robot bounds. The masks are not in the observation:
  :meth:`action_masks` gives them flat (``N * A`` booleans, robot after robot), the form
  sb3-contrib's ``MaskablePPO`` reads for a ``MultiDiscrete`` space, and ``info["action_mask"]``
  carries them as an ``(N, A)`` ``int8`` array.
* **Reward** the team reward; ``terminated`` / ``truncated`` the parallel env's (the episode
  limit ``max_steps`` is the env's own truncation, not a ``TimeLimit`` wrapper).
* ``info`` is a copy of the parallel env's shared info dict (every key of ``infos[agent]``
  but ``accepted``; a fresh object each call, as Gymnasium asks) plus ``action_mask`` and
  ``accepted`` (``(N,)`` bool).
* An action that is masked out is handled as the parallel env's ``illegal_action`` option says
  (``"noop"`` by default: counted, charged, replaced by a no-op).
* Options are :class:`~swarm_env.env.config.SwarmConfig`'s; registered as Gymnasium ids by
  :mod:`swarm_env.registry` (``gymnasium.make("SwarmTopo/Star-v2")`` after ``import swarm_env``).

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
    """The swarm as one agent choosing every robot's action (see the module docstring).

    Parameters
    ----------
    config : SwarmConfig, optional
        The configuration; or give its options as keywords (not both).
    **options
        :class:`~swarm_env.env.config.SwarmConfig` options.
    """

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
        self._masks = out.action_masks
        info = dict(
            copy.deepcopy(out.info),
            action_mask=out.action_masks,
            accepted=np.zeros(self.swarm.n, bool),
        )
        return out.observations.copy(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance the swarm one step with ``action[i]`` for robot ``robot_i``.

        Raises
        ------
        ValueError
            If ``action`` does not have shape ``(N,)`` (or an entry is out of range: the
            parallel env's message names the robot).
        TypeError
            If ``action`` is not an integer array.
        RuntimeError
            Before :meth:`reset`, or after the episode ended.
        """
        a = np.asarray(action)
        if a.shape != (self.swarm.n,):
            raise ValueError(
                f"action must have shape ({self.swarm.n},), one entry per robot; got shape "
                f"{a.shape}"
            )
        out = self.swarm.step_arrays(a)
        self._masks = out.action_masks
        info = dict(copy.deepcopy(out.info), action_mask=out.action_masks, accepted=out.accepted)
        return out.observations.copy(), out.reward, out.terminated, out.truncated, info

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
