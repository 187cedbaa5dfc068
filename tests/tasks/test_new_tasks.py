"""The three tasks with room for learning: ``coverage_floor``, ``switch``, ``lambda2_goal``.

Each is checked through the env (the task hooks ``reset`` / ``begin_step`` / ``observe`` are
only meaningful there), against its docstring's contract, plus PettingZoo's stock seed and
parallel API tests (dynamic task features must not break determinism or the spaces).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from baselines.floor import FloorPolicy
from baselines.planner import PlannerPolicy
from baselines.signal import SignalPolicy
from baselines.star import StarPolicy
from baselines.switch import SwitchPolicy
from swarm_env import topology_v2
from swarm_env.tasks.coverage import coverage_area
from swarm_env.tasks.coverage_floor import FLOOR_RANGE, FLOOR_WEIGHT
from swarm_env.tasks.lambda2 import is_path, is_star
from swarm_env.tasks.lambda2_goal import lambda2_signal
from swarm_env.tasks.switching import flip_window
from swarm_env.topology.spectral import algebraic_connectivity, path_lambda2

NOOP = 0


def _noop(env):
    return dict.fromkeys(env.agents, NOOP)


def _task_features(obs):
    return obs["robot_0"]["observation"][-4:]


# ------------------------------------------------------------------------------ switch
def test_flip_window() -> None:
    assert flip_window(500) == (50, 200)
    assert flip_window(5) == (1, 2)
    assert flip_window(1) == (1, 1)


def test_switch_flip_is_seeded_and_in_the_window() -> None:
    env = topology_v2.parallel_env(objective="switch", target="random", n_robots=8, max_steps=100)
    seen = []
    for seed in range(30):
        env.reset(seed=seed)
        seen.append((env.task.order, env.task.flip_step))
        assert 10 <= env.task.flip_step <= 40
    assert {o for o, _ in seen} == {("star", "path"), ("path", "star")}
    assert len({f for _, f in seen}) > 5
    env.reset(seed=7)
    again = (env.task.order, env.task.flip_step)
    assert again == seen[7]


def test_switch_feature_flips_at_the_flip_step_and_earns_nothing() -> None:
    env = topology_v2.parallel_env(
        objective="switch", target="star_path", n_robots=8, max_steps=60, op_cost=0.0
    )
    obs, _ = env.reset(seed=3)
    flip = env.task.flip_step
    assert _task_features(obs).tolist() == [1.0, 0.0, 1.0, 0.0]
    for step in range(1, flip + 3):
        obs, rew, term, trunc, _ = env.step(_noop(env))
        code = _task_features(obs)[2]
        # Robots see the second target in the observation the flip step returns.
        assert code == (0.0 if step >= flip else 1.0), step
        # No-ops leave the tree as it is: every reward is 0, the flip's included (the env
        # re-takes the potential under the new target).
        assert rew["robot_0"] == 0.0, step
        assert not any(term.values())


def test_switch_ends_only_on_the_second_target() -> None:
    # Path first, starting from a star held by no-ops: the path is never met, then at the flip
    # the target becomes the star, which already holds, so the episode ends exactly there.
    env = topology_v2.parallel_env(
        objective="switch", target="path_star", n_robots=7, max_steps=80, initial_tree="star"
    )
    env.reset(seed=1)
    flip, steps = env.task.flip_step, 0
    while env.agents:
        _, _, term, trunc, _ = env.step(_noop(env))
        steps += 1
    assert steps == flip and any(term.values())
    # Star first from a star: the first target is met, but the second (the path) never is, so
    # meeting only the first target does not end the episode; it runs to the cap.
    env = topology_v2.parallel_env(
        objective="switch", target="star_path", n_robots=7, max_steps=80, initial_tree="star"
    )
    env.reset(seed=1)
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step(_noop(env))
        steps += 1
    assert steps == 80 and any(trunc.values()) and not any(term.values())


def test_switch_rejects_other_targets() -> None:
    with pytest.raises(ValueError, match="star_path"):
        topology_v2.parallel_env(objective="switch")
    with pytest.raises(ValueError, match="objective 'switch' only takes"):
        topology_v2.parallel_env(objective="switch", target=0.5)


@pytest.mark.parametrize("order", ["star_path", "path_star"])
def test_switch_rule_reaches_both_targets(order: str) -> None:
    env = topology_v2.parallel_env(objective="switch", target=order, n_robots=10, max_steps=300)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        policy = SwitchPolicy.for_env(env)
        policy.reset(seed)
        first = is_star if order == "star_path" else is_path
        reached_first = False
        while env.agents:
            obs, _, term, _, _ = env.step(policy.act(obs))
            if env.task.phase == 0:
                reached_first |= first(env.tree)
        assert reached_first and any(term.values())
        assert (is_path if order == "star_path" else is_star)(env.tree)


def test_switch_rule_refuses_a_non_binary_target_feature() -> None:
    env = topology_v2.parallel_env(objective="lambda2_goal", target="random", n_robots=8)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="star \\(1\\) or path \\(0\\)"):
        SwitchPolicy.for_env(env).act(obs)


# ------------------------------------------------------------------------ lambda2_goal
def test_goal_is_the_lambda2_of_a_seeded_random_tree_not_met_at_reset() -> None:
    env = topology_v2.parallel_env(
        objective="lambda2_goal", target="random", n_robots=12, lambda2_tol=0.05
    )
    goals = []
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        t = env.task.target_value
        assert t == pytest.approx(algebraic_connectivity(env.task.goal_tree), rel=1e-12)
        assert path_lambda2(12) - 1e-12 <= t <= 1.0
        lam = info["robot_0"]["lambda2_tree"]
        assert abs(lam - t) > 0.05 * t
        assert _task_features(obs)[2] == pytest.approx(t, rel=1e-6)
        assert _task_features(obs)[3] == lambda2_signal(lam, t, 0.05) != 0.5
        goals.append(t)
    assert len(set(goals)) > 10
    env.reset(seed=4)
    assert env.task.target_value == goals[4]


def test_lambda2_signal() -> None:
    assert lambda2_signal(1.2, 1.0, 0.1) == 1.0
    assert lambda2_signal(0.8, 1.0, 0.1) == 0.0
    assert lambda2_signal(1.05, 1.0, 0.1) == 0.5 == lambda2_signal(0.95, 1.0, 0.1)


def test_planner_meets_the_goal_and_the_signal_follows_lambda2() -> None:
    env = topology_v2.parallel_env(
        objective="lambda2_goal", target="random", n_robots=10, lambda2_tol=0.05, max_steps=400
    )
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        policy = PlannerPolicy(env, env.task.goal_tree)
        policy.reset(seed)
        t = env.task.target_value
        while env.agents:
            obs, _, term, _, info = env.step(policy.act(obs))
            lam = info["robot_0"]["lambda2_tree"]
            assert _task_features(obs)[3] == lambda2_signal(lam, t, 0.05)
        assert any(term.values()) and abs(lam - t) <= 0.05 * t


def test_lambda2_goal_rejects_other_targets() -> None:
    with pytest.raises(ValueError, match="random"):
        topology_v2.parallel_env(objective="lambda2_goal", target="max")


# ----------------------------------------------------------------------- coverage_floor
@pytest.mark.parametrize("c", [0.02, 0.1, 0.4])
def test_floor_potential(c: float) -> None:
    env = topology_v2.parallel_env(objective="coverage_floor", target=c, n_robots=15)
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        lam = info["robot_0"]["lambda2_tree"]
        r = env.config.r_sense
        cover = coverage_area(env.positions, r) / (15 * math.pi * r * r)
        expected = cover - FLOOR_WEIGHT * max(0.0, math.log(c / lam))
        assert info["robot_0"]["potential"] == pytest.approx(expected, rel=1e-12, abs=1e-12)
        signal = float(lam >= c)
        assert _task_features(obs).tolist() == pytest.approx([1, 1, c, signal])


def test_floor_signal_follows_lambda2() -> None:
    # From a path (λ2 below the floor) the star rule raises λ2; the signal turns 1 exactly when
    # λ2 reaches the floor, in every robot's observation.
    env = topology_v2.parallel_env(
        objective="coverage_floor", target=0.3, n_robots=10, max_steps=150, initial_tree="path"
    )
    obs, info = env.reset(seed=0)
    policy = StarPolicy.for_env(env)
    policy.reset(0)
    seen = set()
    while env.agents:
        lam = info["robot_0"]["lambda2_tree"]
        feats = np.stack([o["observation"][-4:] for o in obs.values()])
        assert np.all(feats[:, 3] == float(lam >= 0.3))
        seen.add(float(lam >= 0.3))
        obs, _, _, _, info = env.step(policy.act(obs))
    assert seen == {0.0, 1.0}


def test_random_floor_is_seeded_and_in_range() -> None:
    env = topology_v2.parallel_env(objective="coverage_floor", target="random", n_robots=12)
    floors = []
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        floors.append(env.task.floor)
        assert _task_features(obs)[2] == pytest.approx(env.task.floor)
    assert all(FLOOR_RANGE[0] <= c <= FLOOR_RANGE[1] for c in floors)
    assert len(set(floors)) == 20
    again = [env.reset(seed=s) and env.task.floor for s in range(20)]
    assert again == floors


def test_floor_episodes_never_terminate() -> None:
    env = topology_v2.parallel_env(
        objective="coverage_floor", target=0.1, n_robots=6, max_steps=15, initial_tree="star"
    )
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step(_noop(env))
        steps += 1
    assert steps == 15 and any(trunc.values()) and not any(term.values())


@pytest.mark.parametrize("bad", ["max", "min", 0.0, -0.1, 1.5, math.inf])
def test_floor_rejects_bad_floors(bad) -> None:
    with pytest.raises(ValueError, match="target"):
        topology_v2.parallel_env(objective="coverage_floor", target=bad, n_robots=15)


# ----------------------------------------------------------------- stock PettingZoo tests
TASK_KW = [
    {"objective": "switch", "target": "random", "max_steps": 60},
    {"objective": "lambda2_goal", "target": "random", "lambda2_tol": 0.05},
    {"objective": "coverage_floor", "target": 0.1},
    {"objective": "coverage_floor", "target": "random"},
]


@pytest.mark.parametrize("kw", TASK_KW, ids=lambda kw: f"{kw['objective']}-{kw['target']}")
def test_parallel_api_of_the_new_tasks(kw) -> None:
    parallel_api_test(topology_v2.parallel_env(n_robots=8, **kw), num_cycles=80)


@pytest.mark.parametrize("kw", TASK_KW, ids=lambda kw: f"{kw['objective']}-{kw['target']}")
def test_seed_determinism_of_the_new_tasks(kw) -> None:
    parallel_seed_test(lambda: topology_v2.parallel_env(n_robots=8, **kw), num_cycles=40)


def test_dynamic_features_outside_their_bounds_are_refused() -> None:
    env = topology_v2.parallel_env(objective="lambda2_goal", target="random", n_robots=8)
    env.reset(seed=0)
    env.task.observe = lambda state: np.array([1, 0, 0.5, 2.0], np.float32)
    with pytest.raises(ValueError, match="outside the bounds"):
        env.step(_noop(env))


# ----------------------------------------------------------------------- FloorPolicy
def test_floor_rule_stops_at_the_floor() -> None:
    env = topology_v2.parallel_env(
        objective="coverage_floor", target=0.15, n_robots=12, max_steps=200, initial_tree="path"
    )
    for seed in range(2):
        obs, info = env.reset(seed=seed)
        policy = FloorPolicy.for_env(env)
        policy.reset(seed)
        was_above = False
        while env.agents:
            actions = policy.act(obs)
            above = info["robot_0"]["lambda2_tree"] >= 0.15
            if above:  # the whole team waits once the flag says the floor holds
                assert set(actions.values()) == {0}
            was_above |= above
            obs, _, _, _, info = env.step(actions)
        lam = info["robot_0"]["lambda2_tree"]
        assert was_above and lam >= 0.15 and not is_star(env.tree)  # stopped short of the star


def test_floor_rule_refuses_other_tasks() -> None:
    env = topology_v2.parallel_env(objective="switch", target="star_path", n_robots=8)
    obs, _ = env.reset(seed=0)
    policy = FloorPolicy.for_env(env)
    policy.reset(0)
    obs["robot_0"]["observation"][-1] = 0.5  # not a 0/1 flag
    with pytest.raises(ValueError, match="coverage_floor"):
        policy.act(obs)


# ----------------------------------------------------------------------- SignalPolicy
def test_signal_rule_moves_lambda2_toward_the_target() -> None:
    env = topology_v2.parallel_env(
        objective="lambda2_goal", target="random", n_robots=12, max_steps=200, lambda2_tol=0.05
    )
    met = 0
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        policy = SignalPolicy.for_env(env)
        policy.reset(seed)
        while env.agents:
            s = float(obs["robot_0"]["observation"][-1])
            actions = policy.act(obs)
            if s == 0.5:  # inside the band the whole team waits
                assert set(actions.values()) == {0}
            obs, _, term, _, info = env.step(actions)
        met += any(term.values())
    assert met >= 4  # a bang-bang rule: most, not necessarily all, targets are met


def test_signal_rule_refuses_other_tasks() -> None:
    env = topology_v2.parallel_env(objective="coverage", n_robots=8)
    obs, _ = env.reset(seed=0)
    policy = SignalPolicy.for_env(env)
    policy.reset(0)
    with pytest.raises(ValueError, match="lambda2_goal"):
        policy.act(obs)  # feature 3 is r_sense / R_range = 0.3 here
