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
every circle are merged in one vectorised pass (a sort by ``(circle, start)`` and a running
maximum of the interval ends), and the gaps between them are the boundary arcs. Cost:
``O(P log P)`` for ``P`` overlapping pairs, found with a dense distance matrix for small
swarms and a k-d tree for large ones.

Degenerate cases: all disks share one radius, so one disk contains another only when the
two coincide; coincident centres (found as zero-length pairs) are merged before the
sweep, since a union counts a disk once. Tangent disks (``d == 2r``) touch in a point
and do not overlap. Centres are shifted to their mean before summing, so the terms of
Green's sum stay of the size of the swarm rather than of its absolute coordinates.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError, cKDTree

__all__ = ["convex_hull_area", "coverage_area"]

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
    5.054815
    """
    pts = _as_points(positions)
    radius = _check_radius(r)
    if len(pts) == 0:
        return 0.0
    n = len(pts)
    disk = math.pi * radius * radius
    if n == 1:
        return disk
    pts = pts - pts.mean(axis=0)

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
    # Clip guards arccos against d / 2r rounding a hair above 1 (it cannot: d < 2r, kept
    # for safety at no cost).
    half = np.arccos(np.clip(d / (2.0 * radius), -1.0, 1.0))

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
