"""The built-in tasks: potentials point the right way, target tests, task features free of N,
the registry, goals and presets."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env import registry
from swarm_env.env.config import SwarmConfig
from swarm_env.tasks import (
    TASK_DIM,
    TASK_FEATURES,
    Task,
    TaskState,
    get_task,
    goals,
    make_task,
    register,
    task_names,
)
from swarm_env.tasks.coverage import CoverageTask, coverage_area
from swarm_env.tasks.lambda2 import Lambda2Task
from swarm_env.topology.spectral import algebraic_connectivity, path_lambda2
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env


def state(tree: Tree, *, pending: int = 0, lam: float | None = None, pos=None, r=None) -> TaskState:
    """The state the env would build; with ``r``, the coverage metric at radius ``r``."""
    n = tree.n
    lam = algebraic_connectivity(tree) if lam is None else lam
    pos = np.zeros((n, 2)) if pos is None else pos
    metrics = {} if r is None else {"coverage": coverage_area(pos, r)}
    return TaskState(tree=tree, positions=pos, lambda2=lam, n_pending=pending, n=n, metrics=metrics)


def lam_task(target, n: int, tol: float = 1e-3) -> Lambda2Task:
    """The λ2 task of the config with these options (the config validates them)."""
    return Lambda2Task(SwarmConfig(n_robots=n, target=target, lambda2_tol=tol))


def cov_task(r_sense: float, n: int) -> CoverageTask:
    return CoverageTask(SwarmConfig(objective="coverage", n_robots=n, r_sense=r_sense))


def all_trees(n: int) -> list[Tree]:
    return [Tree.from_networkx(t) for t in nx.nonisomorphic_trees(n)]


# ------------------------------------------------------------------ λ2 potentials


lam_values = st.floats(1e-6, 2.0, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(lam_values, lam_values)
def test_max_potential_increases_and_min_decreases_with_lambda2(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    t = Tree.path(5)
    mx, mn = lam_task("max", n=5), lam_task("min", n=5)
    if math.log(lo) < math.log(hi):  # adjacent floats can share a logarithm
        assert mx.potential(state(t, lam=lo)) < mx.potential(state(t, lam=hi))
        assert mn.potential(state(t, lam=lo)) > mn.potential(state(t, lam=hi))


@settings(max_examples=80, deadline=None)
@given(st.floats(0.05, 1.0), st.floats(0.01, 3.0), st.floats(0.01, 3.0))
def test_float_potential_peaks_at_target_and_falls_with_log_distance(
    t: float, f1: float, f2: float
) -> None:
    n = 10
    t = max(t, path_lambda2(n))
    obj = lam_task(t, n=n)
    tree = Tree.path(n)
    at = obj.potential(state(tree, lam=t))
    assert at == 0.0
    p1 = obj.potential(state(tree, lam=t * f1))
    p2 = obj.potential(state(tree, lam=t * f2))
    assert p1 <= at and p2 <= at
    # Depends on the log-ratio only: symmetric above and below the target.
    assert obj.potential(state(tree, lam=t / f1)) == pytest.approx(p1, abs=1e-12)
    if abs(math.log(f1)) < abs(math.log(f2)):
        assert p1 > p2


def test_potentials_rank_real_trees() -> None:
    n = 8
    trees = all_trees(n)
    mx, mn = lam_task("max", n=n), lam_task("min", n=n)
    phi_max = {t: mx.potential(state(t)) for t in trees}
    phi_min = {t: mn.potential(state(t)) for t in trees}
    star, path = Tree.star(n), Tree.path(n)
    best_max = max(phi_max, key=phi_max.get)
    best_min = max(phi_min, key=phi_min.get)
    assert nx.is_isomorphic(best_max.to_networkx(), star.to_networkx())
    assert nx.is_isomorphic(best_min.to_networkx(), path.to_networkx())
    assert mx.potential(state(star)) == pytest.approx(0.0, abs=1e-12)  # log 1
    assert mn.potential(state(path)) == pytest.approx(-math.log(path_lambda2(n)), rel=1e-12)


# ------------------------------------------------------------------ λ2 target tests


@pytest.mark.parametrize("n", [4, 7, 10])
def test_max_done_exactly_for_the_star(n: int) -> None:
    obj = lam_task("max", n=n, tol=1e-3)
    star = nx.star_graph(n - 1)
    for t in all_trees(n):
        assert obj.done(state(t)) == nx.is_isomorphic(t.to_networkx(), star)


@pytest.mark.parametrize("n", [4, 7, 11])
def test_min_done_exactly_for_the_path_at_default_tol(n: int) -> None:
    # For n <= 38 the nearest tree to the path is > 1e-3 above it in relative λ2.
    obj = lam_task("min", n=n, tol=1e-3)
    path = nx.path_graph(n)
    for t in all_trees(n):
        assert obj.done(state(t)) == nx.is_isomorphic(t.to_networkx(), path)


def test_n2_single_edge_meets_every_target() -> None:
    t = Tree.path(2)
    for target in ("max", "min", 2.0):
        assert lam_task(target, n=2).done(state(t))


def test_float_target_tolerance_boundaries() -> None:
    t, tol = 0.3, 1e-3
    obj = lam_task(t, n=12, tol=tol)
    tree = Tree.path(12)
    assert obj.target_met(state(tree, lam=t))
    assert obj.target_met(state(tree, lam=t * (1 + 0.999 * tol)))
    assert obj.target_met(state(tree, lam=t * (1 - 0.999 * tol)))
    assert not obj.target_met(state(tree, lam=t * (1 + 1.001 * tol)))
    assert not obj.target_met(state(tree, lam=t * (1 - 1.001 * tol)))


def test_max_and_min_ignore_the_tolerance_and_test_the_tree() -> None:
    # The extreme targets are decided by degrees, not by a λ2 tolerance: a λ2 reading that is
    # off (here supplied in the state) cannot make a non-star a star or a non-path a path.
    n, tol = 9, 0.5
    mx, mn = lam_task("max", n=n, tol=tol), lam_task("min", n=n, tol=tol)
    assert not mx.target_met(state(Tree.path(n), lam=1.0))
    assert mx.target_met(state(Tree.star(n), lam=0.9))
    assert not mn.target_met(state(Tree.star(n), lam=path_lambda2(n)))
    assert mn.target_met(state(Tree.path(n), lam=1.0))


def test_done_waits_for_pending_operations() -> None:
    obj = lam_task("max", n=6)
    star = Tree.star(6)
    assert obj.target_met(state(star, pending=2))
    assert not obj.done(state(star, pending=2))
    assert obj.done(state(star, pending=0))


def test_float_target_equal_to_a_tree_lambda2_is_met_by_that_tree() -> None:
    n = 9
    tree = all_trees(n)[len(all_trees(n)) // 2]
    lam = algebraic_connectivity(tree)
    obj = lam_task(lam, n=n, tol=1e-9)
    assert obj.done(state(tree))


@pytest.mark.parametrize("bad", [0.0, float("nan"), -1.0, float("inf")])
def test_nonpositive_lambda2_in_state_raises(bad: float) -> None:
    with pytest.raises(ValueError, match="lambda2"):
        lam_task("max", n=5).potential(state(Tree.path(5), lam=bad))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"target": "maximum"}, r"target = 'maximum' is invalid: .* or a float"),
        ({"target": True}, "target must be a real number"),
        ({"target": 1.5}, "must lie in"),
        ({"target": 0.01}, "must lie in"),
        ({"n_robots": 1}, "n_robots"),
        ({"lambda2_tol": 0.0}, "lambda2_tol"),
        ({"lambda2_tol": 1.0}, "lambda2_tol"),
    ],
)
def test_lambda2_config_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises((ValueError, TypeError), match=match):
        SwarmConfig(**{"n_robots": 5, **kwargs})


def test_interval_ends_are_admitted() -> None:
    for n in (3, 15, 1000):
        lam_task(path_lambda2(n), n=n)
        lam_task(1.0, n=n)


# ------------------------------------------------------------------ coverage


def test_coverage_potential_is_normalised_area() -> None:
    rng = np.random.default_rng(0)
    pos = rng.normal(0, 1, (12, 2))
    obj = cov_task(0.5, n=12)
    s = state(Tree.path(12), pos=pos, r=0.5)
    assert obj.potential(s) == pytest.approx(coverage_area(pos, 0.5) / (12 * math.pi * 0.25))
    # Bounds: all coincident -> 1/N; pairwise >= 2 r apart -> 1.
    assert obj.potential(state(Tree.path(12), pos=np.zeros((12, 2)), r=0.5)) == pytest.approx(
        1 / 12
    )
    apart = np.column_stack([np.arange(12) * 1.0, np.zeros(12)])
    assert obj.potential(state(Tree.path(12), pos=apart, r=0.5)) == pytest.approx(1.0)
    assert not obj.done(state(Tree.path(12), pos=apart, r=0.5))


def test_coverage_potential_grows_as_disks_separate() -> None:
    obj = cov_task(1.0, n=2)
    vals = [
        obj.potential(state(Tree.path(2), pos=np.array([[0.0, 0.0], [d, 0.0]]), r=1.0))
        for d in np.linspace(0, 2.5, 11)
    ]
    assert all(a < b for a, b in zip(vals[:9], vals[1:9], strict=False))
    assert vals[-1] == vals[-2] == pytest.approx(1.0)  # beyond 2 r nothing changes


def test_coverage_potential_reads_the_env_computed_metric() -> None:
    obj = cov_task(1.0, n=3)
    assert obj.metrics == ("coverage",)
    s = state(Tree.path(3), pos=np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]]))
    given = TaskState(s.tree, s.positions, s.lambda2, 0, 3, metrics={"coverage": 7.25})
    assert obj.potential(given) == 7.25 / (3 * math.pi)
    with pytest.raises(KeyError, match="coverage"):
        obj.potential(s)  # the env always supplies the metrics a task names


def test_env_coverage_reward_and_info_are_the_area_of_the_step() -> None:
    env = parallel_env(n_robots=8, objective="coverage", r_sense=1.5, max_steps=5)
    _, infos = env.reset(seed=3)
    area0 = coverage_area(env.positions, 1.5)
    assert infos["robot_0"]["coverage"] == area0
    for _ in range(3):
        _, rew, _, _, infos = env.step({})
        area = coverage_area(env.positions, 1.5)
        assert infos["robot_0"]["coverage"] == area
        norm = 8 * math.pi * 1.5 * 1.5  # the task's N pi r^2, in its order
        assert rew["robot_0"] == env.config.potential_scale * (area / norm - area0 / norm)
        area0 = area


def test_coverage_config_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="r_sense"):
        SwarmConfig(objective="coverage", r_sense=0.0)
    with pytest.raises(ValueError, match=r"objective 'coverage' target must be one of \('max',\)"):
        SwarmConfig(objective="coverage", target="min")
    with pytest.raises(ValueError, match="objective 'coverage' only takes target 'max'"):
        SwarmConfig(objective="coverage", target=0.5)


# ------------------------------------------------------------------ task features


@pytest.mark.parametrize("target", ["max", "min"])
def test_lambda2_task_features_do_not_depend_on_n(target: str) -> None:
    feats = [lam_task(target, n=n).task_features() for n in (3, 15, 60, 1000)]
    for f in feats:
        assert f.dtype == np.float32 and f.shape == (TASK_DIM,)
        np.testing.assert_array_equal(f, feats[0])
    assert feats[0][TASK_FEATURES.index("target")] == (1.0 if target == "max" else 0.0)


def test_float_target_is_encoded_as_itself() -> None:
    for n in (6, 15, 60):  # 0.3 lies in [path_lambda2(n), 1] from n = 6 on
        f = lam_task(0.3, n=n).task_features()
        np.testing.assert_array_equal(f, np.array([1, 0, 0.3, 0], dtype=np.float32))


def test_coverage_task_features_do_not_depend_on_n() -> None:
    feats = [cov_task(0.75, n=n).task_features() for n in (2, 30, 900)]
    for f in feats:
        np.testing.assert_array_equal(f, np.array([0, 1, 1, 0.3], dtype=np.float32))


def test_task_features_are_read_only_and_reach_observation_and_state() -> None:
    for cfg in (
        dict(n_robots=4),
        dict(n_robots=4, target="min"),
        dict(n_robots=4, target=0.7),
        dict(n_robots=2, target=2.0),
        dict(n_robots=4, objective="coverage"),
    ):
        env = parallel_env(**cfg)
        f = env.task.task_features()
        assert f.dtype == np.float32 and f.shape == (TASK_DIM,)
        with pytest.raises(ValueError):
            f[0] = 5.0
        obs, _ = env.reset(seed=0)
        for a in env.agents:
            np.testing.assert_array_equal(env.layout.get(obs[a]["observation"], "task"), f)
            assert env.observation_space(a).contains(obs[a])
        np.testing.assert_array_equal(env.state()[-TASK_DIM:], f)


# ------------------------------------------------------------------ registry, goals, presets


def test_make_task_from_swarm_config() -> None:
    obj = make_task(SwarmConfig(n_robots=20, target="min", lambda2_tol=1e-4))
    assert isinstance(obj, Lambda2Task)
    assert (obj.target, obj.n, obj.tol) == ("min", 20, 1e-4)
    cov = make_task(SwarmConfig(objective="coverage", R_mission=1.2, R_range=2.4))
    assert isinstance(cov, CoverageTask)
    assert cov.r_sense == pytest.approx(0.6)  # R_mission / 2
    assert cov.task_features()[3] == pytest.approx(0.25)


def test_registry_names_the_tasks_and_refuses_unknown_or_clashing_ones() -> None:
    assert task_names()[:2] == ("lambda2", "coverage")
    assert get_task("lambda2") is Lambda2Task and get_task("coverage") is CoverageTask
    with pytest.raises(ValueError, match=r"objective = 'speed' is invalid: .*'lambda2'"):
        get_task("speed")
    with pytest.raises(ValueError, match="objective = 'speed' is invalid"):
        SwarmConfig(objective="speed")
    assert register(Lambda2Task) is Lambda2Task  # registering the same class again is a no-op

    class Impostor(Lambda2Task):
        pass

    with pytest.raises(ValueError, match="'lambda2' is already registered"):
        register(Impostor)
    assert get_task("lambda2") is Lambda2Task


def test_goals_of_the_lambda2_task() -> None:
    g = goals()
    assert set(g) == {"star", "path"}
    assert (g["star"].baseline, g["path"].baseline) == ("star", "line")
    assert (g["star"].arrangement, g["path"].arrangement) == ("evenness", "straightness")
    assert Lambda2Task.goal_for("max") is g["star"] and Lambda2Task.goal_for("min") is g["path"]
    with pytest.raises(ValueError, match="no evaluation target"):
        Lambda2Task.goal_for(0.5)
    assert CoverageTask.goal_for("max") is None
    assert g["star"].reached(Tree.star(7)) and not g["star"].reached(Tree.path(7))
    assert g["path"].reached(Tree.path(7)) and not g["path"].reached(Tree.star(7))
    assert g["star"].lower_bound(Tree.path(6)) == 3 and g["path"].lower_bound(Tree.star(6)) == 3


def test_registry_ids_are_the_tasks_presets() -> None:
    expected = {"SwarmTopo/Topology-v2": {}}
    for name in task_names():
        for preset, p in get_task(name).presets.items():
            expected[f"SwarmTopo/{preset}-{registry.VERSION}"] = dict(p.options)
    assert {i: dict(v) for i, v in registry.PRESETS.items()} == expected
    assert set(registry.ENV_IDS) == {
        "SwarmTopo/Topology-v2",
        "SwarmTopo/Star-v2",
        "SwarmTopo/Line-v2",
        "SwarmTopo/StarScaled-v2",
        "SwarmTopo/Coverage-v2",
        "SwarmTopo/CoverageFloor-v2",
        "SwarmTopo/Switch-v2",
        "SwarmTopo/Lambda2Goal-v2",
    }
    assert issubclass(Lambda2Task, Task) and Lambda2Task.presets["StarScaled"].paper_scaled


def test_min_rejects_the_near_path_that_a_relative_tolerance_would_admit() -> None:
    # The path with one end forked (end leaf moved onto the second node) is the tree nearest
    # the path in λ2: within 1e-3 relative at n = 60, yet it is not a path.
    n = 60
    near = Tree(n, [(i, i + 1) for i in range(n - 2)] + [(1, n - 1)])
    lam, lam_path = algebraic_connectivity(near), path_lambda2(n)
    assert 0 < lam / lam_path - 1 < 1e-3
    assert not lam_task("min", n=n, tol=1e-3).target_met(state(near))
    assert lam_task("min", n=n, tol=1e-3).target_met(state(Tree.path(n)))


def test_tasks_import_nothing_of_the_env_or_the_registry() -> None:
    # The env builds on the tasks, never the reverse (import cycles, and a task file that
    # needed env internals would not be one file).
    import ast
    from pathlib import Path

    import swarm_env.tasks

    bad = []
    for f in Path(swarm_env.tasks.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module:
                mods.append(node.module)
            bad += [
                f"{f.name}: {m}" for m in mods if m.startswith(("swarm_env.env", "swarm_env.reg"))
            ]
    assert not bad, bad
