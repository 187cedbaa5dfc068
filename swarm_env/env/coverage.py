"""Coverage geometry: the exact area of a union of equal disks, and the convex-hull area.

Contract
--------
* :func:`coverage_area` returns the area of the union of the disks of radius ``r``
  centred at ``positions`` -- exactly, up to floating-point rounding (no raster, no
  polygon approximation). It is what the ``coverage`` objective rewards.
* :func:`convex_hull_area` returns the area of the convex hull of ``positions``; 0 for
  fewer than three distinct points or for collinear points.

Both are pure functions of their arguments, raise :class:`ValueError` on malformed input
(wrong shape, non-finite values, a non-positive radius) and never modify their inputs.

Method (``coverage_area``)
--------------------------
Green's theorem turns the area of a region into a line integral over its boundary,
``A = 1/2 \\oint (x dy - y dx)``. The boundary of a union of disks is made of the arcs of
the circles that no other disk covers, each traversed counter-clockwise around its own
circle (which is clockwise around a hole, as Green's theorem needs). For an arc of the
circle with centre ``(cx, cy)`` and radius ``r`` from angle ``t1`` to ``t2``::

    1/2 * [ r^2 (t2 - t1) + r cx (sin t2 - sin t1) - r cy (cos t2 - cos t1) ]

Disk ``j`` at distance ``0 < d < 2r`` from disk ``i`` covers the arc of circle ``i``
centred on the bearing of ``j`` with half-width ``arccos(d / 2r)``. The covered intervals of
each circle are sorted and merged (a running maximum of their ends); the gaps between them
are the boundary arcs. Cost: ``O(N + P log P)`` for ``P`` overlapping pairs.

Two implementations of this method, tested against each other and against shapely and a
grid: a compiled one (numba, one circle at a time, neighbours from a cell list of side
``2r``; used when numba is importable) and a vectorised numpy one (all circles in one sort,
pairs from a dense distance matrix for small swarms and a k-d tree for large ones). Median
cost per call on one thread, for the env's random connected placements with ``r = 0.75``
(numba / numpy): about 0.02 / 0.08 ms at ``N = 15``, 0.05 / 0.19 ms at 60, 0.35 / 0.41 ms at
250 and 2 / 2 ms at 1000.

Degenerate cases: all disks share one radius, so one disk contains another only when the
two coincide; coincident centres (found as zero-length pairs) are merged before the
sweep, since a union counts a disk once. Tangent disks (``d == 2r``) touch in a point
and do not overlap. Centres are shifted to their mean before summing, so the terms of
Green's sum stay of the size of the swarm rather than of its absolute coordinates.
"""

from __future__ import annotations

import functools
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError, cKDTree

from swarm_env._accel import HAVE_NUMBA, resolve_backend
from swarm_env._accel import njit as _njit

__all__ = ["HAVE_NUMBA", "convex_hull_area", "coverage_area"]

Backend = Literal["auto", "numba", "numpy"]

_TWO_PI = 2.0 * math.pi
# Below this many (distinct) centres a dense distance matrix beats building a k-d tree.
_DENSE_PAIRS_MAX_N = 40
# Offset between circles in the merged sweep; any value > 2*pi keeps circles apart.
_GROUP_STRIDE = 8.0


def _as_points(positions: ArrayLike, name: str = "positions") -> NDArray[np.float64]:
    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{name} must be an (N, 2) array of planar points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    return pts


def _check_radius(r: float) -> float:
    try:
        radius = float(r)
    except (TypeError, ValueError):
        raise ValueError(f"r must be a positive finite number, got {r!r}") from None
    if not math.isfinite(radius) or radius <= 0.0:
        raise ValueError(f"r must be a positive finite number, got {r!r}")
    return radius


@functools.lru_cache(maxsize=64)
def _upper_pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    i, j = np.triu_indices(n, k=1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def _overlapping_pairs(
    pts: NDArray[np.float64], reach: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Index pairs ``i < j`` of centres closer than ``reach`` (coincident ones included)."""
    n = len(pts)
    if n <= _DENSE_PAIRS_MAX_N:
        i, j = _upper_pairs(n)
    else:
        pairs = cKDTree(pts).query_pairs(reach, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
    delta = pts[j] - pts[i]
    d = np.hypot(delta[:, 0], delta[:, 1])
    # Strict: tangent disks (d == reach) share one point and cover no arc of each other.
    keep = d < reach
    return i[keep], j[keep], d[keep]


def _union_area_py(pts: np.ndarray, radius: float) -> float:
    """Sequential form of the sweep (numba subset): one circle at a time, cell-list search.

    ``pts`` are distinct-or-not centres already shifted to their mean. A centre equal to an
    earlier one (lower index) contributes nothing, which merges coincident disks.
    """
    n = pts.shape[0]
    reach = 2.0 * radius
    reach2 = reach * reach
    two_pi = 2.0 * math.pi
    xmin = pts[0, 0]
    ymin = pts[0, 1]
    for i in range(1, n):
        xmin = min(xmin, pts[i, 0])
        ymin = min(ymin, pts[i, 1])
    # Cells of side 2r: every overlapping neighbour lies in the 3 x 3 block around a centre.
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    ncy = 1
    for i in range(n):
        cx[i] = int((pts[i, 0] - xmin) / reach)
        cy[i] = int((pts[i, 1] - ymin) / reach)
        ncy = max(ncy, cy[i] + 1)
    key = cx * (ncy + 2) + cy
    order = np.argsort(key)
    skey = key[order]

    starts = np.empty(2 * n + 2, np.float64)
    ends = np.empty(2 * n + 2, np.float64)
    total = 0.0
    r2 = radius * radius
    for i in range(n):
        xi = pts[i, 0]
        yi = pts[i, 1]
        m = 0
        buried = False
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                k = (cx[i] + dx) * (ncy + 2) + (cy[i] + dy)
                lo = np.searchsorted(skey, k)
                q = lo
                while q < n and skey[q] == k:
                    j = order[q]
                    q += 1
                    if j == i:
                        continue
                    ex = pts[j, 0] - xi
                    ey = pts[j, 1] - yi
                    d2 = ex * ex + ey * ey
                    if d2 >= reach2:
                        continue
                    if d2 == 0.0:
                        if j < i:
                            buried = True  # an earlier copy of this disk draws it
                        continue
                    d = math.sqrt(d2)
                    half = math.acos(d / reach)
                    s = (math.atan2(ey, ex) - half) % two_pi
                    e = s + 2.0 * half
                    if e > two_pi:
                        starts[m] = s
                        ends[m] = two_pi
                        m += 1
                        starts[m] = 0.0
                        ends[m] = e - two_pi
                        m += 1
                    else:
                        starts[m] = s
                        ends[m] = e
                        m += 1
        if buried:
            continue
        if m == 0:
            total += math.pi * r2
            continue
        # Insertion sort by start: a circle has few overlapping neighbours, and sorting in
        # place avoids an allocation per circle.
        for p in range(1, m):
            s = starts[p]
            e = ends[p]
            q = p - 1
            while q >= 0 and starts[q] > s:
                starts[q + 1] = starts[q]
                ends[q + 1] = ends[q]
                q -= 1
            starts[q + 1] = s
            ends[q + 1] = e
        run = ends[0]
        first = starts[0]
        acc = 0.0
        for p in range(1, m):
            s = starts[p]
            if s > run:
                acc += r2 * (s - run) + radius * (
                    xi * (math.sin(s) - math.sin(run)) - yi * (math.cos(s) - math.cos(run))
                )
            run = max(run, ends[p])
        t2 = first + two_pi
        if t2 > run:
            acc += r2 * (t2 - run) + radius * (
                xi * (math.sin(t2) - math.sin(run)) - yi * (math.cos(t2) - math.cos(run))
            )
        total += 0.5 * acc
    return total


_union_area_nb = _njit(cache=True)(_union_area_py) if HAVE_NUMBA else None


def _resolve_backend(backend: str) -> str:
    # HAVE_NUMBA is read at call time, so tests can run this module as if numba were absent.
    return resolve_backend(backend, HAVE_NUMBA)


def coverage_area(positions: ArrayLike, r: float, *, backend: Backend = "auto") -> float:
    """Area of the union of the disks of radius ``r`` centred at ``positions``.

    Parameters
    ----------
    positions : array_like, shape (N, 2)
        Disk centres (metres). ``N = 0`` is allowed and gives 0.
    r : float
        Common disk radius, > 0 (metres).
    backend : {"auto", "numba", "numpy"}
        ``"auto"`` runs the compiled sweep when numba is importable, else the vectorised numpy
        one; both implement the same method and are tested against each other.

    Returns
    -------
    float
        The exact area of the union (square metres), up to floating-point rounding.

    Raises
    ------
    ValueError
        If ``positions`` is not an ``(N, 2)`` finite array, ``r`` is not positive and finite,
        or ``backend`` is unknown.
    RuntimeError
        If ``backend="numba"`` and numba is not importable.

    Notes
    -----
    See the module docstring for the method (Green's theorem over the uncovered arcs).
    Coincident centres count once. The result lies between ``pi r^2`` (all centres equal)
    and ``N pi r^2`` (pairwise at least ``2r`` apart).

    Examples
    --------
    >>> round(coverage_area([[0.0, 0.0], [1.0, 0.0]], 1.0), 6)  # two unit disks, 1 apart
    5.054816
    """
    pts = _as_points(positions)
    radius = _check_radius(r)
    which = _resolve_backend(backend)
    if len(pts) == 0:
        return 0.0
    n = len(pts)
    disk = math.pi * radius * radius
    if n == 1:
        return disk
    pts = pts - pts.sum(axis=0) / n
    if which == "numba":
        span = pts.max(axis=0) - pts.min(axis=0)
        # The cell keys are int64: swarms spanning more than ~1e9 disk diameters per axis
        # take the numpy path instead of overflowing them.
        if float(span.max()) / (2.0 * radius) < 1e9:
            return float(_union_area_nb(np.ascontiguousarray(pts), radius))

    i, j, d = _overlapping_pairs(pts, 2.0 * radius)
    coincident = d == 0.0
    if coincident.any():
        # Keep the lowest index of every group of coincident centres: each later copy
        # appears as ``j`` of a zero-length pair with it. (A zero-length pair would still give
        # the right area -- bearing 0, two complementary half circles -- but only through
        # that exact cancellation; merging is cheaper and does not rely on it.)
        dropped = np.zeros(n, dtype=bool)
        dropped[j[coincident]] = True
        keep = ~(dropped[i] | dropped[j])
        i, j, d = i[keep], j[keep], d[keep]
        n -= int(dropped.sum())
    if len(d) == 0:
        return n * disk

    delta = pts[j] - pts[i]
    bearing = np.arctan2(delta[:, 1], delta[:, 0])  # direction i -> j
    # d < 2r, so the correctly rounded quotient is <= 1 and arccos is defined.
    half = np.arccos(d / (2.0 * radius))

    # Every pair covers one interval on each of its two circles.
    owner = np.concatenate([i, j])
    centre = np.concatenate([bearing, bearing + math.pi])
    half2 = np.concatenate([half, half])
    start = np.mod(centre - half2, _TWO_PI)
    end = start + 2.0 * half2

    # Split intervals that pass angle 2*pi into [start, 2pi] and [0, end - 2pi].
    wraps = end > _TWO_PI
    owner = np.concatenate([owner, owner[wraps]])
    start = np.concatenate([start, np.zeros(int(wraps.sum()))])
    end = np.concatenate([np.minimum(end, _TWO_PI), end[wraps] - _TWO_PI])

    # One global sweep: circles are separated by an offset larger than any angle, so a
    # global running maximum of the ends is a per-circle running maximum.
    offset = owner * _GROUP_STRIDE
    order = np.argsort(start + offset)
    owner = owner[order]
    s = start[order]
    e_run = np.maximum.accumulate((end + offset)[order]) - owner * _GROUP_STRIDE

    first = np.ones(len(owner), dtype=bool)
    first[1:] = owner[1:] != owner[:-1]
    last = np.ones(len(owner), dtype=bool)
    last[:-1] = first[1:]

    # Gaps inside a circle's sorted intervals: from the running end to the next start.
    inner = ~first
    inner_idx = np.flatnonzero(inner)
    gap_mask = s[inner_idx] > e_run[inner_idx - 1]
    gap_idx = inner_idx[gap_mask]
    arc_owner = [owner[gap_idx]]
    arc_t1 = [e_run[gap_idx - 1]]
    arc_t2 = [s[gap_idx]]

    # The gap through angle 0: from the circle's last running end to its first start + 2pi.
    first_idx = np.flatnonzero(first)
    last_idx = np.flatnonzero(last)
    wrap_t1 = e_run[last_idx]
    wrap_t2 = s[first_idx] + _TWO_PI
    wrap_mask = wrap_t2 > wrap_t1
    arc_owner.append(owner[first_idx][wrap_mask])
    arc_t1.append(wrap_t1[wrap_mask])
    arc_t2.append(wrap_t2[wrap_mask])

    a_owner = np.concatenate(arc_owner)
    t1 = np.concatenate(arc_t1)
    t2 = np.concatenate(arc_t2)
    cx = pts[a_owner, 0]
    cy = pts[a_owner, 1]
    partial = 0.5 * (
        radius * radius * (t2 - t1)
        + radius * cx * (np.sin(t2) - np.sin(t1))
        - radius * cy * (np.cos(t2) - np.cos(t1))
    )

    # Circles that no other disk reaches contribute their whole disk.
    n_free = n - len(first_idx)
    return float(partial.sum() + n_free * disk)


def convex_hull_area(positions: ArrayLike) -> float:
    """Area of the convex hull of ``positions``.

    Parameters
    ----------
    positions : array_like, shape (N, 2)
        Planar points (metres).

    Returns
    -------
    float
        The hull's area (square metres); 0 for fewer than three distinct points and for
        collinear points.

    Raises
    ------
    ValueError
        If ``positions`` is not an ``(N, 2)`` finite array.

    Notes
    -----
    Uses :class:`scipy.spatial.ConvexHull` (Qhull; in 2-D its ``volume`` is the area).
    Qhull refuses flat input; the points are then tested for collinearity (second singular
    value of the centred points below ``1e-9`` times the first, i.e. the hull is thinner than
    a billionth of its length) and give 0, otherwise Qhull is re-run with joggled input
    (``QJ``), whose relative error is about ``1e-11``.
    """
    pts = _as_points(positions)
    if len(pts) < 3:
        return 0.0
    pts = np.unique(pts, axis=0)
    if len(pts) < 3:
        return 0.0
    pts = pts - pts.mean(axis=0)
    try:
        return float(ConvexHull(pts).volume)
    except QhullError:
        sv = np.linalg.svd(pts, compute_uv=False)
        if sv[1] <= 1e-9 * sv[0]:
            return 0.0
        return float(ConvexHull(pts, qhull_options="QJ").volume)
