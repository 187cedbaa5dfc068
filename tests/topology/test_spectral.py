"""λ2 of trees and graphs against closed forms and ``numpy.linalg.eigvalsh``; inertia counts.

The compiled tree kernel is checked against the oracle in ``tests/oracles/topology_spectral.py``
(a dense ``eigvalsh`` of the Laplacian); its own error is about ``ε ‖L‖ / λ2`` relative, so
closed forms (exact to an ulp) check the small-λ2 end instead.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles.topology_spectral import inertia as expected_inertia
from oracles.topology_spectral import spectrum as eig
from strategies import caterpillar, trees

from swarm_env.topology import spectral
from swarm_env.topology.spectral import (
    algebraic_connectivity,
    algebraic_connectivity_of,
    path_lambda2,
    tree_laplacian_inertia,
)
from swarm_env.topology.tree import Tree

RTOL = 1e-9  # the contract against eigvalsh
RTOL_CLOSED = 1e-12  # against closed forms (the kernels reach a few 1e-14)


# ---------------------------------------------------------------------------- helpers
def spider(legs: list[int]) -> Tree:
    """A centre 0 with one path of each given length hanging from it."""
    edges, k = [], 1
    for length in legs:
        prev = 0
        for _ in range(length):
            edges.append((prev, k))
            prev, k = k, k + 1
    return Tree(k, edges)


def random_tree(n: int, seed: int) -> Tree:
    return Tree.from_networkx(nx.random_labeled_tree(n, seed=seed))


# ---------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("n", [2, 3, 4, 5, 7, 10, 64, 100])
def test_path_lambda2_matches_cosine_formula_and_eigvalsh(n: int) -> None:
    assert path_lambda2(n) == pytest.approx(2.0 * (1.0 - math.cos(math.pi / n)), rel=1e-12)
    assert path_lambda2(n) == pytest.approx(eig(Tree.path(n))[1], rel=1e-12)


def test_path_lambda2_small_cases_are_exact() -> None:
    assert path_lambda2(2) == 2.0
    assert path_lambda2(3) == 1.0


@pytest.mark.parametrize("bad", [1, 0, -3])
def test_path_lambda2_rejects_fewer_than_two_nodes(bad: int) -> None:
    with pytest.raises(ValueError, match="undefined for n < 2"):
        path_lambda2(bad)


@pytest.mark.parametrize("bad", [2.5, "3", True, None])
def test_path_lambda2_rejects_non_integers(bad: object) -> None:
    with pytest.raises(ValueError, match="integer"):
        path_lambda2(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("n", [2, 3, 4, 5, 10, 37, 250, 999, 1000, 2000])
def test_path_closed_form(n: int) -> None:
    got = algebraic_connectivity(Tree.path(n))
    assert isinstance(got, float)
    assert got == pytest.approx(path_lambda2(n), rel=RTOL_CLOSED, abs=0.0)


@pytest.mark.parametrize("n", [3, 4, 5, 10, 250, 1000, 2000])
def test_star_is_exactly_one(n: int) -> None:
    assert algebraic_connectivity(Tree.star(n, center=n // 2)) == 1.0


def test_two_nodes_is_exactly_two() -> None:
    assert algebraic_connectivity(Tree.path(2)) == 2.0


def test_kernel_reaches_lambda2_above_one_by_doubling_the_bracket() -> None:
    # n = 2 is answered by the public function directly; the kernel itself must find λ2 = 2 > 1
    # by moving its upper end outwards.
    e = np.array([[0, 1]], dtype=np.int64)
    got = spectral._lambda2_tree(2, e, spectral._RTOL, spectral.PIVMIN)
    assert got == pytest.approx(2.0, rel=RTOL_CLOSED)


# ---------------------------------------------------------------------------- random trees
@settings(max_examples=40, deadline=None)
@given(t=trees(min_n=2, max_n=300))
def test_random_trees_match_eigvalsh(t: Tree) -> None:
    assert algebraic_connectivity(t) == pytest.approx(eig(t)[1], rel=RTOL)


def test_networkx_random_trees_match_eigvalsh() -> None:
    rng = np.random.default_rng(20250611)
    for _ in range(25):
        t = random_tree(int(rng.integers(2, 301)), int(rng.integers(1 << 31)))
        assert algebraic_connectivity(t) == pytest.approx(eig(t)[1], rel=RTOL)


def test_large_random_tree_matches_eigvalsh() -> None:
    t = random_tree(700, 7)
    assert algebraic_connectivity(t) == pytest.approx(eig(t)[1], rel=RTOL)


@pytest.mark.parametrize(
    "t",
    [
        spider([3, 3, 3]),  # λ2 double
        spider([6, 6, 6, 6]),  # λ2 triple
        spider([1, 1, 1, 5]),
        spider([2, 2, 2, 2, 2, 2]),
        spider([20, 20, 20, 20, 20]),
        caterpillar(30, 3),  # deep and bushy: small λ2, many zero pivots at x = 1
        caterpillar(400, 1),
        Tree(4, [(0, 1), (1, 2), (1, 3)]),  # K_{1,3} with a relabelled centre
    ],
    ids=lambda t: f"n{t.n}",
)
def test_structured_trees_match_eigvalsh(t: Tree) -> None:
    want = eig(t)[1]
    assert algebraic_connectivity(t) == pytest.approx(want, rel=RTOL)


def test_relabelling_does_not_change_lambda2() -> None:
    t = random_tree(400, 11)
    perm = np.random.default_rng(5).permutation(t.n)
    u = Tree(t.n, [(int(perm[a]), int(perm[b])) for a, b in t.edges()])
    assert algebraic_connectivity(u) == pytest.approx(algebraic_connectivity(t), rel=1e-12)


# ---------------------------------------------------------------------------- inertia
@settings(max_examples=30, deadline=None)
@given(t=trees(min_n=1, max_n=120))
def test_inertia_at_zero_is_exact(t: Tree) -> None:
    # σ = 0: every leaf pivot is exactly zero, so the Jacobs–Trevisan rule cascades up the tree.
    assert tree_laplacian_inertia(t, 0.0) == (0, 1, t.n - 1)


@pytest.mark.parametrize("n", [2, 3, 4, 9, 50, 1000])
def test_star_inertia_at_its_eigenvalue_one(n: int) -> None:
    # Spectrum 0, 1 (n - 2 times), n: one leaf edge gets the 2, the others stay zero.
    assert tree_laplacian_inertia(Tree.star(n), 1.0) == (1, n - 2, 1)


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 8, 9, 30, 31, 32, 300])
def test_path_inertia_at_one(n: int) -> None:
    # 2 - 2cos(πj/n) < 1 iff j < n/3; equality iff 3j = n.
    below = sum(1 for j in range(n) if 3 * j < n)
    at = 1 if n % 3 == 0 else 0
    assert tree_laplacian_inertia(Tree.path(n), 1.0) == (
        below,
        at,
        n - below - at,
    )


@pytest.mark.parametrize(
    "legs",
    [
        [1, 1, 1],
        [1, 2, 3],
        [2, 1],  # the cut leg-2 top reaches the centre after the leaf has cut it
        [2, 2, 1, 1],
        [5, 2, 1],
        [2, 2, 2, 2],
        [3, 3, 1, 1, 1],
        [4, 5, 6],
        [1] * 12 + [7, 8],
    ],
)
def test_spider_inertia_at_one(legs: list[int]) -> None:
    # At σ = 1 every pivot along a leg is an integer, so the zero-pivot rule fires exactly
    # where the eigenvalue 1 lives.
    t = spider(legs)
    assert tree_laplacian_inertia(t, 1.0) == expected_inertia(t, 1.0, 1e-9)


def test_inertia_below_zero_and_on_one_node() -> None:
    assert tree_laplacian_inertia(Tree.path(5), -0.5) == (0, 0, 5)
    assert tree_laplacian_inertia(Tree(1, []), 0.0) == (0, 1, 0)
    assert tree_laplacian_inertia(Tree(1, []), 2.0) == (1, 0, 0)


@settings(max_examples=30, deadline=None)
@given(t=trees(min_n=2, max_n=150), data=st.data())
def test_inertia_within_rounding_at_any_shift(t: Tree, data: st.DataObject) -> None:
    # Shifts anywhere, eigenvalues themselves included: the count must be that of a shift within
    # a rounding-sized window (the count is exact only up to the backward error).
    ev = eig(t)
    x = data.draw(
        st.one_of(
            st.sampled_from(list(ev)),
            st.sampled_from([0.5, 1.0, 2.0, 3.0, 4.0, float(t.n)]),
            st.floats(0.0, float(ev[-1]) + 1.0),
        )
    )
    tol = 1e-9 * max(1.0, x)
    neg, zer, pos = tree_laplacian_inertia(t, x)
    assert neg + zer + pos == t.n
    assert np.count_nonzero(ev < x - tol) <= neg <= np.count_nonzero(ev < x + tol)
    assert np.count_nonzero(ev <= x - tol) <= neg + zer <= np.count_nonzero(ev <= x + tol)
    if np.all(np.abs(ev - x) > tol):
        assert (neg, zer, pos) == expected_inertia(t, x, tol)


@settings(max_examples=30, deadline=None)
@given(t=trees(min_n=3, max_n=100), k=st.integers(0, 99))
def test_tiny_pivot_branch_is_a_small_diagonal_perturbation(t: Tree, k: int) -> None:
    # A large pivmin makes pivots near zero (not exactly zero) take the Jacobs–Trevisan branch.
    # The count is then that of A(S) with its diagonal moved by less than pivmin, i.e. of a
    # shift within ~2 sqrt(x) pivmin: exactly what the window below allows.
    ev = eig(t)
    x = float(ev[k % t.n]) + 1e-12  # at an eigenvalue: some pivot is tiny
    pivmin = 1e-7
    tol = 2.0 * math.sqrt(x) * pivmin + 4.0 * pivmin**2 + 1e-9
    neg, zer, _ = tree_laplacian_inertia(t, x, pivmin=pivmin)
    assert np.count_nonzero(ev < x - tol) <= neg <= np.count_nonzero(ev < x + tol)
    assert np.count_nonzero(ev <= x - tol) <= neg + zer <= np.count_nonzero(ev <= x + tol)


# ---------------------------------------------------------------------------- tree errors
class _Fake:
    """A duck-typed tree with arbitrary (possibly invalid) edges."""

    def __init__(self, n: int, edges: list[tuple[int, int]]) -> None:
        self.n = n
        self._e = np.array(edges, dtype=np.int64).reshape(-1, 2)

    def edge_array(self) -> np.ndarray:
        return self._e


def test_one_node_is_undefined() -> None:
    with pytest.raises(ValueError, match="undefined"):
        algebraic_connectivity(Tree(1, []))


@pytest.mark.parametrize(
    ("fake", "msg"),
    [
        (_Fake(4, [(0, 1), (1, 2)]), "shape"),
        (_Fake(4, [(0, 1), (1, 2), (2, 4)]), "out of range"),
        (_Fake(4, [(0, 1), (1, 2), (2, -1)]), "out of range"),
        (_Fake(4, [(0, 1), (1, 2), (2, 0)]), "do not connect"),  # a cycle and node 3 alone
        (_Fake(5, [(0, 1), (1, 2), (2, 0), (0, 3)]), "do not connect"),
        (_Fake(400, [(0, 1), (1, 0)] + [(i, i + 1) for i in range(1, 398)]), "do not connect"),
    ],
)
def test_non_trees_are_refused(fake: _Fake, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        algebraic_connectivity(fake)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_inertia_rejects_non_finite_shift(bad: float) -> None:
    with pytest.raises(ValueError, match="finite"):
        tree_laplacian_inertia(Tree.path(4), bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan])
def test_inertia_rejects_bad_pivmin(bad: float) -> None:
    with pytest.raises(ValueError, match="pivmin"):
        tree_laplacian_inertia(Tree.path(4), 1.0, pivmin=bad)


# ---------------------------------------------------------------------------- general graphs
def graph_lambda2(w: np.ndarray) -> float:
    w = w.copy()
    np.fill_diagonal(w, 0.0)
    return float(np.linalg.eigvalsh(np.diag(w.sum(axis=1)) - w)[1])


def random_weighted_graph(n: int, p: float, rng: np.random.Generator) -> np.ndarray:
    upper = np.triu((rng.random((n, n)) < p) * rng.uniform(0.1, 3.0, (n, n)), k=1)
    return upper + upper.T


def connected(w: np.ndarray) -> bool:
    return nx.is_connected(nx.from_numpy_array(w > 0))


@pytest.mark.parametrize("method", ["auto", "dense", "sparse"])
def test_random_weighted_graphs_match_eigvalsh(method: str) -> None:
    rng = np.random.default_rng(17)
    checked = 0
    while checked < 20:
        n = int(rng.integers(3, 120))
        w = random_weighted_graph(n, float(rng.uniform(min(2.0 / n, 0.5), 0.7)), rng)
        if not connected(w):
            continue
        want = graph_lambda2(w)
        assert algebraic_connectivity_of(w, method=method) == pytest.approx(want, rel=RTOL)
        got = algebraic_connectivity_of(sp.csr_array(w), method=method)
        assert got == pytest.approx(want, rel=RTOL)
        checked += 1


def disk_graph(n: int, rng: np.random.Generator, degree: float = 8.0) -> np.ndarray:
    side = math.sqrt(n * math.pi / degree)
    while True:
        p = rng.uniform(0.0, side, (n, 2))
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        a = ((d <= 1.0) & (d > 0.0)).astype(np.float64)
        if connected(a):
            return a


@pytest.mark.parametrize("n", [15, 60, 400])
def test_disk_graphs_match_eigvalsh(n: int) -> None:
    # n = 400 sends both dense and sparse input to the sparse method under "auto".
    a = disk_graph(n, np.random.default_rng(n))
    want = graph_lambda2(a)
    for x in (a, sp.csr_array(a), sp.coo_matrix(a)):
        assert algebraic_connectivity_of(x) == pytest.approx(want, rel=RTOL)


@pytest.mark.parametrize("method", ["dense", "sparse"])
@pytest.mark.parametrize("n", [3, 5, 30])
def test_degenerate_spectra(method: str, n: int) -> None:
    complete = np.ones((n, n)) - np.eye(n)  # λ2 = n, n - 1 times
    assert algebraic_connectivity_of(sp.csr_array(complete), method=method) == pytest.approx(
        float(n), rel=RTOL
    )
    cycle = nx.to_numpy_array(nx.cycle_graph(n))  # λ2 = 2 - 2cos(2π/n), twice
    want = 2.0 - 2.0 * math.cos(2.0 * math.pi / n)
    assert algebraic_connectivity_of(sp.csr_array(cycle), method=method) == pytest.approx(
        want, rel=RTOL
    )


@pytest.mark.parametrize("method", ["auto", "dense", "sparse"])
def test_trees_as_adjacency(method: str) -> None:
    t = random_tree(90, 4)
    a = nx.to_numpy_array(t.to_networkx(), nodelist=range(t.n))
    want = eig(t)[1]
    assert algebraic_connectivity_of(a, method=method) == pytest.approx(want, rel=RTOL)
    assert algebraic_connectivity_of(sp.csr_array(a), method=method) == pytest.approx(
        want, rel=RTOL
    )
    weighted = a * np.random.default_rng(0).uniform(0.5, 2.0, a.shape)
    weighted = np.triu(weighted) + np.triu(weighted).T
    assert algebraic_connectivity_of(weighted, method=method) == pytest.approx(
        graph_lambda2(weighted), rel=RTOL
    )


def test_star_as_adjacency_is_exactly_one() -> None:
    a = nx.to_numpy_array(nx.star_graph(9))
    assert algebraic_connectivity_of(a) == 1.0


@pytest.mark.parametrize("method", ["auto", "dense", "sparse"])
def test_disconnected_graphs_give_exactly_zero(method: str) -> None:
    two = np.zeros((6, 6))
    two[:3, :3] = 1.0
    two[3:, 3:] = 2.0
    np.fill_diagonal(two, 0.0)
    isolated = nx.to_numpy_array(nx.path_graph(5))
    isolated[4, 3] = isolated[3, 4] = 0.0
    for w in (two, isolated, np.zeros((2, 2)), np.zeros((7, 7))):
        for x in (w, sp.csr_array(w)):
            got = algebraic_connectivity_of(x, method=method)
            assert got == 0.0
            assert isinstance(got, float)


def test_explicit_sparse_zeros_are_not_edges() -> None:
    rows = [0, 1, 1, 2, 2, 3]
    cols = [1, 0, 2, 1, 3, 2]
    vals = [1.0, 1.0, 0.0, 0.0, 1.0, 1.0]  # the 1-2 link is stored, with weight 0
    a = sp.csr_array((vals, (rows, cols)), shape=(4, 4))
    assert a.nnz == 6
    assert algebraic_connectivity_of(a) == 0.0


def test_self_loops_have_no_effect() -> None:
    rng = np.random.default_rng(8)
    w = disk_graph(40, rng)
    loops = w + np.diag(rng.uniform(0.0, 5.0, 40))
    want = algebraic_connectivity_of(w)
    assert algebraic_connectivity_of(loops) == pytest.approx(want, rel=1e-12)
    assert algebraic_connectivity_of(sp.csr_array(loops), method="sparse") == pytest.approx(
        want, rel=RTOL
    )
    # and a self-loop does not connect anything
    assert algebraic_connectivity_of(np.diag([1.0, 2.0, 3.0])) == 0.0


def test_boolean_and_integer_adjacency_accepted() -> None:
    a = nx.to_numpy_array(nx.cycle_graph(7))
    want = 2.0 - 2.0 * math.cos(2.0 * math.pi / 7)
    assert algebraic_connectivity_of(a.astype(bool)) == pytest.approx(want, rel=RTOL)
    assert algebraic_connectivity_of(a.astype(np.int32).tolist()) == pytest.approx(want, rel=RTOL)


def test_input_is_not_modified() -> None:
    a = disk_graph(30, np.random.default_rng(1)) + np.eye(30)
    before = a.copy()
    algebraic_connectivity_of(a)
    np.testing.assert_array_equal(a, before)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 12),
    data=st.data(),
)
def test_small_weighted_graphs_hypothesis(n: int, data: st.DataObject) -> None:
    m = n * (n - 1) // 2
    weights = data.draw(
        st.lists(
            st.one_of(st.just(0.0), st.floats(1e-3, 1e3)),
            min_size=m,
            max_size=m,
        )
    )
    w = np.zeros((n, n))
    w[np.triu_indices(n, 1)] = weights
    w = w + w.T
    if not connected(w):
        assert algebraic_connectivity_of(w) == 0.0
        assert algebraic_connectivity_of(sp.csr_array(w), method="sparse") == 0.0
        return
    want = graph_lambda2(w)
    assert algebraic_connectivity_of(w) == pytest.approx(want, rel=RTOL, abs=1e-12 * w.max())
    if n >= 3:
        got = algebraic_connectivity_of(sp.csr_array(w), method="sparse")
        assert got == pytest.approx(want, rel=RTOL, abs=1e-12 * w.max())


@pytest.mark.parametrize(
    ("bad", "msg"),
    [
        (np.ones(4), "2-D"),
        (np.ones((2, 2, 2)), "2-D"),
        (np.ones((3, 4)), "square"),
        (np.ones((1, 1)), "n = 1"),
        (np.ones((0, 0)), "n = 0"),
        (np.array([[0.0, np.nan], [np.nan, 0.0]]), "non-finite"),
        (np.array([[0.0, np.inf], [np.inf, 0.0]]), "non-finite"),
        (np.array([[0.0, -1.0], [-1.0, 0.0]]), r"negative weight -1.0 at \(0, 1\)"),
        (np.array([[0.0, 1.0, 0.0], [2.0, 0.0, 1.0], [0.0, 1.0, 0.0]]), r"A\[0, 1\] = 1.0"),
        (np.array([[0, 1j], [1j, 0]]), "real"),
        (np.array([["a", "b"], ["b", "a"]]), "numeric"),
        (np.array([[None, 1], [1, None]], dtype=object), "numeric"),
    ],
)
def test_adjacency_validation(bad: np.ndarray, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        algebraic_connectivity_of(bad)
    if bad.ndim == 2 and bad.dtype.kind in "fc":
        with pytest.raises(ValueError, match=msg):
            algebraic_connectivity_of(sp.csr_array(bad))


def test_sparse_validation_names_the_entry() -> None:
    a = sp.csr_array(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 5.0, 0.0]]))
    with pytest.raises(ValueError, match=r"not symmetric: A\[1, 2\] = 0.0 but A\[2, 1\] = 5.0"):
        algebraic_connectivity_of(a)
    b = sp.csr_array(np.array([[0.0, 1.0], [1.0, -0.5]]))
    with pytest.raises(ValueError, match=r"negative weight -0.5 at \(1, 1\)"):
        algebraic_connectivity_of(b)


def test_unknown_method_is_refused() -> None:
    with pytest.raises(ValueError, match="method must be"):
        algebraic_connectivity_of(np.ones((3, 3)), method="lanczos")  # type: ignore[arg-type]
