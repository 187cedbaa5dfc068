"""The low-level controller: commanded velocities of idle and attracted robots.

Contract
--------
:class:`TreeController` turns positions into commanded velocities of speed ``<= v_max``. It
holds structures precomputed once per tree (:meth:`TreeController.install` of
:class:`EdgeTables`) and once per set of attraction pairs (derived lazily at the first command
after :meth:`TreeController.set_attraction` or a new tree), so :meth:`TreeController.command` is
a fixed sequence of operations over half-edges and pairs, with no Python loop over robots: one
gather, one complex modulus and one ``arctan2`` for every offset of the tick (numpy), the
real-valued middle in the compiled kernel :func:`swarm_env.world._kernels.tree_terms`, then
numpy's complex products and per-robot sums. Positions and velocities are complex (``x + iy``):
an ``(N, 2)`` float64 array and its ``(N,)`` complex128 view are the same memory. Robots must be
at distinct positions (the world guarantees it). The command is a function of the positions, the
edge *set* and the attraction pairs alone (not of the order or orientation the edges came in);
when two neighbours of a robot have exactly the same bearing their order is numpy's
``argsort``'s.

Control law (velocity of robot ``i``; ``u_ij`` the unit vector from ``i`` to ``j``)
-----------------------------------------------------------------------------------
* **Spring** on every tree edge ``(i, j)``: ``k_spring * (|x_j - x_i| - R_mission) * u_ij`` on
  each endpoint (the pair closes or opens at twice that rate).
* **Bearing spreading**: around every robot ``i`` of degree ``>= 2`` the neighbours are sorted by
  bearing; a neighbour ``p`` whose angular neighbours around ``i`` are at bearings ``a`` (before
  it) and ``b`` (after it) is pushed tangentially, at ``k_bearing * R_mission * err`` m/s, toward
  the bisector of the arc from ``a`` to ``b`` (``err`` = that bisector's bearing minus ``p``'s, in
  rad) -- Laplacian smoothing on the circle, the gradient of the spread of the angular gaps. For
  degree 2 the bisector is the antipode of the other neighbour (a straight line through ``i``);
  for a hub it converges to an even star. The errors around ``i`` sum to zero, so the term does
  not spin a star, and ``i`` itself takes the opposite of the pushes it gives (zero net force,
  as for a bending energy): without that reaction a bent path inflates like a scaled polygon
  instead of straightening.
* **Attraction** for each ``(robot, anchor)`` pair: ``k_attract * max(d - attract_target, 0) *
  u_robot,anchor`` on the robot, ``attract_target = attract_ratio * R_transfer``. If
  ``robot - anchor`` is a tree edge its spring becomes a *tether*: target ``R_transfer`` and
  pull only (``max(d - R_transfer, 0)``), so it neither fights the attraction nor pushes the pair
  back out toward ``R_mission`` once inside ``R_transfer``.
* The sum so far is scaled down per robot to speed ``<= v_max``.
* **Repulsion** between *any* two robots closer than ``r_repulsion``: each is pushed away at
  ``k_repulsion * (r_repulsion - d) / (r_repulsion - r_collision)`` (``k_repulsion`` at ``d =
  r_collision``, growing below it). It is added *after* the clip above, so once it exceeds
  ``v_max`` (before ``r_collision``, since ``k_repulsion > v_max``) nothing else can push the pair
  together; then the total is clipped to ``v_max`` again.

Per-robot positive scaling keeps every term's direction, so the spring and bearing terms still
descend their energies after clipping (and after the safety filter, which also only scales).

Candidate pairs for repulsion come from :class:`CandidatePairs`, a Verlet list: all pairs within
``r_repulsion + pair_skin``, rebuilt before any pair can have closed by the skin (tracked with
the largest speed of each tick). Small swarms rebuild by brute force in a compiled loop, large
ones with a k-d tree (``cKDTree.query_pairs``; the crossover ``DENSE_PAIRS_MAX_N`` was measured
with ``benchmarks/bench_world.py --pairs``). The order of the pairs matters (a robot's repulsion
terms are summed in it); it depends only on the positions.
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
    "CandidatePairs",
    "EdgeTables",
    "TreeController",
    "close_pairs",
    "half_edge_keys",
]

#: Largest N for which candidate pairs are found by brute force rather than a k-d tree
#: (measured, one thread: the two cost the same near N = 150-200).
DENSE_PAIRS_MAX_N = 200

_EMPTY = np.zeros(0, dtype=np.intp)
_NO_F = np.zeros(0)


class EdgeTables(NamedTuple):
    """Half-edge tables of an edge set (see :meth:`TreeController.command`).

    Half-edges ``(c -> q)`` are stored grouped by centre ``c`` (CSR order), sorted by ``(c, q)``,
    so the sum over a robot's half-edges is one ``add.reduceat``. Sorting the half-edges by
    ``(centre, bearing)`` keeps each group in its index range, so the positions of a half-edge's
    previous and next neighbour in that order, and the unwrapping shift at each group's ends,
    are static; only the sort itself is per tick. Every table is a function of the edge set
    alone, not of the order or orientation the edges came in.
    """

    dup: int  #: smallest repeated key ``c * n + q`` (a repeated edge), or -1; then ignore the rest
    hkey: NDArray[np.int64]  #: sorted keys ``c * n + q``
    hc: NDArray[np.intp]  #: centres
    hcat: NDArray[np.intp]  #: ``[hq, hc]``: ``D = z[hq] - z[hc]`` from one take
    twin: NDArray[np.intp]  #: index of ``(q -> c)``
    prevnext: NDArray[np.intp]  #: previous then next position in the group, cyclic
    shift2: NDArray[np.float64]  #: unwrapping shift of twice the bisector (-2 pi, 0, 2 pi)
    kw: NDArray[np.float64]  #: bearing gain factor (0 on a leaf's single half-edge)
    key_off: NDArray[np.float64]  #: ``8 * c``: separates the groups' sort keys
    gbounds: NDArray[np.intp]  #: first half-edge of each group, then ``h``


def duplicate_pair(key: int, n: int) -> list[int]:
    """The edge ``[lo, hi]`` of a repeated half-edge key."""
    c, q = divmod(int(key), n)
    return [min(c, q), max(c, q)]


def half_edge_keys(ecat: NDArray[np.intp], n: int) -> NDArray[np.int64]:
    """Sorted keys ``c * n + q`` of both half-edges of every edge in ``ecat = [u.., v..]``."""
    m = ecat.size // 2
    key = np.multiply(ecat, n, dtype=np.int64)
    key[:m] += ecat[m:]
    key[m:] += ecat[:m]
    key.sort()
    return key


def _pair_cat(points: NDArray[np.float64], r: float) -> NDArray[np.intp]:
    """The pairs of :func:`close_pairs` as ``[firsts, seconds]`` (``points`` C-contiguous)."""
    if points.shape[0] <= DENSE_PAIRS_MAX_N:
        return _kernels.dense_pairs(points, r * r)
    pairs = cKDTree(points).query_pairs(r, output_type="ndarray").astype(np.intp).reshape(-1, 2)
    return np.ascontiguousarray(pairs.T).reshape(-1)


def close_pairs(points: NDArray[np.float64], r: float) -> NDArray[np.intp]:
    """All pairs ``(i, j)``, ``i < j``, with ``|p_i - p_j| <= r``, as an ``(P, 2)`` array.

    Brute force for ``N <= DENSE_PAIRS_MAX_N`` (``dx * dx + dy * dy <= r * r``, in row-major
    order: scipy's ``pdist(points, "sqeuclidean")`` test, bit for bit), a k-d tree above. The row
    order is deterministic (it depends only on ``points``) but not sorted above the crossover;
    the set agrees between the two methods up to the rounding of a distance within an ulp of
    ``r``.
    """
    cat = _pair_cat(np.ascontiguousarray(points, dtype=np.float64), r)
    m = cat.size // 2
    return np.stack((cat[:m], cat[m:]), axis=1)


class CandidatePairs:
    """Verlet list of robot pairs that may be within ``r_repulsion`` (see module docstring).

    ``pcat`` holds the pairs' first robots then their second robots (one ``take`` fetches both
    ends); ``c`` is the number of pairs. ``travel`` bounds how far any robot has moved since the
    last build: the caller adds ``max speed * dt`` after every tick. The list is complete while
    ``travel <= pair_skin / 2`` (two robots then closed by at most the skin), so :meth:`update`
    rebuilds only beyond that: rarely once the swarm has settled, at worst every
    ``pair_skin / (2 * v_max * dt)`` ticks.
    """

    def __init__(self, params: WorldParams) -> None:
        self.radius = params.r_repulsion + params.pair_skin
        # The factor absorbs the rounding of the clipped speeds and of the sum.
        self.half_skin = 0.5 * params.pair_skin * (1 - 1e-9)
        self.travel = np.inf  # stale: the first update builds
        self.pcat = _EMPTY
        self.c = 0
        self.builds = 0

    def invalidate(self) -> None:
        """Force a rebuild at the next :meth:`update` (after a teleport)."""
        self.travel = np.inf

    def update(self, points: NDArray[np.float64]) -> None:
        """Rebuild the list from ``points`` if robots may have moved more than half the skin."""
        if self.travel > self.half_skin:
            self.pcat = _pair_cat(points, self.radius)
            self.c = self.pcat.size // 2
            self.travel = 0.0
            self.builds += 1


class TreeController:
    """Velocity commands for ``n`` robots on a given edge set (see the module docstring).

    Parameters
    ----------
    params : WorldParams
        Gains and distances.
    n : int
        Number of robots.

    Attributes
    ----------
    pair_dist : numpy.ndarray
        Distances of the candidate pairs at the positions of the last :meth:`command` (the
        world's collision guard reuses them).
    max_speed : float
        Largest commanded speed of the last :meth:`command` (``<= v_max``).
    """

    def __init__(self, params: WorldParams, n: int) -> None:
        self.p = params
        self.n = n
        self.pair_dist = _NO_F
        self.max_speed = 0.0
        self._g_builds = -1  # CandidatePairs.builds when the gather tables were made
        self._consts = np.array(
            [
                params.k_spring,
                -params.k_attract * params.attract_target,
                params.k_attract,
                params.r_repulsion,
                params.k_repulsion / (params.r_repulsion - params.r_collision),
            ]
        )
        self._k_mission = params.k_spring * params.R_mission
        self._k_transfer = params.k_spring * params.R_transfer
        self.au = _EMPTY
        self.aa = _EMPTY
        self.set_edges(_EMPTY, _EMPTY)

    # ------------------------------------------------------------------ per-tree structures
    def set_edges(self, eu: NDArray[np.intp], ev: NDArray[np.intp]) -> None:
        """Precompute the half-edge tables for edges ``(eu[e], ev[e])`` (validated upstream)."""
        tables = self.edge_tables(np.concatenate((eu, ev)))
        if tables.dup >= 0:
            raise ValueError(f"edges: duplicate edge {duplicate_pair(tables.dup, self.n)}")
        self.install(tables)

    def edge_tables(self, ecat: NDArray[np.intp]) -> EdgeTables:
        """The half-edge tables of the edges ``ecat = [u.., v..]`` (see :class:`EdgeTables`).

        Pure: nothing is installed (the world validates the edges in between).
        """
        # -0.5 * k_bearing * R_mission: 0.5 because shift2 gives twice the error, the sign puts
        # the push on the far end as -1j * D[twin] (see command).
        kw = -0.5 * self.p.k_bearing * self.p.R_mission
        return EdgeTables(*_kernels.edge_tables(half_edge_keys(ecat, self.n), self.n, kw))

    def install(self, t: EdgeTables) -> None:
        """Adopt the tables of :meth:`edge_tables` (no duplicate edge) for the next commands."""
        n = self.n
        h = t.hkey.size
        self.h = h
        self.hkey = t.hkey  # sorted: half-edge lookup by searchsorted
        self.hc = t.hc
        self.hcat = t.hcat
        self.twin = t.twin
        self.prevnext = t.prevnext
        self.shift2 = t.shift2
        self.kw = t.kw
        self.key_off = t.key_off
        self._gbounds = t.gbounds
        self.starts = t.gbounds[:-1]  # every robot's first half-edge, when every robot has one
        self.all_have_edges = bool(h) and self.starts.size == n
        scratch = getattr(self, "_coef", None)
        if scratch is None or scratch.size != h:
            self._coef = np.empty(h, dtype=np.complex128)
            self._berr = np.empty(h)
            self._order = np.empty(h, dtype=np.intp)
            self._keys = np.empty(h)
        self._attraction_stale = True  # half-edge indices moved
        self._gather_stale = True

    def set_attraction(self, au: NDArray[np.intp], aa: NDArray[np.intp]) -> None:
        """Set the attraction pairs ``au[k] -> aa[k]`` (validated upstream).

        The tables (which pairs are tree edges, hence tethers) are derived at the next
        :meth:`command`, so a topology change and new pairs in the same tick cost one derivation.
        """
        self.au = au
        self.aa = aa
        self._attraction_stale = True

    def _attraction_tables(self) -> None:
        """Split the attraction pairs into tethers (tree edges) and the others.

        Attraction along tree edges is folded into the half-edge coefficients: ``_ha`` its
        half-edges (robot -> anchor, in pair order); their springs and their twins' become
        tethers (gain k_spring * R_transfer, floor 0; the others: k_spring * R_mission, -inf).
        """
        ha, kt, floor, self._au_off, self._acat = _kernels.attraction_tables(
            self.au, self.aa, self.hkey, self.twin, self.n, self._k_mission, self._k_transfer
        )
        self._ha = ha
        self._kt = kt
        self._floor = floor if ha.size else None
        self._ma = self._au_off.size
        self._attraction_stale = False
        self._gather_stale = True

    def _gather_tables(self, pairs: CandidatePairs) -> None:
        """One gather for every difference a tick needs: half-edges, attraction, pairs.

        ``_g`` is ``[hq, anchors, pair firsts, hc, attracted, pair seconds]``, so
        ``z[_g[:K]] - z[_g[K:]]`` holds ``D`` of every half-edge, then the attraction offsets,
        then the pair offsets; one modulus call measures them all (elementwise, so the numbers
        are those of separate calls).
        """
        h, ma, c = self.h, self._ma, pairs.c
        self._g = np.concatenate(
            (
                self.hcat[:h],
                self._acat[:ma],
                pairs.pcat[:c],
                self.hcat[h:],
                self._au_off,
                pairs.pcat[c:],
            )
        )
        self._gk = (h, h + ma, h + ma + c)
        if self._g_builds != pairs.builds:
            self._frep = np.empty(c)
        self._g_builds = pairs.builds
        self._gather_stale = False

    def fused_tables(self) -> tuple:
        """The tables :func:`swarm_env.world._fused.run_ticks` reads, derived if stale.

        ``(hcat, h, hc, key_off, gbounds, prevnext, shift2, kw, twin, kt, floor, use_floor, ha,
        au_off, acat, consts)`` -- what :meth:`command` uses, in the kernel's argument order.
        """
        if self._attraction_stale:
            self._attraction_tables()
        floor = self._floor
        return (
            self.hcat,
            self.h,
            self.hc,
            self.key_off,
            self._gbounds,
            self.prevnext,
            self.shift2,
            self.kw,
            self.twin,
            self._kt,
            self._kt if floor is None else floor,
            floor is not None,
            self._ha,
            self._au_off,
            self._acat,
            self._consts,
        )

    # ------------------------------------------------------------------ per-tick command
    def command(
        self, z: NDArray[np.complex128], pairs: CandidatePairs, out: NDArray[np.complex128]
    ) -> NDArray[np.complex128]:
        """Write the commanded velocities (speed ``<= v_max``) for positions ``z`` into ``out``."""
        if self._attraction_stale:
            self._attraction_tables()
        if self._gather_stale or self._g_builds != pairs.builds:
            self._gather_tables(pairs)
        h, ha_end, k = self._gk
        zz = z.take(self._g)
        diff = np.subtract(zz[:k], zz[k:])
        dist = np.abs(diff)
        theta = np.arctan2(diff[:h].imag, diff[:h].real)
        state = self._tree_terms(dist, theta, False)
        if state == _kernels.TIE:
            # Equal bearings around a robot: their order is numpy's argsort of the sort keys.
            self._order[:] = np.argsort(self._keys)
            state = self._tree_terms(dist, theta, True)
        n = self.n
        vmax = self.p.v_max
        if h:
            coef = self._coef
            coef *= diff[:h]
            if self.all_have_edges:
                np.add.reduceat(coef, self.starts, out=out)
            else:
                out.real = np.bincount(self.hc, coef.real, n)
                out.imag = np.bincount(self.hc, coef.imag, n)
        else:
            out[:] = 0.0
        if ha_end > h:
            dz = diff[h:ha_end]
            dz *= dist[h:ha_end]
            np.add.at(out, self._au_off, dz)
        if k > ha_end:
            self.pair_dist = dist[ha_end:]
            if state & _kernels.REPULSION:
                _clip(out, vmax)
                dz = diff[ha_end:]
                dz *= self._frep
                _kernels.scatter_pairs(out.view(np.float64), pairs.pcat, dz.view(np.float64))
        else:
            self.pair_dist = _NO_F
        self.max_speed = _clip(out, vmax)
        return out

    def _tree_terms(
        self, dist: NDArray[np.float64], theta: NDArray[np.float64], given_order: bool
    ) -> int:
        """:func:`swarm_env.world._kernels.tree_terms` on this controller's tables."""
        h, ha_end, _ = self._gk
        floor = self._floor
        return _kernels.tree_terms(
            dist, theta, self.key_off, self._gbounds, self.prevnext, self.shift2, self.kw,
            self.twin, self._kt, self._kt if floor is None else floor, floor is not None,
            self._ha, h, ha_end - h, self._consts, self._coef.view(np.float64), self._berr,
            self._order, self._keys, self._frep, given_order,
        )  # fmt: skip


def _clip(v: NDArray[np.complex128], vmax: float) -> float:
    """Scale each entry of ``v`` down to modulus ``<= vmax`` (in place, direction kept).

    Returns the largest modulus before clipping, capped at ``vmax``.
    """
    sp = np.abs(v)
    top = _kernels.clip_scale(sp, vmax)
    v *= sp
    return min(top, vmax)
