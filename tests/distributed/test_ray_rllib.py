"""integrations/rllib.py: RLlib multi-agent PPO, one masked policy shared by every robot.

The improvement check: at N = 5 with the star target the env's team return is a telescoping
potential plus small operation costs, so it moves little once the star is reached at all
(0.52..0.65 -> 0.67..0.73 over 6 iterations on seeds 0..2); the time to reach it is what PPO
learns first (episode length 7.5..8.5 -> 3.5..4.5 steps). Both are asserted, the length with a
clear margin. The env raises on any masked-out action (``illegal_action="raise"``), so a run
that completes sampled none, and the logged count must say 0 too.
"""

from __future__ import annotations

import numpy as np
import pytest

from integrations import rllib
from swarm_env import parallel_env

ENV = {"n_robots": 5, "max_steps": 30, "objective": "lambda2", "target": "max"}


def test_the_observations_get_rllibs_keys_and_a_float_mask():
    env = rllib.RLlibObservations(parallel_env(**ENV))
    obs, _ = env.reset(seed=3)
    raw, _ = parallel_env(**ENV).reset(seed=3)
    for a in env.possible_agents:
        space = env.observation_space(a)
        assert set(space.spaces) == {"observations", "action_mask"}
        assert space["action_mask"].dtype == np.float32 and space.contains(obs[a])
        np.testing.assert_array_equal(obs[a]["observations"], raw[a]["observation"])
        np.testing.assert_array_equal(obs[a]["action_mask"], raw[a]["action_mask"])
    assert rllib.make_env(ENV).par_env.env.config.illegal_action == "raise"


def test_ppo_with_the_shared_masked_policy_learns_the_star_faster(tmp_path):
    rows = rllib.train(
        ENV, 6, seed=0, batch=300, minibatch=150, epochs=5, lr=1e-3, checkpoint=tmp_path / "ck"
    )
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4, 5, 6]
    assert [r["env_steps"] for r in rows] == [300 * i for i in range(1, 7)]
    assert all(r["ops_illegal"] == 0 for r in rows)
    first, last = rows[0], rows[-2:]
    # Episode length (steps to the star; smoothed over RLlib's last 100 episodes).
    assert np.mean([r["episode_len_mean"] for r in last]) < 0.75 * first["episode_len_mean"]
    assert np.mean([r["team_return_mean"] for r in last]) > first["team_return_mean"]
    assert any((tmp_path / "ck").iterdir())


def test_bad_iterations_are_refused_before_ray_starts():
    with pytest.raises(ValueError, match="iterations must be >= 1, got 0"):
        rllib.train(ENV, 0)
    assert rllib.main(["--iterations", "0", "--out", "/nonexistent/x"]) == 2
