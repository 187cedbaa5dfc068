"""Tests of the constructive planner ``swarm_env.topology.prufer.plan``.

Every plan is replayed on the source with each operation's own ``check`` run on the tree it meets
before it is applied; the replay must end exactly on the target.
"""

from __future__ import annotations

import heapq
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import decode_prufer, trees

from swarm_env.topology import prufer as prufer_module
from swarm_env.topology.bounds import excess_degree, internal_nodes
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.prufer import plan, prufer_sequence
from swarm_env.topology.tree import Tree

SETTINGS = settings(max_examples=150, deadline=None)


@st.composite
def tree_pairs(draw: st.DrawFn, min_n: int = 1, max_n: int = 60) -> tuple[Tree, Tree]:
    n = draw(st.integers(min_n, max_n))
    return draw(trees(n, n)), draw(trees(n, n))


def replay(source: Tree, ops: list[Operation]) -> Tree:
    """Apply ``ops`` to ``source``, checking each one and that it really changes the tree."""
    t = source
    for op in ops:
        op.check(t)
        # The variant emitted must be the one the state calls for (its own check would accept
        # the general form too, so this is asserted separately).
        if isinstance(op, SuperLeafTransfer):
            assert t.degree(op.l) >= 2, f"{op} moves a lone leaf; LeafTransfer was due"
        if isinstance(op, SuperLeafization):
            assert op.keep, f"{op} keeps nothing; Leafization was due"
        new = op.apply(t)
        assert new != t, f"{op} is a no-op on {t}"
        t = new
    return t


def random_tree(n: int, rng: random.Random) -> Tree:
    return Tree(n, decode_prufer([rng.randrange(n) for _ in range(n - 2)], n))


# ---------------------------------------------------------------------------- reaching the target
@SETTINGS
@given(tree_pairs())
def test_plan_reaches_random_target(pair: tuple[Tree, Tree]) -> None:
    source, target = pair
    ops = plan(source, target)
    assert all(
        type(op) in (Leafization, LeafTransfer, SuperLeafization, SuperLeafTransfer) for op in ops
    )
    assert replay(source, ops) == target


@SETTINGS
@given(trees(min_n=1, max_n=60), st.data())
def test_plan_reaches_star_and_path(source: Tree, data: st.DataObject) -> None:
    n = source.n
    center = data.draw(st.integers(0, n - 1))
    star, path = Tree.star(n, center), Tree.path(n)
    to_star, to_path = plan(source, star), plan(source, path)
    assert replay(source, to_star) == star
    assert replay(source, to_path) == path
    # Any legal sequence respects the operation lower bounds, the planner's included.
    assert len(to_star) >= internal_nodes(source) - 1
    assert len(to_path) >= excess_degree(source)


@pytest.mark.parametrize("seed", [0, 1])
def test_plan_reaches_target_at_n_300(seed: int) -> None:
    rng = random.Random(seed)
    source, target = random_tree(300, rng), random_tree(300, rng)
    ops = plan(source, target)
    assert replay(source, ops) == target


def test_plan_handles_hub_and_long_path_sources() -> None:
    # Extremes of the construction: every step a big super-leafization (star to path) or a long
    # walk (path to a relabelled path).
    n = 40
    rng = random.Random(7)
    perm = list(range(n))
    rng.shuffle(perm)
    shuffled_path = Tree(n, list(zip(perm, perm[1:], strict=False)))
    for source, target in [
        (Tree.star(n, 5), Tree.path(n)),
        (Tree.path(n), Tree.star(n, n - 1)),
        (Tree.path(n), shuffled_path),
        (shuffled_path, Tree.star(n, 0)),
    ]:
        assert replay(source, plan(source, target)) == target


def removal_order(t: Tree) -> list[int]:
    """Leaves removed by the Prüfer construction of ``t``, smallest leaf first (heap-based)."""
    deg = [t.degree(i) for i in range(t.n)]
    heap = [i for i in range(t.n) if deg[i] == 1]
    heapq.heapify(heap)
    gone = [False] * t.n
    order = []
    for _ in range(t.n - 2):
        leaf = heapq.heappop(heap)
        order.append(leaf)
        gone[leaf] = True
        (p,) = (x for x in t.neighbors(leaf) if not gone[x])
        deg[p] -= 1
        if deg[p] == 1:
            heapq.heappush(heap, p)
    return order


@SETTINGS
@given(tree_pairs(min_n=3))
def test_operations_never_touch_placed_nodes(pair: tuple[Tree, Tree]) -> None:
    # The proof's invariant, observed from outside: steps follow the target's removal order, each
    # operation moves that step's node, and no already-placed node changes its links.
    source, target = pair
    order = removal_order(target)
    step = 0
    t = source
    for op in plan(source, target):
        mover = op.j if isinstance(op, Leafization | SuperLeafization) else op.l
        while order[step] != mover:
            step += 1  # raises IndexError if the mover is not a later step's node
        placed = set(order[:step])
        assert not op.involved(t) & placed, f"{op} touches placed nodes"
        if isinstance(op, SuperLeafization):
            assert set(op.keep) <= placed
        t = op.apply(t)
    assert t == target


# ---------------------------------------------------------------------------- empty plans
@SETTINGS
@given(trees(min_n=1, max_n=60))
def test_identity_plan_is_empty(t: Tree) -> None:
    assert plan(t, t) == []
    # The construction itself emits nothing when source == target, not only the early exit.
    assert prufer_module._construct(t, t) == []


def test_tiny_trees_need_no_operations() -> None:
    assert plan(Tree(1, []), Tree(1, [])) == []
    assert plan(Tree(2, [(0, 1)]), Tree(2, [(1, 0)])) == []


@SETTINGS
@given(tree_pairs(min_n=3))
def test_construction_ends_on_target_prufer_sequence(pair: tuple[Tree, Tree]) -> None:
    source, target = pair
    result = replay(source, prufer_module._construct(source, target))
    assert prufer_sequence(result) == prufer_sequence(target)


# ---------------------------------------------------------------------------- bad input
def test_plan_rejects_mismatched_sizes() -> None:
    with pytest.raises(ValueError, match=r"source has n = 4 nodes but target has n = 5"):
        plan(Tree.path(4), Tree.path(5))


def test_plan_rejects_non_trees() -> None:
    with pytest.raises(TypeError, match="expects two Trees"):
        plan(Tree.path(3), [(0, 1), (1, 2)])  # type: ignore[arg-type]
