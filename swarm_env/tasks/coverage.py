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
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.tasks.base import Preset, Task, TaskState, features, register

__all__ = ["CoverageTask", "convex_hull_area", "coverage_area"]


def _as_points(positions: ArrayLike) -> NDArray[np.float64]:
    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(
            f"positions must be an (N, 2) array of planar points, got shape {pts.shape}"
        )
    if not np.all(np.isfinite(pts)):
        raise ValueError("positions must be finite (found NaN or inf)")
    return pts


def _check_radius(r: float) -> float:
    try:
        radius = float(r)
    except (TypeError, ValueError):
        radius = math.nan
    if not math.isfinite(radius) or radius <= 0.0:
        raise ValueError(f"r must be a positive finite number, got {r!r}")
    return radius


def coverage_area(positions: ArrayLike, r: float) -> float:
    """Area (m²) of the union of the disks of radius ``r > 0`` centred at the ``(N, 2)``
    ``positions`` (``N = 0`` gives 0), exact up to rounding (method:
    :mod:`swarm_env.tasks._union_area`).

    Coincident centres count once; the result lies between ``pi r^2`` (all centres equal) and
    ``N pi r^2`` (pairwise at least ``2r`` apart). ``ValueError`` for a malformed argument.

    >>> round(coverage_area([[0.0, 0.0], [1.0, 0.0]], 1.0), 6)  # two unit disks, 1 apart
    5.054816
    """
    pts = _as_points(positions)
    radius = _check_radius(r)
    n = len(pts)
    if n <= 1:
        return n * math.pi * radius * radius
    from swarm_env.tasks._union_area import union_area  # numba on first use only

    # Centred, so that Green's terms stay of the swarm's size.
    pts = pts - pts.sum(axis=0) / n
    return float(union_area(np.ascontiguousarray(pts), radius))


def convex_hull_area(positions: ArrayLike) -> float:
    """Area (m²) of the convex hull of the ``(N, 2)`` ``positions``; 0 for fewer than three
    distinct points and for collinear ones. ``ValueError`` for a malformed argument.

    Qhull (:class:`scipy.spatial.ConvexHull`) refuses flat input: then points whose centred
    second singular value is below ``1e-9`` times the first are collinear (0), others are re-run
    with joggled input (``QJ``, relative error about ``1e-11``).
    """
    from scipy.spatial import ConvexHull, QhullError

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
        return state.metrics["coverage"] / self._norm

    def target_met(self, state: TaskState) -> bool:
        return False  # no target: episodes end by truncation

    def task_features(self) -> np.ndarray:
        return self._features
