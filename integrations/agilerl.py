"""AgileRL adapter: the env with masks in the infos (AgileRL's convention), masked IPPO on it.

AgileRL refuses observations that carry an ``action_mask`` (``IPPO.get_action`` asserts it) and
reads each agent's mask from ``infos[agent]["action_mask"]`` instead: an array of the action
space's size (1 legal, 0 not), or a list of Python numbers (``agilerl.typing.
coerce_action_mask``). :class:`AgileRLSwarmEnv` moves the mask there.

What AgileRL sees (``obs`` and ``infos`` of a PettingZoo parallel env; AgileRL's vector envs add
a leading env dimension, 1 for :class:`SwarmDummyVecEnv`):

=================================  =================  ==========================================
key                                shape, dtype       what
=================================  =================  ==========================================
``obs["robot_i"]``                 ``(D,)`` float32   the robot's observation (the env's
                                                      ``"observation"`` entry alone)
``infos["robot_i"]["action_mask"]`` list of ``A``     1 for the legal actions now
                                   ints
``infos["robot_i"][...]``          --                 the env's own infos (``ops_illegal`` ...)
``actions["robot_i"]``             int                Discrete(A)
=================================  =================  ==========================================

AgileRL groups agents by the id's prefix before the last ``_``: all robots are group
``"robot"`` and share one actor and one critic (IPPO with parameter sharing).

Contract
--------
* :class:`AgileRLSwarmEnv` wraps ``swarm_env.topology_v2.parallel_env(**options)``: same
  agents, actions, rewards and episode ends; ``observation_space(agent)`` is the env's
  ``"observation"`` Box.
* :class:`SwarmDummyVecEnv` is AgileRL's ``PzDummyVecEnv`` whose infos after an automatic
  reset carry the new episode's masks (``PzDummyVecEnv`` returns the last step's infos with the
  reset observation, so the first action of every later episode would be chosen under the
  previous episode's final masks).
* :func:`make_ippo` is an AgileRL ``IPPO`` for the env; :func:`train_ippo` runs its
  ``get_action`` / ``learn`` cycle (the rollout of AgileRL's ``train_multi_agent_on_policy``
  without its evolutionary population) and returns one :class:`IterationStats` per iteration.

agilerl 2.58 pins pettingzoo < 1.27, below the env's >= 1.27; it is installed with
``--no-deps`` in ``.venv-agilerl`` next to its other dependencies (``docs/integrations.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from agilerl.algorithms import IPPO
from agilerl.vector.dummy_vec_env import PzDummyVecEnv
from pettingzoo import ParallelEnv

import swarm_env

__all__ = [
    "AgileRLSwarmEnv",
    "IterationStats",
    "SwarmDummyVecEnv",
    "make_ippo",
    "train_ippo",
]


def _split(obs: dict, infos: dict) -> tuple[dict, dict]:
    """The env's ``{agent: {"observation", "action_mask"}}`` as AgileRL's (obs, infos)."""
    out_obs, out_infos = {}, {}
    for agent, o in obs.items():
        out_obs[agent] = o["observation"]
        out_infos[agent] = {**infos.get(agent, {}), "action_mask": o["action_mask"].tolist()}
    return out_obs, out_infos


class AgileRLSwarmEnv(ParallelEnv):
    """``topology_v2.parallel_env(**options)`` with each robot's mask in its infos, as a list."""

    def __init__(self, **options: Any) -> None:
        self.env = swarm_env.topology_v2.parallel_env(**options)
        self.possible_agents = list(self.env.possible_agents)
        self.metadata = self.env.metadata
        self.render_mode = self.env.render_mode
        self.resets = 0
        self.last_reset_infos: dict[str, dict[str, Any]] = {}

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    def observation_space(self, agent: str) -> Any:
        return self.env.observation_space(agent)["observation"]

    def action_space(self, agent: str) -> Any:
        return self.env.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = _split(*self.env.reset(seed=seed, options=options))
        self.resets += 1
        self.last_reset_infos = infos
        return obs, infos

    def step(self, actions: dict[str, int]) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        obs, infos = _split(obs, infos)
        return obs, rewards, terminated, truncated, infos

    def state(self) -> np.ndarray:
        return self.env.state()

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


class SwarmDummyVecEnv(PzDummyVecEnv):
    """AgileRL's one-env vector wrapper, with the new episode's masks after an auto-reset."""

    def __init__(self, env: AgileRLSwarmEnv) -> None:
        super().__init__(env)

    def step(self, actions: Any, *args: Any, **kwargs: Any) -> Any:
        resets = self._env.resets
        obs, rewards, terminated, truncated, infos = super().step(actions, *args, **kwargs)
        if self._env.resets != resets:  # auto-reset: the observation is the new episode's
            infos = self._env.last_reset_infos
        return obs, rewards, terminated, truncated, infos


def make_ippo(
    env: AgileRLSwarmEnv | SwarmDummyVecEnv,
    learn_step: int = 64,
    batch_size: int = 32,
    lr: float = 3e-4,
    update_epochs: int = 2,
    hidden: tuple[int, ...] = (64, 64),
) -> IPPO:
    """AgileRL's IPPO for the env: one actor and one critic shared by every robot (group
    ``"robot"``), a masked categorical policy over each robot's ``infos`` mask."""
    base = env._env if isinstance(env, SwarmDummyVecEnv) else env
    agents = base.possible_agents
    return IPPO(
        observation_spaces=[base.observation_space(a) for a in agents],
        action_spaces=[base.action_space(a) for a in agents],
        agent_ids=agents,
        net_config={"encoder_config": {"hidden_size": list(hidden)}},
        learn_step=learn_step,
        batch_size=batch_size,
        lr=lr,
        update_epochs=update_epochs,
    )


@dataclass(frozen=True)
class IterationStats:
    """One iteration: env steps so far, IPPO's loss, the team reward of the rollout, and the
    masked-out actions (counted by the env, ``ops_illegal``; and by comparing with the masks)."""

    steps: int
    loss: float
    team_reward: float
    illegal_env: int
    illegal_vs_mask: int


def train_ippo(
    agent: IPPO,
    vec_env: SwarmDummyVecEnv,
    iterations: int = 3,
    seed: int = 0,
) -> list[IterationStats]:
    """``iterations`` rounds of ``agent.learn_step`` env steps then ``agent.learn``."""
    torch.manual_seed(seed)
    agent.set_training_mode(True)
    obs, info = vec_env.reset(seed=seed)
    ids = agent.agent_ids
    done = {a: np.zeros(1) for a in ids}
    stats: list[IterationStats] = []
    steps = 0
    for _ in range(iterations):
        fields: list[dict[str, list]] = [{a: [] for a in ids} for _ in range(6)]
        states, actions, log_probs, rewards, dones, values = fields
        team_reward = 0.0
        illegal_env = illegal_mask = 0
        for _ in range(agent.learn_step):
            action, log_prob, _, value = agent.get_action(obs=obs, infos=info)
            for a in ids:
                illegal_mask += int(info[a]["action_mask"][int(np.asarray(action[a]).flat[0])] == 0)
            next_obs, reward, terminated, truncated, info_next = vec_env.step(action)
            illegal_env += int(info_next[ids[0]]["ops_illegal"])
            team_reward += float(np.asarray(reward[ids[0]]).sum())
            for a in ids:
                states[a].append(obs[a])
                actions[a].append(action[a])
                log_probs[a].append(log_prob[a])
                rewards[a].append(reward[a])
                values[a].append(value[a])
                dones[a].append(done[a])
            done = {
                a: np.logical_or(terminated[a], truncated[a]).astype(float) for a in ids
            }
            obs, info = next_obs, info_next
            steps += 1
        losses = agent.learn((states, actions, log_probs, rewards, dones, values, obs, done))
        stats.append(
            IterationStats(
                steps=steps,
                loss=float(np.mean([_scalar(v) for v in losses.values()])),
                team_reward=team_reward,
                illegal_env=illegal_env,
                illegal_vs_mask=illegal_mask,
            )
        )
    return stats


def _scalar(value: Any) -> float:
    """IPPO's per-group loss entry: a number, or a dict of numbers (their sum)."""
    if isinstance(value, dict):
        return float(sum(_scalar(v) for v in value.values()))
    v = float(value)
    return v if math.isfinite(v) else math.nan
