"""Neighbour slots and the 2-hop local observation, built for every robot at once.

Over 450 lines because the slot order, the layout and its encodings are one contract, used by
the observation, the mask and the actions alike.

Contract
--------
**Slot order** (shared by observation and action; depends on geometry only, never on robot ids):

1. If robot ``i`` has more than ``K`` tree neighbours, only ``K`` are *visible*; the others are
   *hidden*: counted, not observed, not addressable. Which ones, is the config's
   ``slot_visibility``:

   * ``"internal_first"`` (default): non-leaf neighbours before leaves, each group nearest
     first, ties broken by bearing (a robot with at most ``K`` non-leaf neighbours sees them
     all, however many leaves crowd around it).
   * ``"nearest"``: the ``K`` nearest, ties broken by bearing.
2. The visible neighbours fill slots ``0..deg-1`` by **bearing** ``atan2(dy, dx)`` taken in
   ``[0, 2π)``, i.e. counter-clockwise from the world ``+x`` axis; equal bearings are ordered by
   distance. Slots ``deg..K-1`` are empty.
3. The **2-hop slots** of neighbour slot ``k`` (robot ``n``) are ``n``'s own slot list with ``i``
   removed, truncated to ``K - 1`` entries: the same rule seen from ``n``. (When ``i`` is hidden
   from ``n``, ``n``'s last visible neighbour is the one dropped.)

Two distinct neighbours cannot share both bearing and distance (they would coincide), so the
order is total and id-free. Internally the slot array is ``(N, K)`` int64 with the sentinel ``N``
in empty slots.

**Observation** (``float32``): the fields of :class:`ObservationLayout`, each a contiguous slice
of the vector, in this order (shapes in ``()``; the table with indices and ranges is in
``docs/spaces.md``): ``self_degree``, ``self_locked``, ``self_leaf`` (degree 1),
``self_hidden`` (neighbours beyond the ``K`` slots); per neighbour slot ``(K,)``
``nbr_present``, ``nbr_degree``, ``nbr_locked``, ``nbr_leaf``, ``nbr_rel_pos`` ``(K, 2)``; per
2-hop slot ``(K, K-1)`` ``hop2_present``, ``hop2_degree``, ``hop2_locked``, ``hop2_rel_pos``
``(K, K-1, 2)``; ``task`` ``(T,)``. Degrees and hidden counts are ``enc(d)`` (below), flags 0
or 1, positions relative to the observer in units of ``R_range``; absent slots are all zero.

**Degree encoding** ``enc(d)`` (the config's ``degree_encoding``; hidden counts use it too;
computed in float64, rounded once to float32; rationale in ``docs/spaces.md``):
``"linear"`` (default) ``d / K``; ``"saturating"`` ``d / (d + K/2)``, in ``[0, 1)``, exactly
invertible below degree 4000 (:meth:`ObservationLayout.decode_degree`); ``"relative"``: the
observer's own degree ``s`` and hidden count as ``"saturating"``, every other robot's degree
``d`` as ``d / (d + s)`` (:meth:`ObservationLayout.degrees` inverts it).

Multi-dimensional fields are stored C-order (``nbr_rel_pos`` is ``x0, y0, x1, y1, ...``;
``hop2_*`` iterate the neighbour slot, then its 2-hop slot); ``ObservationLayout.get`` undoes
this. The tests check the compiled slots and observation against numpy oracles.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numba import njit

from swarm_env.topology.tree import Tree

__all__ = ["DEGREE_ENCODINGS", "ObservationLayout", "TreeArrays", "neighbor_slots"]

_TWO_PI = 2.0 * np.pi

#: The degree encodings, in the order of the integer code the compiled observation loop takes.
DEGREE_ENCODINGS = ("linear", "saturating", "relative")


@dataclass(frozen=True)
class TreeArrays:
    """Array views of a tree (the tree protocol of the spectral functions: ``n``,
    ``edge_array()``). ``edges`` ``(N-1, 2)`` int64 in any order; ``src``, ``dst`` both
    orientations, forward ones first (directed edge ``e``'s reverse is ``(e + N - 1) %
    (2 (N - 1))``); ``degrees``; ``max_degree``; ``indptr``, ``nbrs``: CSR adjacency, each
    robot's neighbours ascending (the order of ``Tree.adjacency``).
    """

    n: int
    edges: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    degrees: np.ndarray
    max_degree: int
    indptr: np.ndarray
    nbrs: np.ndarray

    @classmethod
    def from_edges(cls, n: int, edges: np.ndarray) -> TreeArrays:
        """From the ``(n - 1, 2)`` edge array of a tree on ``n`` nodes (kept, not copied, when
        it is already a C-contiguous int64 array).

        Raises ``ValueError`` naming the first edge with a node outside ``0..n-1``.
        """
        e = np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2)
        src, dst, deg, top, indptr, nbrs = _directed(e, n)
        if top < 0:
            bad = int(np.flatnonzero(((e < 0) | (e >= n)).any(axis=1))[0])
            raise ValueError(
                f"edge {tuple(e[bad].tolist())} has a node outside 0..{n - 1} (n = {n})"
            )
        return cls(n, e, src, dst, deg, int(top), indptr, nbrs)

    @classmethod
    def from_tree(cls, tree: Tree) -> TreeArrays:
        return cls.from_edges(tree.n, tree.edge_array())

    def edge_array(self) -> np.ndarray:
        return self.edges


def neighbor_slots(
    arrays: TreeArrays,
    positions: np.ndarray,
    K: int,
    visibility: str = "internal_first",
) -> tuple[np.ndarray, np.ndarray]:
    """Slots by the module's rule: ``(slots, back)``, both ``(N, K)`` int64.

    ``slots[i, k]`` is the robot in ``i``'s slot ``k`` (sentinel ``N`` if empty); ``back[i, k]``
    is the slot in which that robot sees ``i`` (``K`` if ``i`` is hidden from it or the slot is
    empty), by which the 2-hop slots drop ``i`` from its neighbours' lists. ``visibility``:
    ``"internal_first"`` or ``"nearest"``.
    """
    if visibility not in ("internal_first", "nearest"):
        raise ValueError(
            f"visibility = {visibility!r} is invalid: must be 'internal_first' or 'nearest'"
        )
    N = arrays.n
    pos = np.ascontiguousarray(positions, np.float64)
    if pos.shape != (N, 2):  # the kernel indexes it without bounds checks
        raise ValueError(f"positions must have shape ({N}, 2) for a tree of {N}, got {pos.shape}")
    if N < 2:
        return np.full((N, K), N, np.int64), np.full((N, K), K, np.int64)
    first = visibility == "internal_first"
    return _slots(pos, arrays.src, arrays.dst, arrays.degrees, arrays.max_degree > K, first, N, K)


@njit(cache=True)
def _directed(e: np.ndarray, n: int) -> tuple:  # type: ignore[type-arg]
    """``(src, dst, degrees, max_degree, indptr, nbrs)`` of :meth:`TreeArrays.from_edges`;
    ``max_degree = -1`` if an index is outside ``0..n-1``."""
    m = e.shape[0]
    src = np.empty(2 * m, np.int64)
    dst = np.empty(2 * m, np.int64)
    deg = np.zeros(n, np.int64)
    indptr = np.zeros(n + 1, np.int64)
    nbrs = np.empty(2 * m, np.int64)
    for i in range(m):
        u = e[i, 0]
        v = e[i, 1]
        if u < 0 or u >= n or v < 0 or v >= n:
            return src, dst, deg, -1, indptr, nbrs
        src[i] = u
        dst[i] = v
        src[m + i] = v
        dst[m + i] = u
        deg[u] += 1
        deg[v] += 1
    top = 0
    for i in range(n):
        top = max(top, deg[i])
        indptr[i + 1] = indptr[i] + deg[i]
    # Two counting sorts (by dst, then stably by src: each robot's neighbours ascending).
    by_dst = np.empty(2 * m, np.int64)
    fill = indptr[:n].copy()
    for i in range(2 * m):
        by_dst[fill[dst[i]]] = i
        fill[dst[i]] += 1
    fill[:] = indptr[:n]
    for i in by_dst:
        nbrs[fill[src[i]]] = dst[i]
        fill[src[i]] += 1
    return src, dst, deg, top, indptr, nbrs


@njit(cache=True)
def _slots(
    pos: np.ndarray,
    src: np.ndarray,
    dst: np.ndarray,
    deg: np.ndarray,
    truncate: bool,
    internal_first: bool,
    N: int,
    K: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The keys, grouping and sorting of :func:`neighbor_slots`: ``(slots, back)``. Keys per
    directed edge: ``(ang, dist)`` (bearing in ``[0, 2 pi)``, length), with ``truncate``
    ``(dist, ang)``, where ``internal_first`` adds ``2 max(dist) + 1`` to leaves' ``dist``
    (ranking every leaf after every internal neighbour). Each robot keeps its first ``K``
    directed edges by ``(key1, key2, edge index)`` in a list sorted by insertion (stable; at
    most ``K`` shifts per edge even at a hub); with ``truncate`` the kept lists are then stably
    re-sorted by ``(ang, dist)``."""
    E2 = len(src)
    dist = np.empty(E2)
    ang = np.empty(E2)
    for e in range(E2):
        dx = pos[dst[e], 0] - pos[src[e], 0]
        dy = pos[dst[e], 1] - pos[src[e], 1]
        dist[e] = np.hypot(dx, dy)
        a = np.arctan2(dy, dx)
        ang[e] = a + _TWO_PI if a < 0 else a
    if truncate:
        key1 = dist
        if internal_first:
            span = dist.max() * 2.0 + 1.0
            key1 = np.empty(E2)
            for e in range(E2):
                key1[e] = dist[e] + span * (1.0 if deg[dst[e]] == 1 else 0.0)
        key2 = ang
    else:
        key1, key2 = ang, dist
    count = np.zeros(N, np.int64)
    kept = np.empty((N, K), np.int64)  # robot i's kept edges, sorted, in kept[i, :count[i]]
    for e in range(E2):
        i = src[e]
        m = count[i]
        a = key1[e]
        b = key2[e]
        p = m  # e goes after every kept edge whose key is <= its own
        while p > 0:
            f = kept[i, p - 1]
            if key1[f] < a or (key1[f] == a and key2[f] <= b):
                break
            p -= 1
        if p == K:
            continue  # the list is full and e sorts after all of it: hidden
        if m < K:
            count[i] = m + 1
        else:
            m = K - 1  # full: the last kept edge drops out
        for j in range(m, p, -1):
            kept[i, j] = kept[i, j - 1]
        kept[i, p] = e
    if truncate:
        for i in range(N):
            for j in range(1, count[i]):
                f = kept[i, j]
                a = ang[f]
                b = dist[f]
                p = j
                while p > 0:
                    g = kept[i, p - 1]
                    if ang[g] < a or (ang[g] == a and dist[g] <= b):
                        break
                    kept[i, p] = g
                    p -= 1
                kept[i, p] = f
    rank = np.full(E2, K, np.int64)
    for i in range(N):
        for r in range(count[i]):
            rank[kept[i, r]] = r
    slots = np.full((N, K), N, np.int64)
    back = np.full((N, K), K, np.int64)
    half = E2 // 2  # directed edge e's reverse is (e + half) % E2 (TreeArrays.from_edges)
    for i in range(N):
        for r in range(count[i]):
            e = kept[i, r]
            slots[i, r] = dst[e]
            rev = e + half
            if rev >= E2:
                rev -= E2
            back[i, r] = rank[rev]  # K: i is hidden from that neighbour
    return slots, back


@lru_cache(maxsize=16)
def _skip_table(K: int) -> np.ndarray:
    """``SKIP[p]``: the ``K - 1`` slot indices of a list of ``K`` with index ``p`` removed."""
    q = np.arange(K - 1)
    p = np.arange(K + 1)[:, None]
    return q + (q >= p)  # row K (self hidden) equals row K - 1: the last entry is dropped


class ObservationLayout:
    """Named, contiguous fields of the observation vector (``K = max_neighbors``, ``T =
    task_dim``, ``degree_encoding`` as in the module docstring), and its builder.

    ``fields``: ``name -> (slice into the vector, shape)``, in vector order; ``size``: length.

    Examples
    --------
    >>> lay = ObservationLayout(8, task_dim=3)
    >>> lay.size
    335
    >>> lay.slice("nbr_rel_pos"), lay.shape("nbr_rel_pos")
    (slice(36, 52, None), (8, 2))
    """

    #: (name, shape) in vector order; ``"K"``, ``"M"`` (``K - 1``) and ``"T"`` stand for sizes.
    _SPEC = (
        ("self_degree", ()), ("self_locked", ()), ("self_leaf", ()), ("self_hidden", ()),
        ("nbr_present", "K"), ("nbr_degree", "K"), ("nbr_locked", "K"), ("nbr_leaf", "K"),
        ("nbr_rel_pos", ("K", 2)),
        ("hop2_present", ("K", "M")), ("hop2_degree", ("K", "M")), ("hop2_locked", ("K", "M")),
        ("hop2_rel_pos", ("K", "M", 2)),
        ("task", "T"),
    )  # fmt: skip

    def __init__(self, max_neighbors: int, task_dim: int, degree_encoding: str = "linear") -> None:
        if max_neighbors < 2:
            raise ValueError(f"max_neighbors must be >= 2, got {max_neighbors}")
        if task_dim < 0:
            raise ValueError(f"task_dim must be >= 0, got {task_dim}")
        if degree_encoding not in DEGREE_ENCODINGS:
            raise ValueError(
                f"degree_encoding must be one of {DEGREE_ENCODINGS}, got {degree_encoding!r}"
            )
        self.K = int(max_neighbors)
        self.task_dim = int(task_dim)
        self.degree_encoding = degree_encoding
        self._enc_code = DEGREE_ENCODINGS.index(degree_encoding)
        # The code of the observer's own fields: "relative" stores them as "saturating".
        self._self_code = min(self._enc_code, 1)
        self.fields: dict[str, tuple[slice, tuple[int, ...]]] = {}
        sizes = {"K": self.K, "M": self.K - 1, "T": self.task_dim}
        off = 0
        for name, spec in self._SPEC:
            shape = tuple(sizes.get(d, d) for d in (spec if isinstance(spec, tuple) else (spec,)))
            size = int(np.prod(shape, dtype=np.int64))
            self.fields[name] = (slice(off, off + size), shape)
            off += size
        self.size = off
        self._sl = {name: s for name, (s, _) in self.fields.items()}
        # The compiled build's field offsets (the observer's own fields are written first).
        self._nb_offsets = np.array(
            [self._sl[name].start for name in self.fields if not name.startswith("self_")],
            np.int64,
        )

    def __repr__(self) -> str:
        enc = "" if self.degree_encoding == "linear" else f", {self.degree_encoding!r}"
        return f"ObservationLayout(max_neighbors={self.K}, task_dim={self.task_dim}{enc})"

    def encode_degree(self, degrees: np.ndarray | int) -> np.ndarray:
        """The float32 feature of degrees (or hidden counts) ``>= 0``, as :meth:`build` stores
        the observer's own (and, but for ``"relative"``, every other robot's).

        Examples
        --------
        >>> ObservationLayout(8, 3, "saturating").encode_degree([0, 2, 4, 8])
        array([0.        , 0.33333334, 0.5       , 0.6666667 ], dtype=float32)
        """
        d = np.asarray(degrees, dtype=np.float64)
        return _encode(d, self.K, self._self_code).astype(np.float32)

    def decode_degree(self, features: np.ndarray) -> np.ndarray:
        """Integer degrees from their float32 features: the inverse of :meth:`encode_degree`
        (for ``"relative"``, of the observer's own fields; :meth:`degrees` decodes the others).

        Exact for every degree below 4000, any ``K >= 2`` (tested); other features decode to
        the nearest integer of the same formula. ``ValueError`` for a ``"saturating"`` feature
        ``>= 1`` (the inverse is undefined there).
        """
        x = np.asarray(features, dtype=np.float64)
        K = self.K
        if self._enc_code == 0:
            return np.rint(x * K).astype(np.int64)
        if np.any(x >= 1.0):
            raise ValueError("saturating degree features must be < 1")
        return np.rint(0.5 * K * x / (1.0 - x)).astype(np.int64)

    def degrees(self, obs: np.ndarray) -> tuple[Any, Any, np.ndarray, np.ndarray]:
        """``(self_degree, self_hidden, nbr_degree (K,), hop2_degree (K, K-1))`` as integers,
        decoded from one observation vector under this layout's encoding (absent slots: 0).

        A batch ``(..., size)`` decodes row by row in one pass: the first two are then int64
        arrays of shape ``(...)`` and the others gain the same leading axes.

        Under ``"relative"`` a neighbour's ``x = d / (d + s)`` decodes as ``s x / (1 - x)``;
        exact for degrees below 2000 (tested). Raises ``ValueError`` as :meth:`decode_degree`.
        """
        obs = np.asarray(obs)
        get = self.get
        own = self.decode_degree(get(obs, "self_degree"))
        hidden = self.decode_degree(get(obs, "self_hidden"))
        if self._enc_code != 2:
            nbr = self.decode_degree(get(obs, "nbr_degree"))
            hop2 = self.decode_degree(get(obs, "hop2_degree"))
        else:

            def rel(name: str) -> np.ndarray:
                x = get(obs, name).astype(np.float64)
                if np.any(x >= 1.0):
                    raise ValueError("relative degree features must be < 1")
                s = own.reshape(own.shape + (1,) * (x.ndim - own.ndim))
                return np.rint(s * x / (1.0 - x)).astype(np.int64)

            nbr, hop2 = rel("nbr_degree"), rel("hop2_degree")
        if obs.ndim == 1:
            return int(own), int(hidden), nbr, hop2
        return own, hidden, nbr, hop2

    def slice(self, name: str) -> slice:
        """Slice of field ``name`` in the vector."""
        return self._field(name)[0]

    def shape(self, name: str) -> tuple[int, ...]:
        """Shape of field ``name``."""
        return self._field(name)[1]

    def _field(self, name: str) -> tuple[slice, tuple[int, ...]]:
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(f"no observation field {name!r}; fields: {list(self.fields)}") from None

    def get(self, obs: np.ndarray, name: str) -> np.ndarray:
        """Field ``name`` of one observation ``(size,)`` or a batch ``(..., size)``, reshaped."""
        s, shape = self._field(name)
        return obs[..., s].reshape(obs.shape[:-1] + shape)

    def bounds(
        self, n_robots: int, task_low: np.ndarray, task_high: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` float32 vectors of the observation Box for swarms of up to ``n_robots``
        (the env passes ``max(N, MAX_SUPPORTED_ROBOTS)``, so its spaces do not depend on N)."""
        dmax = self.encode_degree(n_robots - 1)
        low = np.zeros(self.size, np.float32)
        high = np.ones(self.size, np.float32)
        for name in ("self_degree", "self_hidden", "nbr_degree", "hop2_degree"):
            high[self._sl[name]] = dmax
        if self._enc_code == 2:  # a neighbour of degree N - 1 beside an observer of degree 1
            for name in ("nbr_degree", "hop2_degree"):
                high[self._sl[name]] = np.float32((n_robots - 1) / n_robots)
        low[self._sl["nbr_rel_pos"]] = -1.0
        low[self._sl["hop2_rel_pos"]] = -2.0
        high[self._sl["hop2_rel_pos"]] = 2.0
        low[self._sl["task"]] = task_low
        high[self._sl["task"]] = task_high
        return low, high

    def build(
        self,
        positions: np.ndarray,
        slots: np.ndarray,
        back: np.ndarray,
        degrees: np.ndarray,
        locked: np.ndarray,
        task: np.ndarray,
        R_range: float,
    ) -> np.ndarray:
        """Observations of all robots, ``(N, size)`` float32; ``slots``, ``back`` are the result
        of :func:`neighbor_slots`."""
        N, K = slots.shape
        out = np.empty((N, self.size), np.float32)
        _build(
            np.ascontiguousarray(positions, dtype=np.float64),
            np.ascontiguousarray(slots, dtype=np.int64),
            np.ascontiguousarray(back, dtype=np.int64),
            _skip_table(K),
            np.ascontiguousarray(degrees, dtype=np.int64),
            np.ascontiguousarray(locked, dtype=np.bool_),
            np.ascontiguousarray(task, dtype=np.float32),
            1.0 / R_range,
            self._nb_offsets,
            self._enc_code,
            out,
        )
        return out


def _encode(d: np.ndarray, K: int, code: int) -> np.ndarray:
    """float64 degree features (``code`` indexes :data:`DEGREE_ENCODINGS`); the compiled build
    repeats these operations per element, so it stores the same float32."""
    if code == 0:
        return d * (1.0 / K)
    return d / (d + 0.5 * K)


@njit(cache=True)
def _build(
    pos: np.ndarray,
    slots: np.ndarray,
    back: np.ndarray,
    skip: np.ndarray,
    degrees: np.ndarray,
    locked: np.ndarray,
    task: np.ndarray,
    inv_r: float,
    offs: np.ndarray,
    enc: int,
    out: np.ndarray,
) -> None:
    """:meth:`ObservationLayout.build` one robot at a time, into ``out``.

    ``offs`` are the starts of the fields after the four ``self_*`` ones, in layout order;
    ``enc`` the degree encoding's code.
    """
    N, K = slots.shape
    M1 = K - 1
    inv_k = 1.0 / K
    half_k = 0.5 * K
    # enc(d) for every degree, as _encode computes it (d / K or d / (d + K/2)).
    ftab = np.empty(N + 1, np.float64)
    for d in range(N + 1):
        ftab[d] = d * inv_k if enc == 0 else d / (d + half_k)
    relative = enc == 2
    o_np, o_nd, o_nl, o_nf, o_nr, o_hp, o_hd, o_hl, o_hr, o_t = offs
    for i in range(N):
        out[i, :] = 0.0
        d = degrees[i]
        out[i, 0] = ftab[d]
        out[i, 1] = 1.0 if locked[i] else 0.0
        out[i, 2] = 1.0 if d == 1 else 0.0
        out[i, 3] = ftab[d - K] if d > K else 0.0
        xi = pos[i, 0] * inv_r
        yi = pos[i, 1] * inv_r
        for k in range(K):
            n = slots[i, k]
            if n >= N:
                continue
            dn = degrees[n]
            out[i, o_np + k] = 1.0
            out[i, o_nd + k] = dn / (dn + max(d, 1.0)) if relative else ftab[dn]
            out[i, o_nl + k] = 1.0 if locked[n] else 0.0
            out[i, o_nf + k] = 1.0 if dn == 1 else 0.0
            out[i, o_nr + 2 * k] = pos[n, 0] * inv_r - xi
            out[i, o_nr + 2 * k + 1] = pos[n, 1] * inv_r - yi
            row = skip[back[i, k]]
            for q in range(M1):
                m = slots[n, row[q]]
                if m >= N:
                    continue
                c = k * M1 + q
                out[i, o_hp + c] = 1.0
                dm = degrees[m]
                out[i, o_hd + c] = dm / (dm + max(d, 1.0)) if relative else ftab[dm]
                out[i, o_hl + c] = 1.0 if locked[m] else 0.0
                out[i, o_hr + 2 * c] = pos[m, 0] * inv_r - xi
                out[i, o_hr + 2 * c + 1] = pos[m, 1] * inv_r - yi
        for t in range(len(task)):
            out[i, o_t + t] = task[t]
