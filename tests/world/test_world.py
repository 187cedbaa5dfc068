"""Tests of the kinematic world: parameters, controller, safety filter, World, placement.

The world has one physics, the compiled tick; the tests hold it to the invariants (every tree
edge within ``R_range``, the speed limit, the collision guard, determinism) at every tick, and
to the slow oracles of ``tests/oracles/world_control.py``: the command to ``CMD_ATOL`` (another
order of sums, other roundings), the tables and the safety filter exactly (integer work,
constants and halvings decided by the same metric). Distances are measured as the world
measures them (:func:`edge_lengths`, ``np.hypot``); where a test uses
another formula it says so.
"""

from __future__ import annotations

import copy
import math
import pickle
import re
from collections import Counter

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracles import world_control as oracle
from scipy.spatial.distance import pdist
from scipy.stats import chisquare
from strategies import caterpillar, trees

from swarm_env.topology.tree import Tree
from swarm_env.world import _kernels
from swarm_env.world.controller import DENSE_PAIRS_MAX_N, close_pairs
from swarm_env.world.params import WorldParams
from swarm_env.world.placement import (
    random_connected_positions,
    random_spanning_tree,
    realise_tree,
)
from swarm_env.world.safety import MAX_HALVINGS, ConnectivityViolation, pair_lengths, safety_filter
from swarm_env.world.world import World

P = WorldParams()
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def edge_lengths(positions, edges) -> np.ndarray:
    """Lengths of ``edges`` at ``positions`` (``(N, 2)``), exactly as the world measures them."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    e = np.asarray(edges, dtype=np.intp).reshape(-1, 2)
    return pair_lengths(pos.view(np.complex128)[:, 0], np.ascontiguousarray(e.T).reshape(-1))


# ---------------------------------------------------------------------------- helpers
def broom(handle: int, bristles: int) -> Tree:
    edges = [(i, i + 1) for i in range(handle - 1)]
    edges += [(handle - 1, handle + j) for j in range(bristles)]
    return Tree(handle + bristles, edges)


def binary_tree(n: int) -> Tree:
    return Tree(n, [(i, (i - 1) // 2) for i in range(1, n)])


def tree_positions(tree: Tree, fractions: list[float], angles: list[float]) -> np.ndarray:
    """Positions with tree edge e of length fractions[e] * R_range (BFS from node 0)."""
    pos = np.zeros((tree.n, 2))
    seen = {0}
    order = [0]
    k = 0
    for c in order:
        for q in tree.neighbors(c):
            if q not in seen:
                r = fractions[k % len(fractions)] * P.R_range
                a = angles[k % len(angles)]
                pos[q] = pos[c] + r * np.array([math.cos(a), math.sin(a)])
                seen.add(q)
                order.append(q)
                k += 1
    return pos


def bent_path(n: int, rng: np.random.Generator, bend: float = 1.2) -> np.ndarray:
    pos = np.zeros((n, 2))
    ang = 0.0
    for i in range(1, n):
        ang += rng.uniform(-bend, bend)
        pos[i] = pos[i - 1] + rng.uniform(1.1, 1.9) * np.array([math.cos(ang), math.sin(ang)])
    return pos


def random_world(n: int, seed: int, params: WorldParams = P) -> tuple[World, Tree]:
    rng = np.random.default_rng(seed)
    pos = random_connected_positions(n, rng, params)
    tree = random_spanning_tree(pos, params.R_mission, rng)
    return World(params, pos, tree.edge_array()), tree


def hub_gaps(pos: np.ndarray, hub: int, nbrs: list[int]) -> np.ndarray:
    d = pos[nbrs] - pos[hub]
    th = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    return np.diff(np.r_[th, th[0] + 2 * np.pi])


def path_angles_deg(pos: np.ndarray) -> np.ndarray:
    """Interior angles (degrees) at the middle nodes of a path 0-1-...-(n-1)."""
    a = pos[:-2] - pos[1:-1]
    b = pos[2:] - pos[1:-1]
    cos = (a * b).sum(1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


# ---------------------------------------------------------------------------- params
def test_params_defaults_are_the_paper_setting() -> None:
    assert (P.R_range, P.R_mission, P.R_transfer, P.v_max, P.dt) == (2.5, 1.5, 1.0, 0.5, 0.1)
    assert P.r_collision == 0.25 * P.R_transfer
    assert P.commit_margin == 0.05 * P.R_range
    assert P.attract_target < P.R_transfer


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"R_range": 0.0}, "R_range"),
        ({"v_max": -1.0}, "v_max"),
        ({"dt": float("nan")}, "dt"),
        ({"k_spring": float("inf")}, "k_spring"),
        ({"R_mission": True}, "R_mission"),
        ({"R_mission": "1.5"}, "R_mission"),
        ({"R_mission": 2.5}, "R_mission must be < R_range"),
        ({"R_transfer": 1.25}, "R_transfer must be < R_range / 2"),
        ({"commit_margin": 0.6}, "commit_margin must be < R_range - 2 * R_transfer"),
        ({"r_collision": 1.0, "r_repulsion": 1.5}, "r_collision must be < R_transfer"),
        ({"r_repulsion": 0.3}, "r_repulsion must be > r_collision + 2 * v_max * dt"),
        ({"r_repulsion": 0.85}, "r_repulsion must be < attract_ratio * R_transfer"),
        ({"k_repulsion": 0.5}, "k_repulsion must be > v_max"),
        ({"attract_ratio": 1.0}, "attract_ratio must be < 1"),
    ],
)
def test_params_validation_names_field_and_rule(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=re.escape(field)):
        WorldParams(**kwargs)


def test_params_from_ranges_scales_derived_lengths() -> None:
    q = WorldParams.from_ranges(5.0, 3.0, 2.0)
    assert (q.r_collision, q.r_repulsion, q.pair_skin, q.commit_margin) == (0.5, 0.8, 1.0, 0.25)
    assert WorldParams.from_ranges(2.5, 1.5, 1.0) == P
    with pytest.raises(ValueError, match="R_transfer"):
        WorldParams.from_ranges(2.5, 1.5, 1.3)


# ---------------------------------------------------------------------------- safety filter
@st.composite
def stretched_states(draw: st.DrawFn) -> tuple[Tree, np.ndarray, np.ndarray, float]:
    tree = draw(trees(min_n=2, max_n=25))
    m = tree.n - 1
    fr = draw(st.lists(st.floats(0.05, 1.0), min_size=m, max_size=m))
    ang = draw(st.lists(st.floats(-math.pi, math.pi), min_size=m, max_size=m))
    pos = tree_positions(tree, fr, ang)
    big = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False)
    comp = st.one_of(big, st.floats(-3.0, 3.0), st.just(0.0))
    vel = np.array(
        draw(st.lists(st.tuples(comp, comp), min_size=tree.n, max_size=tree.n)), dtype=float
    )
    dt = draw(st.sampled_from([0.1, 1.0]))
    return tree, pos, vel, dt


@FAST
@given(stretched_states())
def test_safety_filter_keeps_edges_and_is_local(state) -> None:
    tree, pos, vel, dt = state
    e = tree.edge_array()
    R = P.R_range
    # Edges of length exactly R_range may come out an ulp longer from cos/sin: that input breaks
    # the precondition and must be refused.
    if not (edge_lengths(pos, e) <= R).all():
        with pytest.raises(ValueError, match="precondition"):
            safety_filter(pos, vel, e, R, dt)
        return
    out, slowed = safety_filter(pos, vel, e, R, dt)
    after = pos + out * dt  # the test's own integration, same IEEE operations as the world's
    assert (edge_lengths(after, e) <= R).all()
    # Robots whose move changed were halved (at most MAX_HALVINGS times) or stopped. Compared
    # with repeated halving, not a ratio: a subnormal component may round to zero on the way.
    changed = np.flatnonzero((out != vel).any(axis=1))
    assert changed.size <= slowed
    for i in changed:
        if (out[i] == 0).all():
            continue
        halved = [vel[i]]
        for _ in range(MAX_HALVINGS):
            halved.append(halved[-1] * 0.5)
        assert any(np.array_equal(out[i], h) for h in halved[1:])
    # Locality: every component (in the tree) of the changed robots touches an edge that the
    # unfiltered command would have violated; robots elsewhere keep their exact velocity.
    raw = edge_lengths(pos + vel * dt, e) > R
    touched = set(e[raw].ravel().tolist())
    if not touched:
        assert np.array_equal(out, vel)
        return
    cs = set(changed.tolist())
    g = tree.to_networkx().subgraph(cs)
    for comp in nx.connected_components(g):
        assert comp & touched, f"robots {sorted(comp)} slowed far from any violating edge"


def test_safety_filter_one_stretched_edge_does_not_freeze_the_swarm() -> None:
    n = 12
    pos = np.stack((np.arange(n) * 2.0, np.zeros(n)), axis=1)
    e = np.array([(i, i + 1) for i in range(n - 1)])
    vel = np.tile([0.0, 0.3], (n, 1))  # everyone drifts sideways ...
    vel[0] = [-10.0, 0.0]  # ... and robot 0 bolts away from robot 1
    out, slowed = safety_filter(pos, vel, e, P.R_range, P.dt)
    assert slowed == 2  # robots 0 and 1
    assert (edge_lengths(pos + out * P.dt, e) <= P.R_range).all()
    assert np.array_equal(out[2:], vel[2:])  # nobody beyond the stretched edge is touched
    assert out[0, 0] < 0  # robot 0 still moves away, just less


def test_safety_filter_zeroes_after_bounded_halvings_and_validates() -> None:
    pos = np.array([[0.0, 0.0], [2.5, 0.0]])  # edge exactly at R_range
    vel = np.array([[-1e300, 0.0], [1e300, 0.0]])
    out, _ = safety_filter(pos, vel, [[0, 1]], 2.5, 0.1)
    assert np.array_equal(out, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="precondition"):
        safety_filter(np.array([[0.0, 0], [3.0, 0]]), np.zeros((2, 2)), [[0, 1]], 2.5, 0.1)
    with pytest.raises(ValueError, match="shape"):
        safety_filter(np.zeros((3, 3)), np.zeros((3, 3)), [[0, 1]], 2.5, 0.1)
    with pytest.raises(ValueError, match="finite"):
        safety_filter(pos, np.array([[np.nan, 0], [0, 0]]), [[0, 1]], 2.5, 0.1)
    with pytest.raises(ValueError, match="outside"):
        safety_filter(pos, vel, [[0, 2]], 2.5, 0.1)
    with pytest.raises(ValueError, match="itself"):
        safety_filter(pos, vel, [[1, 1]], 2.5, 0.1)
    with pytest.raises(ValueError, match="dt"):
        safety_filter(pos, vel, [[0, 1]], 2.5, 0.0)


def test_world_metric_is_hypot_in_numpy_and_in_the_kernels() -> None:
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(200, 2)) * 3
    e = np.stack((np.arange(199), np.arange(1, 200)), axis=1)
    d = pos[e[:, 0]] - pos[e[:, 1]]
    ours = edge_lengths(pos, e)
    assert same_bits(ours, np.hypot(d[:, 0], d[:, 1]))
    np.testing.assert_allclose(ours, np.sqrt((d * d).sum(axis=1)), rtol=4e-16, atol=0)
    # The kernels decide on exactly these numbers (their squared pre-test is widened by a
    # margin): each edge is within a bound equal to its length, and not within one ulp less.
    z = pos.view(np.complex128)[:, 0]
    for k in range(0, 199, 7):
        cat = np.array([e[k, 0], e[k, 1]], dtype=np.intp)
        assert _kernels.edges_within(z, cat, float(ours[k]))
        assert not _kernels.edges_within(z, cat, float(np.nextafter(ours[k], 0)))
        vel = np.zeros((200, 2))
        out, slowed = safety_filter(pos, vel, e[k : k + 1], float(ours[k]), 0.1)
        assert slowed == 0
        vel[e[k, 0]] = d[k] * 1e-12  # the smallest stretch: the filter must act
        out, slowed = safety_filter(pos, vel, e[k : k + 1], float(ours[k]), 0.1)
        assert slowed > 0 and edge_lengths(pos + out * 0.1, e[k : k + 1])[0] <= ours[k]


def test_collision_guard_stops_a_head_on_approach() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    v = np.array([[5.0, 0.0], [-5.0, 0.0]])  # would cross
    none = np.zeros((0, 2), dtype=np.intp)
    out, slowed = safety_filter(pos, v, none, 2.5, 0.1, pairs=[[0, 1]], r_min=0.25)
    assert slowed == 2
    assert edge_lengths(pos + out * 0.1, [[0, 1]])[0] >= 0.25
    # A pair already closer than the floor may not get closer, but may separate.
    pos = np.array([[0.0, 0.0], [0.1, 0.0]])
    v = np.array([[1.0, 0.0], [-1.0, 0.0]])
    out, _ = safety_filter(pos, v, none, 2.5, 0.1, pairs=[[0, 1]], r_min=0.25)
    assert edge_lengths(pos + out * 0.1, [[0, 1]])[0] >= 0.1
    out, slowed = safety_filter(pos, -v, none, 2.5, 0.1, pairs=[[0, 1]], r_min=0.25)
    assert slowed == 0 and np.array_equal(out, -v)


# ---------------------------------------------------------------------------- controller
def _shaken_state(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A realised random tree, shaken so every term (tether, attraction, repulsion) is active."""
    rng = np.random.default_rng(seed)
    tree = Tree(n, [(i, int(rng.integers(i))) for i in range(1, n)])
    edges = np.array(tree.edge_array())
    pos = realise_tree(tree, rng, P, min_separation=0.3) + rng.normal(scale=0.15, size=(n, 2))
    pick = edges[rng.choice(n - 1, size=min(4, n - 1), replace=False)]
    extra = rng.integers(0, n, size=(3, 2))
    attract = np.concatenate((pick, extra[extra[:, 0] != extra[:, 1]]))
    return pos, edges, attract


# The oracle sums the terms in another order with hypot and atan2: agreement to rounding (speeds
# are <= v_max = 0.5 m/s, so 1e-12 m/s is a few hundred ulps).
CMD_ATOL = 1e-12


@FAST
@given(st.integers(0, 2**32 - 1), st.integers(2, 70))
def test_controller_matches_robot_by_robot_oracle(seed: int, n: int) -> None:
    pos, edges, attract = _shaken_state(seed, n)
    try:
        w = World(P, pos, edges)
    except ValueError:
        return  # the shake stretched an edge past R_range (rare): not a valid state
    got = w.command(attract)
    np.testing.assert_allclose(got, oracle.command(P, pos, edges, attract), rtol=0, atol=CMD_ATOL)
    assert w.ticks == 0  # command() does not advance time
    assert np.array_equal(w.positions, pos)


def test_controller_reference_exercises_repulsion() -> None:
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [1.5, 0.3], [3.0, 0.0]])
    edges = np.array([[0, 1], [1, 3], [2, 3]])
    w = World(P, pos, edges)
    got = w.command()
    np.testing.assert_allclose(got, oracle.command(P, pos, edges, None), rtol=0, atol=CMD_ATOL)
    assert got[1, 1] < 0 and got[2, 1] > 0  # robots 1 and 2 (0.3 m apart) push apart


def test_tether_only_pulls_and_attraction_stops_at_its_target() -> None:
    # Inside the attraction target: neither the attraction nor the tether acts.
    w = World(P, np.array([[0.0, 0.0], [0.7, 0.0]]), [[0, 1]])
    assert np.array_equal(w.command([[0, 1]]), np.zeros((2, 2)))
    # Without attraction the spring pushes the pair apart toward R_mission.
    assert w.command()[0, 0] < 0 < w.command()[1, 0]
    # Between the target and R_transfer: the robot is drawn in, the anchor is not pushed away.
    w = World(P, np.array([[0.0, 0.0], [0.9, 0.0]]), [[0, 1]])
    v = w.command([[0, 1]])
    assert v[0, 0] == pytest.approx(min(P.k_attract * (0.9 - P.attract_target), P.v_max))
    assert v[1, 0] == 0.0
    # Beyond R_transfer the tether pulls the anchor too.
    w = World(P, np.array([[0.0, 0.0], [1.2, 0.0]]), [[0, 1]])
    assert w.command([[0, 1]])[1, 0] == pytest.approx(-P.k_spring * (1.2 - P.R_transfer))


@pytest.mark.parametrize("n", [40, DENSE_PAIRS_MAX_N + 100])
def test_close_pairs_matches_brute_force(n: int) -> None:
    pos = random_connected_positions(n, np.random.default_rng(n), P, min_separation=0.3)
    r = 1.0
    got = {tuple(x) for x in close_pairs(pos, r).tolist()}
    iu, ju = np.triu_indices(n, 1)
    d = pdist(pos)
    assert got == set(zip(iu[d <= r].tolist(), ju[d <= r].tolist(), strict=True))


@FAST
@given(
    st.integers(2, DENSE_PAIRS_MAX_N),
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.1, 1.0, 30.0, 1e4]),
)
def test_dense_pairs_are_pdists_in_the_same_order(n: int, seed: int, scale: float):
    rng = np.random.default_rng(seed)
    pos = rng.normal(scale=scale, size=(n, 2)) + rng.choice([0.0, 1e3])
    r = float(np.quantile(pdist(pos), 0.2))  # a radius that keeps about a fifth of the pairs
    pos[1] = pos[0] + [r, 0.0]  # a pair at exactly the radius (dy = 0: d^2 = r^2 if exact)
    # The premise: pdist's squared distances are dx * dx + dy * dy, bit for bit.
    iu, ju = np.triu_indices(n, 1)
    dx = pos[iu, 0] - pos[ju, 0]
    dy = pos[iu, 1] - pos[ju, 1]
    assert same_bits(dx * dx + dy * dy, pdist(pos, "sqeuclidean"))
    # scipy's pairs in pdist's (row-major) order: what the compiled scan and close_pairs give.
    k = np.flatnonzero(pdist(pos, "sqeuclidean") <= r * r)
    assert np.array_equal(_kernels.dense_pairs(pos, r * r), np.concatenate((iu[k], ju[k])))
    got = close_pairs(pos, r)
    assert got.dtype == np.intp and np.array_equal(got, np.stack((iu[k], ju[k]), axis=1))


# ---------------------------------------------------------------------------- world dynamics
def test_two_robots_settle_at_r_mission() -> None:
    w = World(P, np.array([[0.0, 0.0], [2.4, 0.0]]), [[0, 1]])
    for _ in range(200):
        w.tick()
    assert abs(edge_lengths(w.positions, w.edges)[0] - P.R_mission) < 1e-6
    assert w.time == pytest.approx(20.0)
    # Settled: the candidate list is no longer rebuilt (it is rebuilt only after half a skin of
    # possible travel, at most every pair_skin / (2 v_max dt) = 5 ticks while moving fast).
    builds = w._pairs.builds
    for _ in range(100):
        w.tick()
    assert w._pairs.builds == builds
    w.set_positions(w.positions + 1.0)  # a teleport forces a rebuild
    w.tick()
    assert w._pairs.builds == builds + 1


@pytest.mark.parametrize("seed", range(3))
def test_path_straightens_and_holds_r_mission(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 8
    w = World(P, bent_path(n, rng), [(i, i + 1) for i in range(n - 1)])
    for _ in range(600):  # 60 s
        w.tick()
    # Tolerances: 0.01 m on every edge, 1 degree at every middle robot.
    assert np.abs(edge_lengths(w.positions, w.edges) - P.R_mission).max() < 0.01
    assert path_angles_deg(w.positions).min() > 179.0


@pytest.mark.parametrize(("k", "seed"), [(3, 0), (4, 1), (5, 2), (6, 3), (8, 4)])
def test_star_gaps_even_out(k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    while True:  # a random start with no two robots inside each other's repulsion radius
        th = rng.uniform(0, 2 * np.pi, k)
        r = rng.uniform(0.8, 2.2, k)
        pos = np.concatenate(([[0.0, 0.0]], np.stack((r * np.cos(th), r * np.sin(th)), axis=1)))
        if pdist(pos).min() >= P.r_repulsion:
            break
    w = World(P, pos, [(0, i) for i in range(1, k + 1)])
    for _ in range(600):  # 60 s
        w.tick()
    gaps = hub_gaps(w.positions, 0, list(range(1, k + 1)))
    # Tolerances: every angular gap within 1 degree of 360/k, every edge within 0.01 m of R_mission.
    assert np.degrees(np.abs(gaps - 2 * np.pi / k)).max() < 1.0
    assert np.abs(edge_lengths(w.positions, w.edges) - P.R_mission).max() < 0.01


def test_caterpillar_settles_at_r_mission() -> None:
    tree = caterpillar(4, 2)
    rng = np.random.default_rng(5)
    pos = realise_tree(tree, rng, P) * rng.uniform(0.7, 1.3)
    w = World(P, pos, tree.edge_array())
    for _ in range(1200):  # 120 s
        w.tick()
    assert np.abs(edge_lengths(w.positions, w.edges) - P.R_mission).max() < 0.02


def test_leaf_transfer_attraction_reaches_r_transfer_quickly() -> None:
    # Path l - j - k plus a branch on k: LT(l, j, k) draws l and k to within R_transfer of j.
    pos = np.array([[-1.5, 0.0], [0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [3.0, 1.5]])
    edges = [(0, 1), (1, 2), (2, 3), (2, 4)]
    w = World(P, pos, edges)
    attract = np.array([[0, 1], [2, 1]])
    ticks = 0
    d = np.full(2, np.inf)
    while ticks < 50 and not (d <= P.R_transfer).all():  # at most 5 s
        w.tick(attract)
        ticks += 1
        d = np.hypot(*(w.positions[[0, 2]] - w.positions[1]).T)
    assert (d <= P.R_transfer).all(), f"not within R_transfer after {ticks} ticks: {d}"
    for _ in range(50):  # held there, at the attraction target, no drift back to R_mission
        w.tick(attract)
    d = np.hypot(*(w.positions[[0, 2]] - w.positions[1]).T)
    assert (d <= P.R_transfer).all()
    # Released: the springs take the pairs back toward R_mission.
    for _ in range(100):
        w.tick()
    assert np.abs(edge_lengths(w.positions, w.edges) - P.R_mission).max() < 0.05


@pytest.mark.parametrize("seed", range(5))
def test_attracting_all_neighbours_of_a_robot_finishes_in_bounded_time(seed: int) -> None:
    # As a pending leafization does: every neighbour of j is drawn toward j.
    w, tree = random_world(30, seed)
    for _ in range(50):
        w.tick()
    rng = np.random.default_rng(100 + seed)
    j = int(rng.integers(30))
    nb = np.array(tree.neighbors(j))
    attract = np.stack((nb, np.full(nb.size, j)), axis=1)
    for _ in range(300):  # bound: 30 s
        w.tick(attract)
        if (np.hypot(*(w.positions[nb] - w.positions[j]).T) <= P.R_transfer).all():
            break
    assert (np.hypot(*(w.positions[nb] - w.positions[j]).T) <= P.R_transfer).all()


@pytest.mark.parametrize("seed", range(2))
def test_random_tree_run_no_collision_speed_limit_connectivity(seed: int) -> None:
    w, tree = random_world(60, seed)
    e = tree.edge_array()
    rng = np.random.default_rng(seed)
    pick = e[rng.choice(e.shape[0], 6, replace=False)]
    attract = pick[np.unique(pick[:, 0], return_index=True)[1]]
    floor = min(P.r_collision, pdist(w.positions).min())
    assert floor == P.r_collision  # placements keep r_repulsion apart, so the floor is r_collision
    prev = w.positions.copy()
    for t in range(400):
        w.tick(attract if t < 250 else None)
        x = w.positions
        assert pdist(x).min() >= floor
        assert np.hypot(*w.velocities.T).max() <= P.v_max * (1 + 1e-12)
        assert np.array_equal(x, prev + w.velocities * P.dt)  # x + v * dt, bit for bit
        assert (edge_lengths(x, e) <= P.R_range).all()
        # The Verlet list is complete: every pair within r_repulsion is a candidate.
        cand = w._pairs.pcat.reshape(2, -1).T
        have = set(map(tuple, cand.tolist()))
        iu, ju = np.triu_indices(w.n, 1)
        close = pdist(x) < P.r_repulsion
        assert set(zip(iu[close].tolist(), ju[close].tolist(), strict=True)) <= have
        prev = x.copy()


def test_safety_filter_engages_in_the_world_and_keeps_range() -> None:
    # Two robots pulled hard in opposite directions along a path: edges hit R_range and hold.
    n = 6
    pos = np.stack((np.arange(n) * 2.2, np.zeros(n)), axis=1)
    w = World(P, pos, [(i, i + 1) for i in range(n - 1)])
    far = np.array([[0, 5], [5, 0]])  # not edges: pure attraction across the path
    engaged = 0
    for _ in range(100):
        w.tick(far)
        engaged += w.last_slowed > 0
        assert (edge_lengths(w.positions, w.edges) <= P.R_range).all()
    # Robots 0 and 5 are drawn toward each other; the path must fold, not break.
    assert np.hypot(*(w.positions[0] - w.positions[5])) < 11.0


def test_world_with_one_robot_and_with_isolated_robots() -> None:
    w = World(P, np.zeros((1, 2)), np.zeros((0, 2), dtype=int))
    w.tick()
    assert np.array_equal(w.positions, np.zeros((1, 2)))
    # A forest: robot 2 has no edge (the world accepts any simple graph).
    w = World(P, np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]]), [[0, 1]])
    for _ in range(100):
        w.tick()
    assert abs(edge_lengths(w.positions, w.edges)[0] - P.R_mission) < 1e-3
    assert np.array_equal(w.positions[2], [5.0, 5.0])


# ---------------------------------------------------------------------------- violations, input
def test_connectivity_violation_on_forced_bad_state_and_bad_set_edges() -> None:
    w = World(P, np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]]), [[0, 1], [1, 2]])
    with pytest.raises(ConnectivityViolation, match="edge"):
        w.set_edges([[0, 2], [0, 1]])  # 3 m > R_range
    assert w.edges.tolist() == [[0, 1], [1, 2]]  # unchanged
    with pytest.raises(ValueError, match="read-only"):
        w.positions[2, 0] = 9.0
    w._pos[2, 0] = 9.0  # someone forces a broken state behind the world's back
    with pytest.raises(ConnectivityViolation, match="check"):
        w.check()
    assert isinstance(ConnectivityViolation("x"), AssertionError)
    broken = w.positions.copy()
    # The filter's precondition fails: the broken edge cannot be repaired by standing still.
    with pytest.raises(ConnectivityViolation, match=re.escape("precondition failed")) as err:
        w.tick(np.array([[2, 0]]))
    assert "robots [1, 2]" in str(err.value)
    assert same_bits(w.positions, broken) and w.ticks == 0  # the failing tick moved nothing


def test_world_input_validation() -> None:
    two = np.array([[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="R_range"):
        World(P, np.array([[0.0, 0.0], [3.0, 0.0]]), [[0, 1]])
    with pytest.raises(ValueError, match=re.escape("duplicate edge [0, 1]")):
        World(P, two, [[0, 1], [1, 0]])
    three = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match=re.escape("duplicate edge [1, 2]")):
        World(P, three, [[2, 1], [0, 1], [1, 2], [0, 2]])
    with pytest.raises(ValueError, match="itself"):
        World(P, two, [[1, 1]])
    with pytest.raises(ValueError, match="outside"):
        World(P, two, [[0, 2]])
    with pytest.raises(ValueError, match="integer"):
        World(P, two, [[0.0, 1.0]])
    with pytest.raises(ValueError, match="same point"):
        World(P, np.zeros((2, 2)), [[0, 1]])
    with pytest.raises(ValueError, match="shape"):
        World(P, np.zeros((2, 3)), [[0, 1]])
    with pytest.raises(TypeError, match="WorldParams"):
        World({}, two, [[0, 1]])  # type: ignore[arg-type]
    w = World(P, two, [[0, 1]])
    with pytest.raises(ValueError, match="attract_pairs"):
        w.tick(np.array([[0, 5]]))
    with pytest.raises(ValueError, match="attract_pairs"):
        w.tick(np.array([0, 1]))
    with pytest.raises(ValueError, match="R_range"):
        w.set_positions([[0.0, 0.0], [4.0, 0.0]])
    w.set_positions([[0.0, 0.0], [2.0, 0.0]])
    assert w.positions[1, 0] == 2.0


# ---------------------------------------------------------------------------- placement
@pytest.mark.parametrize("n", [1, 2, 15, 80])
def test_random_connected_positions(n: int) -> None:
    pos = random_connected_positions(n, np.random.default_rng(n), P)
    assert pos.shape == (n, 2) and pos.dtype == np.float64
    for i in range(1, n):
        assert np.hypot(*(pos[:i] - pos[i]).T).min() <= P.R_mission
    if n > 1:
        assert pdist(pos).min() >= P.r_repulsion
        iu, ju = np.triu_indices(n, 1)
        close = pdist(pos) <= P.R_mission
        g = nx.Graph(list(zip(iu[close].tolist(), ju[close].tolist(), strict=True)))
        g.add_nodes_from(range(n))
        assert nx.is_connected(g)


def test_placement_is_seeded() -> None:
    a = random_connected_positions(40, np.random.default_rng(7), P)
    b = random_connected_positions(40, np.random.default_rng(7), P)
    c = random_connected_positions(40, np.random.default_rng(8), P)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    ta = random_spanning_tree(a, P.R_mission, np.random.default_rng(1))
    tb = random_spanning_tree(a, P.R_mission, np.random.default_rng(1))
    assert ta == tb
    assert any(
        random_spanning_tree(a, P.R_mission, np.random.default_rng(s)) != ta for s in range(2, 5)
    )
    t = broom(6, 9)
    ra = realise_tree(t, np.random.default_rng(3), P)
    assert np.array_equal(ra, realise_tree(t, np.random.default_rng(3), P))
    assert not np.array_equal(ra, realise_tree(t, np.random.default_rng(4), P))


def test_random_connected_positions_errors() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="could not place"):
        random_connected_positions(300, rng, P, min_separation=1.4, max_tries=20)
    with pytest.raises(ValueError, match="min_separation"):
        random_connected_positions(5, rng, P, min_separation=0.1)  # below r_collision
    with pytest.raises(ValueError, match="n must"):
        random_connected_positions(0, rng, P)
    with pytest.raises(ValueError, match="Generator"):
        random_connected_positions(5, np.random.RandomState(0), P)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", range(4))
def test_random_spanning_tree_is_a_spanning_tree_of_the_disk_graph(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 50
    pos = random_connected_positions(n, rng, P)
    radius = P.R_range if seed % 2 else P.R_mission
    t = random_spanning_tree(pos, radius, rng)
    assert t.n == n and len(t.edges()) == n - 1
    disk = nx.Graph()
    disk.add_nodes_from(range(n))
    disk.add_edges_from(
        (i, j) for i in range(n) for j in range(i + 1, n) if np.hypot(*(pos[i] - pos[j])) <= radius
    )
    assert all(disk.has_edge(u, v) for u, v in t.edges())
    assert nx.is_tree(t.to_networkx())


@pytest.mark.parametrize(
    ("pos", "radius", "n_trees"),
    [
        # K4 minus the edge 2-3: 8 spanning trees.
        (np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.8], [0.5, -0.8]]), 1.2, 8),
        # K4 (unit square, diagonals 1.414 < 1.5): 16 spanning trees.
        (np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), 1.5, 16),
    ],
)
def test_wilson_is_uniform(pos: np.ndarray, radius: float, n_trees: int) -> None:
    g = nx.Graph()
    g.add_edges_from(
        (i, j) for i in range(4) for j in range(i + 1, 4) if np.hypot(*(pos[i] - pos[j])) <= radius
    )
    all_trees = {frozenset(tuple(sorted(e)) for e in t.edges()) for t in nx.SpanningTreeIterator(g)}
    assert len(all_trees) == n_trees
    rng = np.random.default_rng(2024)
    samples = 200 * n_trees
    counts = Counter(
        frozenset(random_spanning_tree(pos, radius, rng).edges()) for _ in range(samples)
    )
    assert set(counts) == all_trees
    # Chi-square against the uniform distribution (fixed seed, so the outcome is deterministic).
    assert chisquare([counts[t] for t in all_trees]).pvalue > 1e-3


def test_random_spanning_tree_errors() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="disconnected"):
        random_spanning_tree(np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]]), 1.5, rng)
    with pytest.raises(ValueError, match="radius"):
        random_spanning_tree(np.zeros((3, 2)), 0.0, rng)
    assert random_spanning_tree(np.zeros((1, 2)), 1.0, rng) == Tree(1, [])


def _check_realised(tree: Tree, pos: np.ndarray, sep: float = P.r_collision) -> None:
    assert pos.shape == (tree.n, 2)
    e = tree.edge_array()
    if tree.n > 1:
        assert (edge_lengths(pos, e) <= P.R_mission).all()
        d = pos[e[:, 0]] - pos[e[:, 1]]
        assert (np.hypot(d[:, 0], d[:, 1]) <= P.R_mission).all()
        assert pdist(pos).min() >= sep
    World(P, pos, e)  # a valid initial state


@pytest.mark.parametrize(
    "tree",
    [
        Tree(1, []),
        Tree.path(2),
        Tree.path(40),
        Tree.star(15),
        Tree.star(60),
        Tree.star(100),
        caterpillar(8, 3),
        broom(5, 25),
        binary_tree(63),
        binary_tree(255),
    ],
    ids=lambda t: f"n{t.n}-maxdeg{int(t.degrees().max()) if t.n > 1 else 0}",
)
def test_realise_tree_shapes(tree: Tree) -> None:
    _check_realised(tree, realise_tree(tree, np.random.default_rng(tree.n), P))


@FAST
@given(trees(min_n=2, max_n=60), st.integers(0, 2**32 - 1))
def test_realise_tree_any_tree(tree: Tree, seed: int) -> None:
    _check_realised(tree, realise_tree(tree, np.random.default_rng(seed), P))


def test_realise_tree_capacity_rule_and_errors() -> None:
    rng = np.random.default_rng(0)
    s, R = P.r_collision, P.R_mission
    cap = 4 * R * (R + s) / s**2  # 168 with the defaults
    assert math.floor(cap) == 168
    with pytest.raises(ValueError, match="cannot be realised: node 0 has degree 169"):
        realise_tree(Tree.star(170), rng, P)
    with pytest.raises(ValueError, match="cannot be realised"):
        realise_tree(Tree.star(20), rng, P, min_separation=1.4)  # 4*1.5*2.9/1.96 = 8.9 < 19
    with pytest.raises(ValueError, match="could not realise"):
        realise_tree(Tree.star(150), rng, P, max_restarts=1)  # below the bound, too crowded
    with pytest.raises(ValueError, match="Tree"):
        realise_tree([(0, 1)], rng, P)  # type: ignore[arg-type]
    pos = realise_tree(Tree.star(9), rng, P, min_separation=0.6)
    assert pdist(pos).min() >= 0.6


# ---------------------------------------------------------------------------- lockstep scenarios
# A scripted run that exercises everything a tick depends on: attraction sets that change (with
# tree and non-tree pairs, a duplicate row, None and empty), set_edges with a few edge swaps,
# with a whole new tree, and with the same edge set reordered and flipped. Several worlds are
# driven with the same inputs and compared bit for bit after every tick.
SWAP_RADIUS = P.R_range - 0.2


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-for-bit equality of two float arrays (stricter than ``np.array_equal``: -0.0 != 0.0)."""
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def _side(n: int, edges: np.ndarray, start: int, cut: int) -> np.ndarray:
    """Nodes reachable from ``start`` without edge row ``cut`` (a boolean mask)."""
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(np.delete(edges, cut, axis=0).tolist())
    mask = np.zeros(n, dtype=bool)
    mask[list(nx.node_connected_component(g, start))] = True
    return mask


def swap_edges(pos: np.ndarray, edges: np.ndarray, rng: np.random.Generator, k: int) -> np.ndarray:
    """Up to ``k`` edge swaps (row replaced in place) keeping a spanning tree of short edges."""
    e = edges.copy()
    for _ in range(k):
        for _try in range(20):
            r = int(rng.integers(e.shape[0]))
            side = _side(pos.shape[0], e, int(e[r, 0]), r)
            a = int(rng.choice(np.flatnonzero(side)))
            other = np.flatnonzero(~side)
            ok = other[np.hypot(*(pos[other] - pos[a]).T) <= SWAP_RADIUS]
            if ok.size:
                b = int(rng.choice(ok))
                e[r] = (a, b) if rng.random() < 0.5 else (b, a)
                break
    return e


def attraction_set(n: int, edges: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
    m = int(rng.integers(0, max(2, n // 5)))
    if m == 0 or rng.random() < 0.1:
        return None if rng.random() < 0.5 else np.zeros((0, 2), dtype=np.int64)
    rows = edges[rng.choice(edges.shape[0], size=min(m, edges.shape[0]), replace=False)]
    flip = rng.random(rows.shape[0]) < 0.5
    rows = np.where(flip[:, None], rows[:, ::-1], rows)
    extra = rng.integers(0, n, size=(max(1, m // 4), 2))
    rows = np.concatenate((rows, extra[extra[:, 0] != extra[:, 1]]))
    if rng.random() < 0.3:
        rows = np.concatenate((rows, rows[:1]))  # a duplicate row
    return rows.astype(np.int64)


def scenario_start(kind: str, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    if kind in ("random", "forest"):
        pos = random_connected_positions(n, rng, P)
        tree = random_spanning_tree(pos, P.R_mission, rng)
        if kind == "forest":  # a few edges dropped: some robots have no edge at all
            e = np.array(tree.edge_array(), dtype=np.int64)
            leaves = np.flatnonzero(tree.degrees() == 1)[:3]
            keep = ~np.isin(e, leaves).any(axis=1)
            return pos, e[keep]
    else:
        tree = Tree.star(n) if kind == "star" else caterpillar(max(2, n // 6), 5)
        pos = realise_tree(tree, rng, P)
    return pos, np.array(tree.edge_array(), dtype=np.int64)


def run_lockstep(
    worlds: list[World],
    edges: np.ndarray,
    rng: np.random.Generator,
    ticks: int,
    oracle_every: int = 0,
) -> tuple[np.ndarray, Counter]:
    """Drive ``worlds`` with the same scripted inputs; assert they agree bit for bit every tick.

    With ``oracle_every``, also check the first world against the oracles at every tick
    (:func:`check_against_oracles`; the command's robot-by-robot oracle every
    ``oracle_every``-th tick). Returns the edge array in use at the end and counts of what the
    run exercised (ticks in which the filter slowed someone, repulsion was active, a tether was
    pulled).
    """
    n = worlds[0].n
    att = None
    seen: Counter = Counter()
    for t in range(ticks):
        if t % 23 == 0:
            att = attraction_set(n, edges, rng)
        if t % 37 == 11:
            r = rng.random()
            pos = np.array(worlds[0].positions)
            if r < 0.6:
                edges = swap_edges(pos, edges, rng, int(rng.integers(1, 4)))
            elif r < 0.8:
                edges = np.array(random_spanning_tree(pos, SWAP_RADIUS, rng).edge_array())
            else:
                edges = edges[rng.permutation(edges.shape[0])][:, ::-1].copy()  # same set
            for w in worlds:
                w.set_edges(edges)
        before = np.array(worlds[0].positions)
        if oracle_every:
            expect = check_against_oracles(worlds[0], att, edges, t % oracle_every == 0)
        for w in worlds:
            w.tick(att)
        if oracle_every:
            v, new, slowed = expect
            assert same_bits(worlds[0].velocities, v.view(np.float64).reshape(n, 2)), f"tick {t}"
            assert same_bits(worlds[0].positions, new.view(np.float64).reshape(n, 2)), f"tick {t}"
            assert worlds[0].last_slowed == slowed, f"tick {t}"
        for w in worlds[1:]:
            assert same_bits(w.positions, worlds[0].positions), f"tick {t}"
            assert same_bits(w.velocities, worlds[0].velocities), f"tick {t}"
            assert w.last_slowed == worlds[0].last_slowed
        seen["slowed"] += worlds[0].last_slowed > 0
        seen["repulsion"] += n > 1 and pdist(before).min() < P.r_repulsion
        if att is not None and len(att) and edges.size:
            d = edge_lengths(before, att)
            on_edge = np.isin(att[:, 0] * n + att[:, 1], edges[:, 0] * n + edges[:, 1]) | np.isin(
                att[:, 1] * n + att[:, 0], edges[:, 0] * n + edges[:, 1]
            )
            seen["tether"] += bool((on_edge & (d > P.R_transfer)).any())
    return edges, seen


@pytest.mark.parametrize("how", ["deepcopy", "copy", "pickle"])
def test_copies_keep_moving_like_the_original(how: str) -> None:
    # The reported bug: a copy's public positions froze (its views were copied as arrays).
    w = World(P, [[0, 0], [2, 0]], [[0, 1]])
    dup = {"deepcopy": copy.deepcopy, "copy": copy.copy, "pickle": pickle_round_trip}[how]
    w2 = dup(w)
    for _ in range(50):
        w2.tick()
    assert w2.positions[1, 0] < 1.8  # it moved toward R_mission
    assert np.array_equal(w.positions, [[0, 0], [2, 0]])  # the original did not move
    # Mid-run copies continue exactly as the original, with everything a tick depends on.
    rng = np.random.default_rng(7)
    pos, edges = scenario_start("random", 40, rng)
    w = World(P, pos, edges)
    edges, _ = run_lockstep([w], edges, rng, 60)
    w2 = dup(w)
    assert not np.shares_memory(w2.positions, w.positions)
    before = w2.positions.copy()
    run_lockstep([w, w2], edges, rng, 120)
    assert not np.array_equal(w2.positions, before)
    att = attraction_set(40, edges, rng)
    w3 = dup(w2)
    assert w.advance(80, att) == w3.advance(80, att) == 80  # and as many ticks in one call
    assert same_bits(w3.positions, w.positions) and w3.ticks == w.ticks
    with pytest.raises(ValueError, match="read-only"):
        w2.positions[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        w2.edges[0, 0] = 1


def pickle_round_trip(w: World) -> World:
    return pickle.loads(pickle.dumps(w))


# ---------------------------------------------------------------------------- oracles
def check_against_oracles(
    w: World, att: np.ndarray | None, edges: np.ndarray, command_too: bool
) -> tuple[np.ndarray, np.ndarray, int]:
    """Check what ``w``'s next tick will use, and return what the tick must then produce.

    If ``command_too``, the command is checked against the robot-by-robot oracle (to rounding)
    and the candidate list for completeness (every pair within ``r_repulsion``). The safety
    filter oracle, given the world's own command and candidate pairs, gives the filtered
    velocities, the next positions and the slowed count, which the tick must reproduce exactly
    (the filter only halves or zeroes moves and measures with the same elementwise operations).
    """
    pos = np.array(w.positions)
    cmd = w.command(att)  # rebuilds the candidate list if due, as the tick would
    pcat = w._pairs.pcat
    if command_too:
        want = oracle.command(P, pos, edges, att)
        np.testing.assert_allclose(cmd, want, rtol=0, atol=CMD_ATOL)
        c = pcat.size // 2
        listed = {tuple(sorted(x)) for x in zip(pcat[:c].tolist(), pcat[c:].tolist(), strict=True)}
        assert set(oracle.close_pairs(pos, P.r_repulsion)) <= listed
    z = pos.view(np.complex128)[:, 0]
    ecat = np.ascontiguousarray(np.asarray(edges, dtype=np.intp).reshape(-1, 2).T).reshape(-1)
    v = np.ascontiguousarray(cmd).view(np.complex128)[:, 0]
    return oracle.safety_filter(z, v, ecat, P.R_range, P.dt, pcat, P.r_collision, MAX_HALVINGS)


# (kind, n, seed, ticks, oracle_every): the command's oracle is slow at large n.
ORACLE_CASES = [
    ("random", 15, 1, 300, 1),
    ("random", 60, 2, 300, 1),
    ("star", 15, 4, 200, 1),
    ("star", 40, 7, 200, 1),  # hub of degree 39: long reduction groups
    ("caterpillar", 60, 5, 300, 1),
    ("forest", 60, 8, 300, 1),  # isolated robots: the bincount path
    ("random", 250, 6, 200, 10),
    ("random", 1000, 3, 300, 50),
]


@pytest.mark.parametrize(("kind", "n", "seed", "ticks", "every"), ORACLE_CASES)
def test_world_ticks_match_the_oracles(kind: str, n: int, seed: int, ticks: int, every: int):
    rng = np.random.default_rng(seed)
    pos, edges = scenario_start(kind, n, rng)
    w = World(P, pos, edges)
    _, seen = run_lockstep([w], edges, rng, ticks, oracle_every=every)
    assert w.ticks == ticks
    if n >= 60 and kind != "forest":  # it exercised the filter, repulsion and tethers
        assert min(seen["slowed"], seen["repulsion"], seen["tether"]) > 0, seen


@st.composite
def edge_sets(draw: st.DrawFn) -> tuple[int, np.ndarray]:
    """A tree or a forest (some edges dropped), edges in random order and orientation."""
    tree = draw(trees(min_n=1, max_n=40))
    e = np.array(tree.edge_array(), dtype=np.int64).reshape(-1, 2)
    if e.shape[0]:
        keep = draw(st.lists(st.booleans(), min_size=e.shape[0], max_size=e.shape[0]))
        if draw(st.booleans()):
            e = e[np.array(keep)]
        perm = draw(st.permutations(range(e.shape[0])))
        flips = draw(st.lists(st.booleans(), min_size=len(perm), max_size=len(perm)))
        flip = np.array(flips, dtype=bool)
        e = e[list(perm)]
        e[flip] = e[flip][:, ::-1]
    return tree.n, e


@FAST
@given(edge_sets(), st.integers(0, 2**32 - 1))
def test_controller_tables_match_the_oracle(case, seed: int) -> None:
    # Integer work and constants: exact.
    n, edges = case
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.8, 0.8, size=(n, 2))  # every pair within R_range: any edge set fits
    w = World(P, pos, np.zeros((0, 2), dtype=np.int64))
    w.set_edges(edges)
    want = oracle.half_edge_tables(n, edges)
    t = w._tables
    assert np.array_equal(t.ecat, np.ascontiguousarray(edges.T).reshape(-1))
    for name in ("hkey", "hc", "hcat", "twin", "gbounds"):
        assert np.array_equal(getattr(t, name), want[name]), name
    # Attraction tables: tether gains and floors, and the pairs off the tree.
    if n >= 2:
        att = rng.integers(0, n, size=(int(rng.integers(1, 8)), 2))
        att = att[att[:, 0] != att[:, 1]]
        if edges.shape[0]:
            att = np.concatenate((att, edges[: int(rng.integers(0, edges.shape[0] + 1))]))
        a = w._set_attraction(att)
        want = oracle.attraction_tables(P, n, edges, att)
        for name in ("ha", "pull"):
            assert np.array_equal(getattr(a, name), want[name]), name
        for name in ("kt", "floor"):
            assert same_bits(getattr(a, name), want[name]), name


@FAST
@given(stretched_states(), st.integers(0, 2**32 - 1), st.integers(0, MAX_HALVINGS))
def test_filter_matches_the_plain_oracle(state, seed: int, max_halvings: int) -> None:
    # Exact: the filter's decisions are comparisons of the same lengths, its changes halvings.
    tree, pos, vel, dt = state
    e = tree.edge_array()
    if not (edge_lengths(pos, e) <= P.R_range).all():
        return  # outside the precondition (see test_safety_filter_keeps_edges_and_is_local)
    rng = np.random.default_rng(seed)
    vel = np.clip(vel, -3.0, 3.0)  # world-like speeds, so that pairs matter
    z = pos.view(np.complex128)[:, 0]
    ecat = np.ascontiguousarray(e.T).reshape(-1)
    n = tree.n
    pairs = rng.integers(0, n, size=(int(rng.integers(0, 3 * n)), 2))
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    pcat = np.ascontiguousarray(pairs.T).reshape(-1)
    r_min = float(rng.choice([0.0, 0.25, 1.0]))
    v, s = safety_filter(
        pos, vel, e, P.R_range, dt, pairs=pairs, r_min=r_min, max_halvings=max_halvings
    )
    want_v, want_new, want_s = oracle.safety_filter(
        z, vel.copy().view(np.complex128)[:, 0], ecat, P.R_range, dt, pcat, r_min, max_halvings
    )
    assert s == want_s
    assert same_bits(v, want_v.view(np.float64).reshape(n, 2))
    assert same_bits(pos + v * dt, want_new.view(np.float64).reshape(n, 2))


@pytest.mark.parametrize("attract", [None, [[3, 2]], [[1, 0], [3, 2]]])
def test_a_bearing_tie_is_ordered_by_index_and_matches_the_oracle(attract) -> None:
    # Robots 1 and 2 on one ray from hub 0: equal bearings. The law leaves their order open; the
    # kernel's stable sort keeps index order, the oracle's tie_break=1 (the other order differs).
    # With a tether 1 -> 0 and a pull 3 -> 2 too, where given.
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.5], [-1.2, -0.4]])
    edges = np.array([[0, 1], [0, 2], [0, 3], [0, 4]])
    att = None if attract is None else np.array(attract)
    w = World(P, pos, edges)
    got = w.command(att)
    gaps = [np.abs(got - oracle.command(P, pos, edges, att, tie_break=t)).max() for t in (1, -1)]
    assert gaps[0] <= CMD_ATOL < gaps[1]
    twin = World(P, pos, edges)
    for _ in range(30):
        w.tick(att)
        twin.tick(att)
        assert same_bits(w.positions, twin.positions)  # deterministic through the tie
    d = w.positions[[1, 2]] - w.positions[0]
    assert np.arctan2(d[0, 1], d[0, 0]) != np.arctan2(d[1, 1], d[1, 0])  # the spread broke it


def test_world_has_one_physics() -> None:
    two = np.array([[0.0, 0.0], [1.0, 0.0]])
    for option in ("physics", "backend"):
        with pytest.raises(TypeError, match=option):
            World(P, two, [[0, 1]], **{option: "fused"})  # type: ignore[arg-type]


def test_trajectory_does_not_depend_on_edge_order_or_orientation() -> None:
    rng = np.random.default_rng(11)
    pos, edges = scenario_start("random", 60, rng)
    shuffled = edges[rng.permutation(edges.shape[0])]
    flip = rng.random(edges.shape[0]) < 0.5
    shuffled[flip] = shuffled[flip][:, ::-1]
    a = World(P, pos, edges)
    b = World(P, pos, shuffled)
    att = attraction_set(60, edges, rng)
    for _ in range(150):
        a.tick(att)
        b.tick(att)
    assert same_bits(a.positions, b.positions) and a.last_slowed == b.last_slowed


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 60), st.integers(0, 10**6))
def test_spanning_tree_csr_is_scipys(n: int, seed: int) -> None:
    # random_spanning_tree indexes the disk graph's CSR arrays; they must be scipy's tocsr()
    # arrays entry for entry, or the same seed would grow another tree.
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order

    from swarm_env.world.placement import _graph

    rng = np.random.default_rng(seed)
    pairs = rng.integers(0, n, (int(rng.integers(0, 4 * n)), 2))
    pairs = np.unique(np.sort(pairs[pairs[:, 0] != pairs[:, 1]], axis=1), axis=0)
    rng.shuffle(pairs)
    a = np.concatenate((pairs[:, 0], pairs[:, 1]))
    b = np.concatenate((pairs[:, 1], pairs[:, 0]))
    ref = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(n, n)).tocsr()
    indptr, indices, reached = _graph(np.ascontiguousarray(pairs, dtype=np.intp).reshape(-1, 2), n)
    assert indptr.tolist() == ref.indptr.tolist()
    assert indices.tolist() == ref.indices.tolist()
    want = np.zeros(n, dtype=bool)
    want[breadth_first_order(ref, 0, directed=False, return_predecessors=False)] = True
    assert np.array_equal(reached, want)


@settings(max_examples=100, deadline=None)
@given(st.integers(2, 30), st.integers(0, 10**6), st.booleans())
def test_distinct_positions_check_agrees_with_numpy_unique(n: int, seed: int, grid: bool) -> None:
    from swarm_env.world.world import _require_distinct

    rng = np.random.default_rng(seed)
    pos = rng.integers(-3, 4, (n, 2)).astype(float) if grid else rng.normal(size=(n, 2))
    clash = np.unique(pos, axis=0).shape[0] < n
    if clash:
        with pytest.raises(ValueError, match="same point"):
            _require_distinct(pos)
    else:
        _require_distinct(pos)


# ---------------------------------------------------------------------------- advance
@pytest.mark.parametrize("seed", range(4))
def test_guarantees_hold_at_every_tick(seed: int) -> None:
    """Edges within R_range, speeds within v_max, no pair closer than min(r_collision, start),
    with random attraction changing every tick (robots driven together and edges long)."""
    n = 15
    rng = np.random.default_rng(100 + seed)
    pos = random_connected_positions(n, rng, P)
    w = World(P, pos, random_spanning_tree(pos, P.R_range, rng).edge_array())
    # pdist's sqrt(dx^2 + dy^2) may differ from the world's hypot in the last bit.
    floor = min(P.r_collision, pdist(w.positions).min()) * (1 - 1e-12)
    close = 0
    for _ in range(300):
        m = int(rng.integers(0, 4))
        att = np.array([rng.choice(n, 2, replace=False) for _ in range(m)]).reshape(-1, 2)
        w.tick(att if m else None)
        assert edge_lengths(w.positions, w.edges).max() <= P.R_range
        assert np.hypot(*w.velocities.T).max() <= P.v_max * (1 + 1e-12)
        assert pdist(w.positions).min() >= floor
        close += pdist(w.positions).min() < P.r_repulsion
    assert close > 0  # robots were driven inside each other's repulsion radius


def test_a_stretched_edge_is_filtered_inside_the_tick() -> None:
    # Robot 1 sits at R_range from robot 0 and is pulled away by an attraction to robot 2.
    r = P.R_range * (1 - 1e-12)
    pos = np.array([[0.0, 0.0], [r, 0.0], [r + 1.8, 0.0], [-1.4, 0.0], [r + 1.0, 1.2]])
    edges = np.array([[0, 1], [1, 4], [4, 2], [0, 3]])
    att = np.array([[1, 2], [0, 3]])  # 1 pulled away from 0 (no tree edge); 0 tethered to 3
    w = World(P, pos, edges)
    v, new, slowed = check_against_oracles(w, att, edges, True)
    w.tick(att)
    assert w.last_slowed == slowed > 0
    assert same_bits(w.velocities, v.view(np.float64).reshape(-1, 2))
    assert same_bits(w.positions, new.view(np.float64).reshape(-1, 2))
    assert edge_lengths(w.positions, edges).max() <= P.R_range


@pytest.mark.parametrize("n", [5, 60, 300])
def test_one_advance_is_its_ticks_one_by_one(n: int) -> None:
    # However the ticks are split into calls: pair rebuilds happen between calls, the filter
    # and the collision guard inside, and the trajectory is the same bit for bit.
    rng = np.random.default_rng(n)
    pos, edges = scenario_start("random", n, rng)
    att = attraction_set(n, edges, rng)
    worlds = [World(P, pos, edges) for _ in range(3)]
    for _ in range(150):
        worlds[0].tick(att)
    assert worlds[1].advance(150, att) == 150
    ran = 0
    while ran < 150:
        ran += worlds[2].advance(min(int(rng.integers(1, 40)), 150 - ran), att)
    for w in worlds[1:]:
        assert same_bits(w.positions, worlds[0].positions) and w.ticks == 150
        assert same_bits(w.velocities, worlds[0].velocities)
        assert w.last_slowed == worlds[0].last_slowed
        assert w._pairs.builds == worlds[0]._pairs.builds > 1


def test_advance_stops_after_the_tick_a_watched_group_becomes_ready() -> None:
    """A leaf transfer's pull: robot 3 is drawn to robot 2; the group is ready once the new link
    3-2 is within the limit. advance stops at the first tick where the scheduler's test holds."""
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [0.0, 1.5]])
    edges = np.array([[0, 1], [1, 2], [0, 3]])
    att = np.array([[3, 2], [2, 0]])
    watch = np.array([[3, 2]], dtype=np.int64)
    owner = np.zeros(1, dtype=np.int64)
    limit2 = 1.2**2
    w = World(P, pos, edges)
    k = w.advance(10_000, att, watch, owner, 1, limit2)
    probe = World(P, pos, edges)
    first = 0
    while True:
        probe.tick(att)
        first += 1
        d = probe.positions[3] - probe.positions[2]
        if d @ d <= limit2:
            break
    assert k == first == w.ticks and 1 < first < 10_000
    assert same_bits(w.positions, probe.positions)
    assert w.advance(5, att, watch, owner, 1, limit2) == 1  # still ready: one tick, then stop


def test_advance_validates_its_arguments() -> None:
    w, _ = random_world(5, 0)
    with pytest.raises(ValueError, match="max_ticks must be >= 0"):
        w.advance(-1)
    with pytest.raises(ValueError, match="watch must be"):
        w.advance(1, None, np.zeros((2, 3), np.int64), np.zeros(2, np.int64), 1, 1.0)
    assert w.advance(0) == 0 and w.ticks == 0


def test_env_runs_a_steps_ticks_in_few_world_calls(monkeypatch) -> None:
    from swarm_env.topology_v2 import parallel_env

    calls, ticks = [0], [0]
    advance = World.advance

    def counted(self, *args):
        k = advance(self, *args)
        calls[0] += 1
        ticks[0] += k
        return k

    monkeypatch.setattr(World, "advance", counted)
    env = parallel_env(n_robots=15, max_steps=40)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(40):
        masks = np.stack([obs[a]["action_mask"] for a in env.agents])
        act = [int(rng.choice(np.flatnonzero(m))) for m in masks]
        obs, *_ = env.step(dict(zip(env.agents, act, strict=True)))
    assert ticks[0] == 40 * env.config.ticks_per_step
    assert calls[0] < ticks[0]  # several ticks per call on average
