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
are the boundary arcs. The sweep is compiled (numba): one circle at a time, its overlapping
neighbours found in a cell list of side ``2r`` (wider for swarms spanning more than ``1e9``
disk diameters, so that the int64 cell keys cannot overflow), its covered intervals sorted in
place. Cost: ``O(N + P log P)`` for ``P`` overlapping pairs. The tests check it against shapely,
a grid bracket and a vectorised numpy oracle.

Degenerate cases: all disks share one radius, so one disk contains another only when the
two coincide; coincident centres (found as zero-length pairs) are merged before the
sweep, since a union counts a disk once. Tangent disks (``d == 2r``) touch in a point
and do not overlap. Centres are shifted to their mean before summing, so the terms of
Green's sum stay of the size of the swarm rather than of its absolute coordinates.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

__all__ = ["convex_hull_area", "coverage_area"]

# At most this many cells per axis: keeps the int64 cell keys far from overflow.
_MAX_CELLS = 1e9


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


@njit(cache=True)
def _union_area(pts: np.ndarray, radius: float) -> float:
    """The sweep: one circle at a time, overlapping neighbours from a cell list.

    ``pts`` are distinct-or-not centres already shifted to their mean. A centre equal to an
    earlier one (lower index) contributes nothing, which merges coincident disks.
    """
    n = pts.shape[0]
    reach = 2.0 * radius
    reach2 = reach * reach
    two_pi = 2.0 * math.pi
    xmin = pts[0, 0]
    ymin = pts[0, 1]
    xmax = xmin
    ymax = ymin
    for i in range(1, n):
        xmin = min(xmin, pts[i, 0])
        ymin = min(ymin, pts[i, 1])
        xmax = max(xmax, pts[i, 0])
        ymax = max(ymax, pts[i, 1])
    # Cells of side >= 2r: every overlapping neighbour lies in the 3 x 3 block around a centre
    # (candidates farther than 2r are rejected by the distance test below).
    side = max(reach, max(xmax - xmin, ymax - ymin) / _MAX_CELLS)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    ncy = 1
    for i in range(n):
        cx[i] = int((pts[i, 0] - xmin) / side)
        cy[i] = int((pts[i, 1] - ymin) / side)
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


def coverage_area(positions: ArrayLike, r: float) -> float:
    """Area of the union of the disks of radius ``r`` centred at ``positions``.

    Parameters
    ----------
    positions : array_like, shape (N, 2)
        Disk centres (metres). ``N = 0`` is allowed and gives 0.
    r : float
        Common disk radius, > 0 (metres).

    Returns
    -------
    float
        The exact area of the union (square metres), up to floating-point rounding.

    Raises
    ------
    ValueError
        If ``positions`` is not an ``(N, 2)`` finite array or ``r`` is not positive and finite.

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
    if len(pts) == 0:
        return 0.0
    n = len(pts)
    disk = math.pi * radius * radius
    if n == 1:
        return disk
    pts = pts - pts.sum(axis=0) / n
    return float(_union_area(np.ascontiguousarray(pts), radius))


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
