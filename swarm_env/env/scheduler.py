"""Operation scheduling: locks, pending operations, acceptance, commit and abort (DESIGN §4).

Contract
--------
* :meth:`Scheduler.submit` resolves one step's requests **in the order given** (the env passes
  them in a seeded random order). A request is accepted when every robot its operation involves
  (``Operation.involved``: the initiator ``j``, ``k`` and every re-attached robot) is free; it
  then becomes a :class:`PendingOperation` and its robots are locked. Otherwise it is rejected.
  The caller guarantees each request is legal on the current tree (the action mask), so the
  only reason to reject is a robot locked earlier in the same step.
* Each world tick, :meth:`Scheduler.after_tick` commits every pending operation whose added
  edges are all at most ``commit_length`` long -- through ``Operation.apply`` on the current
  tree, so the edges switch in that one tick -- and aborts every other one that has been pending
  for ``timeout_ticks`` ticks. Both release the operation's locks.
* Invariants (tested): the locked set is exactly the union of the pending operations' involved
  sets; pending operations lock disjoint robot sets, and since every robot whose link set an
  operation changes is locked, a pending operation stays valid while others commit -- the commit
  re-checks it (``apply`` calls ``check``) and a failure is reported as a scheduler bug.
* ``attract_pairs()``: ``(M, 2)`` int64 rows ``(robot, initiator)`` for every involved robot of
  every pending operation other than its initiator; the world draws each robot toward its anchor.

The acceptance loop is plain Python over the requests (it is inherently sequential: a request's
fate depends on the ones before it) but touches only O(involved) entries per request; everything
per tick is vectorised over the pending operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_env.env.actions import LT, SL, SLT, ActionCodec
from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.operations import Operation
from swarm_env.topology.tree import Tree

__all__ = ["PendingOperation", "Scheduler", "request_footprint"]

Edge = tuple[int, int]


@dataclass(frozen=True, slots=True)
class PendingOperation:
    """An accepted operation waiting for its robots to close in.

    Attributes
    ----------
    op : Operation
    involved : tuple of int
        ``op.involved(tree)`` at acceptance, initiator first.
    removed, added : tuple of (int, int)
        ``op.removed_edges(tree)`` / ``op.added_edges(tree)`` at acceptance, sorted pairs, in
        matching order (an operation removes as many edges as it adds; ``removed[i]`` is the
        edge that ``added[i]`` replaces, so an edge list can be updated row by row). The added
        ones are the links that must come within range.
    start_tick : int
        The scheduler's tick count when it was accepted.
    """

    op: Operation
    involved: tuple[int, ...]
    removed: tuple[Edge, ...]
    added: tuple[Edge, ...]
    start_tick: int


def _pair(u: int, v: int) -> Edge:
    return (u, v) if u < v else (v, u)


def request_footprint(
    adjacency: tuple[tuple[int, ...], ...], code: int, j: int, x: int, y: int
) -> tuple[tuple[int, ...], tuple[Edge, ...], tuple[Edge, ...]]:
    """``(involved, removed, added)`` of the request ``(code, j, x, y)`` on a tree.

    ``x``/``y`` are the robots in the first/second slot argument (see
    :meth:`ActionCodec.make_operation`); ``involved`` starts with the initiator ``j``.
    Equal to ``op.involved(tree)``, ``op.removed_edges(tree)``, ``op.added_edges(tree)`` for a
    legal request (tested), computed in O(deg(j)) without building the operation.
    """
    if code == LT or code == SLT:  # (x, j) -> (x, y)
        return (j, x, y), (_pair(x, j),), (_pair(x, y),)
    nj = adjacency[j]
    if code == SL:  # keep x, hand the rest but y to y
        moved = tuple(p for p in nj if p != x and p != y)
        k = y
    else:  # L: hand everyone but x to x
        moved = tuple(p for p in nj if p != x)
        k = x
    removed = tuple(_pair(p, j) for p in moved)
    added = tuple(_pair(p, k) for p in moved)
    return (j, k, *moved), removed, added


class Scheduler:
    """Locks and pending operations of one swarm.

    Parameters
    ----------
    n : int
        Number of robots.
    timeout_ticks : int
        Ticks after which an uncommitted operation aborts.
    commit_length : float
        An operation commits when all its added edges are at most this long
        (``R_range - commit_margin``).
    """

    def __init__(self, n: int, timeout_ticks: int, commit_length: float) -> None:
        if timeout_ticks < 1:
            raise ValueError(f"timeout_ticks must be >= 1, got {timeout_ticks}")
        if not commit_length > 0:
            raise ValueError(f"commit_length must be > 0, got {commit_length}")
        self.n = n
        self.timeout_ticks = int(timeout_ticks)
        self.commit_length = float(commit_length)
        self.reset()

    def reset(self) -> None:
        """Release every lock and drop every pending operation."""
        self.locked = np.zeros(self.n, bool)
        self.pending: list[PendingOperation] = []
        self.tick_count = 0
        self._dirty = True
        self._attract = np.empty((0, 2), np.int64)
        self._added = np.empty((0, 2), np.int64)
        self._added_owner = np.empty(0, np.int64)
        self._start = np.empty(0, np.int64)

    # ------------------------------------------------------------------ acceptance
    def submit(
        self,
        tree: Tree,
        robots: np.ndarray,
        codes: np.ndarray,
        first: np.ndarray,
        second: np.ndarray,
    ) -> np.ndarray:
        """Resolve requests in the given order; return a bool array, ``True`` where accepted.

        ``robots[i]`` requests operation kind ``codes[i]`` on robots ``first[i]`` and
        ``second[i]`` (``second`` unused by L). Every request must be legal on ``tree`` with the
        locks as they were at the start of the step.
        """
        accepted = np.zeros(len(robots), bool)
        if len(robots) == 0:
            return accepted
        adj = tree.adjacency
        busy = self.locked.tolist()
        newly: list[int] = []
        make = ActionCodec.make_operation
        tick = self.tick_count
        pending = self.pending
        for i, (j, code, x, y) in enumerate(
            zip(robots.tolist(), codes.tolist(), first.tolist(), second.tolist(), strict=True)
        ):
            inv, removed, added = request_footprint(adj, code, j, x, y)
            if any(busy[r] for r in inv):
                continue
            for r in inv:
                busy[r] = True
            newly.extend(inv)
            pending.append(PendingOperation(make(code, j, x, y), inv, removed, added, tick))
            accepted[i] = True
        if newly:
            self.locked[newly] = True
            self._dirty = True
        return accepted

    # ------------------------------------------------------------------ per tick
    def _refresh(self) -> None:
        pend = self.pending
        attract = [(r, p.involved[0]) for p in pend for r in p.involved[1:]]
        self._attract = np.array(attract, np.int64).reshape(-1, 2)
        added = [e for p in pend for e in p.added]
        self._added = np.array(added, np.int64).reshape(-1, 2)
        self._added_owner = np.repeat(np.arange(len(pend)), [len(p.added) for p in pend])
        self._start = np.array([p.start_tick for p in pend], np.int64)
        self._dirty = False

    def attract_pairs(self) -> np.ndarray:
        """``(M, 2)`` int64 ``(robot, initiator)`` rows of the pending operations (cached)."""
        if self._dirty:
            self._refresh()
        return self._attract

    def after_tick(
        self, tree: Tree, positions: np.ndarray
    ) -> tuple[Tree, list[PendingOperation], list[PendingOperation]]:
        """Count one tick; commit the ready operations, abort the expired ones.

        Returns ``(new tree, committed operations in commit order, aborted operations)``.
        """
        self.tick_count += 1
        pend = self.pending
        if not pend:
            return tree, [], []
        if self._dirty:
            self._refresh()
        a = self._added
        d = positions[a[:, 0]] - positions[a[:, 1]]
        too_long = np.einsum("ij,ij->i", d, d) > self.commit_length**2
        ready = np.bincount(self._added_owner[too_long], minlength=len(pend)) == 0
        expired = (self.tick_count - self._start) >= self.timeout_ticks
        done = ready | expired
        if not done.any():
            return tree, [], []
        committed: list[PendingOperation] = []
        aborted: list[PendingOperation] = []
        released: list[int] = []
        keep: list[PendingOperation] = []
        for p, is_ready, is_done in zip(pend, ready.tolist(), done.tolist(), strict=True):
            if not is_done:
                keep.append(p)
                continue
            if is_ready:
                try:
                    tree = p.op.apply(tree)
                except InvalidOperationError as e:  # pragma: no cover - would be a bug
                    raise RuntimeError(
                        f"scheduler invariant broken: pending {p.op} became invalid: {e}"
                    ) from e
                committed.append(p)
            else:
                aborted.append(p)
            released.extend(p.involved)
        self.locked[released] = False
        self.pending = keep
        self._dirty = True
        return tree, committed, aborted
