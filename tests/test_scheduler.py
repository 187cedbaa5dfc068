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
    ok = sched.submit(tree, *(np.array([v]) for v in (j, code, x, max(y, 0))))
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
    ok = sched.submit(tree, np.array([1, 5]), np.array([L, L]), np.array([0, 6]), np.array([0, 0]))
    assert ok.tolist() == [True, True]
    rows = sorted(map(tuple, sched.attract_pairs().tolist()))
    assert rows == sorted([(2, 0), (0, 1), (1, 0), (4, 6), (6, 5), (5, 6)])
