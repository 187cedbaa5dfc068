"""``neighbor_slots`` and ``TreeArrays``: the compiled kernels against the oracles in
``tests/oracles/env_observations.py``, exactly.

The kernel must return the oracle's ``slots`` and ``back`` (values and dtype) on random trees,
with the exact ties the sort has to break the same way: equal bearings (collinear neighbours),
equal distances (neighbours on a circle at symmetric bearings), and both at once (coincident
neighbours, which integer grids produce). Exact equality: both sort the same floats, so there is
no rounding to tolerate.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import env_observations as oracle
from strategies import decode_prufer

from swarm_env.env.observations import TreeArrays, neighbor_slots
from swarm_env.topology.tree import Tree

VISIBILITIES = ("internal_first", "nearest")

# Exact offsets from a hub: a ray of equal bearings at distances 0.5, 1, 1.5, ... (multiples of
# 0.5 from an integer position subtract exactly) and twelve points at distance exactly 5 on
# symmetric bearings (3-4-5 triangles).
_RAYS = ((1, 0), (0, 1), (-1, 0), (1, 1), (2, -1))
_CIRCLE = tuple(
    (sx * a, sy * b) for a, b in ((3, 4), (4, 3)) for sx in (1, -1) for sy in (1, -1)
) + ((5, 0), (-5, 0), (0, 5), (0, -5))


@st.composite
def cases(draw: st.DrawFn) -> tuple[TreeArrays, np.ndarray]:
    """A random tree on 2..80 robots and positions of one of four kinds.

    Prüfer entries drawn from a small range make hubs (``hi = 0`` is a star), so robots with
    more than ``K`` neighbours are common.
    """
    n = draw(st.integers(2, 80))
    hi = draw(st.one_of(st.integers(0, 2), st.integers(0, n - 1)))
    seq = draw(st.lists(st.integers(0, hi), min_size=n - 2, max_size=n - 2))
    tree = Tree(n, decode_prufer(seq, n))
    kind = draw(st.sampled_from(["uniform", "grid", "int", "ties"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if kind == "uniform":
        pos = rng.uniform(-50.0, 50.0, (n, 2))
    elif kind in ("grid", "int"):
        # A small grid: many equal bearings and distances, and coincident robots.
        side = draw(st.integers(1, 6))
        pos = rng.integers(-side, side + 1, (n, 2))
        if kind == "grid":
            pos = pos.astype(np.float64)
    else:
        pos = rng.integers(-40, 41, (n, 2)).astype(np.float64)
        hub = int(np.argmax(tree.degrees()))
        for r, p in enumerate(tree.neighbors(hub)):
            if r % 3 == 2:
                off = np.array(_CIRCLE[(r // 3) % len(_CIRCLE)], np.float64)
            else:
                ray = _RAYS[(r // 3) % len(_RAYS)]
                off = 0.5 * (r % 3 + 1 + r // 15) * np.array(ray, np.float64)
            pos[p] = pos[hub] + off
    return TreeArrays.from_tree(tree), pos


def _assert_same(got: tuple[np.ndarray, np.ndarray], ref: tuple[np.ndarray, np.ndarray]) -> None:
    for g, r in zip(got, ref, strict=True):
        assert g.dtype == r.dtype == np.int64
        assert g.shape == r.shape
        assert np.array_equal(g, r)


@pytest.mark.parametrize("visibility", VISIBILITIES)
@pytest.mark.parametrize("K", [2, 3, 8])
@settings(max_examples=60, deadline=None)
@given(case=cases())
def test_kernel_slots_equal_the_oracle(case, K: int, visibility: str) -> None:
    arrays, pos = case
    ref = oracle.neighbor_slots(arrays, pos, K, visibility)
    _assert_same(neighbor_slots(arrays, pos, K, visibility), ref)


def _tied_hub() -> tuple[TreeArrays, np.ndarray]:
    """Hub 0 at the origin; 2 and 1 on the +x ray at distances 1 and 2 (1 has the child 6 at
    (3, 0)); 3, 5, 4 at distance 1 on bearings π/2, π, 3π/2; 7 coincides with 2."""
    edges = [(0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (1, 6), (0, 7)]
    pos = np.array([(0, 0), (2, 0), (1, 0), (0, 1), (0, -1), (-1, 0), (3, 0), (1, 0)], np.float64)
    return TreeArrays.from_tree(Tree(8, edges)), pos


# The hub's expected slots. Bearing ties go by distance; the full tie of 2 and 7 (same
# position) by edge order in "nearest" and among all-leaf candidates. With K = 3,
# "internal_first" shows the non-leaf 1 and the two nearest leaves by (distance, bearing);
# "nearest" the three nearest (distance 1: 2 and 7 at bearing 0 first, then 3).
_EXPECTED = {
    (8, "nearest"): [2, 7, 1, 3, 5, 4, 8, 8],
    (8, "internal_first"): [2, 7, 1, 3, 5, 4, 8, 8],
    (3, "nearest"): [2, 7, 3],
    (3, "internal_first"): [2, 7, 1],
}


@pytest.mark.parametrize(("K", "visibility"), list(_EXPECTED))
@pytest.mark.parametrize("impl", ["kernel", "oracle"])
def test_exact_ties_follow_the_rule(K: int, visibility: str, impl: str) -> None:
    arrays, pos = _tied_hub()
    slots_of = neighbor_slots if impl == "kernel" else oracle.neighbor_slots
    slots, back = slots_of(arrays, pos, K, visibility)
    assert slots[0].tolist() == _EXPECTED[K, visibility]
    # Robot 1 sees 6 at bearing 0 and the hub at π: the hub is in its slot 1.
    assert slots[1, :2].tolist() == [6, 0]
    if 1 in slots[0]:
        assert back[0, slots[0].tolist().index(1)] == 1
    # back is the inverse relation: where robot slots[i, k] sees i (K where i is hidden).
    N = arrays.n
    for i in range(N):
        for k in range(K):
            j = slots[i, k]
            if j == N:
                assert back[i, k] == K
            else:
                row = slots[j].tolist()
                assert back[i, k] == (row.index(i) if i in row else K)


@pytest.mark.parametrize("n", [1, 5])
def test_unknown_visibility_raises(n: int) -> None:
    tree = Tree(n, [(0, j) for j in range(1, n)])
    pos = np.zeros((n, 2))
    with pytest.raises(ValueError, match="visibility = 'bogus' is invalid"):
        neighbor_slots(TreeArrays.from_tree(tree), pos, 3, "bogus")


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 60), st.integers(0, 2**32 - 1))
def test_tree_arrays_equal_the_oracle(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    seq = rng.integers(0, n, max(0, n - 2)).tolist() if n > 2 else []
    edges = Tree(n, decode_prufer(seq, n)).edge_array() if n > 1 else np.zeros((0, 2), np.int64)
    edges = np.array(edges, np.int64)[rng.permutation(len(edges))]  # any edge order
    got = TreeArrays.from_edges(n, edges.copy())
    src, dst, deg, top = oracle.tree_arrays(n, edges)
    assert got.n == n and got.max_degree == top and type(got.max_degree) is int
    np.testing.assert_array_equal(got.edges, edges)
    for g, w in ((got.src, src), (got.dst, dst), (got.degrees, deg)):
        assert g.dtype == np.int64 and np.array_equal(g, w)
    # The CSR adjacency lists each robot's neighbours as Tree.adjacency does (ascending).
    adj = Tree(n, edges.tolist()).adjacency if n > 1 else ((),)
    rows = [got.nbrs[got.indptr[i] : got.indptr[i + 1]].tolist() for i in range(n)]
    assert rows == [list(a) for a in adj] and got.indptr[-1] == 2 * (n - 1)


def test_tree_arrays_keep_a_contiguous_edge_array_and_copy_others() -> None:
    edges = np.array([[0, 1], [1, 2]], np.int64)
    assert np.shares_memory(TreeArrays.from_edges(3, edges).edges, edges)
    strided = np.array([[0, 9, 1], [1, 9, 2]], np.int64)[:, ::2]
    got = TreeArrays.from_edges(3, strided)
    assert not np.shares_memory(got.edges, strided) and got.edges.flags.c_contiguous
    np.testing.assert_array_equal(got.edges, edges)
    assert got.degrees.tolist() == [1, 2, 1]


@pytest.mark.parametrize("bad", [[[0, 1], [1, -2]], [[0, 1], [1, 5]]])
def test_tree_arrays_of_bad_edges_name_the_edge(bad: list[list[int]]) -> None:
    u, v = bad[1]
    with pytest.raises(ValueError, match=rf"edge \({u}, {v}\) has a node outside 0\.\.2"):
        TreeArrays.from_edges(3, np.array(bad, np.int64))
