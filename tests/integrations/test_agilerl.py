"""AgileRL adapter: masks in the infos as lists, masked IPPO rollouts and updates.

Runs in ``.venv-agilerl`` (``scripts/test_integrations.sh agilerl``); the import below fails
loudly there if agilerl is missing.
"""

import math

import numpy as np
import torch
from agilerl.typing import coerce_action_mask
from agilerl.vector.dummy_vec_env import PzDummyVecEnv

import swarm_env
from integrations import agilerl as adapter

N = 5


def test_masks_are_in_infos_as_agilerl_reads_them():
    env = adapter.AgileRLSwarmEnv(n_robots=N, max_steps=20)
    obs, infos = env.reset(seed=0)
    native = swarm_env.topology_v2.parallel_env(n_robots=N)
    native_obs, native_infos = native.reset(seed=0)
    for a in env.possible_agents:
        assert obs[a].shape == native.observation_space(a)["observation"].shape
        np.testing.assert_array_equal(obs[a], native_obs[a]["observation"])
        mask = infos[a]["action_mask"]
        assert coerce_action_mask(mask) == native_obs[a]["action_mask"].tolist()  # not None
        assert set(infos[a]) == set(native_infos[a]) | {"action_mask"}  # env infos kept
    assert env.observation_space("robot_0") == native.observation_space("robot_0")["observation"]


def test_auto_reset_gives_the_new_episodes_masks():
    env = adapter.AgileRLSwarmEnv(n_robots=N, max_steps=2)
    plain = PzDummyVecEnv(adapter.AgileRLSwarmEnv(n_robots=N, max_steps=2))
    vec = adapter.SwarmDummyVecEnv(env)
    noop = {a: np.array([0]) for a in env.possible_agents}
    for v in (vec, plain):
        v.reset(seed=0)
        v.step(noop)
    _, _, _, truncated, info = vec.step(noop)
    _, _, _, _, info_plain = plain.step(noop)
    assert truncated["robot_0"][0] and env.resets == 2
    assert info is env.last_reset_infos and info["robot_0"]["step"] == 0
    assert info_plain["robot_0"]["step"] == 2  # AgileRL's own wrapper: the ended episode's infos


def test_ippo_trains_with_legal_actions():
    torch.manual_seed(0)
    vec = adapter.SwarmDummyVecEnv(adapter.AgileRLSwarmEnv(n_robots=N, max_steps=15))
    agent = adapter.make_ippo(vec, learn_step=32, batch_size=16)
    assert list(agent.actors.keys()) == ["robot"]  # one actor shared by every robot
    before = [p.detach().clone() for p in agent.actors["robot"].parameters()]
    stats = adapter.train_ippo(agent, vec, iterations=2)
    assert [s.steps for s in stats] == [32, 64]
    assert all(s.illegal_env == 0 and s.illegal_vs_mask == 0 for s in stats)
    assert all(math.isfinite(s.loss) for s in stats)
    after = list(agent.actors["robot"].parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))
