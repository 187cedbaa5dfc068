"""The Gymnasium view (swarm_env.env.gym_view) and its registration: spaces, checker, equality
with the parallel env, errors, and MaskablePPO on it."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import swarm_env
from swarm_env.env.actions import sample_masked
from swarm_env.env.gym_view import SwarmGymEnv
from swarm_env.topology_v2 import parallel_env


@pytest.mark.parametrize("env_id", swarm_env.ENV_IDS)
def test_make_and_check_env(env_id):
    env = gymnasium.make(env_id, n_robots=6, max_steps=20)
    assert isinstance(env.unwrapped, SwarmGymEnv)
    # Gymnasium's checker wants the raw env (it warns that make's wrappers could hide faults).
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    agent_box = env.unwrapped.swarm.observation_space("robot_0")["observation"]
    assert obs.shape == (6, *agent_box.shape)
    assert env.observation_space.contains(obs)
    assert info["action_mask"].shape == (6, env.unwrapped.n_actions)
    assert info["action_mask"].dtype == np.int8


def test_rgb_render_through_make():
    env = gymnasium.make("SwarmTopo/Star-v2", n_robots=5, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8


def test_presets_hold_and_refuse_overrides():
    assert gymnasium.make("SwarmTopo/Line-v2", n_robots=5).unwrapped.swarm.config.target == "min"
    with pytest.raises(ValueError, match="SwarmTopo/Star-v2 fixes objective"):
        gymnasium.make("SwarmTopo/Star-v2", objective="coverage")


def test_view_steps_exactly_the_parallel_env():
    """Same seed, same actions: the same observations, masks, rewards and ends as step()."""
    view = SwarmGymEnv(n_robots=8, objective="lambda2", target="max", max_steps=25)
    par = parallel_env(n_robots=8, objective="lambda2", target="max", max_steps=25)
    obs_v, info_v = view.reset(seed=11)
    obs_p, _ = par.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(25):
        agents = par.possible_agents
        np.testing.assert_array_equal(obs_v, np.stack([obs_p[a]["observation"] for a in agents]))
        masks = np.stack([obs_p[a]["action_mask"] for a in agents])
        np.testing.assert_array_equal(info_v["action_mask"], masks)
        np.testing.assert_array_equal(view.action_masks(), masks.reshape(-1).astype(bool))
        act = sample_masked(rng, masks)
        obs_v, r, te, tr, info_v = view.step(act)
        obs_p, rew, term, trunc, _ = par.step(dict(zip(agents, act.tolist(), strict=True)))
        assert r == rew["robot_0"] and te == term["robot_0"] and tr == trunc["robot_0"]
        if te or tr:
            break
    assert view.swarm.tree == par.tree


def test_info_is_fresh_each_call():
    view = SwarmGymEnv(n_robots=5)
    _, a = view.reset(seed=0)
    _, _, _, _, b = view.step(np.zeros(5, dtype=np.int64))
    a["action_mask"][:] = 0
    assert b["action_mask"][:, 0].all()  # the no-op stays legal in the later info


def test_bad_actions_and_order():
    view = SwarmGymEnv(n_robots=5)
    with pytest.raises(RuntimeError, match="before reset"):
        view.action_masks()
    with pytest.raises(RuntimeError, match="before reset"):
        view.step(np.zeros(5, dtype=np.int64))
    view.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        view.step(np.zeros(4, dtype=np.int64))
    with pytest.raises(TypeError, match="integer"):
        view.step(np.zeros(5))
    with pytest.raises(ValueError, match="robot_2"):
        view.step(np.array([0, 0, 10_000, 0, 0]))


def test_maskable_ppo_trains_on_the_view():
    """A few thousand MaskablePPO steps: no illegal action is ever taken, learning runs."""
    import torch
    from sb3_contrib import MaskablePPO

    torch.set_num_threads(1)
    env = SwarmGymEnv(n_robots=6, objective="lambda2", target="max", max_steps=30)
    illegal = []

    class Count(gymnasium.Wrapper):
        def step(self, action):
            out = self.env.step(action)
            illegal.append(out[4]["ops_illegal"])
            return out

        def action_masks(self):
            return self.env.unwrapped.action_masks()

    model = MaskablePPO(
        "MlpPolicy", Count(env), n_steps=256, batch_size=64, n_epochs=2, seed=0, verbose=0
    )
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(2048)
    assert len(illegal) >= 2048
    assert sum(illegal) == 0
    after = list(model.policy.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))
