"""Tests of swarm_env.topology.shapes: the named structured trees and their degree facts."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from swarm_env.topology import SHAPES, Tree, binary, broom, caterpillar, make_shape, spider

SIZES = range(2, 61)


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_every_shape_is_a_spanning_tree_on_0_to_n_minus_1(name: str) -> None:
    for n in SIZES:
        t = make_shape(name, n)
        assert isinstance(t, Tree) and t.n == n
        g = t.to_networkx()
        assert sorted(g.nodes) == list(range(n)) and nx.is_tree(g), (name, n)
        assert t == SHAPES[name](n)  # the registry and the lookup agree


def test_the_shapes_differ_from_each_other() -> None:
    # At n = 12 no two of the four shapes coincide (a registry pointing twice at one would).
    trees = [make_shape(name, 12) for name in sorted(SHAPES)]
    assert len(set(trees)) == len(trees)


def test_caterpillar_is_a_spine_with_one_leaf_per_spine_node() -> None:
    for n in SIZES:
        t = caterpillar(n)
        spine = n // 2
        deg = t.degrees()
        # The leaves are exactly spine..n-1 (for n >= 4; n = 2, 3 is a one-node spine).
        if n >= 4:
            assert set(np.flatnonzero(deg == 1)) == set(range(spine, n)), n
        # Removing the leaves leaves the path 0..spine-1.
        g = t.to_networkx()
        g.remove_nodes_from(range(spine, n))
        assert sorted(g.edges) == [(i, i + 1) for i in range(spine - 1)], n
        # Every spine node holds one leaf, node 0 a second one when n is odd.
        legs = [sum(1 for v in t.neighbors(i) if v >= spine) for i in range(spine)]
        assert legs == [1 + (n % 2 if i == 0 else 0) for i in range(spine)], n
        if n >= 6:
            assert deg.max() == 3


def test_broom_handle_and_bristles() -> None:
    for n in SIZES:
        t = broom(n)
        h = n // 2
        deg = t.degrees()
        assert deg[h - 1] == (n - 1 if h == 1 else n - h + 1), n
        # The handle's interior is degree 2, its free end a leaf, the bristles leaves.
        assert all(deg[i] == 2 for i in range(1, h - 1)), n
        if h >= 2:
            assert deg[0] == 1
        assert all(deg[j] == 1 for j in range(h, n)), n
        assert t.path_between(0, h - 1) == list(range(h))


def test_binary_is_heap_ordered_with_max_degree_three() -> None:
    for n in SIZES:
        t = binary(n)
        deg = t.degrees()
        # Node 1 gets its second child at n = 5; before that the tree is a path or a 3-star.
        assert deg.max() == (3 if n >= 5 else min(2, n - 1)), n
        if n >= 3:
            assert deg[0] == 2  # the root has two children, every other node at most three
        for i in range(1, n):
            assert t.has_edge((i - 1) // 2, i)
    # Depth floor(log2(n)): a complete-ish tree, not a path.
    assert max(len(binary(60).path_between(0, v)) for v in range(60)) - 1 == 5


@pytest.mark.parametrize("legs", [1, 2, 3, 4, 7])
def test_spider_centre_degree_and_near_equal_legs(legs: int) -> None:
    for n in SIZES:
        t = spider(n, legs=legs)
        assert t.degree(0) == min(legs, n - 1), (n, legs)
        # Cutting the centre leaves one path per leg; their lengths differ by at most one.
        g = t.to_networkx()
        g.remove_node(0)
        parts = [len(c) for c in nx.connected_components(g)]
        assert sum(parts) == n - 1 and max(parts) - min(parts) <= 1, (n, legs)
        assert all(t.degrees()[v] <= 2 for v in range(1, n))
    assert spider(10).degree(0) == 3  # the default is three legs
    assert spider(8, legs=3).edges() == ((0, 1), (0, 4), (0, 6), (1, 2), (2, 3), (4, 5), (6, 7))


def test_errors() -> None:
    with pytest.raises(ValueError, match=r"unknown shape 'star'.*broom.*caterpillar"):
        make_shape("star", 10)
    for f in (caterpillar, broom, binary, spider):
        with pytest.raises(ValueError, match="n = 1"):
            f(1)
        with pytest.raises(ValueError, match="n = -3"):
            f(-3)
        with pytest.raises(TypeError, match="n must be an integer"):
            f(5.0)
        with pytest.raises(TypeError, match="bool"):
            f(True)
    with pytest.raises(ValueError, match="n = 0"):
        make_shape("broom", 0)
    with pytest.raises(ValueError, match="legs = 0"):
        spider(10, legs=0)
    with pytest.raises(TypeError, match="legs must be an integer"):
        spider(10, legs="3")
    assert caterpillar(np.int64(9)) == caterpillar(9)  # numpy integers are integers
