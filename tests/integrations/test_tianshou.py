"""Tianshou adapter: the AEC env through Tianshou's PettingZooEnv, masked DQN collection and
updates.

Runs in ``.venv`` (``scripts/test_integrations.sh tianshou``); the import below fails loudly
there if tianshou is missing.
"""

import math

import numpy as np
import torch
from tianshou.data import Batch, ReplayBuffer

import swarm_env
from integrations import tianshou as adapter

N = 5
OPTIONS = {"n_robots": N, "max_steps": 15}


def test_env_shows_tianshou_its_masks():
    env = adapter.make_env(**OPTIONS)
    obs, _ = env.reset(seed=0)
    native = swarm_env.topology_v2.parallel_env(**OPTIONS)
    D = native.observation_space("robot_0")["observation"].shape[0]
    A = native.action_space("robot_0").n
    assert obs["agent_id"] == "robot_0"
    assert obs["obs"].shape == (D,) and obs["obs"].dtype == np.float32
    assert len(obs["mask"]) == A and obs["mask"][0]  # no-op always legal
    assert env.agents == [f"robot_{i}" for i in range(N)]


def test_masked_dqn_collects_legal_actions_and_learns():
    torch.manual_seed(0)
    algorithm = adapter.make_algorithm(adapter.make_env(**OPTIONS))
    assert len({id(p) for p in algorithm.policy.policies.values()}) == 1  # shared by every robot
    before = [p.detach().clone() for p in algorithm.parameters()]
    _, collector, stats = adapter.train_dqn(
        algorithm,
        iterations=2,
        turns_per_iteration=50,
        updates_per_iteration=5,
        batch_size=32,
        n_envs=1,
        **OPTIONS,
    )
    assert [s.turns for s in stats] == [50, 100]
    assert [s.env_steps for s in stats] == [10, 20]
    assert all(s.illegal == 0 for s in stats)
    assert all(math.isfinite(s.loss) for s in stats)
    batch, _ = collector.buffer.sample(0)
    assert int(np.asarray(batch.info.ops_illegal).sum()) == 0  # the env counted none either
    after = list(algorithm.parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))

    # the legality check can fail: a masked-out action in a buffer is counted
    i = int(np.flatnonzero(~np.asarray(batch.obs.mask[0], dtype=bool))[0])
    bad = ReplayBuffer(4)
    bad.add(
        Batch(
            obs=batch.obs[0],
            act=i,
            rew=batch.rew[0],
            terminated=False,
            truncated=False,
            obs_next=batch.obs_next[0],
            info={},
        )
    )
    assert adapter.illegal_actions(bad) == 1
