"""The low-level controller: the control law, and the tables the compiled tick reads.

Contract
--------
The commanded velocity of every robot (speed ``<= v_max``) is a function of the positions, the
edge *set* and the attraction pairs alone. :func:`swarm_env.world._kernels.command` computes it
from tables derived here (:class:`EdgeTables` per edge set, :class:`Attraction` per set of
attraction pairs, :class:`Gains` per :class:`~swarm_env.world.params.WorldParams`). Positions
and velocities are complex (``x + iy``, the ``(N,)`` complex128 view of an ``(N, 2)`` array),
robots at distinct positions; neighbours at exactly the same bearing are ordered by index.

Control law (velocity of robot ``i``; ``u_ij`` the unit vector from ``i`` to ``j``)
-----------------------------------------------------------------------------------
* **Spring** on every tree edge ``(i, j)``: ``k_spring * (|x_j - x_i| - R_mission) * u_ij`` on
  each endpoint (the pair closes or opens at twice that rate).
* **Bearing spreading**: around every robot ``i`` of degree ``>= 2`` the neighbours are sorted by
  bearing; a neighbour ``p`` whose angular neighbours around ``i`` are at bearings ``a`` (before
  it) and ``b`` (after it) is pushed tangentially, at ``k_bearing * R_mission * err`` m/s, toward
  the bisector of the arc from ``a`` to ``b`` (``err`` = that bisector's bearing minus ``p``'s, in
  rad); ``i`` itself takes the opposite of the pushes it gives (zero net force).
* **Attraction** for each ``(robot, anchor)`` pair: ``k_attract * max(d - attract_target, 0) *
  u_robot,anchor`` on the robot, ``attract_target = attract_ratio * R_transfer``. If
  ``robot - anchor`` is a tree edge its spring becomes a *tether*: target ``R_transfer`` and
  pull only (``max(d - R_transfer, 0)``), so it neither fights the attraction nor pushes the pair
  back out toward ``R_mission`` once inside ``R_transfer``.
* The sum so far is scaled down per robot to speed ``<= v_max``.
* **Repulsion** between *any* two robots closer than ``r_repulsion``: each is pushed away at
  ``k_repulsion * (r_repulsion - d) / (r_repulsion - r_collision)``, added *after* the clip
  above (so near ``r_collision`` nothing else can push the pair together); then the total is
  clipped to ``v_max`` again.

Candidate pairs for repulsion come from :class:`CandidatePairs`, a Verlet list of all pairs
within ``r_repulsion + pair_skin`` (brute force up to ``DENSE_PAIRS_MAX_N`` robots, a k-d tree
above); its order, in which a robot's repulsion terms are summed, depends only on the positions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from swarm_env.world import _kernels
from swarm_env.world.params import WorldParams

__all__ = [
    "DENSE_PAIRS_MAX_N",
    "Attraction",
    "CandidatePairs",
    "EdgeTables",
    "Gains",
    "attraction",
    "close_pairs",
    "edge_tables",
    "gains",
]

#: Largest N for which candidate pairs are found by brute force rather than a k-d tree (the
#: crossover of ``benchmarks/bench_world.py --pairs``).
DENSE_PAIRS_MAX_N = 200

_EMPTY = np.zeros(0, dtype=np.intp)


class EdgeTables(NamedTuple):
    """Half-edge tables of an edge set (not of edge order or orientation): half-edges ``(c ->
    q)`` sorted by ``(c, q)``, so each centre's are one index range."""

    ecat: NDArray[np.intp]  #: the edges as ``[firsts, seconds]`` (for the filter and the check)
    hkey: NDArray[np.int64]  #: sorted keys ``c * n + q``
    hc: NDArray[np.intp]  #: centres
    hcat: NDArray[np.intp]  #: ``[hq, hc]``: the offset of half-edge ``k`` is ``z[hq] - z[hc]``
    twin: NDArray[np.intp]  #: index of ``(q -> c)``
    gbounds: NDArray[np.intp]  #: first half-edge of each centre's range, then ``h``


class Attraction(NamedTuple):
    """Attraction pairs split into tethers (on tree edges: the half-edge springs, in pair order,
    and their twins' become tethers) and pulls, for one edge set."""

    ha: NDArray[np.intp]  #: half-edges ``robot -> anchor`` of the pairs on tree edges
    kt: NDArray[np.float64]  #: per half-edge: ``k_spring`` times the spring's target length
    floor: NDArray[np.float64]  #: per half-edge: floor of the spring coefficient
    pull: NDArray[np.intp]  #: the other pairs as ``[robots, anchors]``


class Gains(NamedTuple):
    """The scalars of a tick (from :class:`~swarm_env.world.params.WorldParams`)."""

    k_spring: float
    #: ``-k_bearing * R_mission / 2``: 1/2 as the kernel computes twice the angular error, the
    #: sign puts the push on the far end
    kw: float
    c_att: float  #: ``-k_attract * attract_target``
    k_att: float  #: ``k_attract``
    r_rep: float  #: ``r_repulsion``
    rep_gain: float  #: ``k_repulsion / (r_repulsion - r_collision)``
    v_max: float
    dt: float
    R: float  #: ``R_range``
    r_min: float  #: ``r_collision``, the collision guard's floor
    half_skin: float  #: :attr:`CandidatePairs.half_skin`


def gains(p: WorldParams) -> Gains:
    """The :class:`Gains` of ``p``."""
    return Gains(
        p.k_spring,
        -0.5 * p.k_bearing * p.R_mission,
        -p.k_attract * p.attract_target,
        p.k_attract,
        p.r_repulsion,
        p.k_repulsion / (p.r_repulsion - p.r_collision),
        p.v_max,
        p.dt,
        p.R_range,
        p.r_collision,
        half_skin(p),
    )


def edge_tables(ecat: NDArray[np.intp], n: int) -> EdgeTables:
    """The :class:`EdgeTables` of the edges ``ecat = [u.., v..]``.

    Raises ``ValueError`` naming a duplicate edge (in either orientation).
    """
    dup, key, *rest = _kernels.edge_tables(ecat, n)
    if dup >= 0:
        c, q = divmod(int(dup), n)
        raise ValueError(f"edges: duplicate edge {[min(c, q), max(c, q)]}")
    return EdgeTables(ecat, key, *rest)


def attraction(t: EdgeTables, pairs: NDArray[np.intp], n: int, p: WorldParams) -> Attraction:
    """The :class:`Attraction` of the ``(M, 2)`` C-ordered pairs ``robot -> anchor`` on the edges
    of ``t``."""
    k_mission, k_transfer = p.k_spring * p.R_mission, p.k_spring * p.R_transfer
    return Attraction(*_kernels.attraction_tables(pairs, t.hkey, t.twin, n, k_mission, k_transfer))


def _pair_cat(points: NDArray[np.float64], r: float) -> NDArray[np.intp]:
    """The pairs of :func:`close_pairs` as ``[firsts, seconds]`` (``points`` C-contiguous)."""
    if points.shape[0] <= DENSE_PAIRS_MAX_N:
        return _kernels.dense_pairs(points, r * r)
    pairs = cKDTree(points).query_pairs(r, output_type="ndarray").astype(np.intp).reshape(-1, 2)
    return np.ascontiguousarray(pairs.T).reshape(-1)


def close_pairs(points: NDArray[np.float64], r: float) -> NDArray[np.intp]:
    """All pairs ``(i, j)``, ``i < j``, with ``|p_i - p_j| <= r``, as an ``(P, 2)`` array.

    Brute force (``dx * dx + dy * dy <= r * r``, row-major) for ``N <= DENSE_PAIRS_MAX_N``, a k-d
    tree above (rows in an order that depends only on ``points``); the two sets agree up to the
    rounding of a distance within an ulp of ``r``.
    """
    cat = _pair_cat(np.ascontiguousarray(points, dtype=np.float64), r)
    m = cat.size // 2
    return np.stack((cat[:m], cat[m:]), axis=1)


def half_skin(p: WorldParams) -> float:
    """Half the Verlet skin, less a factor that absorbs the rounding of speeds and sums."""
    return 0.5 * p.pair_skin * (1 - 1e-9)


class CandidatePairs:
    """Verlet list of robot pairs that may be within ``r_repulsion``, as ``pcat = [firsts,
    seconds]``; complete while ``travel`` (a bound on any robot's move since the last build)
    is at most :attr:`half_skin`, and :meth:`update` rebuilds only beyond that."""

    def __init__(self, params: WorldParams) -> None:
        self.radius = params.r_repulsion + params.pair_skin
        self.half_skin = half_skin(params)
        self.travel = np.inf  # stale: the first update builds
        self.pcat = _EMPTY
        self.builds = 0

    def invalidate(self) -> None:
        """Force a rebuild at the next :meth:`update` (after a teleport)."""
        self.travel = np.inf

    def update(self, points: NDArray[np.float64]) -> None:
        """Rebuild the list from ``points`` if robots may have moved more than half the skin."""
        if self.travel > self.half_skin:
            self.pcat = _pair_cat(points, self.radius)
            self.travel = 0.0
            self.builds += 1
