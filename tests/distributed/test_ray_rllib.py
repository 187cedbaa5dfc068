"""integrations/rllib.py: RLlib multi-agent PPO, one masked policy shared by every robot.

The improvement check: at N = 5 with the star target the env's team return is a telescoping
potential plus small operation costs, so it moves little once the star is reached at all
(random play 0.61 on 200 episodes, PPO about 0.70 after 10 iterations); the time to reach it
is what PPO learns first. Both are held against **uniform random masked play on 200 episodes**
(7.5 steps, std 6.8), not against RLlib's first iteration: that one averages some 40 episodes of
a policy near random, so its length ranged 4.8..9.4 and its return 0.54..0.71 between runs of
the same seed (RLlib's sampling is not bit-reproducible here), and the tests against it failed
about one run in two. After 10 iterations the mean length of the last three lay at 3.4..4.2 in
four runs, against the bar 0.75 x 7.5 = 5.6. The env raises on any masked-out action
(``illegal_action="raise"``), so a run that completes sampled none, and the logged count must
say 0 too.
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


def _random_play(episodes: int = 200) -> tuple[float, float]:
    """Mean episode length and team return (one robot's: the reward is shared) of uniform
    random masked play in ``ENV`` (seeded, exact)."""
    from swarm_env.env.actions import sample_masked

    env = parallel_env(**ENV)
    rng = np.random.default_rng(0)
    lengths, returns = [], []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        steps, ret = 0, 0.0
        while env.agents:
            masks = np.stack([obs[a]["action_mask"] for a in env.agents])
            actions = sample_masked(rng, masks).tolist()
            obs, rewards, *_ = env.step(dict(zip(env.agents, actions, strict=True)))
            steps, ret = steps + 1, ret + rewards["robot_0"]
        lengths.append(steps)
        returns.append(ret)
    return float(np.mean(lengths)), float(np.mean(returns))


def test_ppo_with_the_shared_masked_policy_learns_the_star_faster(tmp_path):
    length, team_return = _random_play()
    rows = rllib.train(
        ENV, 10, seed=0, batch=300, minibatch=150, epochs=5, lr=1e-3, checkpoint=tmp_path / "ck"
    )
    assert [r["iteration"] for r in rows] == list(range(1, 11))
    assert [r["env_steps"] for r in rows] == [300 * i for i in range(1, 11)]
    assert all(r["ops_illegal"] == 0 for r in rows)
    last = rows[-3:]
    # Episode length (steps to the star; smoothed over RLlib's last 100 episodes) and return,
    # both against random play.
    assert np.mean([r["episode_len_mean"] for r in last]) < 0.75 * length
    assert np.mean([r["team_return_mean"] for r in last]) > team_return
    assert any((tmp_path / "ck").iterdir())


def test_bad_iterations_are_refused_before_ray_starts():
    with pytest.raises(ValueError, match="iterations must be >= 1, got 0"):
        rllib.train(ENV, 0)
    assert rllib.main(["--iterations", "0", "--out", "/nonexistent/x"]) == 2
