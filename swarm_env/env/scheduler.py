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
* ``attract_pairs()``: ``(M, 2)`` int64 rows ``(robot, anchor)``; the world draws each robot
  toward its anchor. Every pending operation with initiator ``j`` and new partner ``k`` (the
  robot every added edge ends at: ``k`` of L, LT, SL and SLT) contributes, in this order, one
  row ``(p, k)`` per re-attached robot ``p`` (L and SL: ``N_j`` minus ``k`` and the kept
  branch; LT and SLT: ``l``), then ``(k, j)`` and ``(j, k)``. (The v0 env drew everyone
  to ``j``; drawing each robot to the robot it will link to is what lets a large group join a
  hub that is already crowded with leaves -- measured, ``docs/baselines.md``.)

The acceptance loop is plain Python over the requests (it is inherently sequential: a request's
fate depends on the ones before it) but touches only O(involved) entries per request; the
per-tick commit test and the compression of the flat arrays are compiled loops over the pending
operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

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

    Notes
    -----
    Besides the list :attr:`pending`, the scheduler keeps flat arrays over all pending
    operations -- attraction rows, added edges (each with the index of its operation) and start
    ticks -- appended to on acceptance and compressed on commit/abort, so a tick costs two
    compiled loops over them and no Python loop over the pending operations.

    The operations that commit in the same tick are applied together: their involved sets are
    disjoint and every robot whose links an operation changes is involved, so each one's
    ``check`` on the tree before the tick is its check on the tree just before it in commit
    order, and the rewired tree equals applying them one by one with ``Operation.apply``
    (tested). This keeps a tick with many commits at O(n + changes) instead of O(n) per commit.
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
        self._attract = np.empty((0, 2), np.int64)
        self._attract_owner = np.empty(0, np.int64)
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
        # Rows appended to the flat arrays: (robot, anchor) rows and added edges, each with its
        # operation's index in ``pending`` (``owner``).
        att_rows: list[tuple[int, int]] = []
        att_owner: list[int] = []
        add_rows: list[Edge] = []
        add_owner: list[int] = []
        make = ActionCodec.make_operation
        tick = self.tick_count
        pending = self.pending
        owner = len(pending)
        for i, (j, code, x, y) in enumerate(
            zip(robots.tolist(), codes.tolist(), first.tolist(), second.tolist(), strict=True)
        ):
            inv, removed, added = request_footprint(adj, code, j, x, y)
            if any(busy[r] for r in inv):
                continue
            for r in inv:
                busy[r] = True
            newly.extend(inv)
            # Anchors: every re-attached robot is drawn to k, the robot it will link to (in a
            # crowd around a hub only k's neighbourhood has room for it); j and k to each other.
            # One row per involved robot: the movers, then k and j.
            if code == LT or code == SLT:
                k, movers = inv[2], inv[1:2]
            else:
                k, movers = inv[1], inv[2:]
            att_rows.extend([(m, k) for m in movers])
            att_rows.append((k, j))
            att_rows.append((j, k))
            att_owner.extend([owner] * len(inv))
            add_rows.extend(added)
            add_owner.extend([owner] * len(added))
            pending.append(PendingOperation(make(code, j, x, y), inv, removed, added, tick))
            owner += 1
            accepted[i] = True
        if newly:
            self.locked[newly] = True
            i64 = np.int64
            self._attract = np.concatenate((self._attract, np.array(att_rows, i64)))
            self._attract_owner = np.concatenate((self._attract_owner, np.array(att_owner, i64)))
            self._added = np.concatenate((self._added, np.array(add_rows, i64).reshape(-1, 2)))
            self._added_owner = np.concatenate((self._added_owner, np.array(add_owner, i64)))
            n_new = owner - len(self._start)
            self._start = np.concatenate((self._start, np.full(n_new, tick, i64)))
        return accepted

    # ------------------------------------------------------------------ per tick
    def attract_pairs(self) -> np.ndarray:
        """``(M, 2)`` int64 ``(robot, anchor)`` rows of the pending operations (module contract)."""
        return self._attract

    def watch(self) -> tuple[np.ndarray, np.ndarray, int, float]:
        """``(added, owner, n_pending, commit_length**2)``: the commit test's inputs, for a world
        that advances several ticks at once and stops where an operation becomes ready
        (:meth:`swarm_env.world.world.World.advance`)."""
        return self._added, self._added_owner, len(self.pending), self.commit_length**2

    def ticks_to_timeout(self) -> int | None:
        """Ticks until the earliest pending operation aborts (its tick included), or ``None``."""
        if not self.pending:
            return None
        return int(self._start.min()) + self.timeout_ticks - self.tick_count

    def skip_ticks(self, k: int) -> None:
        """Count ``k`` ticks in which no operation became ready or due (``k`` after_tick calls
        that would have changed nothing else); the caller guarantees it."""
        if k < 0:
            raise ValueError(f"k must be >= 0, got {k}")
        self.tick_count += k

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
        ready = np.empty(len(pend), np.bool_)
        any_done = _check(
            positions,
            self._added,
            self._added_owner,
            self._start,
            self.tick_count,
            self.timeout_ticks,
            self.commit_length**2,
            ready,
        )
        if not any_done:
            return tree, [], []
        keep = ~ready & ((self.tick_count - self._start) < self.timeout_ticks)
        flags = zip(pend, ready.tolist(), keep.tolist(), strict=True)
        committed, aborted, kept = [], [], []
        for p, is_ready, is_kept in flags:
            (kept if is_kept else committed if is_ready else aborted).append(p)
        if committed:
            tree = _commit_all(tree, committed)
        released = [r for p in committed for r in p.involved]
        released += [r for p in aborted for r in p.involved]
        self.locked[released] = False
        self.pending = kept
        self._attract, self._attract_owner = _drop(keep, self._attract, self._attract_owner)
        self._added, self._added_owner = _drop(keep, self._added, self._added_owner)
        self._start = self._start[keep]
        return tree, committed, aborted


@njit(cache=True)
def _drop(keep: np.ndarray, rows: np.ndarray, owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``rows`` (``(R, 2)``) whose operation ``owner[r]`` is kept, with the owners
    renumbered over the kept operations (``keep`` is one bool per operation)."""
    new_index = np.empty(keep.size, np.int64)
    c = 0
    for p in range(keep.size):
        new_index[p] = c
        if keep[p]:
            c += 1
    m = 0
    for r in range(owner.size):
        if keep[owner[r]]:
            m += 1
    out = np.empty((m, 2), np.int64)
    out_owner = np.empty(m, np.int64)
    m = 0
    for r in range(owner.size):
        q = owner[r]
        if keep[q]:
            out[m, 0] = rows[r, 0]
            out[m, 1] = rows[r, 1]
            out_owner[m] = new_index[q]
            m += 1
    return out, out_owner


def _commit_all(tree: Tree, ops: list[PendingOperation]) -> Tree:
    """The tree after the (pairwise disjoint) pending operations ``ops``, each checked first."""
    for p in ops:
        try:
            p.op.check(tree)
        except InvalidOperationError as e:  # pragma: no cover - would be a scheduler bug
            raise RuntimeError(
                f"scheduler invariant broken: pending {p.op} became invalid: {e}"
            ) from e
    adj = tree.adjacency
    touched: dict[int, set[int]] = {}
    for p in ops:
        for u, v in p.removed:
            touched.setdefault(u, set(adj[u])).remove(v)
            touched.setdefault(v, set(adj[v])).remove(u)
        for u, v in p.added:
            touched.setdefault(u, set(adj[u])).add(v)
            touched.setdefault(v, set(adj[v])).add(u)
    new = list(adj)
    for x, nbrs in touched.items():
        new[x] = tuple(sorted(nbrs))
    return Tree._trusted(tree.n, tuple(new))


@njit(cache=True)
def _check(
    positions: np.ndarray,
    added: np.ndarray,
    owner: np.ndarray,
    start: np.ndarray,
    tick: int,
    timeout: int,
    limit2: float,
    ready: np.ndarray,
) -> bool:
    """Fill ``ready`` (every added edge of the operation within ``sqrt(limit2)``); return
    whether any operation is ready or has timed out."""
    ready[:] = True
    for e in range(added.shape[0]):
        u = added[e, 0]
        v = added[e, 1]
        dx = positions[u, 0] - positions[v, 0]
        dy = positions[u, 1] - positions[v, 1]
        if dx * dx + dy * dy > limit2:
            ready[owner[e]] = False
    for p in range(len(ready)):
        if ready[p] or tick - start[p] >= timeout:
            return True
    return False

