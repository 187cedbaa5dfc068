"""Algebraic connectivity (λ2, the Fiedler value) of trees and of general graphs.

Contract
--------
* :func:`algebraic_connectivity` ``(tree)`` returns λ2 of the Laplacian ``L = D - A`` of a
  :class:`~swarm_env.topology.tree.Tree`; it reads only ``tree.n`` and ``tree.edge_array()``.
  O(n) per shift and about 15 shifts per call, so it can be refreshed after every topology
  change; accurate to a few 1e-14 relative even where λ2
  is tiny (see Notes).
  ``n = 1`` raises ``ValueError`` (λ2 is undefined), ``n = 2`` gives ``2.0``, a star gives
  exactly ``1.0``.
* :func:`tree_laplacian_inertia` ``(tree, x)`` is the eigenvalue count underneath: how many
  Laplacian eigenvalues lie below, at and above ``x``.
* :func:`algebraic_connectivity_of` ``(adjacency)`` returns λ2 of the Laplacian of any undirected
  graph given as a dense array or a ``scipy.sparse`` matrix of non-negative, symmetric weights.
  A disconnected graph gives exactly ``0.0``. Bad input raises ``ValueError`` naming the fault.
* :func:`path_lambda2` ``(n)`` is the closed form ``2 (1 - cos(π/n))``, the smallest λ2 of any
  connected graph on ``n`` nodes (the path's).
* The tree kernel is compiled with numba (``cache=True``); the tests check it against a dense
  ``numpy.linalg.eigvalsh`` of ``L`` and against closed forms.

Method
------
*Counting eigenvalues on a tree.* Sylvester's law of inertia: the number of negative pivots of
any congruence diagonalisation of ``M - σI`` is the number of eigenvalues of ``M`` below ``σ``.
When the graph of ``M`` is a tree, Gaussian elimination that always removes a current leaf creates
no fill-in (Jacobs & Trevisan 2011), so with the tree rooted and processed children first the
pivots obey ``a(v) = m_vv - σ - Σ_children m_vc² / a(c)``: O(n) per shift. If a child has
``a(c) = 0``, its row (zero except at ``v``) eliminates every other entry of row and column
``v``, including the link to ``v``'s parent, and leaves the block ``[[0, m], [m, 0]]`` with one
positive and one negative eigenvalue. Jacobs & Trevisan's rule: ``a(c) := 2``, ``a(v) := -1/2``,
cut ``v`` from its parent; further zero children of ``v`` stay zero and its other children keep
their pivots without feeding ``v``. Negative pivots count the eigenvalues ``< σ``, zero pivots
their multiplicity at ``σ``.

*Which matrix.* Applied to ``L - xI`` directly (Braga, Rodrigues & Trevisan 2013) the recursion
forms ``deg(v) - x``, which keeps ``x`` only to absolute precision ε: λ2 of a path at
``n = 2000`` (2.5e-6) would come out with ~1e-10 relative error, the same as a dense
``eigvalsh``. Instead the count is taken on the adjacency matrix ``A(S)`` of the *subdivided*
tree ``S`` (a new node on every edge; ``2n - 1`` nodes, zero diagonal, unit off-diagonals). With
``B`` the ``n x (n-1)`` incidence matrix, ``A(S) = [[0, B], [Bᵀ, 0]]`` up to a ±1 diagonal
similarity, so its eigenvalues are ``±sqrt(λ_i)`` for ``i = 2..n`` and one ``0``. Hence, for
``x >= 0``::

    #{eigenvalues of L below x} = #{eigenvalues of A(S) below sqrt(x)} - (n - 1)

and the multiplicities at ``x`` and ``sqrt(x)`` agree. The recursion costs one division per
tree node: with ``t = σ a(c) + 1`` the edge node above ``c`` has pivot ``a(e) = -t / a(c)`` and
feeds ``-a(c) / t`` into ``a(v) = -σ - Σ_children 1/a(e)``.

*Search.* λ2 is the smallest ``x`` with at least two Laplacian eigenvalues ``<= x``. For a tree
with ``n >= 3``, ``path_lambda2(n) <= λ2 <= 1`` (Fiedler 1973; equality on the right only for
the star), so the search starts from ``[path_lambda2(n) / 2, 1]``; both ends are re-verified by
counts at run time, not assumed (a failing end is moved outwards). Bisection, geometric while
``hi > 2 lo`` (the convergence must be relative: λ2 of a path at ``n = 2000`` is 2.5e-6), runs
until the bracket is that narrow and holds λ2 alone (count 2 at ``hi``). Then Brent's method
takes over on ``g(x) = Π_{i>=2} (λ_i - x)``, whose only root in the bracket is λ2 and whose
magnitude is the product of the pivots (one multiplication per node); its *sign* is taken from
the count, so the bracket is moved by counts only and the result is certified exactly as by
bisection, while the interpolation cuts ~50 sweeps to ~15. The search stops at
``hi - lo <= 2**-45 lo`` and returns the midpoint. A shift with ``neg <= 1 < neg + zero``
(Laplacian counts) is λ2 exactly and is returned as is: this is how the star gives exactly
``1.0``. If λ2 is multiple the count never isolates it and plain bisection finishes the job.

Notes
-----
*Zero and tiny pivots.* A pivot with ``|a| < PIVMIN = 2**-960`` is treated as an exact zero by
the Jacobs–Trevisan rule. Changing a pivot by ``δ`` is the same as changing that node's diagonal
entry by ``δ`` (the pivot is the entry minus terms that do not depend on it), so the count is
exact for a matrix within ``PIVMIN`` of the input (Weyl), and no ``1 / a`` can overflow or make
``inf - inf``: every pivot stays below ``2 + n / PIVMIN`` in magnitude.

*Rounding.* As in Kahan's analysis of the tridiagonal Sturm count, each rounding error of the
recursion can be pushed into a relative perturbation of O(deg ε) of one off-diagonal entry, the
zero diagonal and the shift staying exact. A matrix whose graph is acyclic absorbs such
perturbations into a diagonal scaling ``D A(S) D`` with ``|log D| <= O(depth · deg · ε)``, which
moves every eigenvalue by that *relative* amount (Demmel & Gragg 1993). So the count is exact
for a ``σ`` within that relative distance, whatever the size of λ2; in practice the error is a
few 1e-14 at ``n = 2000``. The computed count need not be monotone in ``x`` inside that window;
the search only ever moves an end of the bracket to a shift whose count puts it on that side,
so it keeps a valid bracket regardless.

*Costs.* O(n) per sweep, about 15 sweeps per call (about 50 when λ2 is multiple);
``benchmarks/bench_topology.py`` times it. The first call on a machine compiles (numba), later
processes load numba's on-disk cache.

References
----------
.. [1] D. P. Jacobs and V. Trevisan, "Locating the eigenvalues of trees", Linear Algebra Appl.
   434 (2011) 81-88.
.. [2] R. O. Braga, V. M. Rodrigues and V. Trevisan, "On the distribution of Laplacian
   eigenvalues of trees", Discrete Math. 313 (2013) 2382-2389.
.. [3] M. Fiedler, "Algebraic connectivity of graphs", Czech. Math. J. 23 (1973) 298-305.
.. [4] J. Demmel and W. Gragg, "On computing accurate singular values and eigenvalues of
   matrices with acyclic graphs", Linear Algebra Appl. 185 (1993) 203-217.
.. [5] J. W. Demmel, Applied Numerical Linear Algebra, SIAM 1997, §5.3.4 and §5.4 (bisection,
   inertia, the PIVMIN safeguard of LAPACK ``dstebz``).
.. [6] R. P. Brent, Algorithms for Minimization without Derivatives, Prentice-Hall 1973, ch. 4.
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

#: Pivots smaller than this in magnitude are treated as exact zeros (see module Notes).
PIVMIN = 2.0**-960
#: Relative width of the final bracket around λ2.
_RTOL = 2.0**-45
#: Sweeps are capped so that a broken invariant cannot loop forever.
_MAX_SWEEPS = 400


class _TreeLike(Protocol):
    @property
    def n(self) -> int: ...

    def edge_array(self) -> np.ndarray: ...


# ============================================================================ closed forms
def path_lambda2(n: int) -> float:
    """λ2 of the path on ``n`` nodes, ``2 (1 - cos(π/n))``.

    It is the smallest algebraic connectivity of any connected graph on ``n`` nodes (Fiedler
    1973), hence the λ2 target of a line formation.

    Parameters
    ----------
    n : int
        Number of nodes, ``n >= 2``.

    Returns
    -------
    float
        ``4 sin²(π / 2n)``: the same number without the cancellation of ``1 - cos`` (which would
        cost 6 of 16 digits at ``n = 2000``); exactly ``2.0`` and ``1.0`` for ``n = 2, 3``.

    Raises
    ------
    ValueError
        If ``n`` is not an integer ``>= 2`` (λ2 is undefined on one node).
    """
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


# ============================================================================ compiled kernel
@njit(cache=True)
def _tree_order(n: int, edges: np.ndarray) -> np.ndarray:
    """Relabel a tree children first: ``par[i] > i`` is the parent of ``i``; the root is ``n - 1``.

    Raises ``ValueError`` if a label is out of range or the edges do not connect all ``n`` nodes.
    """
    m = edges.shape[0]
    deg = np.zeros(n, np.int64)
    for e in range(m):
        u = edges[e, 0]
        v = edges[e, 1]
        if u < 0 or u >= n or v < 0 or v >= n:
            raise ValueError("edge label out of range 0..n-1")
        deg[u] += 1
        deg[v] += 1
    ptr = np.zeros(n + 1, np.int64)
    for i in range(n):
        ptr[i + 1] = ptr[i] + deg[i]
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
    """Inertia of ``A(S) - sqrt(x) I`` (``x >= 0``) and ``log |g(x)|``, ``g = Π_{i>=2} (λ_i - x)``.

    Returns ``(neg, zer, logg)``: the numbers of negative and zero pivots, and ``log |g(x)|``
    from the pivots (``nan`` when the Jacobs–Trevisan rule fired, since the pivots of that
    congruence no longer multiply to the determinant; ``-inf`` when ``g(x) = 0``).

    ``S`` is the subdivided tree (module Method). Node ``i`` (children first, ``par[i] > i``, root
    ``n - 1``) is followed by its edge node ``e_i`` towards ``p = par[i]``. ``s[i]`` accumulates
    ``Σ 1/a(e_c)`` over the child edges of ``i``, so ``a(i) = -σ - s[i]`` is final when ``i`` is
    reached; ``s[i] = +inf`` marks a node cut by the Jacobs–Trevisan rule (pivot ``-1/2``, no
    longer feeding ``e_i``; later children add finite numbers to it, so it stays ``inf``).

    One division per node: with ``t = σ a(i) + 1`` the edge pivot is ``a(e_i) = -t / a(i)`` and
    its contribution to ``p`` is ``1 / a(e_i) = -a(i) / t``. That is the exact recursion for edge
    weights perturbed by the rounding of ``t`` (module Notes); ``|t| >= pivmin |a(i)|`` (else
    ``a(e_i)`` counts as zero) bounds every contribution by ``1 / pivmin``. The two pivots of the
    pair multiply to ``-t``, so ``|det(A(S) - σI)| = Π |t_i| · |a(root)|`` and
    ``|g(x)| = |det| / σ`` (the eigenvalues of ``A(S)`` are ``0`` and ``±sqrt(λ_i)``, ``i >= 2``).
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
    """λ2 of the tree given children first (``par`` from :func:`_tree_order`), by the search
    of the module Method: bracket, bisection until λ2 is isolated, then Brent on counts."""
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
    """``(sign · exp(logg - lref), True)`` clamped to the float range, or ``(sign, False)``.

    The second item says whether the magnitude is known (``logg`` is ``nan`` when the
    Jacobs–Trevisan rule fired); the sign is always known, from the count.
    """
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


# ============================================================================ public, trees
def _tree_input(tree: _TreeLike, caller: str) -> tuple[int, np.ndarray]:
    n = int(tree.n)
    if n < 1:
        raise ValueError(f"{caller}: a tree has n >= 1 nodes, got n = {n}")
    edges = np.ascontiguousarray(tree.edge_array(), dtype=np.int64).reshape(-1, 2)
    if edges.shape != (n - 1, 2):
        raise ValueError(
            f"{caller}: edge_array() must have shape ({n - 1}, 2), got {edges.shape}"
        )
    if edges.size and (edges.min() < 0 or edges.max() >= n):
        row = int(np.flatnonzero(((edges < 0) | (edges >= n)).any(axis=1))[0])
        raise ValueError(
            f"{caller}: node out of range: edge {tuple(edges[row].tolist())} has a label not "
            f"in 0..{n - 1}"
        )
    return n, edges


def algebraic_connectivity(tree: _TreeLike) -> float:
    """Algebraic connectivity λ2 of a tree's Laplacian ``L = D - A``.

    Parameters
    ----------
    tree : Tree
        Any object with ``.n`` and ``.edge_array()`` (an ``(n - 1, 2)`` int array of the edges of
        a spanning tree on ``0..n-1``), normally a :class:`~swarm_env.topology.tree.Tree`.

    Returns
    -------
    float
        λ2, to a few 1e-14 relative; exactly ``2.0`` for ``n = 2`` and ``1.0`` for a star.

    Raises
    ------
    ValueError
        If ``n < 2`` (λ2 is undefined on one node), the edge array has the wrong shape or does not
        form a spanning tree.

    Notes
    -----
    Method: Sylvester inertia by leaf-first elimination, O(n) per shift (Jacobs & Trevisan
    2011; Braga, Rodrigues & Trevisan 2013 for Laplacians), taken on the subdivided tree for
    relative accuracy (Demmel & Gragg 1993), with multisection on ``[path_lambda2(n)/2, 1]``.
    The module docstring gives the zero-pivot rule and the error argument.

    References
    ----------
    D. P. Jacobs and V. Trevisan, Linear Algebra Appl. 434 (2011) 81-88; R. O. Braga,
    V. M. Rodrigues and V. Trevisan, Discrete Math. 313 (2013) 2382-2389; J. Demmel and
    W. Gragg, Linear Algebra Appl. 185 (1993) 203-217.

    Examples
    --------
    >>> from swarm_env.topology.tree import Tree
    >>> algebraic_connectivity(Tree.star(6))
    1.0
    >>> abs(algebraic_connectivity(Tree.path(50)) / path_lambda2(50) - 1) < 1e-13
    True
    """
    n, edges = _tree_input(tree, "algebraic_connectivity")
    if n == 1:
        raise ValueError("λ2 is undefined for a tree on n = 1 node; need n >= 2")
    if n == 2:
        return 2.0  # K2: eigenvalues 0 and 2
    return float(_lambda2_tree(n, edges, _RTOL, PIVMIN))


def tree_laplacian_inertia(
    tree: _TreeLike, x: float, *, pivmin: float = PIVMIN
) -> tuple[int, int, int]:
    """Inertia of ``L - x I`` for a tree Laplacian ``L``: ``(#eig < x, #eig == x, #eig > x)``.

    Counted by the Jacobs–Trevisan elimination on the subdivided tree (module Method): exact in
    exact arithmetic, and in floating point exact for a shift within a relative O(depth · deg · ε)
    of ``x`` and a diagonal perturbation below ``pivmin``.

    Parameters
    ----------
    tree : Tree
        As for :func:`algebraic_connectivity` (``n >= 1``).
    x : float
        The shift, finite. For ``x < 0`` the answer ``(0, 0, n)`` is that of any positive
        semidefinite matrix and is not counted.
    pivmin : float
        Pivots with ``|a| < pivmin`` count as exact zeros; exposed to test that branch.

    Raises
    ------
    ValueError
        If ``x`` or ``pivmin`` is not finite, ``pivmin <= 0``, or the edges are not a tree.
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


# ============================================================================ general graphs
#: ``method="auto"``: at most this many nodes go to the dense solver.
_DENSE_MAX_N = 300


def _as_weights(adjacency: Any) -> tuple[np.ndarray | sp.csr_array, int]:
    """Validate an adjacency matrix; return a float64 copy (dense, or CSR without zeros)."""
    if sp.issparse(adjacency):
        if adjacency.ndim != 2:
            raise ValueError(f"adjacency must be 2-D, got {adjacency.ndim}-D")
        if not (np.issubdtype(adjacency.dtype, np.number) or adjacency.dtype == np.bool_):
            raise ValueError(f"adjacency must be numeric, got dtype {adjacency.dtype}")
        if np.issubdtype(adjacency.dtype, np.complexfloating):
            raise ValueError("adjacency must be real, got a complex matrix")
        a: np.ndarray | sp.csr_array = sp.csr_array(adjacency, dtype=np.float64, copy=True)
        data = a.data
    else:
        arr = np.asarray(adjacency)
        if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
            raise ValueError(f"adjacency must be a numeric array, got dtype {arr.dtype}")
        if np.issubdtype(arr.dtype, np.complexfloating):
            raise ValueError("adjacency must be real, got a complex array")
        if arr.ndim != 2:
            raise ValueError(f"adjacency must be 2-D, got shape {arr.shape}")
        a = arr.astype(np.float64, copy=True)
        data = a
    rows, cols = a.shape
    if rows != cols:
        raise ValueError(f"adjacency must be square, got shape {a.shape}")
    if rows < 2:
        raise ValueError(f"λ2 is undefined for a graph on n = {rows} node(s); need n >= 2")
    if not np.all(np.isfinite(data)):
        raise ValueError("adjacency has non-finite entries (nan or inf)")
    if data.size and data.min() < 0.0:
        if sp.issparse(a):
            coo = a.tocoo()
            k = int(np.argmin(coo.data))
            i, j, w = int(coo.row[k]), int(coo.col[k]), float(coo.data[k])
        else:
            i, j = (int(t) for t in np.unravel_index(int(np.argmin(a)), a.shape))
            w = float(a[i, j])
        raise ValueError(f"negative weight {w} at ({i}, {j}): weights must be >= 0")
    if sp.issparse(a):
        a.eliminate_zeros()  # csgraph would count explicit zeros as edges
        diff = (a - a.T).tocoo()
        diff.eliminate_zeros()
        if diff.nnz:
            i, j = int(diff.row[0]), int(diff.col[0])
            raise ValueError(
                f"adjacency is not symmetric: A[{i}, {j}] = {a[i, j]} but A[{j}, {i}] = {a[j, i]}"
            )
    else:
        bad = a != a.T
        if bad.any():
            i, j = (int(t) for t in np.argwhere(bad)[0])
            raise ValueError(
                f"adjacency is not symmetric: A[{i}, {j}] = {a[i, j]} but A[{j}, {i}] = {a[j, i]}"
            )
    return a, rows


class _EdgeTree:
    """Minimal tree view (``n``, ``edge_array``) to hand a recognised tree to the tree kernel."""

    __slots__ = ("_e", "n")

    def __init__(self, n: int, edges: np.ndarray) -> None:
        self.n = n
        self._e = np.ascontiguousarray(edges, dtype=np.int64)

    def edge_array(self) -> np.ndarray:
        return self._e


def algebraic_connectivity_of(
    adjacency: Any, *, method: Literal["auto", "dense", "sparse"] = "auto"
) -> float:
    """Algebraic connectivity λ2 of a weighted undirected graph.

    Parameters
    ----------
    adjacency : (n, n) array_like or scipy.sparse matrix
        Symmetric (exactly, ``A[i, j] == A[j, i]``), finite, non-negative edge weights, ``n >= 2``;
        zero means no edge (explicit zeros of a sparse matrix too). Diagonal entries (self-loops)
        are allowed and have no effect: in ``L = D - A``, with ``D`` the weighted degrees, they
        cancel (as in networkx).
    method : {"auto", "dense", "sparse"}
        ``"dense"``: ``eigh`` of the dense Laplacian, O(n³). ``"sparse"``: Lanczos (ARPACK) for the
        largest eigenvalue ``1/λ2`` of the Laplacian pseudo-inverse, applied through a sparse LU
        of the grounded Laplacian. ``"auto"``: a tree with unit weights (connected, ``n - 1``
        edges of weight 1) goes to :func:`algebraic_connectivity`; otherwise sparse when
        ``n > 300`` and at most 5 % of the entries are edges, dense else.

    Returns
    -------
    float
        λ2 >= 0; exactly ``0.0`` for a disconnected graph (decided by a graph search, not by an
        eigenvalue close to zero).

    Raises
    ------
    ValueError
        If the input is not a real, numeric, 2-D square matrix with ``n >= 2``, has non-finite or
        negative entries, or is not symmetric, or ``method`` is unknown. The message names the
        fault and the offending entry.

    Notes
    -----
    Method (sparse): asking an iterative solver for the *smallest* eigenvalues of the singular
    ``L`` invites the zero eigenvalue or λ3 in place of λ2 (``eigsh(which="SM")`` and networkx's
    Lanczos variants do this on some trees). Here the solver never sees the null vector: with
    ``r`` a grounded node and ``L_r`` the Laplacian without row and column ``r`` (positive
    definite on a connected graph), ``b -> P [L_r^{-1} (P b)_{-r}; 0]`` with ``P = I - 11ᵀ/n`` is
    exactly ``L⁺`` (``L y = b`` holds in the rows ``!= r`` by construction and in row ``r`` because
    the columns of ``L`` sum to zero). Its largest eigenvalue is ``1/λ2``; Lanczos converges to it
    at the rate ``λ2/λ3``, to ARPACK's machine-precision tolerance. Accuracy is that of a
    backward-stable solve, comparable to the dense ``eigh``.

    References
    ----------
    M. Fiedler, "Algebraic connectivity of graphs", Czech. Math. J. 23 (1973) 298-305.

    Examples
    --------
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
        if csgraph.connected_components(off, directed=False, return_labels=False) > 1:
            return 0.0
        m = off.nnz // 2
    else:
        off = a
        np.fill_diagonal(off, 0.0)
        linked = off > 0.0
        if not _connected_dense(linked):
            return 0.0
        m = int(np.count_nonzero(linked)) // 2
    if method == "auto":
        if m == n - 1:  # connected with n - 1 edges: a tree
            up = sp.triu(off, k=1, format="coo") if sp.issparse(off) else None
            if up is not None:
                rows, cols, w = up.row, up.col, up.data
            else:
                rows, cols = np.nonzero(np.triu(linked, k=1))
                w = off[rows, cols]
            if np.all(w == 1.0):
                return algebraic_connectivity(_EdgeTree(n, np.stack([rows, cols], axis=1)))
        method = "sparse" if n > _DENSE_MAX_N and 2 * m <= 0.05 * n * n else "dense"
    if method == "dense" or n < 3:
        dense = off.toarray() if sp.issparse(off) else off
        lap = -dense
        lap[np.diag_indices(n)] = dense.sum(axis=1)
        return float(scipy.linalg.eigh(lap, eigvals_only=True, subset_by_index=[1, 1])[0])
    return _lambda2_sparse(sp.csr_array(off), n)


def _connected_dense(linked: np.ndarray) -> bool:
    """Whether the graph of a boolean adjacency matrix is connected (BFS, O(n²) in total)."""
    n = linked.shape[0]
    reached = np.zeros(n, np.bool_)
    reached[0] = True
    frontier = reached.copy()
    while frontier.any():
        nxt = linked[frontier].any(axis=0) & ~reached
        reached |= nxt
        frontier = nxt
    return bool(reached.all())


def _lambda2_sparse(w: sp.csr_array, n: int) -> float:
    """λ2 of a connected graph (``n >= 3``) as ``1 / λmax(L⁺)``.

    See :func:`algebraic_connectivity_of` for why this is exactly the pseudo-inverse.
    """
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
