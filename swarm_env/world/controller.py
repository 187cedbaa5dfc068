"""The low-level controller: commanded velocities of idle and attracted robots.

Contract
--------
:class:`TreeController` turns positions into commanded velocities of speed ``<= v_max``. It
holds structures precomputed once per tree (:meth:`TreeController.install` of
:class:`EdgeTables`) and once per set of attraction pairs (derived lazily at the first command
after :meth:`TreeController.set_attraction` or a new tree), so :meth:`TreeController.command` is
a fixed sequence of vectorised operations over half-edges and pairs, with no Python loop over
robots: one gather and one modulus for every offset of the tick, then either numpy or (backend
``"numba"``, the default when numba is importable) compiled kernels for the real-valued
stretches (:mod:`swarm_env.world._kernels`). The two backends give bit-identical commands
(tested): the kernels repeat numpy's operations element by element, and the operations whose
numpy implementation is CPU-specific (complex modulus and products, ``arctan2``, ``reduceat``)
stay in numpy. Positions and velocities are complex (``x + iy``): an ``(N, 2)`` float64 array and
its ``(N,)`` complex128 view are the same memory. Robots must be at distinct positions (the
world guarantees it).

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
the largest speed of each tick). Small swarms rebuild by brute force (``scipy`` ``pdist``, or
the same squared distances and order in a compiled loop), large ones with a k-d tree
(``cKDTree.query_pairs``); the crossover ``DENSE_PAIRS_MAX_N`` was measured with
``benchmarks/bench_world.py --pairs``. The order of the pairs matters (a robot's repulsion terms
are summed in it), so both ways list them alike.

Measured (``benchmarks/bench_world.py``, one thread, CPU time, a shared machine): a tick at
N = 60 about 26 µs compiled / 54 µs numpy (58 µs before the rewrite of this module), at
N = 1000 about 230 / 320 µs (345 µs); ``set_edges`` about 30 µs at N = 60 and 100 µs at
N = 1000 (100 and 410 µs before).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from swarm_env.world import _kernels
from swarm_env.world.params import WorldParams

__all__ = [
    "DENSE_PAIRS_MAX_N",
    "CandidatePairs",
    "EdgeTables",
    "TreeController",
    "close_pairs",
    "edge_tables_numpy",
    "half_edge_keys",
    "use_numba",
]

#: Largest N for which candidate pairs are found by brute force rather than a k-d tree
#: (measured, one thread: the two cost the same near N = 150-200).
DENSE_PAIRS_MAX_N = 200

_TWO_PI = 2 * float(np.pi)
_EMPTY = np.zeros(0, dtype=np.intp)
_ZERO = np.zeros(1, dtype=np.intp)
_INT16_MAX = int(np.iinfo(np.int16).max)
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


def edge_tables_numpy(ecat: NDArray[np.intp], n: int, kw_value: float) -> EdgeTables:
    """:class:`EdgeTables` of ``ecat = [u.., v..]`` with a fixed number of vectorised steps."""
    key = half_edge_keys(ecat, n)
    h = key.size
    dups = np.flatnonzero(key[1:] == key[:-1])
    dup = int(key[dups[0]]) if dups.size else -1
    hc, hq = np.divmod(key, n)
    hcat = np.concatenate((hq, hc))
    key_off = hc * 8.0  # bearings span 2*pi < 8
    if dup >= 0 or not h:
        return EdgeTables(dup, key, hc, hcat, _EMPTY, _EMPTY, _NO_F, _NO_F, key_off, _ZERO)
    # Group boundaries: i_first[g] and i_last[g] are the first and last half-edge of the g-th
    # centre that has any (aligned: one entry per such centre).
    brk = np.flatnonzero(hc[1:] != hc[:-1])
    i_first = np.concatenate((_ZERO, brk + 1))
    i_last = np.concatenate((brk, (h - 1,)))
    # The twin of (c -> q) is (q -> c), at the rank of (q, c) among the keys. Listing the
    # half-edges by far end, stably, lists them in exactly that order (for one q, the centres c
    # come in increasing order), so the twins invert a stable argsort of hq -- a radix sort for
    # 16-bit labels, much cheaper than searching each reversed key.
    ar = np.arange(h)
    order = np.argsort(hq.astype(np.int16 if n <= _INT16_MAX else np.int64), kind="stable")
    twin = np.empty(h, dtype=np.intp)
    twin[order] = ar
    # Previous and next neighbour in (centre, bearing) order, cyclic within the group.
    pn = np.empty(2 * h, dtype=np.intp)
    np.subtract(ar, 1, out=pn[:h])
    pn[i_first] = i_last
    np.add(ar, 1, out=pn[h:])
    pn[i_last + h] = i_first
    # Sorted bearings lie in [-pi, pi] within a group: the previous neighbour of a group's first
    # element is its last, 2*pi lower once unwrapped; the next of the last is the first, 2*pi
    # higher. Twice the bisector is prev + next + shift2 with this static shift (0 for a leaf,
    # whose one element is both).
    shift2 = np.zeros(h)
    shift2[i_last] = _TWO_PI
    shift2[i_first] -= _TWO_PI
    # kw_value = -0.5 * k_bearing * R_mission: 0.5 because shift2 gives twice the error, the sign
    # puts the push on the far end as -1j * D[twin] (see command); leaves spread nothing.
    kw = np.full(h, kw_value)
    kw[i_first[i_first == i_last]] = 0.0
    gbounds = np.concatenate((i_first, (h,)))
    return EdgeTables(dup, key, hc, hcat, twin, pn, shift2, kw, key_off, gbounds)


@lru_cache(maxsize=8)
def _triu(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Row and column indices of ``pdist``'s condensed order (``i < j``, row-major)."""
    i, j = np.triu_indices(n, 1)
    return i.astype(np.intp), j.astype(np.intp)


def close_pairs(points: NDArray[np.float64], r: float) -> NDArray[np.intp]:
    """All pairs ``(i, j)``, ``i < j``, with ``|p_i - p_j| <= r``, as an ``(P, 2)`` array.

    Brute force for ``N <= DENSE_PAIRS_MAX_N``, a k-d tree above. The row order is deterministic
    (it depends only on ``points``) but not sorted; the set agrees between the two methods up to
    the rounding of a distance within an ulp of ``r``.
    """
    n = points.shape[0]
    if n < 2:
        return np.zeros((0, 2), dtype=np.intp)
    if n <= DENSE_PAIRS_MAX_N:
        if _kernels.HAVE_NUMBA:
            # pdist's pairs in pdist's order (tested bit for bit), without scipy's per-call
            # overhead, which dominated at the sizes the env resets to.
            cat = _kernels.dense_pairs(np.ascontiguousarray(points, dtype=np.float64), r * r)
            m = cat.size // 2
            return np.stack((cat[:m], cat[m:]), axis=1)
        k = np.flatnonzero(pdist(points, "sqeuclidean") <= r * r)
        iu, ju = _triu(n)
        return np.stack((iu[k], ju[k]), axis=1)
    pairs = cKDTree(points).query_pairs(r, output_type="ndarray")
    return pairs.astype(np.intp).reshape(-1, 2)


class CandidatePairs:
    """Verlet list of robot pairs that may be within ``r_repulsion`` (see module docstring).

    ``pcat`` holds the pairs' first robots then their second robots (one ``take`` fetches both
    ends); ``c`` is the number of pairs. ``travel`` bounds how far any robot has moved since the
    last build: the caller adds ``max speed * dt`` after every tick. The list is complete while
    ``travel <= pair_skin / 2`` (two robots then closed by at most the skin), so :meth:`update`
    rebuilds only beyond that: rarely once the swarm has settled, at worst every
    ``pair_skin / (2 * v_max * dt)`` ticks.
    """

    def __init__(self, params: WorldParams, compiled: bool = False) -> None:
        self.compiled = compiled  # brute force in a compiled loop (the same pairs, same order)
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
            if self.compiled and points.shape[0] <= DENSE_PAIRS_MAX_N:
                self.pcat = _kernels.dense_pairs(points, self.radius * self.radius)
            else:
                pairs = close_pairs(points, self.radius)
                self.pcat = np.ascontiguousarray(pairs.T).reshape(-1)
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
    backend : {"auto", "numba", "numpy"}, optional
        Compiled kernels or numpy for the real-valued stretches (bit-identical; see the module
        docstring). ``"auto"``: numba when importable.

    Raises
    ------
    ValueError
        On an unknown backend, or ``"numba"`` without numba.

    Attributes
    ----------
    pair_dist : numpy.ndarray
        Distances of the candidate pairs at the positions of the last :meth:`command` (the
        world's collision guard reuses them).
    max_speed : float
        Largest commanded speed of the last :meth:`command` (``<= v_max``).
    """

    def __init__(self, params: WorldParams, n: int, backend: str = "auto") -> None:
        self.p = params
        self.n = n
        self.backend = backend
        self._use_numba = use_numba(backend)
        self._rep_gain = params.k_repulsion / (params.r_repulsion - params.r_collision)
        self._rep_r = params.r_repulsion
        self.pair_dist = _NO_F
        self.max_speed = 0.0
        self._g_builds = -1  # CandidatePairs.builds when the gather tables were made
        self._consts = np.array(
            [
                params.k_spring,
                -params.k_attract * params.attract_target,
                params.k_attract,
                params.r_repulsion,
                self._rep_gain,
            ]
        )
        self._k_mission = params.k_spring * params.R_mission
        self._k_transfer = params.k_spring * params.R_transfer
        self.au = _EMPTY
        self.aa = _EMPTY
        self.set_edges(_EMPTY, _EMPTY)

    # ------------------------------------------------------------------ copies and pickling
    #: Views of other attributes: rebuilt after a copy or unpickling, never copied (a copied
    #: view is a separate array, so writes through it would no longer reach ``_coef``).
    _VIEWS = ("_coef_re", "_coef_im")

    def _bind_views(self) -> None:
        self._coef_re = self._coef.real
        self._coef_im = self._coef.imag

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        for name in self._VIEWS:
            del state[name]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._bind_views()

    # ------------------------------------------------------------------ per-tree structures
    def set_edges(self, eu: NDArray[np.intp], ev: NDArray[np.intp]) -> None:
        """Precompute the half-edge tables for edges ``(eu[e], ev[e])`` (validated upstream)."""
        tables = self.edge_tables(np.concatenate((eu, ev)))
        if tables.dup >= 0:
            raise ValueError(f"edges: duplicate edge {duplicate_pair(tables.dup, self.n)}")
        self.install(tables)

    def edge_tables(self, ecat: NDArray[np.intp]) -> EdgeTables:
        """The half-edge tables of the edges ``ecat = [u.., v..]`` (see :class:`EdgeTables`).

        Pure: nothing is installed (the world validates the edges in between). Compiled when
        the backend is numba; both implementations give the same tables (tested).
        """
        kw = -0.5 * self.p.k_bearing * self.p.R_mission
        if self._use_numba:
            return EdgeTables(*_kernels.edge_tables(half_edge_keys(ecat, self.n), self.n, kw))
        return edge_tables_numpy(ecat, self.n, kw)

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
            self._bind_views()
            self._berr = np.empty(h)
            self._order = np.empty(h, dtype=np.intp)
            self._keys = np.empty(h)
            self._kt_mission = np.full(h, self._k_mission)
            self._no_floor = np.full(h, -np.inf)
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
        """Split the attraction pairs into tethers (tree edges) and the others."""
        au, aa = self.au, self.aa
        if self._use_numba:
            ha, kt, floor, self._au_off, self._acat = _kernels.attraction_tables(
                au, aa, self.hkey, self.twin, self.n, self._k_mission, self._k_transfer
            )
            self._ha = ha
            self._kt, self._floor = (kt, floor) if ha.size else (self._kt_mission, None)
            self._ma = self._au_off.size
            self._attraction_stale = False
            self._gather_stale = True
            return
        ha = _EMPTY
        off = None
        if au.size and self.h:
            key = au * self.n
            key += aa
            k = np.searchsorted(self.hkey, key)
            np.minimum(k, self.h - 1, out=k)
            on_edge = self.hkey.take(k) == key
            ha = k[on_edge]
            off = ~on_edge
        # Attraction along tree edges is folded into the half-edge coefficients: ``_ha`` its
        # half-edges (robot -> anchor, in pair order); their springs and their twins' become
        # tethers (gain k_spring * R_transfer, floor 0; the others: k_spring * R_mission, -inf).
        self._ha = ha
        if ha.size:
            self._kt = self._kt_mission.copy()
            self._kt[ha] = self._k_transfer
            self._kt[self.twin.take(ha)] = self._k_transfer
            self._floor = self._no_floor.copy()
            self._floor[ha] = 0.0
            self._floor[self.twin.take(ha)] = 0.0
        else:
            self._kt = self._kt_mission
            self._floor = None
        self._au_off = au if off is None else au[off]
        self._acat = np.concatenate((aa if off is None else aa[off], self._au_off))
        self._ma = self._au_off.size
        self._attraction_stale = False
        self._gather_stale = True

    def _gather_tables(self, pairs: CandidatePairs) -> None:
        """One gather for every difference a tick needs: half-edges, attraction, pairs.

        ``_g`` is ``[hq, anchors, pair firsts, hc, attracted, pair seconds]``, so
        ``z[_g[:K]] - z[_g[K:]]`` holds ``D`` of every half-edge, then the attraction offsets,
        then the pair offsets; one modulus call measures them all (elementwise, so the numbers
        are those of separate calls). ``_pidx2`` scatters a pair term's real and imaginary parts
        with one ``bincount`` into the float view of the result, each bin summed in the same
        order as two separate bincounts would.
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
            idx2 = np.empty(4 * c, dtype=np.intp)
            np.multiply(pairs.pcat, 2, out=idx2[0::2])
            np.add(idx2[0::2], 1, out=idx2[1::2])
            self._pidx2 = idx2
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
        if self._use_numba and self._command_numba(diff, dist, theta, pairs, out):
            return out
        return self._command_numpy(diff, dist, theta, pairs, out)

    def _command_numba(
        self,
        diff: NDArray[np.complex128],
        dist: NDArray[np.float64],
        theta: NDArray[np.float64],
        pairs: CandidatePairs,
        out: NDArray[np.complex128],
    ) -> bool:
        """:meth:`_command_numpy` with its real-valued stretches compiled (bit-identical).

        Returns False, having changed nothing, if the bearing sort has a tie (see
        :mod:`swarm_env.world._kernels`); the caller then runs the numpy path.
        """
        h, ha_end, k = self._gk
        floor = self._floor
        state = _kernels.tree_terms(
            dist,
            theta,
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
            h,
            ha_end - h,
            self._consts,
            self._coef.view(np.float64),
            self._berr,
            self._order,
            self._keys,
            self._frep,
        )
        if state == _kernels.TIE:
            return False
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
                _clip_nb(out, vmax)
                dz = diff[ha_end:]
                dz *= self._frep
                _kernels.scatter_pairs(out.view(np.float64), pairs.pcat, dz.view(np.float64))
        else:
            self.pair_dist = _NO_F
        self.max_speed = _clip_nb(out, vmax)
        return True

    def _command_numpy(
        self,
        diff: NDArray[np.complex128],
        dist: NDArray[np.float64],
        theta: NDArray[np.float64],
        pairs: CandidatePairs,
        out: NDArray[np.complex128],
    ) -> NDArray[np.complex128]:
        """The command from the offsets ``diff``, their moduli ``dist`` and the half-edge
        bearings ``theta`` (see :meth:`_gather_tables`), vectorised with numpy."""
        p = self.p
        n = self.n
        h, ha_end, k = self._gk
        vmax = p.v_max
        if h:
            D = diff[:h]
            inv = dist[:h]
            np.divide(1.0, inv, out=inv)
            # Bearing spreading, in (centre, bearing) order.
            order = np.argsort(theta + self.key_off)
            ts = theta.take(order)
            ab = ts.take(self.prevnext)
            e2 = ab[:h] + ab[h:]
            ts *= 2.0
            e2 -= ts
            e2 += self.shift2
            berr = self._berr
            berr[order] = e2
            berr *= self.kw
            berr *= inv
            # coef * D is the velocity contribution to the centre of each half-edge: real part the
            # spring, imaginary part the bearing push received from the twin (-1j * berr[twin]
            # relative to D) plus the reaction of the push given (-1j * berr).
            np.add(berr.take(self.twin), berr, out=self._coef_im)
            re = self._coef_re
            np.multiply(self._kt, inv, out=re)
            np.subtract(p.k_spring, re, out=re)
            if self._floor is not None:
                # Tethers: target R_transfer and pull only (floor 0); the others keep their sign.
                np.maximum(re, self._floor, out=re)
                fa = inv.take(self._ha)
                fa *= -p.k_attract * p.attract_target
                fa += p.k_attract
                np.maximum(fa, 0.0, out=fa)
                np.add.at(re, self._ha, fa)
            coef = self._coef
            coef *= D
            if self.all_have_edges:
                np.add.reduceat(coef, self.starts, out=out)
            else:
                out.real = np.bincount(self.hc, coef.real, n)
                out.imag = np.bincount(self.hc, coef.imag, n)
        else:
            out[:] = 0.0
        if ha_end > h:
            dz = diff[h:ha_end]
            f = dist[h:ha_end]
            np.divide(-p.k_attract * p.attract_target, f, out=f)
            f += p.k_attract
            np.maximum(f, 0.0, out=f)
            dz *= f
            np.add.at(out, self._au_off, dz)
        if k > ha_end:
            dz = diff[ha_end:]
            d = dist[ha_end:]
            self.pair_dist = d
            if d.min() < self._rep_r:
                _clip(out, vmax)
                f = self._rep_r - d
                np.maximum(f, 0.0, out=f)
                f *= self._rep_gain
                f /= d
                dz *= f
                w = np.concatenate((dz, -dz))
                out += np.bincount(self._pidx2, w.view(np.float64), 2 * n).view(np.complex128)
        else:
            self.pair_dist = _NO_F
        self.max_speed = _clip(out, vmax)
        return out


def _clip_nb(v: NDArray[np.complex128], vmax: float) -> float:
    """:func:`_clip` with its real-valued middle compiled (bit-identical)."""
    sp = np.abs(v)
    top = _kernels.clip_scale(sp, vmax)
    v *= sp
    return min(top, vmax)


def use_numba(backend: str) -> bool:
    """Whether ``backend`` (``"auto"``, ``"numba"`` or ``"numpy"``) runs the compiled kernels."""
    if backend == "auto":
        return _kernels.HAVE_NUMBA
    if backend == "numba":
        if not _kernels.HAVE_NUMBA:
            raise ValueError("backend='numba' needs numba, which is not importable")
        return True
    if backend == "numpy":
        return False
    raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")


def _clip(v: NDArray[np.complex128], vmax: float) -> float:
    """Scale each entry of ``v`` down to modulus ``<= vmax`` (in place, direction kept).

    Returns the largest modulus after clipping (``vmax`` or less, up to rounding).
    """
    sp = np.abs(v)
    top = float(sp.max()) if sp.size else 0.0
    np.maximum(sp, vmax, out=sp)
    np.divide(vmax, sp, out=sp)
    v *= sp
    return min(top, vmax)
