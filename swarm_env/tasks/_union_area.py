"""The compiled union-of-disks sweep behind :func:`swarm_env.tasks.coverage.coverage_area`.

A module of its own so that numba is imported only when a coverage is first computed.
``union_area(pts, r)`` takes ``(N, 2)`` float64 C-contiguous centres, shifted to their mean,
and ``r > 0`` (checked by the caller) and returns the area of the union of their disks:
coincident centres count once, tangent disks do not overlap. Method (Green's theorem over the
uncovered arcs, neighbours from a cell list): ``docs/rewards.md``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# At most this many cells per axis: keeps the int64 cell keys far from overflow.
_MAX_CELLS = 1e9


@njit(cache=True)
def _arc(r: float, cx: float, cy: float, t1: float, t2: float) -> float:
    """Twice the Green's term of the arc from ``t1`` to ``t2`` of the circle ``(cx, cy), r``."""
    return r * r * (t2 - t1) + r * (
        cx * (math.sin(t2) - math.sin(t1)) - cy * (math.cos(t2) - math.cos(t1))
    )


@njit(cache=True)
def union_area(pts: np.ndarray, radius: float) -> float:
    n = pts.shape[0]
    reach = 2.0 * radius
    reach2 = reach * reach
    two_pi = 2.0 * math.pi
    xmin, xmax = pts[:, 0].min(), pts[:, 0].max()
    ymin, ymax = pts[:, 1].min(), pts[:, 1].max()
    # Cells of side >= 2r: every overlapping neighbour lies in the 3 x 3 block around a centre
    # (candidates farther than 2r are rejected by the distance test below).
    side = max(reach, max(xmax - xmin, ymax - ymin) / _MAX_CELLS)
    cx = ((pts[:, 0] - xmin) / side).astype(np.int64)
    cy = ((pts[:, 1] - ymin) / side).astype(np.int64)
    ncy = cy.max() + 1
    key = cx * (ncy + 2) + cy
    order = np.argsort(key)
    skey = key[order]

    starts = np.empty(2 * n + 2, np.float64)
    ends = np.empty(2 * n + 2, np.float64)
    total = 0.0
    r2 = radius * radius
    for i in range(n):
        xi, yi = pts[i, 0], pts[i, 1]
        m = 0
        buried = False
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                k = (cx[i] + dx) * (ncy + 2) + (cy[i] + dy)
                q = np.searchsorted(skey, k)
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
                    starts[m] = s
                    ends[m] = min(e, two_pi)
                    m += 1
                    if e > two_pi:  # wraps past 0: the rest from 0
                        starts[m] = 0.0
                        ends[m] = e - two_pi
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
                acc += _arc(radius, xi, yi, run, s)
            run = max(run, ends[p])
        if first + two_pi > run:
            acc += _arc(radius, xi, yi, run, first + two_pi)
        total += 0.5 * acc
    return total
