"""training.evaluate.evaluate_team: each team episode counted once (SB3's evaluate_policy counts
it once per robot row)."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy

from training.evaluate import evaluate_team
from training.vec_env import SwarmVecEnv


class Idle:
    """Always the no-op; counts its calls and checks it is given the current masks."""

    def __init__(self, venv):
        self.venv, self.calls = venv, 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True, action_masks=None):
        self.calls += 1
        if action_masks is not None:
            np.testing.assert_array_equal(action_masks, self.venv.action_masks())
        return np.zeros(len(obs), dtype=np.int64), None


def _venv(n=4, copies=2, max_steps=5):
    # Every episode starts as a path and the idle policy never makes the star: each one is
    # truncated at max_steps.
    kwargs = {"n_robots": n, "max_steps": max_steps, "target": "max", "initial_tree": "path"}
    venv = SwarmVecEnv(copies, kwargs)
    venv.seed(3)
    return venv


def test_counts_each_team_episode_once():
    venv = _venv()
    model = Idle(venv)
    ev = evaluate_team(model, venv, n_episodes=6)
    # 2 copies x 3 episodes each, every one truncated at 5 steps: 15 vectorised steps.
    assert len(ev.returns) == 6 and (ev.lengths == 5).all() and not ev.successes.any()
    assert model.calls == 15
    venv.close()


def test_sb3_evaluate_policy_counts_every_robot_row():
    """The trap this helper exists for: SB3 reaches 6 'episodes' at the first truncation."""
    venv = _venv()
    model = Idle(venv)
    rewards, lengths = evaluate_policy(
        model, venv, n_eval_episodes=6, return_episode_rewards=True, warn=False
    )
    assert len(rewards) == 6 and model.calls == 5  # 8 rows ended at step 5; 6 were counted
    venv.close()


def test_returns_are_the_team_return():
    venv = _venv(copies=1, max_steps=4)
    model = Idle(venv)
    ev = evaluate_team(model, venv, n_episodes=1)
    venv2 = _venv(copies=1, max_steps=4)
    venv2.reset()
    total = 0.0
    for _ in range(4):
        _, r, _, _ = venv2.step(np.zeros(venv2.num_envs, dtype=np.int64))
        assert np.all(r == r[0])  # every robot row gets the team reward
        total += float(r[0])
    assert ev.returns[0] == pytest.approx(total)
    venv.close()
    venv2.close()


def test_bad_arguments():
    venv = _venv(copies=1)
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate_team(Idle(venv), venv, n_episodes=0)
    with pytest.raises(TypeError, match="SwarmVecEnv"):
        evaluate_team(Idle(venv), object(), n_episodes=1)
    with pytest.raises(RuntimeError, match="max_steps"):
        evaluate_team(Idle(venv), venv, n_episodes=1, max_steps=2)
    venv.close()
