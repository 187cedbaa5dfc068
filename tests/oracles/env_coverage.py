"""Oracle for :func:`swarm_env.tasks.coverage.coverage_area`: the union-of-disks area, plainly.

Every pair of centres is examined (no cell list), each circle's covered arcs are collected as
angle intervals, sorted and merged by Python's ``sorted``, and Green's theorem is summed over
the gaps. O(N²) and slow; the same formulas as the kernel, but none of its search structure.
"""

from __future__ import annotations

import math

import numpy as np


def union_area(positions: np.ndarray, r: float) -> float:
    """Area of the union of the radius-``r`` disks centred at ``positions`` (``(N, 2)``)."""
    pts = np.asarray(positions, dtype=np.float64)
    n = len(pts)
    if n == 0:
        return 0.0
    pts = pts - pts.mean(axis=0)  # keep Green's terms of the size of the swarm
    two_pi = 2.0 * math.pi
    total = 0.0
    for i in range(n):
        xi, yi = float(pts[i, 0]), float(pts[i, 1])
        if any(float(pts[j, 0]) == xi and float(pts[j, 1]) == yi for j in range(i)):
            continue  # an earlier copy of this disk counts it
        arcs: list[tuple[float, float]] = []
        for j in range(n):
            dx, dy = float(pts[j, 0]) - xi, float(pts[j, 1]) - yi
            d = math.hypot(dx, dy)
            if d == 0.0 or d >= 2.0 * r:
                continue  # itself or a copy, or too far (tangent disks share only a point)
            half = math.acos(d / (2.0 * r))
            start = (math.atan2(dy, dx) - half) % two_pi
            end = start + 2.0 * half
            if end > two_pi:
                arcs += [(start, two_pi), (0.0, end - two_pi)]
            else:
                arcs.append((start, end))
        if not arcs:
            total += math.pi * r * r
            continue
        arcs.sort()
        gaps = []
        run = arcs[0][1]
        for s, e in arcs[1:]:
            if s > run:
                gaps.append((run, s))
            run = max(run, e)
        if arcs[0][0] + two_pi > run:
            gaps.append((run, arcs[0][0] + two_pi))
        for t1, t2 in gaps:
            total += 0.5 * (
                r * r * (t2 - t1)
                + r * xi * (math.sin(t2) - math.sin(t1))
                - r * yi * (math.cos(t2) - math.cos(t1))
            )
    return total
