"""PettingZoo's stock tests (``pettingzoo.test``) against ``swarm_env.topology_v2``.

At the default options (15 robots, ``max_steps = 500``) unless a test's point is another
setting; cycle counts kept small so the file stays fast. Each stock test asserts internally,
so a test here fails exactly when PettingZoo's does. No reset-option warning is filtered: the
env ignores PettingZoo's ``options={"options": 1}`` silently, and ``error::UserWarning`` below
would catch any other surprise except the two named.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

from swarm_env import topology_v2

# api_test's two notes on the Dict observation holding an action mask, which is PettingZoo's own
# convention for masked envs; every other UserWarning fails the test.
OBS_NOTES = (
    "ignore:Observation space for each agent probably:UserWarning",
    "ignore:Observation is not a NumPy array:UserWarning",
)
pytestmark = pytest.mark.filterwarnings("error::UserWarning")


@pytest.mark.parametrize("kw", [{}, {"target": "min"}, {"n_robots": 6}])
def test_parallel_api(kw) -> None:
    parallel_api_test(topology_v2.parallel_env(**kw), num_cycles=200)


@pytest.mark.filterwarnings(OBS_NOTES[0])
@pytest.mark.filterwarnings(OBS_NOTES[1])
def test_aec_api() -> None:
    api_test(topology_v2.env(), num_cycles=20)


@pytest.mark.filterwarnings(OBS_NOTES[0])
@pytest.mark.filterwarnings(OBS_NOTES[1])
def test_aec_api_through_an_episode_end() -> None:
    # A short episode, so api_test also sees the truncation and the agents' removal.
    api_test(topology_v2.env(n_robots=5, max_steps=30), num_cycles=60)


def test_parallel_seed() -> None:
    parallel_seed_test(topology_v2.parallel_env, num_cycles=20)


def test_aec_seed() -> None:
    seed_test(topology_v2.env, num_cycles=10)


def test_max_cycles() -> None:
    # max_cycles_test builds mod.parallel_env(max_cycles=4) and mod.env(max_cycles=4).
    max_cycles_test(topology_v2)


def test_render() -> None:
    # "human" on a headless (Agg) backend draws nothing and says so once; render_test still
    # checks that render() returns None there and a uint8 H x W x 3 frame for "rgb_array".
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "matplotlib backend .* is not interactive", UserWarning)
        render_test(topology_v2.env)


def test_state() -> None:
    state_test(topology_v2.env(), topology_v2.parallel_env(), num_cycles=10)


def test_seeded_runs_have_equal_infos_at_the_defaults() -> None:
    # What the seed tests need from infos: equal as data, so nothing NaN among them.
    a, b = topology_v2.parallel_env(), topology_v2.parallel_env()
    _, ia = a.reset(seed=3)
    _, ib = b.reset(seed=3)
    for _ in range(3):
        act = {r: 0 for r in a.agents}
        ia, ib = a.step(act)[4], b.step(act)[4]
    for r in a.possible_agents:
        for k, v in ia[r].items():
            assert not (isinstance(v, float) and np.isnan(v)), (r, k)
            np.testing.assert_array_equal(v, ib[r][k])
