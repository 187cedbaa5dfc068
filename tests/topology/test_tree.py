"""Tests of swarm_env.topology.tree.Tree: validation, queries against networkx, value semantics."""

from __future__ import annotations

import copy
import doctest
import pickle

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import decode_prufer, trees

from swarm_env.topology import tree as tree_module
from swarm_env.topology.errors import InvalidNodeError, InvalidTreeError
from swarm_env.topology.tree import Tree

SETTINGS = settings(max_examples=60, deadline=None)


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("n", "edges", "match"),
    [
        (0, [], r"n must be >= 1, got n = 0"),
        (-3, [], r"n must be >= 1, got n = -3"),
        (2.0, [(0, 1)], r"n must be an integer"),
        (True, [], r"n must be an integer"),
        ("3", [], r"n must be an integer"),
        (3, [(0, 1)], r"wrong edge count: got 1 edges for 3 nodes, a tree needs 2"),
        (4, [(0, 1), (2, 3)], r"disconnected: node 2 is not connected to node 0"),
        (
            3,
            [(0, 1), (1, 2), (2, 0)],
            r"wrong edge count: got 3 edges.*edge \(2, 0\) closes a cycle",
        ),
        (4, [(0, 1), (1, 2), (2, 0)], r"cycle: edge \(2, 0\) closes a cycle"),
        (4, [(0, 1), (1, 2), (2, 0)], r"disconnected \(node 3 is not connected to node 0\)"),
        (3, [(0, 1), (2, 2)], r"self-loop: edge \(2, 2\)"),
        (3, [(0, 1), (0, 1)], r"duplicate edge: \(0, 1\) repeats edge \(0, 1\)"),
        (3, [(0, 1), (1, 0)], r"duplicate edge: \(1, 0\) repeats edge \(0, 1\)"),
        (3, [(0, 1), (1, 3)], r"label out of range: node 3 in edge \(1, 3\)"),
        (3, [(0, 1), (-1, 2)], r"label out of range: node -1 in edge \(-1, 2\)"),
        (3, [(0, 1), (1, 2.0)], r"non-integer label in edge \(1, 2\.0\)"),
        (3, [(0, 1), (1, "2")], r"non-integer label in edge \(1, '2'\)"),
        (3, [(0, 1), (1, True)], r"non-integer label in edge \(1, True\)"),
        (3, [(0, 1), (1, 2, 0)], r"edge \(1, 2, 0\) is not a pair"),
        (3, [(0, 1), 2], r"edge 2 is not a pair"),
    ],
)
def test_invalid_tree_names_the_fault(n, edges, match):
    with pytest.raises(InvalidTreeError, match=match):
        Tree(n, edges)


def test_invalid_tree_error_is_value_error():
    assert issubclass(InvalidTreeError, ValueError)
    assert issubclass(InvalidNodeError, IndexError) and issubclass(InvalidNodeError, ValueError)


def test_numpy_inputs_accepted_and_normalised():
    t = Tree(np.int64(4), np.array([[1, 0], [1, 2], [3, 2]], dtype=np.int32))
    assert t == Tree(4, [(0, 1), (1, 2), (2, 3)])
    assert all(type(x) is int for nb in t.adjacency for x in nb)
    assert type(t.n) is int
    with pytest.raises(InvalidTreeError, match="non-integer label"):
        Tree(2, np.array([[0.0, 1.0]]))


def test_single_node_tree():
    t = Tree(1, [])
    assert t.n == 1 and t.edges() == ()
    assert t.edge_array().shape == (0, 2) and t.edge_array().dtype == np.int64
    assert t.degrees().tolist() == [0]
    assert not t.is_leaf(0)
    assert t.neighbors(0) == ()
    assert t.path_between(0, 0) == [0]
    assert nx.utils.graphs_equal(t.to_networkx(), nx.empty_graph(1))


# ---------------------------------------------------------------------------- networkx interop
@SETTINGS
@given(trees(min_n=1, max_n=200))
def test_networkx_round_trip(t):
    g = t.to_networkx()
    assert list(g.nodes) == list(range(t.n))
    assert nx.is_tree(g)
    assert Tree.from_networkx(g) == t
    assert Tree(t.n, t.edges()) == t


def test_from_networkx_matches_networkx_random_tree():
    g = nx.random_labeled_tree(50, seed=7)
    t = Tree.from_networkx(g)
    assert set(t.edges()) == {tuple(sorted(e)) for e in g.edges()}


@pytest.mark.parametrize(
    ("graph", "match"),
    [
        (nx.DiGraph([(0, 1)]), "directed"),
        (nx.Graph(), "no nodes"),
        (nx.path_graph([1, 2, 3]), r"exactly the integers 0\.\.2; offending node 3"),
        (nx.path_graph(["a", "b"]), r"offending node 'a'"),
        (nx.path_graph([0.0, 1.0]), r"offending node 0\.0"),
        (nx.cycle_graph(4), r"wrong edge count"),
        (nx.empty_graph(3), r"disconnected"),
        (nx.Graph([(0, 0), (0, 1)]), r"self-loop"),
        (nx.MultiGraph([(0, 1), (0, 1)]), r"duplicate edge"),
    ],
)
def test_from_networkx_rejects(graph, match):
    with pytest.raises(InvalidTreeError, match=match):
        Tree.from_networkx(graph)


# ---------------------------------------------------------------------------- constructors
@pytest.mark.parametrize("n", [1, 2, 3, 10])
def test_path_and_star(n):
    assert Tree.path(n) == Tree(n, [(i, i + 1) for i in range(n - 1)])
    assert nx.utils.graphs_equal(Tree.path(n).to_networkx(), nx.path_graph(n))
    for c in range(n):
        assert Tree.star(n, c) == Tree(n, [(c, i) for i in range(n) if i != c])
    assert Tree.star(n) == Tree.star(n, center=0)


def test_path_and_star_reject_bad_arguments():
    with pytest.raises(InvalidTreeError, match="n must be >= 1"):
        Tree.path(0)
    with pytest.raises(InvalidTreeError, match="n must be >= 1"):
        Tree.star(0)
    with pytest.raises(InvalidTreeError, match=r"star center 5 is not in 0\.\.4"):
        Tree.star(5, center=5)
    with pytest.raises(InvalidTreeError, match="star center must be an integer"):
        Tree.star(5, center=1.0)


# ---------------------------------------------------------------------------- queries
@SETTINGS
@given(trees(min_n=1, max_n=200))
def test_queries_agree_with_networkx(t):
    g = t.to_networkx()
    edges = t.edges()
    assert len(edges) == t.n - 1
    assert list(edges) == sorted(edges)
    assert all(u < v for u, v in edges)
    assert set(edges) == {tuple(sorted(e)) for e in g.edges()}
    arr = t.edge_array()
    assert arr.dtype == np.int64 and arr.shape == (t.n - 1, 2)
    assert [tuple(r) for r in arr.tolist()] == list(edges)
    deg = t.degrees()
    assert deg.dtype == np.int64 and deg.tolist() == [g.degree(i) for i in range(t.n)]
    for i in range(t.n):
        assert t.neighbors(i) == tuple(sorted(g[i]))
        assert t.degree(i) == g.degree(i)
        assert t.is_leaf(i) == (g.degree(i) == 1)


def test_cached_arrays_are_read_only_and_shared():
    t = Tree(4, [(0, 1), (1, 2), (1, 3)])
    assert t.edge_array() is t.edge_array()
    assert t.degrees() is t.degrees()
    assert t.edges() is t.edges()
    with pytest.raises(ValueError, match="read-only"):
        t.edge_array()[0, 0] = 3
    with pytest.raises(ValueError, match="read-only"):
        t.degrees()[0] = 3


@SETTINGS
@given(st.data())
def test_branch_matches_networkx_component(data):
    t = data.draw(trees(min_n=2, max_n=200))
    g = t.to_networkx()
    for _ in range(4):
        u, v = data.draw(st.sampled_from(t.edges()))
        root, away = data.draw(st.sampled_from([(u, v), (v, u)]))
        h = g.copy()
        h.remove_edge(root, away)
        expected = frozenset(nx.node_connected_component(h, root))
        got = t.branch(root, away)
        assert isinstance(got, frozenset)
        assert got == expected
        assert got | t.branch(away, root) == frozenset(range(t.n))
        assert not got & t.branch(away, root)


@SETTINGS
@given(st.data())
def test_path_between_matches_networkx(data):
    t = data.draw(trees(min_n=1, max_n=200))
    g = t.to_networkx()
    for _ in range(4):
        a = data.draw(st.integers(0, t.n - 1))
        b = data.draw(st.integers(0, t.n - 1))
        assert t.path_between(a, b) == nx.shortest_path(g, a, b)


def test_branch_rejects_non_edge():
    t = Tree(4, [(0, 1), (1, 2), (2, 3)])
    with pytest.raises(InvalidTreeError, match=r"\(0, 2\) is not an edge of the tree"):
        t.branch(0, 2)
    with pytest.raises(InvalidTreeError, match=r"\(1, 1\) is not an edge"):
        t.branch(1, 1)
    with pytest.raises(InvalidNodeError, match=r"root 4 is out of range 0\.\.3"):
        t.branch(4, 3)
    with pytest.raises(InvalidNodeError, match=r"away_from -1 is out of range"):
        t.branch(0, -1)


@pytest.mark.parametrize(
    ("method", "args", "match"),
    [
        ("neighbors", (5,), r"node 5 is out of range 0\.\.4"),
        ("neighbors", (-1,), r"node -1 is out of range 0\.\.4"),
        ("degree", (1.0,), r"node 1\.0 is not an integer node label"),
        ("is_leaf", (True,), r"node True is not an integer node label"),
        ("has_edge", (0, 7), r"node 7 is out of range"),
        ("path_between", (0, 9), r"b 9 is out of range"),
        ("path_between", ("0", 1), r"a '0' is not an integer node label"),
    ],
)
def test_node_arguments_validated(method, args, match):
    t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    with pytest.raises(InvalidNodeError, match=match):
        getattr(t, method)(*args)


def test_numpy_node_arguments_accepted():
    t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    assert t.neighbors(np.int64(1)) == (0, 2, 3)
    assert t.degree(np.uint8(3)) == 2
    assert t.has_edge(np.int32(4), 3) and not t.has_edge(0, 4)


# ---------------------------------------------------------------------------- value semantics
@SETTINGS
@given(st.data())
def test_equality_and_hash_by_edge_set(data):
    t = data.draw(trees(min_n=2, max_n=60))
    edges = list(data.draw(st.permutations(t.edges())))
    flips = data.draw(st.lists(st.booleans(), min_size=len(edges), max_size=len(edges)))
    other = Tree(t.n, [(v, u) if f else (u, v) for (u, v), f in zip(edges, flips, strict=True)])
    assert other == t and hash(other) == hash(t)
    assert len({t, other}) == 1


def test_inequality():
    a = Tree(4, [(0, 1), (1, 2), (2, 3)])
    assert a != Tree(4, [(0, 1), (1, 2), (1, 3)])
    assert a != Tree.path(5)
    assert Tree(1, []) != Tree(2, [(0, 1)])
    assert a != a.edges()
    assert a.__eq__("tree") is NotImplemented


def test_immutable():
    t = Tree(3, [(0, 1), (1, 2)])
    with pytest.raises(AttributeError, match="immutable"):
        t.n = 4
    with pytest.raises(AttributeError, match="immutable"):
        t._adj = ()
    with pytest.raises(AttributeError, match="immutable"):
        del t._n
    with pytest.raises(AttributeError):
        t.extra = 1
    assert t == Tree(3, [(0, 1), (1, 2)])


def test_pickle_and_copy():
    t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    assert pickle.loads(pickle.dumps(t)) == t
    assert copy.copy(t) is t and copy.deepcopy(t) is t


def test_repr_round_trips():
    t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    assert repr(t) == "Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])"
    assert eval(repr(t)) == t


# ---------------------------------------------------------------------------- the strategy itself
def _prufer_input(n: int) -> st.SearchStrategy[tuple[int, list[int]]]:
    return st.tuples(st.just(n), st.lists(st.integers(0, n - 1), min_size=n - 2, max_size=n - 2))


@SETTINGS
@given(st.integers(2, 60).flatmap(_prufer_input))
def test_local_prufer_decoder_matches_networkx(n_seq):
    n, seq = n_seq
    expected = nx.from_prufer_sequence(seq) if n > 2 else nx.path_graph(2)
    assert Tree(n, decode_prufer(seq, n)) == Tree.from_networkx(expected)


def test_doctests():
    result = doctest.testmod(tree_module)
    assert result.attempted > 0 and result.failed == 0
