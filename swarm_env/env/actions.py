"""The discrete action encoding of the topology operations, and its vectorised legality mask.

Contract
--------
A robot ``j`` addresses its tree neighbours through ``K = max_neighbors`` **slots** (the slot
order is defined in :mod:`swarm_env.env.observations` and is the same in observation and action).
Its action is one integer in ``Discrete(1 + K + 3 K (K - 1))``, in segments (DESIGN §3):

==========  =====================================  ============  =============================
segment     indices                                meaning       operation (initiator j)
==========  =====================================  ============  =============================
no-op       ``0``                                  do nothing    --
L(k)        ``1 + k``                              leafize j     ``Leafization(j, s[k])``
LT(l, k)    ``1 + K + p(l, k)``                    leaf move     ``LeafTransfer(s[l], j, s[k])``
SL(m, k)    ``1 + K + P + p(m, k)``                keep m        ``SuperLeafization(j, s[k],
                                                                  keep=(s[m],))``
SLT(l, k)   ``1 + K + 2 P + p(l, k)``              branch move   ``SuperLeafTransfer(s[l], j,
                                                                  s[k])``
==========  =====================================  ============  =============================

where ``s[k]`` is the robot in slot ``k``, ``P = K (K - 1)`` and ``p(a, b)`` is the rank of the
ordered pair ``a != b`` in row-major order over ``a`` then ``b`` with the diagonal skipped:
``p(a, b) = a (K - 1) + (b if b < a else b - 1)``.

Legality (the mask; 1 exactly when the request would be accepted were it the step's only one):

* L(k): slot k occupied, ``deg(j) > 1``, j and **every** neighbour of j free (hidden ones too).
* LT(l, k): ``l != k`` both occupied, ``s[l]`` a leaf, j, ``s[l]``, ``s[k]`` free.
* SL(m, k): ``m != k`` both occupied, ``deg(j) >= 3``, j, ``s[k]`` and every moved neighbour
  (all of ``N_j`` but ``s[m]`` and ``s[k]``, hidden ones too) free; ``s[m]`` itself may be busy.
* SLT(l, k): ``l != k`` both occupied, ``deg(s[l]) >= 2``, j, ``s[l]``, ``s[k]`` free (a leaf's
  branch move is LT, so SLT on a leaf is not offered).

Each rule is exactly ``Operation.check`` plus "every robot in ``Operation.involved`` is free",
read from 2-hop knowledge only (the degrees and locks of the neighbours, the number of locked
neighbours). :meth:`ActionCodec.masks` computes it for all robots at once from a padded
``(N, K)`` slot array whose empty slots hold the sentinel ``N``.
"""

from __future__ import annotations

import operator
import sys
from typing import Any

import numpy as np

from swarm_env._accel import HAVE_NUMBA
from swarm_env._accel import njit as _njit
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)

__all__ = [
    "HAVE_NUMBA",
    "KIND_NAMES",
    "L",
    "LT",
    "NOOP",
    "SL",
    "SLT",
    "ActionCodec",
    "sample_masked",
]

# Kind codes, in segment order.
NOOP, L, LT, SL, SLT = 0, 1, 2, 3, 4
KIND_NAMES: tuple[str, ...] = ("noop", "L", "LT", "SL", "SLT")
_SLOT_NAMES: dict[int, tuple[str, str]] = {
    L: ("k", ""),
    LT: ("l", "k"),
    SL: ("m", "k"),
    SLT: ("l", "k"),
}


class ActionCodec:
    """Encode, decode and mask the actions of a swarm whose robots address ``K`` neighbour slots.

    Parameters
    ----------
    max_neighbors : int
        ``K >= 2``, the number of addressable neighbour slots.

    Attributes
    ----------
    K : int
    n_actions : int
        ``1 + K + 3 K (K - 1)``.
    offsets : dict[str, int]
        First index of each segment: ``{"noop": 0, "L": 1, "LT": 1 + K, "SL": ..., "SLT": ...}``.
    kind, first, second : numpy.ndarray
        Read-only decoding tables of length ``n_actions``: the kind code (``NOOP`` .. ``SLT``) and
        the first / second slot argument of each action (``-1`` where there is none). For ``L(k)``
        ``first`` is ``k``.

    Examples
    --------
    >>> c = ActionCodec(8)
    >>> c.n_actions
    177
    >>> c.encode("LT", 2, 5), c.decode(c.encode("LT", 2, 5))
    (27, ('LT', 2, 5))
    >>> c.describe(c.encode("SL", 0, 1))
    'SL(m=slot 0, k=slot 1)'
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

        # Lookup tables of _pairs: for every byte of K flags, its pair-expanded forms.
        self._lut: tuple[np.ndarray, np.ndarray] | None = None
        if K <= 8:
            bits = (np.arange(256)[:, None] >> np.arange(K)) & 1 == 1  # (256, K)
            self._lut = (bits[:, self.pair_first], bits[:, self.pair_second])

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
        if isinstance(action, bool | np.bool_):
            raise TypeError(f"action must be an integer, got the bool {action!r}")
        try:
            a = operator.index(action)
        except TypeError:
            raise TypeError(
                f"action must be an integer, got {action!r} of type {type(action).__name__}"
            ) from None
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
        """The topology operation robot ``j`` requests with ``action`` (``None`` for the no-op).

        ``slots_j`` is ``j``'s row of the slot array of a swarm of ``n`` robots. Raises
        ``ValueError`` if an addressed slot is empty (holds the sentinel ``n``); legality beyond
        that is ``Operation.check``'s.
        """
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
        backend: str = "auto",
    ) -> np.ndarray:
        """Legality mask of every action of every robot, shape ``(N, n_actions)``, ``np.int8``.

        Parameters
        ----------
        slots : (N, K) int array
            ``slots[j, k]`` is the robot in ``j``'s slot ``k``, or the sentinel ``N`` if empty.
        degrees : (N,) int array
            Tree degrees.
        locked : (N,) bool array
            Robots locked by a pending operation.
        n_locked_neighbors : (N,) int array
            Number of locked tree neighbours of each robot, over **all** its neighbours (also
            those beyond the K slots).
        backend : {"auto", "numba", "numpy"}
            ``"auto"`` is the compiled loop when numba is importable, else the vectorised numpy
            computation; both give identical masks (tested).
        """
        N, K = slots.shape
        if K != self.K:
            raise ValueError(f"slot array has {K} columns, the codec {self.K}")
        if _use_numba(backend):
            out = np.empty((N, self.n_actions), np.int8)
            _masks_nb(
                np.ascontiguousarray(slots, dtype=np.int64),
                np.ascontiguousarray(degrees, dtype=np.int64),
                np.ascontiguousarray(locked, dtype=np.bool_),
                np.ascontiguousarray(n_locked_neighbors, dtype=np.int64),
                self.pair_first,
                self.pair_second,
                out,
            )
            return out
        # Per-robot facts, with a sentinel row N that is busy (so empty slots are refused).
        deg_ext = np.zeros(N + 1, np.int64)
        deg_ext[:N] = degrees
        free_ext = np.zeros(N + 1, bool)
        np.logical_not(locked, out=free_ext[:N])
        nbr_deg = np.take(deg_ext, slots)
        nbr_free = np.take(free_ext, slots)
        free = free_ext[:N]

        out = np.empty((N, self.n_actions), np.int8)
        out[:, 0] = 1
        # L(k): j and all of N_j free (so k, which is in N_j, too), deg(j) > 1.
        out[:, 1 : 1 + K] = (free & (degrees > 1) & (n_locked_neighbors == 0))[:, None] & nbr_free

        # The pair segments LT, SL, SLT: a condition on the first slot (l or m) and, for all
        # three, "the second slot k holds a free robot"; j itself must be free.
        firsts = np.empty((N, 3, K), bool)
        firsts[:, 0] = nbr_free & (nbr_deg == 1)  # LT: l a free leaf
        # SL: m occupied and the moved set N_j \ {m, k} free, i.e. the locked neighbours are at
        # most m (k's own lock is excluded by the second-slot condition); deg(j) >= 3.
        locked_m = (slots < N) & ~nbr_free
        firsts[:, 1] = (slots < N) & (n_locked_neighbors[:, None] == locked_m)
        firsts[:, 1] &= (degrees >= 3)[:, None]
        firsts[:, 2] = nbr_free & (nbr_deg >= 2)  # SLT: l a free non-leaf
        firsts &= free[:, None, None]
        out[:, 1 + K :].reshape(N, 3, self.n_pairs)[...] = self._pairs(firsts, nbr_free)
        return out

    def _pairs(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """``first[..., a] & second[:, b]`` over the ordered slot pairs ``p(a, b)``.

        ``first`` is ``(N, S, K)``, ``second`` ``(N, K)``; the result ``(N, S, P)`` bool. For
        ``K <= 8`` each robot's K flags are packed into one byte and expanded through two
        256-row lookup tables (``first[a]`` repeated over its row of pairs; ``second`` with
        entry ``a`` left out), which is several times faster than gathering pairs of flags.
        """
        if self._lut is None:
            return (
                np.take(first, self.pair_first, axis=2)
                & np.take(second, self.pair_second, axis=1)[:, None, :]
            )
        rows, cols = self._lut
        return (
            np.take(rows, _pack_flags(first), axis=0)
            & np.take(cols, _pack_flags(second), axis=0)[:, None, :]
        )

    def refusal_reason(
        self,
        action: int,
        j: int,
        slots_j: np.ndarray,
        degrees: np.ndarray,
        locked: np.ndarray,
        neighbors_j: tuple[int, ...],
    ) -> str | None:
        """Why ``action`` of robot ``j`` is masked out, or ``None`` if it is legal.

        The scalar twin of :meth:`masks`, for error messages (``illegal_action="raise"``); the
        test suite checks that the two agree on every action.
        """
        a = self.check_index(action)
        code = int(self.kind[a])
        if code == NOOP:
            return None
        N = len(degrees)
        if locked[j]:
            return "the robot itself is locked in a pending operation"
        f, s = int(self.first[a]), int(self.second[a])
        names = _SLOT_NAMES[code]
        for slot, name in ((f, names[0]), (s, names[1])):
            if slot >= 0 and not 0 <= slots_j[slot] < N:
                return f"neighbour slot {slot} ({name}) is empty"
        x = int(slots_j[f])
        deg_j = len(neighbors_j)
        if code == L:
            if deg_j <= 1:
                return f"leafization needs deg(j) > 1, but the robot has degree {deg_j}"
            busy = [p for p in neighbors_j if locked[p]]
            if busy:
                return f"{len(busy)} neighbour(s) locked; leafization moves every neighbour"
            return None
        y = int(slots_j[s])
        if code == LT:
            if degrees[x] != 1:
                return f"the robot in slot {f} (l) has degree {degrees[x]}, not a leaf"
        elif code == SLT:
            if degrees[x] < 2:
                return f"the robot in slot {f} (l) is a leaf; use LT to move a single leaf"
        elif code == SL:
            if deg_j < 3:
                return f"super leafization with a kept branch needs deg(j) >= 3, got {deg_j}"
        if locked[y]:
            return f"the robot in slot {s} (k) is locked"
        if code in (LT, SLT):
            if locked[x]:
                return f"the robot in slot {f} (l) is locked"
        else:
            busy = [p for p in neighbors_j if p not in (x, y) and locked[p]]
            if busy:
                return f"{len(busy)} neighbour(s) to be moved are locked"
        return None


def _use_numba(backend: str) -> bool:
    if backend == "auto":
        return HAVE_NUMBA
    if backend == "numba":
        if not HAVE_NUMBA:
            raise ValueError("backend='numba' needs numba, which is not importable")
        return True
    if backend == "numpy":
        return False
    raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")


def _masks_py(
    slots: np.ndarray,
    degrees: np.ndarray,
    locked: np.ndarray,
    n_locked: np.ndarray,
    pair_first: np.ndarray,
    pair_second: np.ndarray,
    out: np.ndarray,
) -> None:
    """The mask rules one robot at a time (numba subset; compiled when numba is present)."""
    N, K = slots.shape
    P = len(pair_first)
    free = np.zeros(K, np.bool_)
    present = np.zeros(K, np.bool_)
    nlock = np.zeros(K, np.bool_)
    ndeg = np.zeros(K, np.int64)
    for j in range(N):
        out[j, :] = 0
        out[j, 0] = 1
        if locked[j]:
            continue
        for k in range(K):
            n = slots[j, k]
            present[k] = n < N
            nlock[k] = present[k] and locked[n]
            free[k] = present[k] and not locked[n]
            ndeg[k] = degrees[n] if present[k] else 0
        dj = degrees[j]
        nl = n_locked[j]
        if dj > 1 and nl == 0:
            for k in range(K):
                if free[k]:
                    out[j, 1 + k] = 1
        for p in range(P):
            a = pair_first[p]
            b = pair_second[p]
            if not free[b]:
                continue
            if free[a] and ndeg[a] == 1:
                out[j, 1 + K + p] = 1
            if present[a] and dj >= 3 and nl == (1 if nlock[a] else 0):
                out[j, 1 + K + P + p] = 1
            if free[a] and ndeg[a] >= 2:
                out[j, 1 + K + 2 * P + p] = 1


_masks_nb = _njit(cache=True)(_masks_py) if HAVE_NUMBA else _masks_py


_BYTE_GATHER = np.uint64(sum(1 << (56 - 7 * i) for i in range(8)))


def _pack_flags(flags: np.ndarray) -> np.ndarray:
    """Pack the last axis (length <= 8) of a bool array into one byte, flag ``i`` as bit ``i``."""
    if flags.shape[-1] == 8 and sys.byteorder == "little" and flags.flags.c_contiguous:
        # Eight 0/1 bytes read as one uint64; one multiplication gathers bit 8i to bit 56 + i.
        x = flags.view(np.uint64)[..., 0]
        return ((x * _BYTE_GATHER) >> np.uint64(56)).astype(np.uint8)
    return np.packbits(flags, axis=-1, bitorder="little")[..., 0]


def sample_masked(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    """One uniformly random legal action per row of an ``(N, A)`` mask (``int64``, ``(N,)``).

    A seeded random policy for tests and benchmarks: row ``i`` draws uniformly among the ``a``
    with ``masks[i, a] == 1`` (the no-op is always legal, so every row has one). Uses ``N``
    random numbers.
    """
    cs = np.cumsum(masks, axis=1, dtype=np.int32)
    r = (rng.random(len(masks)) * cs[:, -1]).astype(np.int32)
    # The chosen action is the first index whose running count exceeds r.
    return np.count_nonzero(cs <= r[:, None], axis=1).astype(np.int64)
