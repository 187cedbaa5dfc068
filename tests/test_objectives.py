"""Objectives: potentials point the right way, target tests, task features free of N."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env.env.config import SwarmConfig
from swarm_env.env.coverage import coverage_area
from swarm_env.env.objectives import (
    TASK_DIM,
    TASK_FEATURES,
    TASK_HIGH,
    TASK_LOW,
    CoverageObjective,
    Lambda2Objective,
    TaskState,
    make_objective,
)
from swarm_env.env.parallel_env import parallel_env
from swarm_env.topology.spectral import algebraic_connectivity, path_lambda2
from swarm_env.topology.tree import Tree


def state(tree: Tree, *, pending: int = 0, lam: float | None = None, pos=None) -> TaskState:
    n = tree.n
    lam = algebraic_connectivity(tree) if lam is None else lam
    pos = np.zeros((n, 2)) if pos is None else pos
    return TaskState(tree=tree, positions=pos, lambda2=lam, n_pending=pending, n=n)


def all_trees(n: int) -> list[Tree]:
    return [Tree.from_networkx(t) for t in nx.nonisomorphic_trees(n)]


# ------------------------------------------------------------------ λ2 potentials


lam_values = st.floats(1e-6, 2.0, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(lam_values, lam_values)
def test_max_potential_increases_and_min_decreases_with_lambda2(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    t = Tree.path(5)
    mx, mn = Lambda2Objective("max", n=5), Lambda2Objective("min", n=5)
    if lo < hi:
        assert mx.potential(state(t, lam=lo)) < mx.potential(state(t, lam=hi))
        assert mn.potential(state(t, lam=lo)) > mn.potential(state(t, lam=hi))


@settings(max_examples=80, deadline=None)
@given(st.floats(0.05, 1.0), st.floats(0.01, 3.0), st.floats(0.01, 3.0))
def test_float_potential_peaks_at_target_and_falls_with_log_distance(
    t: float, f1: float, f2: float
) -> None:
    n = 10
    t = max(t, path_lambda2(n))
    obj = Lambda2Objective(t, n=n)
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
    mx, mn = Lambda2Objective("max", n=n), Lambda2Objective("min", n=n)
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
    obj = Lambda2Objective("max", n=n, tol=1e-3)
    star = nx.star_graph(n - 1)
    for t in all_trees(n):
        assert obj.done(state(t)) == nx.is_isomorphic(t.to_networkx(), star)


@pytest.mark.parametrize("n", [4, 7, 11])
def test_min_done_exactly_for_the_path_at_default_tol(n: int) -> None:
    # For n <= 38 the nearest tree to the path is > 1e-3 above it in relative λ2.
    obj = Lambda2Objective("min", n=n, tol=1e-3)
    path = nx.path_graph(n)
    for t in all_trees(n):
        assert obj.done(state(t)) == nx.is_isomorphic(t.to_networkx(), path)


def test_n2_single_edge_meets_every_target() -> None:
    t = Tree.path(2)
    for target in ("max", "min", 2.0):
        assert Lambda2Objective(target, n=2).done(state(t))


def test_float_target_tolerance_boundaries() -> None:
    t, tol = 0.3, 1e-3
    obj = Lambda2Objective(t, n=12, tol=tol)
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
    mx, mn = Lambda2Objective("max", n=n, tol=tol), Lambda2Objective("min", n=n, tol=tol)
    assert not mx.target_met(state(Tree.path(n), lam=1.0))
    assert mx.target_met(state(Tree.star(n), lam=0.9))
    assert not mn.target_met(state(Tree.star(n), lam=path_lambda2(n)))
    assert mn.target_met(state(Tree.path(n), lam=1.0))


def test_done_waits_for_pending_operations() -> None:
    obj = Lambda2Objective("max", n=6)
    star = Tree.star(6)
    assert obj.target_met(state(star, pending=2))
    assert not obj.done(state(star, pending=2))
    assert obj.done(state(star, pending=0))


def test_float_target_equal_to_a_tree_lambda2_is_met_by_that_tree() -> None:
    n = 9
    tree = all_trees(n)[len(all_trees(n)) // 2]
    lam = algebraic_connectivity(tree)
    obj = Lambda2Objective(lam, n=n, tol=1e-9)
    assert obj.done(state(tree))


@pytest.mark.parametrize("bad", [0.0, float("nan"), -1.0, float("inf")])
def test_nonpositive_lambda2_in_state_raises(bad: float) -> None:
    with pytest.raises(ValueError, match="lambda2"):
        Lambda2Objective("max", n=5).potential(state(Tree.path(5), lam=bad))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"target": "maximum", "n": 5}, "target"),
        ({"target": True, "n": 5}, "target"),
        ({"target": 1.5, "n": 5}, "out of range"),
        ({"target": 0.01, "n": 5}, "out of range"),
        ({"target": "max", "n": 1}, "n must"),
        ({"target": "max", "n": 5, "tol": 0.0}, "tol"),
        ({"target": "max", "n": 5, "tol": 1.0}, "tol"),
    ],
)
def test_lambda2_objective_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Lambda2Objective(**kwargs)


def test_interval_ends_are_admitted() -> None:
    for n in (3, 15, 1000):
        Lambda2Objective(path_lambda2(n), n=n)
        Lambda2Objective(1.0, n=n)


# ------------------------------------------------------------------ coverage


def test_coverage_potential_is_normalised_area() -> None:
    rng = np.random.default_rng(0)
    pos = rng.normal(0, 1, (12, 2))
    obj = CoverageObjective(0.5, n=12, length_scale=2.5)
    s = state(Tree.path(12), pos=pos)
    assert obj.potential(s) == pytest.approx(coverage_area(pos, 0.5) / (12 * math.pi * 0.25))
    # Bounds: all coincident -> 1/N; pairwise >= 2 r apart -> 1.
    assert obj.potential(state(Tree.path(12), pos=np.zeros((12, 2)))) == pytest.approx(1 / 12)
    apart = np.column_stack([np.arange(12) * 1.0, np.zeros(12)])
    assert obj.potential(state(Tree.path(12), pos=apart)) == pytest.approx(1.0)
    assert not obj.done(state(Tree.path(12), pos=apart))


def test_coverage_potential_grows_as_disks_separate() -> None:
    obj = CoverageObjective(1.0, n=2, length_scale=2.5)
    vals = [
        obj.potential(state(Tree.path(2), pos=np.array([[0.0, 0.0], [d, 0.0]])))
        for d in np.linspace(0, 2.5, 11)
    ]
    assert all(a < b for a, b in zip(vals[:9], vals[1:9], strict=False))
    assert vals[-1] == vals[-2] == pytest.approx(1.0)  # beyond 2 r nothing changes


def test_coverage_objective_uses_the_env_computed_area_when_given() -> None:
    obj = CoverageObjective(1.0, n=3, length_scale=2.5)
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]])
    s = state(Tree.path(3), pos=pos)
    assert s.coverage is None and obj.coverage(s) == coverage_area(pos, 1.0)
    given = dataclasses.replace(s, coverage=7.25)  # what the env passes: its own computation
    assert obj.coverage(given) == 7.25 and obj.potential(given) == 7.25 / (3 * math.pi)


def test_env_coverage_reward_and_info_are_the_area_of_the_step() -> None:
    env = parallel_env(n_robots=8, objective="coverage", r_sense=1.5, max_steps=5)
    _, infos = env.reset(seed=3)
    area0 = coverage_area(env.positions, 1.5)
    assert infos["robot_0"]["coverage"] == area0
    for _ in range(3):
        _, rew, _, _, infos = env.step({})
        area = coverage_area(env.positions, 1.5)
        assert infos["robot_0"]["coverage"] == area
        norm = 8 * math.pi * 1.5 * 1.5  # the objective's N pi r^2, in its order
        assert rew["robot_0"] == env.config.potential_scale * (area / norm - area0 / norm)
        area0 = area


def test_coverage_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="r_sense"):
        CoverageObjective(0.0, n=5, length_scale=1.0)
    with pytest.raises(ValueError, match="length_scale"):
        CoverageObjective(1.0, n=5, length_scale=-1.0)
    with pytest.raises(ValueError, match="n must"):
        CoverageObjective(1.0, n=1, length_scale=1.0)


# ------------------------------------------------------------------ task features


@pytest.mark.parametrize("target", ["max", "min"])
def test_lambda2_task_features_do_not_depend_on_n(target: str) -> None:
    feats = [Lambda2Objective(target, n=n).task_features() for n in (3, 15, 60, 1000)]
    for f in feats:
        assert f.dtype == np.float32 and f.shape == (TASK_DIM,)
        np.testing.assert_array_equal(f, feats[0])
    assert feats[0][TASK_FEATURES.index("target")] == (1.0 if target == "max" else 0.0)


def test_float_target_is_encoded_as_itself() -> None:
    for n in (6, 15, 60):  # 0.3 lies in [path_lambda2(n), 1] from n = 6 on
        f = Lambda2Objective(0.3, n=n).task_features()
        np.testing.assert_array_equal(f, np.array([1, 0, 0.3, 0], dtype=np.float32))


def test_coverage_task_features_do_not_depend_on_n() -> None:
    feats = [CoverageObjective(0.75, n=n, length_scale=2.5).task_features() for n in (2, 30, 900)]
    for f in feats:
        np.testing.assert_array_equal(f, np.array([0, 1, 1, 0.3], dtype=np.float32))


def test_task_features_lie_within_bounds_and_are_read_only() -> None:
    objs = [
        Lambda2Objective("max", n=4),
        Lambda2Objective("min", n=4),
        Lambda2Objective(0.7, n=4),
        Lambda2Objective(2.0, n=2),
        CoverageObjective(0.75, n=4, length_scale=2.5),
    ]
    for obj in objs:
        f = obj.task_features()
        low, high = obj.task_bounds()
        assert np.all(low <= f) and np.all(f <= high)
        with pytest.raises(ValueError):
            f[0] = 5.0
    assert TASK_LOW.shape == TASK_HIGH.shape == (TASK_DIM,)


# ------------------------------------------------------------------ make_objective


def test_make_objective_from_swarm_config() -> None:
    obj = make_objective(SwarmConfig(n_robots=20, target="min", lambda2_tol=1e-4))
    assert isinstance(obj, Lambda2Objective)
    assert (obj.target, obj.n, obj.tol) == ("min", 20, 1e-4)
    cov = make_objective(SwarmConfig(objective="coverage", R_mission=1.2, R_range=2.4))
    assert isinstance(cov, CoverageObjective)
    assert cov.r_sense == pytest.approx(0.6)  # R_mission / 2
    assert cov.task_features()[3] == pytest.approx(0.25)


def test_make_objective_resolves_missing_r_sense_and_rejects_bad_configs() -> None:
    base = dict(n_robots=5, target="max", lambda2_tol=1e-3, R_mission=2.0, R_range=3.0)
    cov = make_objective(SimpleNamespace(objective="coverage", r_sense=None, **base))
    assert cov.r_sense == 1.0
    with pytest.raises(ValueError, match="objective"):
        make_objective(SimpleNamespace(objective="speed", r_sense=None, **base))
    bad = {**base, "target": "min"}
    with pytest.raises(ValueError, match="coverage"):
        make_objective(SimpleNamespace(objective="coverage", r_sense=None, **bad))


def test_min_rejects_the_near_path_that_a_relative_tolerance_would_admit() -> None:
    # The path with one end forked (end leaf moved onto the second node) is the tree nearest
    # the path in λ2: within 1e-3 relative at n = 60, yet it is not a path.
    n = 60
    near = Tree(n, [(i, i + 1) for i in range(n - 2)] + [(1, n - 1)])
    lam, lam_path = algebraic_connectivity(near), path_lambda2(n)
    assert 0 < lam / lam_path - 1 < 1e-3
    assert not Lambda2Objective("min", n=n, tol=1e-3).target_met(state(near))
    assert Lambda2Objective("min", n=n, tol=1e-3).target_met(state(Tree.path(n)))
