"""The discrete action encoding of the topology operations, and its vectorised legality mask.

Contract
--------
A robot ``j`` addresses its tree neighbours through ``K = max_neighbors`` **slots** (the slot
order is defined in :mod:`swarm_env.env.observations`, the same in observation and action).
Its action is one integer in ``Discrete(1 + K + 3 K (K - 1))``, in segments (DESIGN §3;
table and pair ranks in ``docs/spaces.md``): no-op ``0``; ``L(k)`` ``1 + k``:
``Leafization(j, s[k])``; ``LT(l, k)`` ``1 + K + p(l, k)``: ``LeafTransfer(s[l], j, s[k])``;
``SL(m, k)`` ``1 + K + P + p(m, k)``: ``SuperLeafization(j, s[k], keep=(s[m],))``;
``SLT(l, k)`` ``1 + K + 2 P + p(l, k)``: ``SuperLeafTransfer(s[l], j, s[k])``. Here ``s[k]``
is the robot in slot ``k``, ``P = K (K - 1)`` and ``p(a, b) = a (K - 1) + (b if b < a else
b - 1)``, the row-major rank of the ordered pair ``a != b``.

Legality (the mask; 1 exactly when the request would be accepted were it the step's only one):

* L(k): slot k occupied, ``deg(j) > 1``, j and **every** neighbour of j free (hidden ones too).
* LT(l, k): ``l != k`` both occupied, ``s[l]`` a leaf, j, ``s[l]``, ``s[k]`` free.
* SL(m, k): ``m != k`` both occupied, ``deg(j) >= 3``, j, ``s[k]`` and every moved neighbour
  (all of ``N_j`` but ``s[m]`` and ``s[k]``, hidden ones too) free; ``s[m]`` itself may be busy.
* SLT(l, k): ``l != k`` both occupied, ``deg(s[l]) >= 2``, j, ``s[l]``, ``s[k]`` free (a leaf's
  branch move is LT).

Each rule is exactly ``Operation.check`` plus "every robot in ``Operation.involved`` is free"
(and, for SLT, ``deg(s[l]) >= 2``), read from 2-hop knowledge only. :meth:`ActionCodec.masks`
computes it for all robots at once from a padded ``(N, K)`` slot array (sentinel ``N`` in empty
slots); its lock part is :func:`locks_free`, which the scheduler's acceptance uses too. The
tests check both against ``Operation.check`` and ``Operation.involved`` by brute force.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from swarm_env._checks import as_int
from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.tree import Tree

__all__ = [
    "KIND_NAMES",
    "L",
    "LT",
    "NOOP",
    "SL",
    "SLT",
    "ActionCodec",
    "locks_free",
    "sample_masked",
]

# Kind codes, in segment order.
NOOP, L, LT, SL, SLT = 0, 1, 2, 3, 4
KIND_NAMES: tuple[str, ...] = ("noop", "L", "LT", "SL", "SLT")
_SLOT_NAMES = {L: ("k", ""), LT: ("l", "k"), SL: ("m", "k"), SLT: ("l", "k")}


class ActionCodec:
    """Encode, decode and mask the actions of robots addressing ``K = max_neighbors >= 2`` slots.

    ``n_actions = 1 + K + 3 K (K - 1)``; ``offsets``: each segment's first index by kind name;
    ``kind``, ``first``, ``second``: read-only tables of length ``n_actions``, the kind code
    (``NOOP`` .. ``SLT``) and the first / second slot argument of each action (``-1`` where
    there is none; ``L(k)``'s first is ``k``).

    Examples
    --------
    >>> c = ActionCodec(8)
    >>> c.n_actions
    177
    >>> c.encode("LT", 2, 5), c.decode(c.encode("LT", 2, 5))
    (27, ('LT', 2, 5))
    """

    def __init__(self, max_neighbors: int) -> None:
        if isinstance(max_neighbors, bool) or not isinstance(max_neighbors, int | np.integer):
            raise TypeError(f"max_neighbors must be an integer, got {max_neighbors!r}")
        K = int(max_neighbors)
        if K < 2:
            raise ValueError(f"max_neighbors must be >= 2, got {K}")
        self.K = K
        P = K * (K - 1)
        self.n_pairs = P
        self.n_actions = 1 + K + 3 * P
        self.offsets = {"noop": 0, "L": 1, "LT": 1 + K, "SL": 1 + K + P, "SLT": 1 + K + 2 * P}

        a, b = np.meshgrid(np.arange(K), np.arange(K), indexing="ij")
        off = a != b
        # Row-major over the first slot, then the second, diagonal skipped: p(a, b) above.
        self.pair_first = a[off].astype(np.int64)
        self.pair_second = b[off].astype(np.int64)
        for arr in (self.pair_first, self.pair_second):
            arr.setflags(write=False)

        kind = np.empty(self.n_actions, np.int8)
        first = np.full(self.n_actions, -1, np.int64)
        second = np.full(self.n_actions, -1, np.int64)
        kind[0] = NOOP
        kind[1 : 1 + K] = L
        first[1 : 1 + K] = np.arange(K)
        for code, name in ((LT, "LT"), (SL, "SL"), (SLT, "SLT")):
            s = slice(self.offsets[name], self.offsets[name] + P)
            kind[s] = code
            first[s] = self.pair_first
            second[s] = self.pair_second
        for arr in (kind, first, second):
            arr.setflags(write=False)
        self.kind, self.first, self.second = kind, first, second

    def __repr__(self) -> str:
        return f"ActionCodec(max_neighbors={self.K})"

    # ------------------------------------------------------------------ encode / decode
    def pair_index(self, a: int, b: int) -> int:
        """Rank ``p(a, b)`` of the ordered slot pair ``a != b``."""
        K = self.K
        if not (0 <= a < K and 0 <= b < K) or a == b:
            raise ValueError(f"slot pair ({a}, {b}) must be two different slots in 0..{K - 1}")
        return a * (K - 1) + (b if b < a else b - 1)

    def encode(self, kind: str, a: int | None = None, b: int | None = None) -> int:
        """Action index of ``kind`` (``"noop"``, ``"L"``, ``"LT"``, ``"SL"``, ``"SLT"``) on slots.

        ``L`` takes one slot (``k``), the other operations two (``l`` or ``m``, then ``k``).
        """
        if kind == "noop":
            if a is not None or b is not None:
                raise ValueError("noop takes no slot arguments")
            return 0
        if kind == "L":
            if a is None or b is not None:
                raise ValueError("L takes exactly one slot argument k")
            if not 0 <= a < self.K:
                raise ValueError(f"slot k = {a} is not in 0..{self.K - 1}")
            return 1 + int(a)
        if kind in ("LT", "SL", "SLT"):
            if a is None or b is None:
                raise ValueError(f"{kind} takes two slot arguments")
            return self.offsets[kind] + self.pair_index(int(a), int(b))
        raise ValueError(f"unknown action kind {kind!r}; expected one of {KIND_NAMES}")

    def check_index(self, action: Any) -> int:
        """Return ``action`` as an int in ``0..n_actions-1``; raise ``TypeError``/``ValueError``."""
        a = as_int(action, "action must be an integer")
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action {a} is out of range 0..{self.n_actions - 1}")
        return a

    def decode(self, action: int) -> tuple[str, int | None, int | None]:
        """``(kind name, first slot, second slot)``; absent arguments are ``None``."""
        a = self.check_index(action)
        f, s = int(self.first[a]), int(self.second[a])
        return KIND_NAMES[self.kind[a]], (f if f >= 0 else None), (s if s >= 0 else None)

    def describe(self, action: int) -> str:
        """Human-readable form, e.g. ``'LT(l=slot 2, k=slot 5)'``."""
        kind, f, s = self.decode(action)
        if kind == "noop":
            return "noop"
        n1, n2 = _SLOT_NAMES[KIND_NAMES.index(kind)]
        if s is None:
            return f"{kind}({n1}=slot {f})"
        return f"{kind}({n1}=slot {f}, {n2}=slot {s})"

    def to_operation(self, j: int, action: int, slots_j: np.ndarray, n: int) -> Operation | None:
        """The operation robot ``j`` (slot row ``slots_j``, ``n`` robots) requests with
        ``action`` (``None`` for the no-op); ``ValueError`` if an addressed slot is empty."""
        a = self.check_index(action)
        code = int(self.kind[a])
        if code == NOOP:
            return None
        f, s = int(self.first[a]), int(self.second[a])
        for slot in (f, s):
            if slot >= 0 and not 0 <= slots_j[slot] < n:
                raise ValueError(f"{self.describe(a)}: neighbour slot {slot} is empty")
        x = int(slots_j[f])
        y = int(slots_j[s]) if s >= 0 else -1
        return self.make_operation(code, j, x, y)

    @staticmethod
    def make_operation(code: int, j: int, x: int, y: int) -> Operation:
        """Operation of kind ``code`` by initiator ``j`` on robots ``x`` (first), ``y`` (second)."""
        if code == L:
            return Leafization(j, x)
        if code == LT:
            return LeafTransfer(x, j, y)
        if code == SL:
            return SuperLeafization(j, y, (x,))
        if code == SLT:
            return SuperLeafTransfer(x, j, y)
        raise ValueError(f"kind code {code} is not an operation")

    # ------------------------------------------------------------------ mask
    def masks(
        self,
        slots: np.ndarray,
        degrees: np.ndarray,
        locked: np.ndarray,
        n_locked_neighbors: np.ndarray,
    ) -> np.ndarray:
        """Legality mask of every action of every robot, ``(N, n_actions)`` int8, from the
        ``(N, K)`` slots (sentinel ``N``), tree degrees, lock flags and each robot's number of
        locked tree neighbours (over **all** its neighbours, hidden ones too)."""
        N, K = slots.shape
        if K != self.K:
            raise ValueError(f"slot array has {K} columns, the codec {self.K}")
        out = np.empty((N, self.n_actions), np.int8)
        _masks(
            np.ascontiguousarray(slots, dtype=np.int64),
            np.ascontiguousarray(degrees, dtype=np.int64),
            np.ascontiguousarray(locked, dtype=np.bool_),
            np.ascontiguousarray(n_locked_neighbors, dtype=np.int64),
            self.pair_first,
            self.pair_second,
            out,
        )
        return out

    def refusal_reason(
        self, action: int, j: int, slots_j: np.ndarray, tree: Tree, locked: np.ndarray
    ) -> str | None:
        """Why ``action`` of robot ``j`` (slot row ``slots_j``) is masked out, or ``None`` exactly
        where :meth:`masks` is 1 (tested): ``j`` locked, an empty slot, ``Operation.check``'s
        message, SLT on a leaf, or locked robots of ``Operation.involved``."""
        a = self.check_index(action)
        code = int(self.kind[a])
        if code == NOOP:
            return None
        if locked[j]:
            return "the robot itself is locked in a pending operation"
        f, s = int(self.first[a]), int(self.second[a])
        names = _SLOT_NAMES[code]
        for slot, name in ((f, names[0]), (s, names[1])):
            if slot >= 0 and not 0 <= slots_j[slot] < tree.n:
                return f"neighbour slot {slot} ({name}) is empty"
        op = self.to_operation(j, a, slots_j, tree.n)
        assert op is not None  # not the no-op
        try:
            op.check(tree)
        except InvalidOperationError as e:
            return str(e)
        x = int(slots_j[f])
        if code == SLT and tree.degree(x) < 2:
            return f"{op}: l = {x} is a leaf; use LT to move a single leaf"
        busy = sorted(p for p in op.involved(tree) if locked[p])
        if busy:
            return (
                f"{op}: robot(s) {busy} locked in a pending operation; "
                "every robot the operation rewires must be free"
            )
        return None


@njit(cache=True)
def locks_free(code: int, j: int, x: int, y: int, locked: np.ndarray, n_locked: np.ndarray) -> bool:
    """Whether every robot of ``Operation.involved`` of the legal request ``(code, j, x, y)``
    is free (``x``, ``y``: the robots in its first / second slot argument; ``n_locked[j]``:
    ``j``'s locked neighbours). L involves ``j`` and all of ``N_j``; SL all of them but the kept
    ``x``; LT and SLT ``j``, ``x``, ``y``. The one lock rule of the mask and of
    :meth:`~swarm_env.env.scheduler.Scheduler.submit`."""
    if locked[j]:
        return False
    if code == L:
        return n_locked[j] == 0
    if code == SL:
        return n_locked[j] == (1 if locked[x] else 0)
    return not locked[x] and not locked[y]


@njit(cache=True)
def _masks(
    slots: np.ndarray,
    degrees: np.ndarray,
    locked: np.ndarray,
    n_locked: np.ndarray,
    pair_first: np.ndarray,
    pair_second: np.ndarray,
    out: np.ndarray,
) -> None:
    """The mask rules one robot at a time, written into ``out`` (see :meth:`ActionCodec.masks`):
    the slots hold neighbours (so adjacency and ``l != k`` hold), the degree condition of each
    kind, and :func:`locks_free`."""
    N, K = slots.shape
    P = len(pair_first)
    for j in range(N):
        out[j, :] = 0
        out[j, 0] = 1
        dj = degrees[j]
        for k in range(K):
            x = slots[j, k]
            if x < N and dj > 1 and locks_free(L, j, x, x, locked, n_locked):
                out[j, 1 + k] = 1
        for p in range(P):
            x = slots[j, pair_first[p]]
            y = slots[j, pair_second[p]]
            if x >= N or y >= N:
                continue
            dx = degrees[x]
            if dx == 1 and locks_free(LT, j, x, y, locked, n_locked):
                out[j, 1 + K + p] = 1
            if dj >= 3 and locks_free(SL, j, x, y, locked, n_locked):
                out[j, 1 + K + P + p] = 1
            if dx >= 2 and locks_free(SLT, j, x, y, locked, n_locked):
                out[j, 1 + K + 2 * P + p] = 1


def sample_masked(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    """One uniformly random legal action per row of an ``(N, A)`` mask (``(N,)`` int64, from
    ``N`` draws of ``rng``): a seeded random policy for tests and benchmarks."""
    cs = np.cumsum(masks, axis=1, dtype=np.int32)
    r = (rng.random(len(masks)) * cs[:, -1]).astype(np.int32)
    # The chosen action is the first index whose running count exceeds r.
    return np.count_nonzero(cs <= r[:, None], axis=1).astype(np.int64)
