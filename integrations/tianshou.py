"""Tianshou adapter: the AEC env as Tianshou's ``PettingZooEnv``, one masked DQN for all robots.

What Tianshou sees
------------------
Tianshou's multi-agent support is turn-based: it steps the AEC form of the env
(``swarm_env.topology_v2.env``, robots acting one after another; the parallel step happens when
the last robot of the cycle has chosen) and wraps it as ``tianshou.env.PettingZooEnv``. Each
turn's observation is a ``Batch``:

=============  ==================  =======================================================
key            shape, dtype        what
=============  ==================  =======================================================
``obs.obs``    ``(D,)`` float32    the acting robot's observation
``obs.mask``   ``(A,)`` bool       its legal actions (``action_mask == 1``): Tianshou's
                                   DQN gives masked-out actions ``-inf`` value, and its
                                   epsilon exploration draws only among legal ones
``obs.agent_id``  str              ``"robot_i"``, the robot whose turn it is
``act``        ``()`` int          that robot's action
``rew``        ``(N,)`` float      one column per robot: the team reward of the parallel step,
                                   set on the turn that completes the cycle, 0 on the others
``info``       dict                the acting robot's env infos (``ops_illegal`` ...)
=============  ==================  =======================================================

Contract
--------
* :func:`make_env` is ``PettingZooEnv(swarm_env.topology_v2.env(**options))``; the masks are in
  the form Tianshou's ``MultiAgentPolicy`` dispatches (``obs.mask``), nothing else is changed.
* :func:`make_algorithm` is a ``MultiAgentOffPolicyAlgorithm`` in which every robot maps to the
  same masked ``DQN`` (parameter sharing). Tianshou computes TD targets along the buffer's turn
  order, so the DQN bootstraps from the next turn's observation and reads the reward of the
  turn that closes the cycle: its n-step horizon is ``N`` (a whole cycle, so each robot's
  transition sees its step's team reward) and its discount per turn ``gamma ** (1 / N)`` (``gamma``
  per env step). This is Tianshou's own MARL model, a sequential relaxation of the simultaneous
  game, not MAPPO.
* :func:`train_dqn` collects and updates for a few iterations and returns the algorithm, its
  collector (whose buffer holds every turn) and one :class:`IterationStats` per iteration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tianshou.algorithm import DQN, MultiAgentOffPolicyAlgorithm
from tianshou.algorithm.modelfree.dqn import DiscreteQLearningPolicy
from tianshou.algorithm.optim import AdamOptimizerFactory
from tianshou.data import Collector, ReplayBuffer, VectorReplayBuffer
from tianshou.env import DummyVectorEnv
from tianshou.env.pettingzoo_env import PettingZooEnv
from tianshou.utils.net.common import Net
from tianshou.utils.torch_utils import policy_within_training_step, torch_train_mode

from swarm_env import topology_v2

__all__ = [
    "IterationStats",
    "illegal_actions",
    "make_algorithm",
    "make_env",
    "train_dqn",
]


def make_env(**options: Any) -> PettingZooEnv:
    """The AEC env with ``options`` (:class:`~swarm_env.SwarmConfig` fields) for Tianshou."""
    return PettingZooEnv(topology_v2.env(**options))


def make_algorithm(
    env: PettingZooEnv,
    hidden: tuple[int, ...] = (64, 64),
    lr: float = 1e-3,
    gamma: float = 0.99,
    eps_training: float = 0.1,
    target_update_freq: int = 50,
) -> MultiAgentOffPolicyAlgorithm:
    """One masked DQN shared by every robot, wrapped for Tianshou's multi-agent dispatch."""
    n = len(env.agents)
    space = env.observation_space["observation"]
    net = Net(state_shape=space.shape, action_shape=int(env.action_space.n), hidden_sizes=hidden)
    policy = DiscreteQLearningPolicy(
        model=net,
        action_space=env.action_space,
        eps_training=eps_training,
        eps_inference=0.0,
    )
    dqn = DQN(
        policy=policy,
        optim=AdamOptimizerFactory(lr=lr),
        gamma=gamma ** (1.0 / n),
        n_step_return_horizon=n,
        target_update_freq=target_update_freq,
    )
    return MultiAgentOffPolicyAlgorithm(algorithms=[dqn] * n, env=env)


@dataclass(frozen=True)
class IterationStats:
    """One iteration: turns (robot decisions) collected so far, env steps among them, the mean
    TD loss of its updates and the buffer's masked-out actions (compared to ``obs.mask``)."""

    turns: int
    env_steps: int
    loss: float
    illegal: int


def illegal_actions(buffer: ReplayBuffer) -> int:
    """Actions in ``buffer`` that their turn's ``obs.mask`` forbade."""
    n = len(buffer)
    if n == 0:
        return 0
    batch, _ = buffer.sample(0)  # sample size 0: the whole buffer, in order
    act = np.asarray(batch.act, dtype=np.int64)
    mask = np.asarray(batch.obs.mask, dtype=bool)
    return int((~mask[np.arange(len(act)), act]).sum())


def train_dqn(
    algorithm: MultiAgentOffPolicyAlgorithm | None = None,
    iterations: int = 3,
    turns_per_iteration: int = 200,
    updates_per_iteration: int = 10,
    batch_size: int = 64,
    n_envs: int = 2,
    seed: int = 0,
    **options: Any,
) -> tuple[MultiAgentOffPolicyAlgorithm, Collector, list[IterationStats]]:
    """Train ``algorithm`` (default: a new :func:`make_algorithm`) on ``n_envs`` envs built with
    ``options``; each iteration collects ``turns_per_iteration`` turns, then updates."""
    torch.manual_seed(seed)
    np.random.seed(seed)  # noqa: NPY002 -- Tianshou's epsilon exploration draws from it
    envs = DummyVectorEnv([lambda: make_env(**options) for _ in range(n_envs)])
    envs.seed(seed)
    if algorithm is None:
        algorithm = make_algorithm(make_env(**options))
    n = len(algorithm.policy.policies)
    collector = Collector(
        algorithm,
        envs,
        VectorReplayBuffer(max(10_000, iterations * turns_per_iteration), n_envs),
        exploration_noise=True,
    )
    collector.reset()
    stats: list[IterationStats] = []
    turns = 0
    for _ in range(iterations):
        # Tianshou's trainers set these flags: training-step behaviour (epsilon exploration) for
        # collection, and torch train mode on top of it for the updates
        with policy_within_training_step(algorithm.policy):
            with torch_train_mode(algorithm.policy, False):
                collected = collector.collect(n_step=turns_per_iteration)
            turns += collected.n_collected_steps
            losses = []
            with torch_train_mode(algorithm.policy):
                for _ in range(updates_per_iteration):
                    out = algorithm.update(buffer=collector.buffer, sample_size=batch_size)
                    losses += list(out.get_loss_stats_dict().values())
        stats.append(
            IterationStats(
                turns=turns,
                env_steps=turns // n,
                loss=float(np.mean(losses)),
                illegal=illegal_actions(collector.buffer),
            )
        )
    return algorithm, collector, stats
