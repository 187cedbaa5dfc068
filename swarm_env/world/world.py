"""The kinematic world: single-integrator robots on a spanning tree that never loses a link.

Contract
--------
* :class:`World` owns the positions ``(N, 2)`` float64 (m) and the current tree edges ``(E, 2)``.
  It knows nothing of operations or rewards: the environment changes the edges with
  :meth:`World.set_edges` and says who is drawn to whom with ``tick(attract_pairs)``.
* :meth:`World.tick` advances one ``dt``: controller (:mod:`swarm_env.world.controller`) ->
  safety filter with collision guard (:mod:`swarm_env.world.safety`) -> integrate -> check. The
  check raises :class:`~swarm_env.world.safety.ConnectivityViolation` if any tree edge exceeds
  ``R_range``; by construction of the filter that is a bug, never an outcome of control.
* Invariants after every tick: every tree edge ``<= R_range``; every speed ``<= v_max`` (up to
  the rounding of one scaling); no pair of robots is closer than ``min(r_collision, its distance
  before the tick)``, so the minimum pairwise distance never drops below ``min(r_collision, the
  initial minimum)`` (the collision guard; see :class:`~swarm_env.world.params.WorldParams` for
  the rule that makes its candidate list complete).
* :attr:`World.positions` is a read-only view that ``tick`` updates in place; copy it to keep a
  snapshot. :meth:`World.set_positions` teleports (validated).
* Two physics compute a tick: ``"reference"`` (the controller, the safety filter and the check
  as separate vectorised steps) and ``"fused"`` (:mod:`swarm_env.world._fused`: whole ticks in
  one compiled call, the same control law and guarantees, handing a tick back to the reference
  when the safety filter must act, the bearing sort ties or the pair list is rebuilt; its
  rounding differs from the reference's in the last bits, so the two drift apart over long
  horizons).
* Determinism: for the same inputs (initial state, then the same sequence of ``tick`` and
  ``set_edges`` calls) the trajectory is the same bit for bit on a given machine, in whatever
  order or orientation the edges are given.
* Cost per tick: O(N + E + P) vectorised work (P the Verlet candidate pairs) plus a pair-list
  rebuild whenever the robots may have moved half the skin (at most every
  ``pair_skin / (2 v_max dt)`` ticks, rarely once settled), plus, when the safety filter
  engages, a few passes over the robots it slows; ``set_edges`` costs one sort of the 2E
  integer half-edge keys and O(N + E) table work, and the attraction tables are re-derived
  lazily, once, at the next tick.
* Copies (:func:`copy.copy`, :func:`copy.deepcopy`, pickling) are independent worlds that
  continue exactly as the original would (the internal views are rebuilt, never copied).
"""

from __future__ import annotations

import copy

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.world import _fused
from swarm_env.world.controller import CandidatePairs, TreeController, duplicate_pair
from swarm_env.world.params import WorldParams
from swarm_env.world.safety import (
    MAX_HALVINGS,
    ConnectivityViolation,
    _as_points,
    as_index_pairs,
    edges_within,
    filter_inplace,
    join_pairs,
    pair_lengths,
)

__all__ = ["PHYSICS", "World"]

#: The physics a :class:`World` can run.
PHYSICS = ("reference", "fused")

_NO_WATCH = np.zeros((0, 2), dtype=np.int64)
_NO_OWNER = np.zeros(0, dtype=np.int64)


def _require_distinct(pos: NDArray[np.float64]) -> None:
    """Raise ``ValueError`` if two robots share a position (bearings would be undefined)."""
    if pos.shape[0] > 1:
        # Sort the rows and compare neighbours (np.unique(axis=0) does the same, slower).
        srt = pos[np.lexsort((pos[:, 1], pos[:, 0]))]
        if (srt[1:] == srt[:-1]).all(axis=1).any():
            raise ValueError("positions: two robots are at exactly the same point")


class World:
    """Kinematic world of ``N`` single-integrator robots linked by tree edges.

    Parameters
    ----------
    params : WorldParams
        Distances, speeds and gains.
    positions : array_like, shape (N, 2)
        Initial positions (m), finite, ``N >= 1``.
    edges : array_like, shape (E, 2)
        Tree edges as robot index pairs (any simple graph is accepted; the environment passes
        spanning trees). Every edge must be ``<= R_range`` long.
    physics : {"reference", "fused"}, optional
        How a tick is computed (see the module docstring). ``"fused"`` is cheaper for small
        swarms (``benchmarks/bench_world.py``).

    Attributes
    ----------
    params : WorldParams
    n : int
        Number of robots.
    ticks : int
        Ticks advanced so far (``time = ticks * dt``).
    last_slowed : int
        Robots the safety filter or the collision guard slowed in the last tick (0 in the common
        case; a diagnostic, e.g. for ``infos``).

    Raises
    ------
    ValueError
        On malformed positions or edges (shape, dtype, non-finite, index out of range, self-loop,
        duplicate edge), two robots at the same point, an edge longer than ``R_range``, or an
        unknown ``physics``; the message names the fault.

    Notes
    -----
    An environment commits an operation when its new links are within ``R_range -
    commit_margin``, measured with :func:`swarm_env.world.safety.edge_lengths` (the world's own
    metric), then calls :meth:`set_edges`.

    Examples
    --------
    >>> import numpy as np
    >>> w = World(WorldParams(), np.array([[0.0, 0.0], [2.0, 0.0]]), [[0, 1]])
    >>> for _ in range(100):
    ...     w.tick()
    >>> round(float(np.linalg.norm(w.positions[1] - w.positions[0])), 3)
    1.5
    """

    def __init__(
        self,
        params: WorldParams,
        positions: ArrayLike,
        edges: ArrayLike,
        *,
        physics: str = "reference",
    ) -> None:
        if not isinstance(params, WorldParams):
            raise TypeError(f"params must be a WorldParams, got {type(params).__name__}")
        if physics not in PHYSICS:
            raise ValueError(f"physics must be one of {PHYSICS}, got {physics!r}")
        pos = _as_points("positions", positions)
        n = pos.shape[0]
        if n < 1:
            raise ValueError("positions must hold at least one robot (N >= 1)")
        self.params = params
        self.n = n
        _require_distinct(pos)
        self._R = params.R_range
        self._pos = pos.copy()
        self._new = np.empty(n, dtype=np.complex128)
        self._vel = np.zeros(n, dtype=np.complex128)
        self._bind_views()
        self.physics = physics
        self._fused = physics == "fused"
        # The fused physics hands some ticks back to the reference, which uses these.
        self._ctrl = TreeController(params, n)
        self._pairs = CandidatePairs(params)
        self._travel = np.zeros(1)
        self._speed = np.zeros(1)
        self._attract: NDArray[np.intp] | None = None
        self._joined: NDArray[np.intp] | None = None  # edges and candidate pairs, for the filter
        self._joined_at = -1  # pairs.builds when _joined was made
        self.ticks = 0
        self.last_slowed = 0
        self._set_edges(edges, error=ValueError)

    # ------------------------------------------------------------------ copies and pickling
    #: Attributes that are views of others (rebuilt, never copied: a copied view would be a
    #: separate array, and ``tick`` would no longer move what ``positions`` shows).
    _VIEWS = ("_z", "_pos_ro", "_vel_ro")

    def _bind_views(self) -> None:
        """(Re)create the views of ``_pos`` and ``_vel`` that ``tick`` and the properties use."""
        self._z = self._pos.view(np.complex128)[:, 0]
        self._pos_ro = self._pos.view()
        self._pos_ro.flags.writeable = False
        self._vel_ro = self._vel.view(np.float64).reshape(self.n, 2).view()
        self._vel_ro.flags.writeable = False

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        for name in self._VIEWS:
            del state[name]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._edges.flags.writeable = False
        self._bind_views()

    def __copy__(self) -> World:
        """An independent copy (as :func:`copy.deepcopy`): a world shares no buffers."""
        return copy.deepcopy(self)

    # ------------------------------------------------------------------ state
    @property
    def positions(self) -> NDArray[np.float64]:
        """Read-only ``(N, 2)`` view of the positions (m), updated in place by :meth:`tick`."""
        return self._pos_ro

    @property
    def velocities(self) -> NDArray[np.float64]:
        """Read-only ``(N, 2)`` view of the velocities (m/s) applied in the last tick."""
        return self._vel_ro

    @property
    def edges(self) -> NDArray[np.intp]:
        """Read-only ``(E, 2)`` array of the current tree edges."""
        return self._edges

    @property
    def time(self) -> float:
        """Simulated time (s): ``ticks * dt``."""
        return self.ticks * self.params.dt

    def set_positions(self, positions: ArrayLike) -> None:
        """Teleport every robot (e.g. on reset); every current edge must stay ``<= R_range``.

        Raises
        ------
        ValueError
            On a shape other than ``(N, 2)``, non-finite values, or an edge longer than
            ``R_range`` at the new positions.
        """
        pos = _as_points("positions", positions)
        if pos.shape != self._pos.shape:
            raise ValueError(f"positions must have shape {self._pos.shape}, got {pos.shape}")
        _require_distinct(pos)
        z = pos.view(np.complex128)[:, 0]
        self._require_within(z, self._ecat, ValueError, "set_positions")
        self._pos[...] = pos
        self._pairs.invalidate()

    def set_edges(self, edges: ArrayLike) -> None:
        """Replace the tree edges after a topology change and precompute the controller's tables.

        The caller guarantees every new edge is ``<= R_range`` at the current positions; if one
        is not, :class:`ConnectivityViolation` is raised (a bug upstream) and nothing changes.
        Malformed edges raise ``ValueError``.
        """
        self._set_edges(edges, error=ConnectivityViolation)

    def _set_edges(self, edges: ArrayLike, error: type[Exception]) -> None:
        n = self.n
        e = as_index_pairs("edges", edges, n)
        ecat = np.ascontiguousarray(e.T).reshape(-1)
        # The controller's sorted half-edge keys double as the duplicate test: a repeated edge,
        # in either orientation, repeats both of its keys.
        tables = self._ctrl.edge_tables(ecat)
        if tables.dup >= 0:
            raise ValueError(f"edges: duplicate edge {duplicate_pair(tables.dup, n)}")
        self._require_within(self._z, ecat, error, "edges")
        self._ecat = ecat
        self._edges = e.copy()
        self._edges.flags.writeable = False
        self._joined = None
        self._ctrl.install(tables)

    def _require_within(
        self, z: NDArray[np.complex128], ecat: NDArray[np.intp], error: type[Exception], what: str
    ) -> None:
        if edges_within(z, ecat, self._R):
            return
        d = pair_lengths(z, ecat)
        k = int(np.argmax(~(d <= self._R)))
        m = ecat.size // 2
        raise error(
            f"{what}: edge {[int(ecat[k]), int(ecat[m + k])]} has length {float(d[k])!r} > "
            f"R_range = {self._R!r}"
        )

    # ------------------------------------------------------------------ dynamics
    def _set_attraction(self, attract_pairs: ArrayLike | None) -> None:
        """Install attraction pairs, re-deriving the controller's tables only when they change."""
        if attract_pairs is None:
            if self._attract is not None:
                self._attract = None
                empty = np.zeros(0, dtype=np.intp)
                self._ctrl.set_attraction(empty, empty)
            return
        a = np.asarray(attract_pairs)
        last = self._attract
        if last is None:
            if a.size == 0:
                return  # still nobody attracted
        elif a.shape == last.shape and bool((a == last).all()):
            return  # unchanged (compared by value: the caller may reuse and mutate its array)
        pairs = as_index_pairs("attract_pairs", a, self.n)
        if pairs.shape[0] == 0:
            self._set_attraction(None)
            return
        self._attract = pairs.copy()
        self._ctrl.set_attraction(
            np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
        )

    def command(self, attract_pairs: ArrayLike | None = None) -> NDArray[np.float64]:
        """The controller's speed-limited command ``(N, 2)`` now, before the safety filter.

        Does not advance time (the repulsion candidate list may be rebuilt).
        """
        self._set_attraction(attract_pairs)
        self._pairs.update(self._pos)
        out = np.empty(self.n, dtype=np.complex128)
        self._ctrl.command(self._z, self._pairs, out)
        return out.view(np.float64).reshape(self.n, 2)

    def tick(self, attract_pairs: ArrayLike | None = None) -> None:
        """Advance one ``dt``: controller -> safety filter -> integrate -> check.

        Parameters
        ----------
        attract_pairs : array_like of int, shape (M, 2), optional
            Rows ``(robot, anchor)``: ``robot`` is drawn to within ``R_transfer`` of ``anchor``
            (to ``attract_ratio * R_transfer``), and a tree edge ``robot - anchor`` becomes a
            tether (see :mod:`swarm_env.world.controller`). ``None`` or empty: nobody is
            attracted. Tables are re-derived only when the pairs change.

        Raises
        ------
        ValueError
            On malformed ``attract_pairs``.
        ConnectivityViolation
            If a tree edge exceeds ``R_range`` after the step (a bug).
        """
        if self._fused:
            self.advance(1, attract_pairs)
        else:
            self._tick_reference(attract_pairs)

    def _tick_reference(self, attract_pairs: ArrayLike | None = None) -> None:
        """One tick by the reference physics."""
        self._set_attraction(attract_pairs)
        pairs = self._pairs
        pairs.update(self._pos)
        v = self._ctrl.command(self._z, pairs, self._vel)
        self._finish_tick(v, self._ctrl.pair_dist)

    def _finish_tick(self, v: NDArray[np.complex128], old_pair_dist: NDArray | None) -> None:
        """The tick after the command ``v``: safety filter, integrate, count, check."""
        pairs = self._pairs
        if self._joined is None or self._joined_at != pairs.builds:
            self._joined = join_pairs(self._ecat, pairs.pcat)
            self._joined_at = pairs.builds
        self.last_slowed = filter_inplace(
            self._z,
            v,
            self._ecat,
            self._R,
            self.params.dt,
            self._new,
            pcat=pairs.pcat,
            old_pair_dist=old_pair_dist,
            r_min=self.params.r_collision,
            max_halvings=MAX_HALVINGS,
            joined=self._joined,
        )
        self._z[...] = self._new
        # The filter only shrinks moves, so the commanded top speed bounds everyone's travel.
        pairs.travel += self._ctrl.max_speed * self.params.dt
        self.ticks += 1
        self.check()

    def advance(
        self,
        max_ticks: int,
        attract_pairs: ArrayLike | None = None,
        watch: NDArray[np.int64] | None = None,
        owner: NDArray[np.int64] | None = None,
        n_groups: int = 0,
        limit2: float = 0.0,
    ) -> int:
        """Up to ``max_ticks`` ticks with fixed ``attract_pairs``; stop after a tick in which a
        watched group of edges is short. Returns the number of ticks run.

        ``watch`` is an ``(W, 2)`` int64 array of robot pairs, ``owner[w]`` the group (``0 ..
        n_groups - 1``) of pair ``w``; a group is ready when every pair of it has ``dx * dx + dy
        * dy <= limit2`` (the environment's commit test). With ``n_groups = 0`` all
        ``max_ticks`` run. The reference physics runs :meth:`tick` ``max_ticks`` times (testing
        the groups after each); ``"fused"`` runs them in one compiled call where it can (see
        :mod:`swarm_env.world._fused`), handing single ticks back to the reference when the
        safety filter engages or the bearing sort ties.

        Raises
        ------
        ValueError
            ``max_ticks < 0``, malformed ``attract_pairs``, or watch arrays of the wrong shape.
        ConnectivityViolation
            If a tree edge exceeds ``R_range`` (a bug).
        """
        max_ticks = int(max_ticks)
        if max_ticks < 0:
            raise ValueError(f"max_ticks must be >= 0, got {max_ticks}")
        if n_groups:
            watch = np.asarray(watch, dtype=np.int64)
            owner = np.asarray(owner, dtype=np.int64)
            if watch.ndim != 2 or watch.shape[1] != 2 or owner.shape != (watch.shape[0],):
                raise ValueError(
                    f"watch must be (W, 2) and owner (W,); got {watch.shape} and {owner.shape}"
                )
        else:
            watch, owner = _NO_WATCH, _NO_OWNER
        if not self._fused:
            for t in range(max_ticks):
                self._tick_reference(attract_pairs)
                if _fused.watch_ready(self._pos, watch, owner, n_groups, limit2):
                    return t + 1
            return max_ticks
        self._set_attraction(attract_pairs)
        p = self.params
        ctrl, pairs = self._ctrl, self._pairs
        r_edge = self._R * (1 - _fused.SAFETY_MARGIN)
        r_pair = p.r_collision * (1 + _fused.SAFETY_MARGIN)
        ran = 0
        while ran < max_ticks:
            pairs.update(self._pos)
            self._travel[0] = pairs.travel
            status, k = _fused.run_ticks(
                self._z, self._vel, self._travel, max_ticks - ran, *ctrl.fused_tables(),
                pairs.pcat, self._ecat, p.v_max, p.dt, r_edge, r_pair,
                pairs.half_skin, watch, owner, n_groups, limit2, self._speed,
            )  # fmt: skip
            pairs.travel = float(self._travel[0])
            if k:
                self.ticks += k
                ran += k
                ctrl.max_speed = float(self._speed[0])
                self.last_slowed = 0
            if status == _fused.DONE or status == _fused.READY:
                break
            if status == _fused.REBUILD:
                continue
            if status == _fused.TIE:
                self._tick_reference(attract_pairs)
            else:  # FILTER: the kernel's command, through the reference filter
                ctrl.max_speed = float(self._speed[0])
                self._finish_tick(self._vel, None)
            ran += 1
            if _fused.watch_ready(self._pos, watch, owner, n_groups, limit2):
                break
        # No final check(): every tick was checked where it ran -- a kernel tick by the kernel's
        # margined test, which implies check()'s (module docstring of _fused; tested tick by
        # tick), and every handed-back tick by _finish_tick's own check().
        return ran

    def check(self) -> None:
        """Raise :class:`ConnectivityViolation` if any tree edge is longer than ``R_range`` now."""
        if not edges_within(self._z, self._ecat, self._R):
            self._require_within(self._z, self._ecat, ConnectivityViolation, "check")
