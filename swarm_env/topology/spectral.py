"""Algebraic connectivity (λ2, the Fiedler value) of trees and of general graphs.

Over 450 lines because the tree kernel (a compiled inertia count, bisected) carries its own
validation, and the general-graph path (dense and sparse) shares it; docs/topology.md has the
method.

* :func:`algebraic_connectivity` ``(tree)``: λ2 of the Laplacian ``L = D - A`` of a tree; reads
  only ``tree.n`` and ``tree.edge_array()``. O(n) per shift, about 15 shifts per call (about 50
  when λ2 is multiple); accurate to a few 1e-14 relative even where λ2 is tiny. ``n = 1`` raises
  ``ValueError``, ``n = 2`` gives ``2.0``, a star exactly ``1.0``.
* :func:`tree_laplacian_inertia` ``(tree, x)``: how many Laplacian eigenvalues lie below, at and
  above ``x`` (the count underneath).
* :func:`algebraic_connectivity_of` ``(adjacency)``: λ2 of any undirected graph given as a dense
  array or a ``scipy.sparse`` matrix of non-negative, symmetric weights; exactly ``0.0`` when it
  is disconnected.
* :func:`path_lambda2` ``(n)``: ``2 (1 - cos(π/n))``, the smallest λ2 of a connected graph on
  ``n`` nodes (the path's).

Bad input raises ``ValueError`` naming the fault. The tree kernel (numba) counts eigenvalues by
Sylvester inertia with leaf-first elimination on the subdivided tree (Jacobs & Trevisan 2011;
Demmel & Gragg 1993) and searches λ2 by bisection and count-certified Brent steps: method, error
argument and references in docs/topology.md; oracle in ``tests/oracles/topology_spectral.py``.
"""

from __future__ import annotations

import math
import operator
from typing import Any, Literal, Protocol

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numba import njit
from scipy.sparse import csgraph
from scipy.sparse.linalg import LinearOperator, eigsh, splu

__all__ = [
    "PIVMIN",
    "algebraic_connectivity",
    "algebraic_connectivity_of",
    "path_lambda2",
    "tree_laplacian_inertia",
]

#: Pivots smaller than this in magnitude are treated as exact zeros (docs/topology.md).
PIVMIN = 2.0**-960
#: Relative width of the final bracket around λ2.
_RTOL = 2.0**-45
#: Sweeps are capped so that a broken invariant cannot loop forever.
_MAX_SWEEPS = 400


class _TreeLike(Protocol):
    @property
    def n(self) -> int: ...

    def edge_array(self) -> np.ndarray: ...


def path_lambda2(n: int) -> float:
    """λ2 of the path on ``n >= 2`` nodes, ``2 (1 - cos(π/n))``, computed as ``4 sin²(π / 2n)``
    (no cancellation); exactly ``2.0`` and ``1.0`` for ``n = 2, 3``. ``ValueError`` if ``n`` is
    not an integer ``>= 2``."""
    if isinstance(n, bool | np.bool_):
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    try:
        n = operator.index(n)
    except TypeError:
        raise ValueError(f"n must be an integer >= 2, got {n!r}") from None
    if n < 2:
        raise ValueError(f"λ2 is undefined for n < 2 nodes, got n = {n}")
    if n <= 3:
        return 2.0 if n == 2 else 1.0  # sin(π/4)² and sin(π/6)² are not exact in binary
    s = math.sin(math.pi / (2 * n))
    return 4.0 * s * s


@njit(cache=True)
def _tree_order(n: int, edges: np.ndarray) -> np.ndarray:
    """Relabel a tree (labels in range, checked by the caller) children first: ``par[i] > i``
    is the parent of ``i``, the root is ``n - 1``. ``ValueError`` if the edges do not connect
    all ``n`` nodes."""
    m = edges.shape[0]
    ptr = np.zeros(n + 1, np.int64)
    for e in range(m):
        ptr[edges[e, 0] + 1] += 1
        ptr[edges[e, 1] + 1] += 1
    for i in range(n):
        ptr[i + 1] += ptr[i]
    fill = ptr[:n].copy()
    adj = np.empty(2 * m, np.int64)
    for e in range(m):
        u = edges[e, 0]
        v = edges[e, 1]
        adj[fill[u]] = v
        fill[u] += 1
        adj[fill[v]] = u
        fill[v] += 1
    order = np.empty(n, np.int64)
    parent = np.full(n, -1, np.int64)
    seen = np.zeros(n, np.bool_)
    order[0] = 0
    seen[0] = True
    head = 0
    tail = 1
    while head < tail:
        u = order[head]
        head += 1
        for t in range(ptr[u], ptr[u + 1]):
            w = adj[t]
            if not seen[w]:
                seen[w] = True
                parent[w] = u
                order[tail] = w
                tail += 1
    if tail != n:
        raise ValueError("the edges do not connect all n nodes (not a spanning tree)")
    # Reverse BFS order: every node comes after all of its children.
    new = np.empty(n, np.int64)
    for t in range(n):
        new[order[t]] = n - 1 - t
    par = np.empty(n - 1, np.int64)
    for t in range(1, n):
        par[n - 1 - t] = new[parent[order[t]]]
    return par


@njit(cache=True)
def _sweep(par: np.ndarray, x: float, pivmin: float) -> tuple[int, int, float]:
    """Inertia of ``A(S) - sqrt(x) I`` (``x >= 0``, ``S`` the subdivided tree) and ``log |g(x)|``,
    ``g = Π_{i>=2} (λ_i - x)``: ``(neg, zer, logg)``, the numbers of negative and zero pivots and
    ``log |g|`` (``nan`` once the Jacobs–Trevisan rule fired, ``-inf`` when ``g(x) = 0``).

    Node ``i`` (children first, ``par[i] > i``, root ``n - 1``) is followed by its edge node
    ``e_i`` towards ``p = par[i]``. ``s[i]`` accumulates ``Σ 1/a(e_c)`` over the child edges of
    ``i``, so ``a(i) = -σ - s[i]`` is final when ``i`` is reached; ``s[i] = +inf`` marks a node cut
    by the Jacobs–Trevisan rule (pivot ``-1/2``). docs/topology.md derives the recursion.
    """
    n = par.shape[0] + 1
    s = np.zeros(n, np.float64)
    sg = math.sqrt(x)
    inf = np.inf
    neg = 0
    zer = 0
    cut = False
    prod = 1.0
    expo = 0
    for i in range(n - 1):
        p = par[i]
        si = s[i]
        if si == inf:
            cut = True
            neg += 1  # a(i) = -1/2, cut from e_i, so a(e_i) = -σ:
            if sg < pivmin:
                if s[p] == inf:
                    zer += 1
                else:
                    s[p] = inf
            else:
                neg += 1
                s[p] -= 1.0 / sg
            continue
        ai = -sg - si
        if abs(ai) < pivmin:
            cut = True
            neg += 1  # J&T at e_i: a(i) := 2, a(e_i) := -1/2, e_i cut from p
            continue
        if ai < 0.0:
            neg += 1
        t = sg * ai + 1.0
        if t == 0.0 or abs(t) < pivmin * abs(ai):
            cut = True
            if s[p] == inf:
                zer += 1  # p already cut: e_i stays an isolated zero pivot
            else:
                s[p] = inf  # J&T at p: a(e_i) := 2 (not negative), a(p) := -1/2
            continue
        if (t > 0.0) == (ai > 0.0):
            neg += 1  # a(e_i) = -t / a(i) < 0
        s[p] -= ai / t
        prod *= abs(t)
        if prod > 1e150 or prod < 1e-150:
            m, e = math.frexp(prod)
            prod = m
            expo += e
    r = n - 1
    ar = 0.0
    if s[r] == inf:
        cut = True
        neg += 1
    else:
        ar = -sg - s[r]
        if abs(ar) < pivmin:
            zer += 1
            ar = 0.0
        elif ar < 0.0:
            neg += 1
    if cut:
        logg = np.nan
    elif ar == 0.0:
        logg = -inf
    else:
        logg = math.log(prod) + expo * math.log(2.0) + math.log(abs(ar)) - math.log(sg)
    return neg, zer, logg


@njit(cache=True)
def _lambda2_from_order(par: np.ndarray, rtol: float, pivmin: float) -> float:
    """λ2 of the tree given children first (``par`` from :func:`_tree_order`): bracket,
    bisection until λ2 is isolated, then Brent on counts (docs/topology.md, "Search")."""
    n = par.shape[0] + 1
    base = n - 1  # A(S) has n - 1 negative eigenvalues and one zero below every σ > 0
    # Lower end: λ2 >= path_lambda2(n) (Fiedler); half of it, verified by a count.
    sn = math.sin(math.pi / (2 * n))
    lo = 2.0 * sn * sn
    glo = np.nan
    for _ in range(2100):
        neg, zer, glo = _sweep(par, lo, pivmin)
        if neg - base <= 1:
            break
        lo *= 0.5
    # Upper end: λ2 <= 1 for trees with n >= 3; verified, and doubled while it fails
    # (which is how n = 2, λ2 = 2, gets there).
    hi = 1.0
    ghi = np.nan
    chi = 0
    for _ in range(64):
        neg, zer, ghi = _sweep(par, hi, pivmin)
        chi = neg - base
        if chi >= 2:
            break
        if chi + zer >= 2:
            return hi  # at most one eigenvalue below hi and at least two at or below it
        lo = hi
        glo = ghi
        hi *= 2.0
    # Phase 1, bisection (geometric while hi > 2 lo) until the bracket is narrow and holds
    # λ2 alone (count 2 at hi: λ3 >= hi), so that g has a single simple root in it.
    for _ in range(_MAX_SWEEPS):
        if hi - lo <= rtol * lo:
            return lo + 0.5 * (hi - lo)
        if hi <= 2.0 * lo and chi == 2:
            break
        x = math.sqrt(lo) * math.sqrt(hi) if hi > 2.0 * lo else lo + 0.5 * (hi - lo)
        if not lo < x < hi:
            return lo + 0.5 * (hi - lo)
        neg, zer, gx = _sweep(par, x, pivmin)
        cx = neg - base
        if cx >= 2:
            hi, ghi, chi = x, gx, cx
        elif cx + zer >= 2:
            return x
        else:
            lo, glo = x, gx
    # Phase 2, Brent's method (Brent 1973, "zeroin") on g over [lo, hi]: g > 0 at count 1,
    # g < 0 at count 2. Signs come from the counts, which alone move the bracket, so the
    # result is certified exactly as by bisection; |g| only steers the interpolation, and a
    # missing |g| (nan: the J&T rule fired) forces a bisection step.
    tol = rtol * lo
    lref = glo if math.isfinite(glo) else 0.0  # a common scale for exp(log|g|)
    a, b = lo, hi
    fa, ka = _scaled(1.0, glo, lref)  # k*: whether |f*| is known
    fb, kb = _scaled(-1.0, ghi, lref)
    c, fc, kc = a, fa, ka
    d = b - a
    e = d
    for _ in range(_MAX_SWEEPS):
        if (fb > 0.0) == (fc > 0.0):
            c, fc, kc = a, fa, ka
            d = b - a
            e = d
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
            ka, kb, kc = kb, kc, kb
        tol1 = 0.5 * tol
        xm = 0.5 * (c - b)
        if abs(xm) <= tol1:
            break
        if ka and kb and kc and abs(e) >= tol1 and abs(fa) > abs(fb):
            sr = fb / fa
            if a == c:
                pp = 2.0 * xm * sr
                q = 1.0 - sr
            else:
                q = fa / fc
                r = fb / fc
                pp = sr * (2.0 * xm * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (sr - 1.0)
            if pp > 0.0:
                q = -q
            pp = abs(pp)
            if 2.0 * pp < min(3.0 * xm * q - abs(tol1 * q), abs(e * q)):
                e = d
                d = pp / q
            else:
                d = xm
                e = d
        else:
            d = xm
            e = d
        a, fa, ka = b, fb, kb
        b = b + d if abs(d) > tol1 else b + (tol1 if xm > 0.0 else -tol1)
        neg, zer, gx = _sweep(par, b, pivmin)
        cx = neg - base
        if cx <= 1 and cx + zer >= 2:
            return b
        fb, kb = _scaled(1.0 if cx <= 1 else -1.0, gx, lref)
    return b + 0.5 * (c - b)


@njit(cache=True)
def _scaled(sign: float, logg: float, lref: float) -> tuple[float, bool]:
    """``(sign · exp(logg - lref), True)`` clamped to the float range, or ``(sign, False)``
    when the magnitude is unknown (``logg`` is ``nan``: the Jacobs–Trevisan rule fired)."""
    if logg != logg:
        return sign, False
    z = min(max(logg - lref, -700.0), 700.0)
    return sign * math.exp(z), True


@njit(cache=True)
def _lambda2_tree(n: int, edges: np.ndarray, rtol: float, pivmin: float) -> float:
    return _lambda2_from_order(_tree_order(n, edges), rtol, pivmin)


@njit(cache=True)
def _inertia_tree(n: int, edges: np.ndarray, x: float, pivmin: float) -> tuple[int, int]:
    neg, zer, _ = _sweep(_tree_order(n, edges), x, pivmin)
    return neg, zer


def _tree_input(tree: _TreeLike, caller: str) -> tuple[int, np.ndarray]:
    n = int(tree.n)
    if n < 1:
        raise ValueError(f"{caller}: a tree has n >= 1 nodes, got n = {n}")
    edges = np.ascontiguousarray(tree.edge_array(), dtype=np.int64).reshape(-1, 2)
    if edges.shape != (n - 1, 2):
        raise ValueError(f"{caller}: edge_array() must have shape ({n - 1}, 2), got {edges.shape}")
    if edges.size and (edges.min() < 0 or edges.max() >= n):
        row = int(np.flatnonzero(((edges < 0) | (edges >= n)).any(axis=1))[0])
        raise ValueError(
            f"{caller}: node out of range: edge {tuple(edges[row].tolist())} has a label not "
            f"in 0..{n - 1}"
        )
    return n, edges


def algebraic_connectivity(tree: _TreeLike) -> float:
    """Algebraic connectivity λ2 of a tree's Laplacian ``L = D - A``.

    ``tree`` is anything with ``.n`` and ``.edge_array()`` (an ``(n - 1, 2)`` int array of the
    edges of a spanning tree on ``0..n-1``), normally a :class:`~swarm_env.topology.tree.Tree`.
    Returns λ2 to a few 1e-14 relative; exactly ``2.0`` for ``n = 2`` and ``1.0`` for a star.
    Raises ``ValueError`` if ``n < 2``, the edge array has the wrong shape or does not form a
    spanning tree.

    >>> from swarm_env.topology.tree import Tree
    >>> algebraic_connectivity(Tree.star(6))
    1.0
    >>> abs(algebraic_connectivity(Tree.path(50)) / path_lambda2(50) - 1) < 1e-13
    True
    """
    n, edges = _tree_input(tree, "algebraic_connectivity")
    if n == 1:
        raise ValueError("λ2 is undefined for a tree on n = 1 node; need n >= 2")
    return _tree_lambda2(n, edges)


def _tree_lambda2(n: int, edges: np.ndarray) -> float:
    """λ2 of a valid tree on ``n >= 2`` nodes given by its ``(n - 1, 2)`` int64 edges."""
    return 2.0 if n == 2 else float(_lambda2_tree(n, edges, _RTOL, PIVMIN))  # K2: 0 and 2


def tree_laplacian_inertia(
    tree: _TreeLike, x: float, *, pivmin: float = PIVMIN
) -> tuple[int, int, int]:
    """Inertia of ``L - x I`` for a tree Laplacian ``L``: ``(#eig < x, #eig == x, #eig > x)``.

    Exact for a shift within a relative O(depth · deg · ε) of ``x`` and a diagonal perturbation
    below ``pivmin`` (pivots with ``|a| < pivmin`` count as exact zeros; exposed to test that
    branch). ``tree`` as for :func:`algebraic_connectivity` (``n >= 1``); for ``x < 0`` the answer
    is ``(0, 0, n)``. Raises ``ValueError`` if ``x`` or ``pivmin`` is not finite, ``pivmin <= 0``,
    or the edges are not a tree.
    """
    n, edges = _tree_input(tree, "tree_laplacian_inertia")
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"shift x must be finite, got {x}")
    if not (math.isfinite(pivmin) and pivmin > 0.0):
        raise ValueError(f"pivmin must be finite and > 0, got {pivmin}")
    if x < 0.0:
        return 0, 0, n
    if n == 1:
        return (0, 1, 0) if x == 0.0 else (1, 0, 0)  # L = [0]
    nega, zer = _inertia_tree(n, edges, x, pivmin)
    neg = int(nega) - (n - 1)
    zer = int(zer)
    return neg, zer, n - neg - zer


#: ``method="auto"``: at most this many nodes go to the dense solver.
_DENSE_MAX_N = 300


def _as_weights(adjacency: Any) -> tuple[np.ndarray | sp.csr_array, int]:
    """Validate an adjacency matrix; return a float64 copy (dense, or CSR without zeros)."""
    sparse = sp.issparse(adjacency)
    if sparse and adjacency.ndim != 2:
        raise ValueError(f"adjacency must be 2-D, got {adjacency.ndim}-D")
    arr = adjacency if sparse else np.asarray(adjacency)
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        what = "numeric" if sparse else "a numeric array"
        raise ValueError(f"adjacency must be {what}, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"adjacency must be real, got a complex {'matrix' if sparse else 'array'}")
    if not sparse and arr.ndim != 2:
        raise ValueError(f"adjacency must be 2-D, got shape {arr.shape}")
    if sparse:
        a: np.ndarray | sp.csr_array = sp.csr_array(arr, dtype=np.float64, copy=True)
        data = a.data
    else:
        a = data = arr.astype(np.float64, copy=True)
    rows, cols = a.shape
    if rows != cols:
        raise ValueError(f"adjacency must be square, got shape {a.shape}")
    if rows < 2:
        raise ValueError(f"λ2 is undefined for a graph on n = {rows} node(s); need n >= 2")
    if not np.all(np.isfinite(data)):
        raise ValueError("adjacency has non-finite entries (nan or inf)")
    if data.size and data.min() < 0.0:
        if sparse:
            coo = a.tocoo()
            k = int(np.argmin(coo.data))
            i, j, w = int(coo.row[k]), int(coo.col[k]), float(coo.data[k])
        else:
            i, j = (int(t) for t in np.unravel_index(int(np.argmin(a)), a.shape))
            w = float(a[i, j])
        raise ValueError(f"negative weight {w} at ({i}, {j}): weights must be >= 0")
    if sparse:
        a.eliminate_zeros()  # csgraph would count explicit zeros as edges
        diff = (a - a.T).tocoo()
        diff.eliminate_zeros()
        bad = np.stack([diff.row, diff.col], axis=1)
    else:
        bad = np.argwhere(a != a.T)
    if len(bad):
        i, j = (int(t) for t in bad[0])
        raise ValueError(
            f"adjacency is not symmetric: A[{i}, {j}] = {a[i, j]} but A[{j}, {i}] = {a[j, i]}"
        )
    return a, rows


def algebraic_connectivity_of(
    adjacency: Any, *, method: Literal["auto", "dense", "sparse"] = "auto"
) -> float:
    """Algebraic connectivity λ2 of a weighted undirected graph.

    ``adjacency``: ``(n, n)`` array_like or scipy.sparse matrix, symmetric (exactly), finite,
    non-negative weights, ``n >= 2``; zero means no edge (explicit sparse zeros too); diagonal
    entries (self-loops) cancel in ``L = D - A`` and have no effect (as in networkx).

    ``method``: ``"dense"``, ``eigh`` of the dense Laplacian, O(n³); ``"sparse"``, Lanczos
    (ARPACK) for the largest eigenvalue ``1/λ2`` of the Laplacian pseudo-inverse, applied through
    a sparse LU of the grounded Laplacian (docs/topology.md); ``"auto"``, a tree with unit
    weights goes to :func:`algebraic_connectivity`, otherwise sparse when ``n > 300`` and at most
    5 % of the entries are edges, dense else.

    Returns λ2 >= 0, exactly ``0.0`` for a disconnected graph (decided by a graph search). Raises
    ``ValueError`` naming the fault and the offending entry if the input is not a real, numeric,
    2-D square matrix with ``n >= 2``, has non-finite or negative entries, or is not symmetric,
    or ``method`` is unknown.

    >>> import numpy as np
    >>> round(algebraic_connectivity_of(np.ones((4, 4)) - np.eye(4)), 12)  # K4: λ2 = 4
    4.0
    >>> algebraic_connectivity_of(np.zeros((3, 3)))
    0.0
    """
    if method not in ("auto", "dense", "sparse"):
        raise ValueError(f"method must be 'auto', 'dense' or 'sparse', got {method!r}")
    a, n = _as_weights(adjacency)
    if sp.issparse(a):
        off = sp.csr_array(a - sp.diags_array(a.diagonal())) if a.diagonal().any() else a
        off.eliminate_zeros()
        m = off.nnz // 2
    else:
        off = a
        np.fill_diagonal(off, 0.0)
        m = int(np.count_nonzero(off)) // 2
    if csgraph.connected_components(off, directed=False, return_labels=False) > 1:
        return 0.0
    if method == "auto":
        if m == n - 1:  # connected with n - 1 edges: a tree
            up = sp.triu(off, k=1, format="coo")
            if np.all(up.data == 1.0):
                edges = np.stack([up.row, up.col], axis=1).astype(np.int64)
                return _tree_lambda2(n, edges)
        method = "sparse" if n > _DENSE_MAX_N and 2 * m <= 0.05 * n * n else "dense"
    if method == "dense" or n < 3:
        dense = off.toarray() if sp.issparse(off) else off
        lap = -dense
        lap[np.diag_indices(n)] = dense.sum(axis=1)
        return float(scipy.linalg.eigh(lap, eigvals_only=True, subset_by_index=[1, 1])[0])
    return _lambda2_sparse(sp.csr_array(off), n)


def _lambda2_sparse(w: sp.csr_array, n: int) -> float:
    """λ2 of a connected graph (``n >= 3``) as ``1 / λmax(L⁺)`` (docs/topology.md)."""
    deg = np.asarray(w.sum(axis=1)).ravel()
    lap = (sp.diags_array(deg) - w).tocsc()
    r = int(np.argmax(deg))  # ground the best-connected node
    keep = np.flatnonzero(np.arange(n) != r)
    lu = splu(
        lap[keep][:, keep].tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,  # positive definite: no pivoting needed
        options={"SymmetricMode": True},
    )

    def matvec(b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=np.float64).ravel()
        b = b - b.mean()
        y = np.zeros(n)
        y[keep] = lu.solve(b[keep])
        return y - y.mean()

    op = LinearOperator((n, n), matvec=matvec, rmatvec=matvec, dtype=np.float64)
    v0 = np.random.default_rng(0x5EED).standard_normal(n)  # deterministic start
    theta = eigsh(
        op, k=1, which="LA", tol=0.0, v0=v0, ncv=min(n - 1, 24), return_eigenvectors=False
    )
    return float(1.0 / theta[0])
