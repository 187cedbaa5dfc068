"""A new task is one file: this one defines a toy task ``"hull"`` (maximise the area of the
robots' convex hull), registers it, and runs the env on it -- nothing else in the repository
changes. The reward must be the potential difference minus the operation costs, and the task's
features must reach every robot's observation and the global state."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from swarm_env.tasks import TASK_DIM, Task, TaskState, base, register
from swarm_env.tasks.coverage import convex_hull_area
from swarm_env.topology_v2 import parallel_env


class HullTask(Task):
    """``Φ = hull_area / R_range²``; no target (episodes truncate); target ``"max"`` only."""

    name = "hull"
    metrics = ("hull_area",)

    def __init__(self, config: Any) -> None:
        self.scale = config.R_range**2
        self._features = base.features(0.0, 0.0, 0.5, 0.25)

    def potential(self, state: TaskState) -> float:
        return state.metrics["hull_area"] / self.scale

    def target_met(self, state: TaskState) -> bool:
        return False

    def task_features(self) -> np.ndarray:
        return self._features


@pytest.fixture
def hull_registered():
    register(HullTask)
    yield
    del base._TASKS["hull"]  # leave the registry as the other tests expect it


def test_toy_hull_task_rewards_potential_differences_and_shows_its_features(hull_registered):
    costs = dict(op_cost=0.02, reject_cost=0.03, illegal_cost=0.3, abort_cost=0.07)
    env = parallel_env(n_robots=9, objective="hull", potential_scale=2.0, max_steps=40, **costs)
    assert isinstance(env.task, HullTask)
    obs, infos = env.reset(seed=5)
    rng = np.random.default_rng(3)
    R2 = env.config.R_range**2
    phi = convex_hull_area(env.positions) / R2
    assert infos["robot_0"]["potential"] == phi and infos["robot_0"]["hull_area"] == phi * R2
    assert "coverage" not in infos["robot_0"]  # only the metrics the task names
    started = steps = 0
    while env.agents:
        for a in env.agents:
            np.testing.assert_array_equal(env.layout.get(obs[a]["observation"], "task"),
                                          [0.0, 0.0, 0.5, 0.25])  # fmt: skip
        np.testing.assert_array_equal(env.state()[-TASK_DIM:], [0.0, 0.0, 0.5, 0.25])
        actions = {}
        for a in env.agents:
            mask = obs[a]["action_mask"]
            if rng.random() < 0.05:  # now and then an illegal action: charged illegal_cost
                actions[a] = int(rng.choice(np.flatnonzero(mask == 0)))
            elif rng.random() < 0.4:
                actions[a] = int(rng.choice(np.flatnonzero(mask)))
        obs, rew, term, trunc, infos = env.step(actions)
        info = infos["robot_0"]
        new_phi = convex_hull_area(env.positions) / R2
        expected = env.config.potential_scale * (new_phi - phi) - (
            costs["op_cost"] * info["ops_started"]
            + costs["reject_cost"] * info["ops_rejected"]
            + costs["illegal_cost"] * info["ops_illegal"]
            + costs["abort_cost"] * info["ops_aborted"]
        )
        assert set(rew.values()) == {expected}
        assert info["potential"] == new_phi and not any(term.values())
        phi, started, steps = new_phi, started + info["ops_started"], steps + 1
    assert steps == 40 and all(trunc.values())
    assert started > 0 and info["ops_illegal_total"] > 0  # the costs were exercised
