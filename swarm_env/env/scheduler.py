"""Operation scheduling and the episode's tree: locks, pending operations, commit and abort
(DESIGN §4).

Contract
--------
* The scheduler holds the tree in one place: :attr:`Scheduler.tree`, :attr:`Scheduler.edges`
  (``(N-1, 2)`` int64, the world's edge list: a commit replaces each removed edge's row by the
  edge that takes its place) and :attr:`Scheduler.arrays` (the
  :class:`~swarm_env.env.observations.TreeArrays` of ``edges``, rebuilt after a commit).
* :meth:`Scheduler.submit` resolves one step's requests **in the order given**. A request is
  accepted when every robot of ``Operation.involved`` is free
  (:func:`~swarm_env.env.actions.locks_free`); it becomes pending and its robots are locked.
  The caller guarantees each request is legal on the current tree (the action mask), so the
  only reason to reject is a robot locked earlier in the same step.
* :meth:`Scheduler.run` advances the world some ticks. After every tick it commits each pending
  operation whose added edges are all at most ``commit_length`` long (its edges switch in that
  tick, in :attr:`Scheduler.edges` and in the world) and aborts every other one pending for
  ``timeout_ticks`` ticks; both release the locks. :attr:`Scheduler.tree` is rewired once at
  the end of the run, every commit checked by ``Operation.check`` first.
* Invariants (tested): the locked set is the union of the pending operations' involved sets,
  which are disjoint; a pending operation stays valid while others commit (a failed re-check
  is reported as a scheduler bug).
* ``attract_pairs()``: ``(M, 2)`` int64 rows ``(robot, anchor)``; the world draws each robot
  toward its anchor. Every pending operation with initiator ``j`` and new partner ``k`` (where
  every added edge ends) contributes, in this order, ``(p, k)`` per re-attached robot ``p``
  (L and SL: ``N_j`` minus ``k`` and the kept branch, ascending; LT and SLT: ``l``), then
  ``(k, j)`` and ``(j, k)``: one row per involved robot.

A request's footprint (:func:`_footprint`) is tested against the operation's own.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

from swarm_env.env.actions import LT, SL, SLT, ActionCodec, locks_free
from swarm_env.env.observations import TreeArrays
from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.operations import Operation
from swarm_env.topology.tree import Tree

__all__ = ["Scheduler"]

_I64 = np.int64


class _Rows(NamedTuple):
    """The pending operations' flat arrays; ``*_owner`` index :attr:`Scheduler.pending`."""

    attract: np.ndarray  # (M, 2) (robot, anchor), one row per involved robot
    att_owner: np.ndarray
    removed: np.ndarray  # (R, 2): row i is the edge that added[i] replaces
    added: np.ndarray
    add_owner: np.ndarray
    start: np.ndarray  # (P,) tick of acceptance


class Scheduler:
    """Locks, pending operations (``pending``, oldest first; ``locked`` ``(N,)`` bool) and the
    tree of ``n`` robots; an operation aborts after ``timeout_ticks`` and commits when its added
    edges are at most ``commit_length`` long (``R_range - commit_margin``).

    Besides :attr:`pending` it keeps flat arrays over all pending operations (:class:`_Rows`),
    appended to on acceptance and compressed on commit/abort. The operations that commit in one
    run are applied to :attr:`tree` together: no request is accepted during a run and their
    involved sets (every robot whose links change or whose adjacency ``check`` reads) are
    disjoint, so each one's ``check`` on the tree before the run is its check in commit order,
    and the rewired tree equals applying them one by one (tested).
    """

    def __init__(self, n: int, timeout_ticks: int, commit_length: float) -> None:
        if timeout_ticks < 1:
            raise ValueError(f"timeout_ticks must be >= 1, got {timeout_ticks}")
        if not commit_length > 0:
            raise ValueError(f"commit_length must be > 0, got {commit_length}")
        self.n = n
        self.timeout_ticks = int(timeout_ticks)
        self.commit_length = float(commit_length)
        self.reset(Tree.path(n))

    def reset(self, tree: Tree) -> None:
        """Start from ``tree``: release every lock and drop every pending operation."""
        if tree.n != self.n:
            raise ValueError(f"the tree has {tree.n} nodes, the scheduler {self.n}")
        self.tree = tree
        self.edges = np.array(tree.edge_array(), _I64).reshape(-1, 2)
        self._arrays: TreeArrays | None = None
        self.locked = np.zeros(self.n, bool)
        self.pending: list[Operation] = []
        self.tick_count = 0
        pairs, ints = np.empty((0, 2), _I64), np.empty(0, _I64)
        self._rows = _Rows(pairs, ints, pairs, pairs, ints, ints)

    @property
    def arrays(self) -> TreeArrays:
        """The :class:`TreeArrays` of :attr:`edges` (of :attr:`tree`)."""
        if self._arrays is None:
            self._arrays = TreeArrays.from_edges(self.n, self.edges.copy())
        return self._arrays

    # ------------------------------------------------------------------ acceptance
    def submit(
        self, robots: np.ndarray, codes: np.ndarray, first: np.ndarray, second: np.ndarray
    ) -> np.ndarray:
        """Resolve requests in the given order (``robots[i]`` requests kind ``codes[i]`` on
        robots ``first[i]``, ``second[i]``; each legal on :attr:`tree` at the step's start);
        return a bool array, ``True`` where accepted."""
        if len(robots) == 0:
            return np.zeros(0, bool)
        a = self.arrays
        arg = [np.ascontiguousarray(v, _I64) for v in (robots, codes, first, second)]
        accepted, *new = _accept(a.indptr, a.nbrs, self.locked, *arg, len(self.pending))
        if new[0].shape[0]:
            make = ActionCodec.make_operation
            acc = [v[accepted].tolist() for v in arg]
            self.pending.extend(make(c, j, x, y) for j, c, x, y in zip(*acc, strict=True))
            new.append(np.full(len(acc[0]), self.tick_count, _I64))
            self._rows = _Rows._make(map(np.concatenate, zip(self._rows, new, strict=True)))
        return accepted

    # ------------------------------------------------------------------ ticks
    def attract_pairs(self) -> np.ndarray:
        """``(M, 2)`` int64 ``(robot, anchor)`` rows of the pending operations (module contract)."""
        return self._rows.attract

    def run(self, world: Any, ticks: int) -> tuple[list[Operation], list[Operation]]:
        """Advance the :class:`~swarm_env.world.world.World` ``ticks`` ticks, committing and
        aborting after every tick (module contract); return ``(commits in commit order,
        aborts)``. ``World.advance`` stops after a tick in which an operation became ready, and
        each call stops where the earliest pending operation is due."""
        commits: list[Operation] = []
        aborts: list[Operation] = []
        switched: list[list[Any]] = [[], []]  # the commits' removed and added edges
        limit2 = self.commit_length**2
        done = 0
        while done < ticks:
            lim = ticks - done
            rows, n_pend = self._rows, len(self.pending)
            if n_pend:
                lim = min(lim, int(rows.start.min()) + self.timeout_ticks - self.tick_count)
            k = world.advance(lim, rows.attract, rows.added, rows.add_owner, n_pend, limit2)
            done += k
            self.tick_count += k
            if not n_pend:
                continue
            state = np.empty(n_pend, _I64)
            if not _check(world.positions, rows.added, rows.add_owner, rows.start,
                          self.tick_count, self.timeout_ticks, limit2, state):  # fmt: skip
                continue  # none ready or due (the common case: no arrays to hand back)
            removed, added, rows = _settle(state, self.locked, self.edges, rows)
            self._rows = _Rows._make(rows)
            kept: list[Operation] = []
            ended: list[Operation] = []
            for p, st in zip(self.pending, state.tolist(), strict=True):
                (kept, ended, aborts)[st].append(p)
            self.pending = kept
            if ended:
                world.set_edges(self.edges)
                commits.extend(ended)
                switched[0] += removed.tolist()
                switched[1] += added.tolist()
        if commits:
            self._commit(commits, *switched)
        return commits, aborts

    def _commit(self, ops: list[Operation], removed: list[Any], added: list[Any]) -> None:
        """Rewire :attr:`tree` by the (pairwise disjoint) operations ``ops`` of a run, each
        checked first, whose removed and added edges are ``removed`` and ``added``."""
        tree = self.tree
        for op in ops:
            try:
                op.check(tree)
            except InvalidOperationError as e:  # pragma: no cover - would be a scheduler bug
                raise RuntimeError(
                    f"scheduler invariant broken: pending {op} became invalid: {e}"
                ) from e
        adj = tree.adjacency
        touched: dict[int, set[int]] = {}
        for pairs, change in ((removed, set.remove), (added, set.add)):
            for u, v in pairs:
                change(touched.setdefault(u, set(adj[u])), v)
                change(touched.setdefault(v, set(adj[v])), u)
        new = list(adj)
        for x, nbrs in touched.items():
            new[x] = tuple(sorted(nbrs))
        self.tree = Tree._trusted(tree.n, tuple(new))
        self._arrays = None


@njit(cache=True)
def _footprint(
    indptr: np.ndarray,
    nbrs: np.ndarray,
    code: int,
    j: int,
    x: int,
    y: int,
    inv: np.ndarray,
    removed: np.ndarray,
    added: np.ndarray,
) -> int:
    """``Operation.involved`` (into ``inv``: ``j``, ``k``, the re-attached robots),
    ``removed_edges`` and ``added_edges`` (sorted pairs; ``removed[i]`` is the edge of
    ``inv[2 + i]`` that ``added[i]`` replaces) of the legal request ``(code, j, x, y)`` on the
    CSR tree ``indptr``, ``nbrs``. Returns the number of involved robots."""
    inv[0] = j
    if code == LT or code == SLT:
        k, c = y, 1
        inv[2] = x
    else:
        k = y if code == SL else x
        c = 0
        for e in range(indptr[j], indptr[j + 1]):
            p = nbrs[e]
            if p != k and not (code == SL and p == x):
                inv[2 + c] = p
                c += 1
    inv[1] = k
    for i in range(c):
        p = inv[2 + i]
        removed[i, 0], removed[i, 1] = min(p, j), max(p, j)
        added[i, 0], added[i, 1] = min(p, k), max(p, k)
    return c + 2


@njit(cache=True)
def _accept(
    indptr: np.ndarray,
    nbrs: np.ndarray,
    locked: np.ndarray,
    robots: np.ndarray,
    codes: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    owner: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`Scheduler.submit`'s loop: lock the robots of each request in turn whose robots
    are all free; return ``accepted`` and the new rows of :class:`_Rows` but the start ticks
    (owners numbered from ``owner``). Each robot is locked at most once: at most ``n`` rows."""
    n = locked.size
    n_locked = np.zeros(n, np.int64)
    for u in range(n):
        if locked[u]:
            for e in range(indptr[u], indptr[u + 1]):
                n_locked[nbrs[e]] += 1
    m = robots.size
    accepted = np.zeros(m, np.bool_)
    att = np.empty((n, 2), np.int64)
    att_owner = np.empty(n, np.int64)
    added = np.empty((n, 2), np.int64)
    removed = np.empty((n, 2), np.int64)
    add_owner = np.empty(n, np.int64)
    inv = np.empty(n, np.int64)
    na = 0
    ne = 0
    for q in range(m):
        j, code, x = robots[q], codes[q], xs[q]
        if not locks_free(code, j, x, ys[q], locked, n_locked):
            continue
        c = _footprint(indptr, nbrs, code, j, x, ys[q], inv, removed[ne:], added[ne:])
        for i in range(c):
            r = inv[i]
            locked[r] = True
            for e in range(indptr[r], indptr[r + 1]):
                n_locked[nbrs[e]] += 1
        k = inv[1]
        for i in range(2, c):
            att[na, 0], att[na, 1] = inv[i], k
            na += 1
        att[na, 0], att[na, 1] = k, j
        att[na + 1, 0], att[na + 1, 1] = j, k
        na += 2
        att_owner[na - c : na] = owner
        add_owner[ne : ne + c - 2] = owner
        ne += c - 2
        owner += 1
        accepted[q] = True
    return accepted, att[:na], att_owner[:na], removed[:ne], added[:ne], add_owner[:ne]


@njit(cache=True)
def _keep_rows(
    state: np.ndarray, rows: np.ndarray, owner: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(kept rows, their owners renumbered over the kept operations, rows of the committed
    operations)``; ``state[p]`` is 0 (kept), 1 (committed) or 2 (aborted) per operation."""
    kept = state == 0
    sel = kept[owner]
    new_index = np.cumsum(kept) - 1
    return rows[sel], new_index[owner[sel]], rows[state[owner] == 1]


@njit(cache=True)
def _settle(
    state: np.ndarray,
    locked: np.ndarray,
    edges: np.ndarray,
    rows: tuple,  # type: ignore[type-arg]
) -> tuple:  # type: ignore[type-arg]
    """After a tick in which :func:`_check` found operations ready or due (``state``: 0 kept, 1
    committed, 2 aborted, per operation): unlock the robots of those that end, switch the
    committed ones' edges in ``edges`` and drop the ended ones' rows. Returns ``(committed
    removed edges, committed added edges, kept rows)``."""
    attract, att_owner, removed, added, add_owner, start = rows
    for r in range(att_owner.size):
        if state[att_owner[r]] != 0:
            locked[attract[r, 0]] = False
    attract, att_owner, _ = _keep_rows(state, attract, att_owner)
    removed_kept, _, removed_done = _keep_rows(state, removed, add_owner)
    added_kept, add_owner, added_done = _keep_rows(state, added, add_owner)
    _replace_rows(edges, removed_done, added_done, locked.size)
    kept = (attract, att_owner, removed_kept, added_kept, add_owner, start[state == 0])
    return removed_done, added_done, kept


@njit(cache=True)
def _replace_rows(edges: np.ndarray, removed: np.ndarray, added: np.ndarray, n: int) -> None:
    """Replace the row of ``edges`` that holds ``removed[i]`` by ``added[i]``, for every ``i``
    (rows and pairs sorted)."""
    starts = np.zeros(n, np.bool_)
    for i in range(removed.shape[0]):
        starts[removed[i, 0]] = True
    for r in range(edges.shape[0]):
        u = edges[r, 0]
        if not starts[u]:
            continue
        for i in range(removed.shape[0]):
            if removed[i, 0] == u and removed[i, 1] == edges[r, 1]:
                edges[r, 0] = added[i, 0]
                edges[r, 1] = added[i, 1]
                break


@njit(cache=True)
def _check(
    positions: np.ndarray,
    added: np.ndarray,
    owner: np.ndarray,
    start: np.ndarray,
    tick: int,
    timeout: int,
    limit2: float,
    state: np.ndarray,
) -> bool:
    """Fill ``state`` per operation: 1 ready (every added edge within ``sqrt(limit2)``), else 2
    due (pending ``timeout`` ticks), else 0; return whether any is ready or due."""
    state[:] = 1
    for e in range(added.shape[0]):
        u = added[e, 0]
        v = added[e, 1]
        dx = positions[u, 0] - positions[v, 0]
        dy = positions[u, 1] - positions[v, 1]
        if dx * dx + dy * dy > limit2:
            state[owner[e]] = 0
    any_done = False
    for p in range(len(state)):
        if state[p] == 0 and tick - start[p] >= timeout:
            state[p] = 2
        any_done = any_done or state[p] != 0
    return any_done
