"""Tests of the four local operations: tree invariance, edge bookkeeping, preconditions, values."""

from __future__ import annotations

import dataclasses
import doctest

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import ALL_OPERATION_TYPES, legal_operation, tree_and_legal_operation, trees

from swarm_env.topology import operations as operations_module
from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.tree import Tree

SETTINGS = settings(max_examples=80, deadline=None)

# 0 - 1 - 3 - 4
#     |
#     2
T5 = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])


# ---------------------------------------------------------------------------- legal operations
@pytest.mark.parametrize("kind", ALL_OPERATION_TYPES, ids=lambda c: c.__name__)
@SETTINGS
@given(data=st.data())
def test_legal_operation_yields_spanning_tree_with_exact_bookkeeping(kind, data):
    t, op = data.draw(tree_and_legal_operation(max_n=200, kinds=(kind,)))
    before_edges = t.edges()
    op.check(t)
    new = op.apply(t)

    assert t.edges() == before_edges  # the input is untouched
    assert new.n == t.n
    g = new.to_networkx()
    assert nx.is_tree(g) and set(g.nodes) == set(range(t.n))
    rebuilt = Tree(new.n, new.edges())  # full validation of the trusted result
    assert rebuilt == new and hash(rebuilt) == hash(new)
    assert rebuilt.adjacency == new.adjacency
    assert all(type(x) is int for nb in new.adjacency for x in nb)

    old_set, new_set = set(t.edges()), set(new.edges())
    assert op.removed_edges(t) == old_set - new_set
    assert op.added_edges(t) == new_set - old_set
    assert op.removed_edges(t) and op.added_edges(t)
    changed = {i for i in range(t.n) if t.neighbors(i) != new.neighbors(i)}
    assert op.involved(t) == changed
    assert op.initiator == op.j and op.j in changed


@SETTINGS
@given(tree_and_legal_operation(kinds=(Leafization,)))
def test_leafization_semantics(case):
    t, op = case
    new = op.apply(t)
    j, k = op.j, op.k
    assert new.neighbors(j) == (k,)
    moved = set(t.neighbors(j)) - {k}
    assert moved <= set(new.neighbors(k))
    assert op.involved(t) == {j, k} | moved


@SETTINGS
@given(tree_and_legal_operation(kinds=(LeafTransfer,)))
def test_leaf_transfer_semantics(case):
    t, op = case
    new = op.apply(t)
    assert new.neighbors(op.l) == (op.k,)
    assert op.removed_edges(t) == {tuple(sorted((op.l, op.j)))}
    assert op.added_edges(t) == {tuple(sorted((op.l, op.k)))}
    assert op.involved(t) == {op.l, op.j, op.k}


@SETTINGS
@given(tree_and_legal_operation(kinds=(SuperLeafization,)))
def test_super_leafization_semantics(case):
    t, op = case
    new = op.apply(t)
    j, k, keep = op.j, op.k, set(op.keep)
    assert set(new.neighbors(j)) == keep | {k}
    moved = set(t.neighbors(j)) - keep - {k}
    assert moved and moved <= set(new.neighbors(k))
    # S_j = j plus the kept branches is untouched and now hangs from k alone.
    s_j = {j}.union(*(t.branch(x, j) for x in keep))
    assert new.branch(j, k) == s_j
    assert op.involved(t) == {j, k} | moved


@SETTINGS
@given(tree_and_legal_operation(kinds=(SuperLeafTransfer,)))
def test_super_leaf_transfer_moves_the_whole_branch(case):
    t, op = case
    new = op.apply(t)
    assert new.branch(op.l, op.k) == t.branch(op.l, op.j)
    assert set(new.neighbors(op.l)) == set(t.neighbors(op.l)) - {op.j} | {op.k}
    assert op.involved(t) == {op.l, op.j, op.k}


@SETTINGS
@given(tree_and_legal_operation(kinds=(Leafization,)))
def test_empty_keep_is_leafization(case):
    t, op = case
    sl = SuperLeafization(op.j, op.k, ())
    assert sl.apply(t) == op.apply(t)
    assert sl.removed_edges(t) == op.removed_edges(t)
    assert sl.added_edges(t) == op.added_edges(t)
    assert sl.involved(t) == op.involved(t)


@SETTINGS
@given(tree_and_legal_operation(kinds=(LeafTransfer,)))
def test_super_leaf_transfer_of_a_leaf_is_leaf_transfer(case):
    t, op = case
    slt = SuperLeafTransfer(op.l, op.j, op.k)
    assert slt.apply(t) == op.apply(t)
    assert slt.involved(t) == op.involved(t)


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_chains_of_operations_stay_trees(data):
    t = data.draw(trees(min_n=3, max_n=80))
    for _ in range(15):
        op = data.draw(legal_operation(t))
        t = op.apply(t)
        assert Tree(t.n, t.edges()) == t


# ---------------------------------------------------------------------------- an independent oracle
_PRECONDITIONS = {
    Leafization: lambda op, g: g.has_edge(op.j, op.k) and g.degree(op.j) > 1,
    LeafTransfer: lambda op, g: (
        g.degree(op.l) == 1 and g.has_edge(op.l, op.j) and op.k != op.l and g.has_edge(op.j, op.k)
    ),
    SuperLeafization: lambda op, g: (
        set(op.keep) <= set(g[op.j])
        and g.has_edge(op.j, op.k)
        and op.k not in op.keep
        and len(set(g[op.j]) - set(op.keep)) >= 2
    ),
    SuperLeafTransfer: lambda op, g: (
        g.has_edge(op.l, op.j) and op.k != op.l and g.has_edge(op.j, op.k)
    ),
}


def _legal(op: Operation, g: nx.Graph) -> bool:
    """The paper's preconditions, restated independently on a networkx graph."""
    n = g.number_of_nodes()
    nodes = [getattr(op, f) for f in ("l", "j", "k") if hasattr(op, f)]
    nodes += list(getattr(op, "keep", ()))
    return all(0 <= x < n for x in nodes) and _PRECONDITIONS[type(op)](op, g)


_BUILDERS = {
    Leafization: lambda j, node: Leafization(j, node()),
    LeafTransfer: lambda j, node: LeafTransfer(node(), j, node()),
    SuperLeafization: lambda j, node: SuperLeafization(
        j, node(), sorted({node() for _ in range(node() % 4 + 1)})
    ),
    SuperLeafTransfer: lambda j, node: SuperLeafTransfer(node(), j, node()),
}


@st.composite
def _any_operation(draw: st.DrawFn, t: Tree) -> Operation:
    """Operations whose arguments are often, but not always, neighbours of j (or in range)."""
    j = draw(st.integers(-1, t.n))
    near = list(t.neighbors(j)) if 0 <= j < t.n else []

    def node() -> int:
        if near and draw(st.booleans()):
            return draw(st.sampled_from(near))
        return draw(st.integers(-1, t.n))

    return _BUILDERS[draw(st.sampled_from(ALL_OPERATION_TYPES))](j, node)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_check_accepts_exactly_the_legal_operations(data):
    t = data.draw(trees(min_n=1, max_n=30))
    op = data.draw(_any_operation(t))
    if _legal(op, t.to_networkx()):
        op.check(t)
        assert nx.is_tree(op.apply(t).to_networkx())
    else:
        for call in (op.check, op.apply, op.removed_edges, op.added_edges, op.involved):
            with pytest.raises(InvalidOperationError):
                call(t)


# ---------------------------------------------------------------------------- each precondition
# On T5 (0-1-3-4 with 2 on 1): each case violates exactly one precondition.
@pytest.mark.parametrize(
    ("op", "match"),
    [
        (Leafization(5, 1), r"node out of range: j = 5 is not in 0\.\.4"),
        (Leafization(1, -1), r"node out of range: k = -1"),
        (Leafization(1, 4), r"k = 4 is not a neighbour of j = 1"),
        (Leafization(1, 1), r"k = 1 is not a neighbour of j = 1"),
        (Leafization(0, 1), r"leafization needs deg\(j\) > 1, but j = 0 has degree 1"),
        (LeafTransfer(9, 1, 3), r"node out of range: l = 9"),
        (LeafTransfer(0, 1, 5), r"node out of range: k = 5"),
        (LeafTransfer(3, 1, 0), r"l = 3 is not a leaf \(degree 2\)"),
        (LeafTransfer(4, 1, 3), r"l = 4 is not adjacent to j = 1"),
        (LeafTransfer(0, 1, 0), r"k == l = 0"),
        (LeafTransfer(0, 1, 4), r"k = 4 is not a neighbour of j = 1"),
        (LeafTransfer(0, 1, 1), r"k = 1 is not a neighbour of j = 1"),
        (SuperLeafization(1, 3, (7,)), r"node out of range: keep node = 7"),
        (SuperLeafization(1, 3, (4,)), r"keep is not a subset of N_j: 4 is not a neighbour of j"),
        (SuperLeafization(1, 4, (0,)), r"k = 4 is not a neighbour of j = 1"),
        (SuperLeafization(1, 3, (3,)), r"k = 3 is in keep"),
        (
            SuperLeafization(1, 3, (0, 2)),
            r"j = 1 has 1 neighbour\(s\) outside keep; needs at least 2",
        ),
        (SuperLeafization(0, 1, ()), r"j = 0 has 1 neighbour\(s\) outside keep"),
        (SuperLeafTransfer(1, 5, 3), r"node out of range: j = 5"),
        (SuperLeafTransfer(4, 1, 3), r"l = 4 is not adjacent to j = 1"),
        (SuperLeafTransfer(3, 1, 3), r"k == l = 3"),
        (SuperLeafTransfer(3, 1, 4), r"k = 4 is not a neighbour of j = 1"),
    ],
    ids=repr,
)
def test_each_precondition_is_named(op, match):
    with pytest.raises(InvalidOperationError, match=match):
        op.check(T5)
    with pytest.raises(InvalidOperationError, match=match):
        op.apply(T5)


def test_each_type_enforces_its_own_definition():
    # SuperLeafTransfer may move the branch {3, 4}; LeafTransfer may not, since 3 is no leaf.
    assert SuperLeafTransfer(3, 1, 0).apply(T5) == Tree(5, [(0, 1), (0, 3), (1, 2), (3, 4)])
    with pytest.raises(InvalidOperationError, match="not a leaf"):
        LeafTransfer(3, 1, 0).apply(T5)


def test_no_operation_is_legal_on_two_nodes():
    t = Tree(2, [(0, 1)])
    for op in (
        Leafization(0, 1),
        LeafTransfer(0, 1, 0),
        SuperLeafization(0, 1),
        SuperLeafTransfer(0, 1, 0),
    ):
        with pytest.raises(InvalidOperationError):
            op.apply(t)


# ---------------------------------------------------------------------------- values
def test_operations_are_values():
    a, b = SuperLeafization(1, 3, [2, 0]), SuperLeafization(1, 3, (0, 2))
    assert a == b and hash(a) == hash(b) and a.keep == (0, 2)
    assert len({Leafization(1, 3), Leafization(1, 3), LeafTransfer(0, 1, 3)}) == 2
    assert Leafization(1, 3) != SuperLeafization(1, 3)
    assert LeafTransfer(0, 1, 3) != SuperLeafTransfer(0, 1, 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        Leafization(1, 3).j = 2
    with pytest.raises(TypeError):
        Operation()


def test_arguments_are_normalised_to_python_ints():
    op = LeafTransfer(np.int64(0), np.int32(1), np.uint8(3))
    assert (op.l, op.j, op.k) == (0, 1, 3)
    assert all(type(x) is int for x in (op.l, op.j, op.k))
    sl = SuperLeafization(np.int64(1), 3, np.array([2, 0]))
    assert sl.keep == (0, 2) and all(type(x) is int for x in sl.keep)
    assert SuperLeafization(1, 3, {2}).keep == (2,)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: Leafization(1.0, 3), r"j must be an integer node label, got 1\.0"),
        (lambda: Leafization(1, True), r"k must be an integer node label, got True"),
        (lambda: LeafTransfer("0", 1, 3), r"l must be an integer node label, got '0'"),
        (lambda: SuperLeafTransfer(0, 1, None), r"k must be an integer node label, got None"),
        (lambda: SuperLeafization(1, 3, 2), r"keep must be an iterable of node labels, got 2"),
        (lambda: SuperLeafization(1, 3, "02"), r"keep must be an iterable of node labels"),
        (lambda: SuperLeafization(1, 3, [0.5]), r"keep node must be an integer node label"),
        (lambda: SuperLeafization(1, 3, [0, 2, 0]), r"keep lists node 0 more than once"),
    ],
)
def test_bad_constructor_arguments(factory, match):
    with pytest.raises(InvalidOperationError, match=match):
        factory()


def test_initiator_is_j():
    assert Leafization(1, 3).initiator == 1
    assert LeafTransfer(0, 1, 3).initiator == 1
    assert SuperLeafization(1, 3, (0,)).initiator == 1
    assert SuperLeafTransfer(3, 1, 0).initiator == 1


def test_doctests():
    result = doctest.testmod(operations_module)
    assert result.attempted > 0 and result.failed == 0
