"""The kinematic world: single-integrator robots on a spanning tree that never loses a link.

Contract
--------
* :class:`World` owns the positions ``(N, 2)`` float64 (m) and the current tree edges ``(E, 2)``;
  the environment changes the edges (:meth:`World.set_edges`) and the attraction pairs.
* One physics: :meth:`World.advance` runs whole ticks in one compiled call
  (:func:`swarm_env.world._kernels.run_ticks`): controller (:mod:`swarm_env.world.controller`)
  -> safety filter with collision guard (:mod:`swarm_env.world.safety`) -> integrate -> check.
* Invariants after every tick: every tree edge ``<= R_range`` (else
  :class:`~swarm_env.world.safety.ConnectivityViolation`, a bug); every speed ``<= v_max`` (up
  to the rounding of one scaling); no pair of robots closer than ``min(r_collision, its
  distance before the tick)`` (the collision guard).
* :attr:`World.positions` is a read-only view that ticks update in place.
* Determinism: the same inputs give the same trajectory bit for bit on a given machine, in
  whatever order or orientation the edges are given and however the ticks are split into
  ``advance`` calls.
* Copies (:func:`copy.copy`, :func:`copy.deepcopy`, pickling) are independent worlds that
  continue exactly as the original would.
"""

from __future__ import annotations

import copy

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.world import _kernels
from swarm_env.world.controller import Attraction, CandidatePairs, attraction, edge_tables, gains
from swarm_env.world.params import WorldParams
from swarm_env.world.safety import ConnectivityViolation, _as_points, as_index_pairs, long_edge

__all__ = ["World"]

_NO_WATCH = np.zeros((0, 2), dtype=np.int64)
_NO_OWNER = np.zeros(0, dtype=np.int64)


def _require_distinct(pos: NDArray[np.float64]) -> None:
    """Raise ``ValueError`` if two robots share a position (bearings would be undefined)."""
    if pos.shape[0] > 1:
        srt = pos[np.lexsort((pos[:, 1], pos[:, 0]))]
        if (srt[1:] == srt[:-1]).all(axis=1).any():
            raise ValueError("positions: two robots are at exactly the same point")


def _same(a: NDArray, last: NDArray[np.intp]) -> bool:
    """``(a == last).all()`` for arrays of one shape (compiled for the world's own dtype)."""
    if a.dtype == np.intp and a.flags.c_contiguous:
        return _kernels.equal_pairs(a, last)
    return bool((a == last).all())


class World:
    """Kinematic world of ``N`` single-integrator robots linked by tree edges.

    Parameters
    ----------
    params : WorldParams
        Distances, speeds and gains.
    positions : array_like, shape (N, 2)
        Initial positions (m), finite, ``N >= 1``.
    edges : array_like, shape (E, 2)
        Tree edges as robot index pairs (any simple graph), each ``<= R_range`` long.

    Attributes ``params``, ``n`` (robots), ``ticks`` (advanced so far) and ``last_slowed``
    (robots the safety filter or the collision guard slowed in the last tick).

    Raises
    ------
    ValueError
        On malformed positions or edges (shape, dtype, non-finite, index out of range, self-loop,
        duplicate edge), two robots at the same point, or an edge longer than ``R_range``.

    Examples
    --------
    >>> import numpy as np
    >>> w = World(WorldParams(), np.array([[0.0, 0.0], [2.0, 0.0]]), [[0, 1]])
    >>> w.advance(100)
    100
    >>> round(float(np.linalg.norm(w.positions[1] - w.positions[0])), 3)
    1.5
    """

    def __init__(self, params: WorldParams, positions: ArrayLike, edges: ArrayLike) -> None:
        if not isinstance(params, WorldParams):
            raise TypeError(f"params must be a WorldParams, got {type(params).__name__}")
        pos = _as_points("positions", positions)
        n = pos.shape[0]
        if n < 1:
            raise ValueError("positions must hold at least one robot (N >= 1)")
        _require_distinct(pos)
        self.params = params
        self.n = n
        self._gains = gains(params)
        self._pos = pos.copy()
        self._vel = np.zeros(n, dtype=np.complex128)
        self._bind_views()
        self._pairs = CandidatePairs(params)
        self._io = np.zeros(3)  # run_ticks' [travel, slowed, stuck count]
        self._stuck = np.zeros(n, dtype=np.intp)
        self._attract: NDArray[np.intp] | None = None
        self._att: Attraction | None = None  # derived from _attract and the tree when needed
        self.ticks = 0
        self.last_slowed = 0
        self._set_edges(edges, error=ValueError)

    #: Views of other attributes: rebuilt, never copied (a copied view would be a separate array).
    _VIEWS = ("_z", "_pos_ro", "_vel_ro")

    def _bind_views(self) -> None:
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

    @property
    def positions(self) -> NDArray[np.float64]:
        """Read-only ``(N, 2)`` view of the positions (m), updated in place by every tick."""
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
        """Teleport every robot; ``ValueError`` on a shape other than ``(N, 2)``, non-finite
        values, two robots at the same point, or an edge longer than ``R_range`` there."""
        pos = _as_points("positions", positions)
        if pos.shape != self._pos.shape:
            raise ValueError(f"positions must have shape {self._pos.shape}, got {pos.shape}")
        _require_distinct(pos)
        z = pos.view(np.complex128)[:, 0]
        self._require_within(z, self._tables.ecat, ValueError, "set_positions")
        self._pos[...] = pos
        self._pairs.invalidate()

    def set_edges(self, edges: ArrayLike) -> None:
        """Replace the tree edges (every one ``<= R_range`` now, else
        :class:`ConnectivityViolation` and nothing changes; malformed: ``ValueError``)."""
        self._set_edges(edges, error=ConnectivityViolation)

    def _set_edges(self, edges: ArrayLike, error: type[Exception]) -> None:
        e = as_index_pairs("edges", edges, self.n)
        tables = edge_tables(np.ascontiguousarray(e.T).reshape(-1), self.n)
        self._require_within(self._z, tables.ecat, error, "edges")
        self._tables = tables
        self._edges = e.copy()
        self._edges.flags.writeable = False
        self._att = None  # the tethers' half-edge indices moved

    def _require_within(
        self, z: NDArray[np.complex128], ecat: NDArray[np.intp], error: type[Exception], what: str
    ) -> None:
        long = long_edge(z, ecat, self.params.R_range)
        if long is not None:
            raise error(f"{what}: {long}")

    def check(self) -> None:
        """Raise :class:`ConnectivityViolation` if any tree edge is longer than ``R_range`` now."""
        self._require_within(self._z, self._tables.ecat, ConnectivityViolation, "check")

    def _set_attraction(self, attract_pairs: ArrayLike | None) -> Attraction:
        """Install attraction pairs (compared by value: the caller may reuse and mutate its
        array); return the tables, re-derived only when the pairs or the tree changed."""
        last = self._attract
        if attract_pairs is None or np.size(attract_pairs) == 0:
            if last is not None:
                self._attract, self._att = None, None
        else:
            a = np.asarray(attract_pairs)
            if last is None or a.shape != last.shape or not _same(a, last):
                self._attract = as_index_pairs("attract_pairs", a, self.n).copy()
                self._att = None
        if self._att is None:
            a = self._attract if self._attract is not None else np.zeros((0, 2), dtype=np.intp)
            self._att = attraction(self._tables, a, self.n, self.params)
        return self._att

    def command(self, attract_pairs: ArrayLike | None = None) -> NDArray[np.float64]:
        """The controller's speed-limited command ``(N, 2)`` now, before the safety filter."""
        att = self._set_attraction(attract_pairs)
        self._pairs.update(self._pos)
        out = np.empty(self.n, dtype=np.complex128)
        t, g = tuple(self._tables), tuple(self._gains)
        _kernels.command(self._z, t, tuple(att), self._pairs.pcat, g, out)
        return out.view(np.float64).reshape(self.n, 2)

    def tick(self, attract_pairs: ArrayLike | None = None) -> None:
        """Advance one ``dt``: ``advance(1, attract_pairs)``."""
        self.advance(1, attract_pairs)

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

        ``attract_pairs``: ``(M, 2)`` rows ``(robot, anchor)``, ``robot`` drawn to
        ``attract_ratio * R_transfer`` of ``anchor`` (a tree edge ``robot - anchor`` becomes a
        tether, :mod:`swarm_env.world.controller`); ``None`` or empty: nobody. ``watch``:
        ``(W, 2)`` int64 robot pairs, ``owner[w]`` the group (``0 .. n_groups - 1``) of pair
        ``w``; a group is ready when every pair of it has ``dx * dx + dy * dy <= limit2`` (the
        environment's commit test). With ``n_groups = 0`` all ``max_ticks`` run.

        Raises
        ------
        ValueError
            ``max_ticks < 0``, malformed ``attract_pairs``, or watch arrays of the wrong shape.
        ConnectivityViolation
            If the safety filter's precondition or a tick's check fails (a bug).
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
        att = tuple(self._set_attraction(attract_pairs))
        t, g = tuple(self._tables), tuple(self._gains)
        pairs, io = self._pairs, self._io
        ran = 0
        while ran < max_ticks:
            pairs.update(self._pos)
            io[0] = pairs.travel
            status, k = _kernels.run_ticks(
                self._z, self._vel, t, att, pairs.pcat, g, max_ticks - ran,
                watch, owner, n_groups, limit2, io, self._stuck,
            )  # fmt: skip
            pairs.travel = float(io[0])
            if k:
                ran += k
                self.ticks += k
                self.last_slowed = int(io[1])
            if status == _kernels.VIOLATION:
                self._violation(int(io[2]))
            if status != _kernels.REBUILD:
                break
        return ran

    def _violation(self, m: int) -> None:
        if m:
            raise ConnectivityViolation(
                "safety filter precondition failed: a tree edge (or a guarded pair) violates "
                f"its bound with both endpoints standing still; robots {self._stuck[:m].tolist()}"
            )
        raise ConnectivityViolation("check: a filtered step left a tree edge beyond R_range")
