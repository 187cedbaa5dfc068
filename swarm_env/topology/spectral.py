"""Algebraic connectivity (λ2, the Fiedler value) of trees and of general graphs.

Contract
--------
* :func:`algebraic_connectivity` ``(tree)`` returns λ2 of the Laplacian ``L = D - A`` of a
  :class:`~swarm_env.topology.tree.Tree`; it reads only ``tree.n`` and ``tree.edge_array()``.
  O(n) per shift and about 15 shifts per call, so it can be refreshed after every topology
  change (under 0.1 ms at ``n = 1000`` compiled); accurate to a few 1e-14 relative even where λ2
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
* Backends: the tree kernel is compiled with numba when numba is importable (``HAVE_NUMBA``)
  and runs on numpy/scipy otherwise; ``backend="numba" | "numpy" | "auto"`` chooses explicitly.
  Both are tested against ``numpy.linalg.eigvalsh``.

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

*Costs (one thread, median, on a shared 2-core machine).* Compiled: about 0.004 / 0.006 / 0.015 /
0.06-0.09 ms for random trees with ``n = 15 / 60 / 250 / 1000`` (0.13 ms for the path at
``n = 1000``; ~15 sweeps, ~50 when λ2 is multiple); the first call in a fresh environment compiles
for 2-5 s, later processes load numba's on-disk cache (~0.5 s). The numpy fallback returns the
star's closed form, sends a path to LAPACK's bisection ``dstebz`` on the zero-diagonal tridiagonal
``A(S)`` (``scipy.linalg.eigvalsh_tridiagonal`` with the tolerance at the underflow threshold,
where it attains full relative accuracy; ~1 ms at ``n = 1000``), uses a dense ``eigh`` of ``L`` up
to 320 nodes (~0.1 ms at 15, ~2 ms at 250; error ~ε‖L‖/λ2, at worst ~1e-11 relative there), and
above that eliminates one BFS level at a time for 16 shifts at once from a tree centre (so the
number of levels is the radius): 8-15 ms at ``n = 1000``.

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
from collections.abc import Callable
from typing import Any, Literal, Protocol

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.sparse.linalg import LinearOperator, eigsh, splu

from swarm_env._accel import HAVE_NUMBA, resolve_backend
from swarm_env._accel import njit as _njit

__all__ = [
    "HAVE_NUMBA",
    "PIVMIN",
    "algebraic_connectivity",
    "algebraic_connectivity_of",
    "path_lambda2",
    "tree_laplacian_inertia",
]

Backend = Literal["auto", "numba", "numpy"]

#: Pivots smaller than this in magnitude are treated as exact zeros (see module Notes).
PIVMIN = 2.0**-960
#: Relative width of the final bracket around λ2.
_RTOL = 2.0**-45
#: Shifts per numpy sweep: each level costs a few numpy calls whatever the number of shifts.
_K_NUMPY = 16
#: The numpy backend uses a dense ``eigh`` up to this many nodes (faster there than the sweep).
_NUMPY_DENSE_MAX_N = 320
#: Sweeps are capped so that a broken invariant cannot loop forever.
_MAX_SWEEPS = 400
_TINY = 2.0 * np.finfo(np.float64).tiny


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


# ============================================================================ sequential kernel
# Written once in the numba subset: compiled with njit when numba is present, and otherwise still
# callable as plain Python (slow; a reference for the tests).


def _tree_order_py(n: int, edges: np.ndarray) -> np.ndarray:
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


def _sweep_py(par: np.ndarray, x: float, pivmin: float) -> tuple[int, int, float]:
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


def _make_solver(sweep: Callable[..., tuple[int, int, float]]) -> Callable[..., float]:
    """Bind the λ2 search to a sweep (so that numba compiles the pair together)."""

    def solve(par: np.ndarray, rtol: float, pivmin: float) -> float:
        n = par.shape[0] + 1
        base = n - 1  # A(S) has n - 1 negative eigenvalues and one zero below every σ > 0
        # Lower end: λ2 >= path_lambda2(n) (Fiedler); half of it, verified by a count.
        sn = math.sin(math.pi / (2 * n))
        lo = 2.0 * sn * sn
        glo = np.nan
        for _ in range(2100):
            neg, zer, glo = sweep(par, lo, pivmin)
            if neg - base <= 1:
                break
            lo *= 0.5
        # Upper end: λ2 <= 1 for trees with n >= 3; verified, and doubled while it fails
        # (which is how n = 2, λ2 = 2, gets there).
        hi = 1.0
        ghi = np.nan
        chi = 0
        for _ in range(64):
            neg, zer, ghi = sweep(par, hi, pivmin)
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
            neg, zer, gx = sweep(par, x, pivmin)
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
            neg, zer, gx = sweep(par, b, pivmin)
            cx = neg - base
            if cx <= 1 and cx + zer >= 2:
                return b
            fb, kb = _scaled(1.0 if cx <= 1 else -1.0, gx, lref)
        return b + 0.5 * (c - b)

    return solve


def _scaled_py(sign: float, logg: float, lref: float) -> tuple[float, bool]:
    """``(sign · exp(logg - lref), True)`` clamped to the float range, or ``(sign, False)``.

    The second item says whether the magnitude is known (``logg`` is ``nan`` when the
    Jacobs–Trevisan rule fired); the sign is always known, from the count.
    """
    if logg != logg:
        return sign, False
    z = min(max(logg - lref, -700.0), 700.0)
    return sign * math.exp(z), True


_lambda2_from_order_py = _make_solver(_sweep_py)
_scaled = _scaled_py

if HAVE_NUMBA:
    _scaled = _njit(cache=True)(_scaled_py)
    _tree_order_nb = _njit(cache=True)(_tree_order_py)
    _sweep_nb = _njit(cache=True)(_sweep_py)
    _lambda2_from_order_nb = _njit(cache=True)(_make_solver(_sweep_nb))

    @_njit(cache=True)
    def _lambda2_tree_nb(n: int, edges: np.ndarray, rtol: float, pivmin: float) -> float:
        return _lambda2_from_order_nb(_tree_order_nb(n, edges), rtol, pivmin)

    @_njit(cache=True)
    def _inertia_tree_nb(n: int, edges: np.ndarray, x: float, pivmin: float) -> tuple[int, int]:
        neg, zer, _ = _sweep_nb(_tree_order_nb(n, edges), x, pivmin)
        return neg, zer


def _lambda2_tree_numba(n: int, edges: np.ndarray) -> float:
    """λ2 by the compiled kernel (``n >= 2``; ``edges`` a contiguous ``(n-1, 2)`` int64 array)."""
    if not HAVE_NUMBA:
        raise RuntimeError("the numba backend was requested but numba is not importable")
    return float(_lambda2_tree_nb(n, edges, _RTOL, PIVMIN))


# ============================================================================ numpy kernel
class _Levels:
    """A tree in BFS order from a centre, cut into levels for a vectorised children-first sweep.

    Attributes
    ----------
    n : int
        Number of nodes; label 0 is the root.
    levels : list of tuple
        Deepest level first. Each ``(s, e, pidx, gstart, sizes)``: the level's nodes are the
        labels ``s..e-1``, grouped by parent in increasing parent order (a BFS property);
        ``pidx`` holds the distinct parents, ``gstart`` each group's first offset in ``s..e-1``,
        ``sizes`` the group sizes.
    """

    __slots__ = ("levels", "n")

    def __init__(self, n: int, edges: np.ndarray) -> None:
        self.n = n
        if n == 1:
            self.levels: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
            return
        g = _tree_csr(n, edges)
        # A centre minimises the depth (the number of sequential numpy steps); it is the middle
        # of a longest path a..b, found by the classical double sweep.
        d0 = csgraph.shortest_path(g, unweighted=True, indices=0)
        if not np.all(np.isfinite(d0)):
            raise ValueError("the edges do not connect all n nodes (not a spanning tree)")
        a = int(np.argmax(d0))
        da = csgraph.shortest_path(g, unweighted=True, indices=a)
        b = int(np.argmax(da))
        db = csgraph.shortest_path(g, unweighted=True, indices=b)
        on_path = np.flatnonzero(da + db == da[b])
        root = int(on_path[np.argmin(np.maximum(da[on_path], db[on_path]))])
        order, pred = csgraph.breadth_first_order(g, root, directed=False)
        new = np.empty(n, np.int64)
        new[order] = np.arange(n)
        depth = csgraph.shortest_path(g, unweighted=True, indices=root)[order].astype(np.int64)
        par = np.full(n, -1, np.int64)
        par[1:] = new[pred[order[1:]]]
        starts = np.flatnonzero(np.diff(depth)) + 1  # first label of each level >= 1
        ends = np.append(starts[1:], n)
        levels = []
        for s, e in zip(starts[::-1], ends[::-1], strict=True):
            ps = par[s:e]
            gstart = np.flatnonzero(np.r_[True, ps[1:] != ps[:-1]])
            sizes = np.diff(np.append(gstart, e - s))
            levels.append((int(s), int(e), ps[gstart], gstart, sizes))
        self.levels = levels


def _tree_csr(n: int, edges: np.ndarray) -> sp.csr_array:
    u = edges[:, 0]
    v = edges[:, 1]
    return sp.csr_array(
        (np.ones(2 * (n - 1)), (np.concatenate([u, v]), np.concatenate([v, u]))), shape=(n, n)
    )


def _sweep_levels(lv: _Levels, xs: np.ndarray, pivmin: float) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`_sweep_py`: one numpy step per BFS level, all shifts at once.

    A fast pass ignores the zero-pivot rule; if any pivot it divided by was below ``pivmin``
    (or not finite), the careful pass recomputes the sweep with the rule. Without such a pivot
    the two passes do the same arithmetic. Returns ``(neg, zer)`` for ``A(S) - sqrt(x) I``.
    """
    res = _sweep_levels_fast(lv, xs, pivmin)
    return res if res is not None else _sweep_levels_careful(lv, xs, pivmin)


def _count(a: np.ndarray, ae: np.ndarray, pivmin: float) -> tuple[np.ndarray, np.ndarray]:
    tiny_a = np.abs(a) < pivmin
    tiny_e = np.abs(ae[1:]) < pivmin  # row 0 is the root, which has no parent edge
    neg = np.count_nonzero((a < 0.0) & ~tiny_a, axis=0) + np.count_nonzero(
        (ae[1:] < 0.0) & ~tiny_e, axis=0
    )
    zer = np.count_nonzero(tiny_a, axis=0) + np.count_nonzero(tiny_e, axis=0)
    return neg.astype(np.int64), zer.astype(np.int64)


def _sweep_levels_fast(
    lv: _Levels, xs: np.ndarray, pivmin: float
) -> tuple[np.ndarray, np.ndarray] | None:
    n = lv.n
    negsig = -np.sqrt(xs)
    a = np.broadcast_to(negsig, (n, xs.shape[0])).copy()  # pivots of the original nodes
    ae = np.empty_like(a)  # pivots of the edge nodes (row i: the edge from i to its parent)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for s, e, pidx, gstart, _sizes in lv.levels:
            np.subtract(negsig, 1.0 / a[s:e], out=ae[s:e])
            a[pidx] -= np.add.reduceat(1.0 / ae[s:e], gstart, axis=0)
    if n > 1 and not (np.abs(a[1:]).min() >= pivmin and np.abs(ae[1:]).min() >= pivmin):
        return None  # a tiny, zero or non-finite divisor: the careful pass decides
    return _count(a, ae, pivmin)


def _sweep_levels_careful(
    lv: _Levels, xs: np.ndarray, pivmin: float
) -> tuple[np.ndarray, np.ndarray]:
    n = lv.n
    negsig = -np.sqrt(xs)
    a = np.broadcast_to(negsig, (n, xs.shape[0])).copy()
    ae = np.zeros_like(a)
    fixed = np.zeros(a.shape, np.bool_)  # cut by the Jacobs–Trevisan rule: pivot -1/2
    with np.errstate(divide="ignore", invalid="ignore"):
        for s, e, pidx, gstart, sizes in lv.levels:
            ch = a[s:e]  # view: the pivots of this level are final
            cut = fixed[s:e]
            small_i = ~cut & (np.abs(ch) < pivmin)  # J&T at the edge node above i
            live = ~cut & ~small_i
            ch[small_i] = 2.0
            ce = np.where(live, negsig - 1.0 / np.where(live, ch, 1.0), negsig)
            ce[small_i] = -0.5
            # J&T at the parent p (a cut child's edge pivot is -σ, zero only at σ = 0)
            small_e = ~small_i & (np.abs(ce) < pivmin)
            cs = np.cumsum(small_e, axis=0)
            before = np.repeat(cs[gstart] - small_e[gstart], sizes, axis=0)
            first = small_e & (cs - before == 1)
            pfix = np.logical_or.reduceat(small_e, gstart, axis=0)
            ce[small_e] = 0.0
            ce[first] = 2.0
            feeds = ~small_i & ~small_e & ~np.repeat(pfix, sizes, axis=0)
            contrib = np.where(feeds, 1.0 / np.where(feeds, ce, 1.0), 0.0)
            a[pidx] -= np.add.reduceat(contrib, gstart, axis=0)
            a[pidx] = np.where(pfix, -0.5, a[pidx])
            fixed[pidx] |= pfix
            ae[s:e] = ce
    return _count(a, ae, pivmin)


def _lambda2_levels(lv: _Levels, kk: int, rtol: float, pivmin: float) -> float:
    """Multisection for λ2 on :func:`_sweep_levels` (the same rules as the compiled driver)."""
    n = lv.n
    base = n - 1
    lo = 0.5 * path_lambda2(n)
    for _ in range(2100):
        neg, _zer = _sweep_levels(lv, np.array([lo]), pivmin)
        if neg[0] - base <= 1:
            break
        lo *= 0.5
    hi = 1.0
    for _ in range(64):
        neg, zer = _sweep_levels(lv, np.array([hi]), pivmin)
        if neg[0] - base >= 2:
            break
        if neg[0] - base + zer[0] >= 2:
            return hi
        lo, hi = hi, 2.0 * hi
    frac = np.arange(1, kk + 1) / (kk + 1.0)
    for _ in range(_MAX_SWEEPS):
        if hi - lo <= rtol * lo:
            break
        xs = lo * (hi / lo) ** frac if hi > 2.0 * lo else lo + (hi - lo) * frac
        neg, zer = _sweep_levels(lv, xs, pivmin)
        cnt = neg - base
        above = xs[cnt >= 2]
        new_hi = min(hi, float(above.min())) if above.size else hi
        ok = (xs < new_hi) & (cnt <= 1)
        exact = ok & (cnt + zer >= 2)
        if exact.any():
            return float(xs[np.argmax(exact)])
        new_lo = max(lo, float(xs[ok].max())) if ok.any() else lo
        if new_lo == lo and new_hi == hi:
            break
        lo, hi = new_lo, new_hi
    return lo + 0.5 * (hi - lo)


def _lambda2_tree_numpy(n: int, edges: np.ndarray) -> float:
    """λ2 without numba (``n >= 3``): closed form, LAPACK, dense or level-vectorised sweep.

    The star is ``1.0`` exactly. A path goes to LAPACK's bisection on its zero-diagonal ``A(S)``
    (tridiagonal of order ``2n - 1``; its ``(n+1)``-th eigenvalue is ``sqrt(λ2)``). Up to
    ``_NUMPY_DENSE_MAX_N`` nodes a dense ``eigh`` is faster than the level sweep.
    """
    deg = np.bincount(edges.ravel(), minlength=n)
    if deg.max() == n - 1:
        return 1.0  # a star (n - 1 edges at one node): spectrum 0, 1 (n - 2 times), n
    if deg.max() <= 2:
        order = csgraph.breadth_first_order(
            _tree_csr(n, edges), int(np.argmin(deg)), directed=False, return_predecessors=False
        )
        if order.shape[0] != n:
            raise ValueError("the edges do not connect all n nodes (not a spanning tree)")
        sig = scipy.linalg.eigvalsh_tridiagonal(
            np.zeros(2 * n - 1), np.ones(2 * n - 2), select="i", select_range=(n, n), tol=_TINY
        )[0]
        return float(sig * sig)
    if n <= _NUMPY_DENSE_MAX_N:
        lap = np.zeros((n, n))
        lap[edges[:, 0], edges[:, 1]] = -1.0
        lap[edges[:, 1], edges[:, 0]] = -1.0
        if not _connected_dense(lap != 0.0):
            raise ValueError("the edges do not connect all n nodes (not a spanning tree)")
        lap[np.diag_indices(n)] = deg
        return float(scipy.linalg.eigh(lap, eigvals_only=True, subset_by_index=[1, 1])[0])
    return _lambda2_levels(_Levels(n, edges), _K_NUMPY, _RTOL, PIVMIN)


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


def _resolve_backend(backend: str) -> str:
    # HAVE_NUMBA is read at call time, so tests can run this module as if numba were absent.
    return resolve_backend(backend, HAVE_NUMBA)


def algebraic_connectivity(tree: _TreeLike, *, backend: Backend = "auto") -> float:
    """Algebraic connectivity λ2 of a tree's Laplacian ``L = D - A``.

    Parameters
    ----------
    tree : Tree
        Any object with ``.n`` and ``.edge_array()`` (an ``(n - 1, 2)`` int array of the edges of
        a spanning tree on ``0..n-1``), normally a :class:`~swarm_env.topology.tree.Tree`.
    backend : {"auto", "numba", "numpy"}
        ``"auto"`` uses the compiled kernel when numba is installed; ``"numpy"`` never touches
        numba (level-vectorised sweep; LAPACK bisection for a path).

    Returns
    -------
    float
        λ2, to a few 1e-14 relative; exactly ``2.0`` for ``n = 2`` and ``1.0`` for a star.

    Raises
    ------
    ValueError
        If ``n < 2`` (λ2 is undefined on one node), the edge array has the wrong shape or does not
        form a spanning tree, or ``backend`` is not one of the three names.
    RuntimeError
        If ``backend="numba"`` and numba is not importable.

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
    which = _resolve_backend(backend)
    n, edges = _tree_input(tree, "algebraic_connectivity")
    if n == 1:
        raise ValueError("λ2 is undefined for a tree on n = 1 node; need n >= 2")
    if n == 2:
        return 2.0  # K2: eigenvalues 0 and 2
    if which == "numba":
        return _lambda2_tree_numba(n, edges)
    return _lambda2_tree_numpy(n, edges)


def tree_laplacian_inertia(
    tree: _TreeLike, x: float, *, backend: Backend = "auto", pivmin: float = PIVMIN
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
    backend : {"auto", "numba", "numpy"}
        ``"numpy"`` runs the level-vectorised sweep.
    pivmin : float
        Pivots with ``|a| < pivmin`` count as exact zeros; exposed to test that branch.

    Raises
    ------
    ValueError
        If ``x`` or ``pivmin`` is not finite, ``pivmin <= 0``, or the edges are not a tree.
    """
    which = _resolve_backend(backend)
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
    if which == "numba":
        nega, zer = _inertia_tree_nb(n, edges, x, pivmin)
    else:
        negs, zers = _sweep_levels(_Levels(n, edges), np.array([x]), pivmin)
        nega, zer = int(negs[0]), int(zers[0])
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
