"""The scheduler's attraction rows: who is drawn to whom while an operation is pending."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import trees

from swarm_env.env.actions import LT, SL, SLT, ActionCodec, L
from swarm_env.env.scheduler import Scheduler
from swarm_env.topology.tree import Tree


@st.composite
def request(draw: st.DrawFn, tree: Tree) -> tuple[int, int, int, int]:
    """A legal ``(code, j, x, y)`` of the action space's subset (SL keeps one branch)."""
    deg = tree.degrees()
    choices = []
    for j in range(tree.n):
        nj = tree.neighbors(j)
        if deg[j] >= 2:
            choices += [(L, j, x, -1) for x in nj]
            choices += [(SLT, j, x, y) for x in nj for y in nj if x != y and deg[x] >= 2]
            choices += [(LT, j, x, y) for x in nj for y in nj if x != y and deg[x] == 1]
        if deg[j] >= 3:
            choices += [(SL, j, x, y) for x in nj for y in nj if x != y]
    return draw(st.sampled_from(choices))


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_movers_are_drawn_to_their_new_partner_and_j_k_to_each_other(data) -> None:
    tree = data.draw(trees(3, 40))
    code, j, x, y = data.draw(request(tree))
    op = ActionCodec.make_operation(code, j, x, y)
    op.check(tree)
    sched = Scheduler(tree.n, timeout_ticks=5, commit_length=1.0)
    sched.reset(tree)
    ok = sched.submit(*(np.array([v]) for v in (j, code, x, max(y, 0))))
    assert ok.tolist() == [True]
    k = op.k
    movers = sorted({a if b == k else b for a, b in op.added_edges(tree)})
    rows = sched.attract_pairs()
    assert sorted(map(tuple, rows.tolist())) == sorted([(p, k) for p in movers] + [(k, j), (j, k)])
    # Every involved robot is drawn somewhere, and nobody else.
    assert set(rows[:, 0].tolist()) == set(op.involved(tree))


def test_disjoint_operations_each_contribute_their_own_rows() -> None:
    # Two leafizations on a path 0-1-2-3-4-5-6: L(1, 0) and L(5, 6) lock disjoint robots.
    tree = Tree.path(7)
    sched = Scheduler(7, timeout_ticks=1, commit_length=10.0)
    sched.reset(tree)
    ok = sched.submit(np.array([1, 5]), np.array([L, L]), np.array([0, 6]), np.array([0, 0]))
    assert ok.tolist() == [True, True]
    rows = sorted(map(tuple, sched.attract_pairs().tolist()))
    assert rows == sorted([(2, 0), (0, 1), (1, 0), (4, 6), (6, 5), (5, 6)])


class _StillWorld:
    """A world whose robots never move (``advance`` runs every tick it may), for the
    scheduler's timing: ``stops`` records each call's ``max_ticks``."""

    def __init__(self, positions: np.ndarray) -> None:
        self.positions = positions
        self.stops: list[int] = []
        self.edges: list[np.ndarray] = []

    def advance(self, max_ticks, attract, watch, owner, n_groups, limit2) -> int:
        self.stops.append(max_ticks)
        return max_ticks

    def set_edges(self, edges: np.ndarray) -> None:
        self.edges.append(edges.copy())


def test_run_stops_where_an_operation_is_due_and_aborts_it() -> None:
    tree = Tree(4, [(0, 1), (1, 2), (0, 3)])
    s = Scheduler(4, timeout_ticks=7, commit_length=1.0)
    s.reset(tree)
    assert s.submit(np.array([1]), np.array([LT]), np.array([2]), np.array([0])).tolist() == [True]
    assert s.locked.tolist() == [True, True, True, False]
    far = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0]])  # (2, 0) stays 2 m long
    world = _StillWorld(far)
    assert s.run(world, 5) == ([], []) and world.stops == [5] and s.pending
    commits, aborts = s.run(world, 5)
    assert world.stops == [5, 2, 3]  # stopped at the timeout tick, 7 ticks after acceptance
    assert commits == [] and aborts == [ActionCodec.make_operation(LT, 1, 2, 0)]
    assert not s.locked.any() and s.pending == [] and s.attract_pairs().shape == (0, 2)
    assert s.tree == tree and world.edges == []


def test_run_commits_ready_operations_as_operation_apply_does() -> None:
    tree = Tree.path(7)
    s = Scheduler(7, timeout_ticks=50, commit_length=10.0)  # every edge is short enough
    s.reset(tree)
    reqs = ([1, 5], [L, LT], [0, 6], [0, 4])  # L(1, 0) and LT(6, 5, 4) on disjoint robots
    assert s.submit(*map(np.array, reqs)).all()
    world = _StillWorld(np.c_[np.arange(7.0), np.zeros(7)])
    commits, aborts = s.run(world, 5)
    want = [ActionCodec.make_operation(c, j, x, y) for j, c, x, y in zip(*reqs, strict=True)]
    assert commits == want and aborts == [] and world.stops == [5]
    assert s.tree == want[1].apply(want[0].apply(tree))
    assert Tree(7, world.edges[-1].tolist()) == s.tree and np.array_equal(world.edges[-1], s.edges)
    assert Tree(7, s.arrays.edges.tolist()) == s.tree and not s.locked.any()


def test_commit_check_kernel_matches_the_oracle() -> None:
    # Exact: the same squared lengths compared with the same limit (integer decisions).
    from oracles.env_scheduler import commit_check

    from swarm_env.env.scheduler import _check

    rng = np.random.default_rng(0)
    seen = np.zeros(3, int)
    for _ in range(200):
        n = int(rng.integers(3, 40))
        pos = rng.uniform(-3, 3, (n, 2))
        q = int(rng.integers(1, 30))
        added = rng.integers(0, n, (q, 2))
        owner = np.sort(rng.integers(0, max(1, q // 2), q))
        p = int(owner.max()) + 1
        start = rng.integers(0, 10, p)
        tick = int(rng.integers(0, 20))
        d = pos[added[:, 0]] - pos[added[:, 1]]
        # Limits exactly at some edge's squared length test the <= boundary.
        limit2 = float((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])[rng.integers(q)])
        state = np.empty(p, np.int64)
        got = _check(pos, added, owner, start, tick, 12, limit2, state)
        want, want_state = commit_check(pos, added, owner, start, tick, 12, limit2)
        assert got == want
        np.testing.assert_array_equal(state, want_state)
        seen += np.bincount(want_state, minlength=3)
    assert (seen > 50).all()  # kept, ready and due operations occur: the comparison bites


def test_row_keeping_kernel_matches_the_oracle() -> None:
    from oracles.env_scheduler import keep_rows

    from swarm_env.env.scheduler import _keep_rows

    rng = np.random.default_rng(1)
    for _ in range(300):
        p = int(rng.integers(1, 12))
        r = int(rng.integers(0, 40))
        owner = np.sort(rng.integers(0, p, r)).astype(np.int64)
        rows = rng.integers(0, 50, (r, 2)).astype(np.int64)
        state = rng.integers(0, 3, p).astype(np.int64)
        got, want = _keep_rows(state, rows, owner), keep_rows(state, rows, owner)
        for x, y in zip(got, want, strict=True):
            assert x.dtype == np.int64
            np.testing.assert_array_equal(x, y)
        assert got[0].shape == (int((state[owner] == 0).sum()), 2)
