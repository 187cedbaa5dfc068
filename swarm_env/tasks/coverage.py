"""``coverage``: maximise the area covered by the robots' sensing disks; its geometry.

Contract
--------
* :class:`CoverageTask`: ``Φ = A / (N π r²)``, the area ``A`` of the union of the robots' disks
  of radius ``r = r_sense`` (``SwarmConfig.r_sense``, default ``R_mission / 2``) as a fraction of
  its upper bound, ``N`` disjoint disks, so ``Φ`` lies in ``[1/N, 1]``. No target: it never
  terminates an episode (only truncation does). Target ``"max"`` only. Task features
  ``[0, 1, 1, r_sense / R_range]``. It needs the env metric ``"coverage"``
  (= :func:`coverage_area` of the positions at ``r_sense``). Preset ``Coverage``; no goal.
* :func:`coverage_area` returns the area of the union of the disks of radius ``r`` centred at
  ``positions`` -- exactly, up to floating-point rounding (no raster, no polygon approximation).
* :func:`convex_hull_area` returns the area of the convex hull of ``positions``; 0 for
  fewer than three distinct points or for collinear points.

Both functions are pure, raise :class:`ValueError` on malformed input (wrong shape, non-finite
values, a non-positive radius) and never modify their inputs.

Method (``coverage_area``)
--------------------------
Green's theorem, ``A = 1/2 \\oint (x dy - y dx)``, over the boundary of the union: the arcs of
each circle that no other disk covers, counter-clockwise around their own circle. An arc of the
circle with centre ``(cx, cy)`` from angle ``t1`` to ``t2`` contributes
``1/2 [r^2 (t2 - t1) + r cx (sin t2 - sin t1) - r cy (cos t2 - cos t1)]``. Disk ``j`` at
distance ``0 < d < 2r`` covers the arc of circle ``i`` centred on the bearing of ``j`` with
half-width ``arccos(d / 2r)``; each circle's covered intervals are sorted and merged, and the
gaps are the boundary arcs. The compiled sweep (numba) finds overlapping neighbours in a cell
list of side ``2r`` (wider beyond ``1e9`` cells per axis, so int64 cell keys cannot overflow):
``O(N + P log P)`` for ``P`` overlapping pairs. Coincident centres count once; tangent disks do
not overlap; centres are shifted to their mean so Green's terms stay of the swarm's size.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from swarm_env.tasks.base import Preset, Task, TaskState, features, register

__all__ = ["CoverageTask", "convex_hull_area", "coverage_area"]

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
    """Area (m²) of the union of the disks of radius ``r > 0`` centred at the ``(N, 2)``
    ``positions`` (``N = 0`` gives 0), exact up to rounding (method: module docstring).

    Coincident centres count once; the result lies between ``pi r^2`` (all centres equal) and
    ``N pi r^2`` (pairwise at least ``2r`` apart). ``ValueError`` for a malformed argument.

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
    """Area (m²) of the convex hull of the ``(N, 2)`` ``positions``; 0 for fewer than three
    distinct points and for collinear ones. ``ValueError`` for a malformed argument.

    Qhull (:class:`scipy.spatial.ConvexHull`; in 2-D its ``volume`` is the area) refuses flat
    input; the points are then tested for collinearity (second singular value of the centred
    points below ``1e-9`` times the first) and give 0, else Qhull is re-run with joggled input
    (``QJ``, relative error about ``1e-11``).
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


@register
class CoverageTask(Task):
    """The coverage task of a ``SwarmConfig`` (reads ``r_sense``, ``n_robots``, ``R_range``)."""

    name = "coverage"
    metrics = ("coverage",)
    presets = {"Coverage": Preset({"objective": "coverage", "target": "max"})}

    def __init__(self, config: Any) -> None:
        self.r_sense = float(config.r_sense)
        self.n = config.n_robots
        self._norm = self.n * math.pi * self.r_sense * self.r_sense
        self._features = features(0.0, 1.0, 1.0, self.r_sense / config.R_range)

    def potential(self, state: TaskState) -> float:
        """Covered area / ``(N π r_sense²)``, in ``[1/N, 1]``."""
        return state.metrics["coverage"] / self._norm

    def target_met(self, state: TaskState) -> bool:
        """Never: coverage has no target; episodes end by truncation."""
        return False

    def task_features(self) -> np.ndarray:
        """``[0, 1, 1, r_sense / R_range]``."""
        return self._features
