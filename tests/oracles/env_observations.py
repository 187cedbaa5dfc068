"""Oracles for :mod:`swarm_env.env.observations`: slots, tree arrays and the observation.

* :func:`neighbor_slots`: each robot's neighbours sorted by Python's stable ``sorted`` on the
  documented keys. Distances and bearings are the same numpy ``hypot``/``arctan2`` of the same
  differences as in the package, and the visibility key the same float expression, so the
  result must equal the kernel's exactly.
* :func:`tree_arrays`: ``src``/``dst``/degrees by concatenation and ``bincount``.
* :func:`build`: the observation vectorised over all robots (gathers from a per-robot table,
  relative positions in complex128), the same IEEE operations as the compiled per-robot loop,
  so equal to it bit for bit.
"""

from __future__ import annotations

import numpy as np

from swarm_env.env.observations import ObservationLayout, TreeArrays, _encode, _skip_table


def two_hop_slots(slots: np.ndarray, back: np.ndarray) -> np.ndarray:
    """``(N, K, K-1)`` 2-hop slots: for each neighbour slot, that neighbour's slots minus self
    (``back``: the second result of ``neighbor_slots``)."""
    N, K = slots.shape
    ext = np.empty((N + 1, K), np.int64)
    ext[:N] = slots
    ext[N] = N
    idx = np.take(_skip_table(K), back, axis=0)  # (N, K, K-1) positions in the neighbour's list
    idx += slots[:, :, None] * K
    return np.take(ext, idx)


def tree_arrays(n: int, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(src, dst, degrees, max_degree)`` of a tree's ``(n - 1, 2)`` edge array."""
    e = np.asarray(edges, np.int64).reshape(-1, 2)
    src = np.concatenate((e[:, 0], e[:, 1]))
    dst = np.concatenate((e[:, 1], e[:, 0]))
    deg = np.bincount(src, minlength=n)
    return src, dst, deg, int(deg.max()) if n else 0


def neighbor_slots(
    arrays: TreeArrays, positions: np.ndarray, K: int, visibility: str
) -> tuple[np.ndarray, np.ndarray]:
    """``(slots, back)`` by the slot rule of the module docstring, robot by robot."""
    N = len(positions)
    src, dst, deg = arrays.src, arrays.dst, arrays.degrees
    E2 = len(src)
    slots = np.full((N, K), N, np.int64)
    back = np.full((N, K), K, np.int64)
    if E2 == 0:
        return slots, back
    d = positions[dst] - positions[src]
    dist = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0])
    ang[ang < 0] += 2.0 * np.pi
    vis_key = dist
    if visibility == "internal_first":
        # Leaves after every non-leaf: distances are < span (the package's own expression).
        vis_key = dist + (float(dist.max()) * 2.0 + 1.0) * (deg[dst] == 1)
    # When some robot has more than K neighbours, every robot's list is first put in visibility
    # order (the kernel's rule; it only shows in full ties of bearing and distance, i.e.
    # coincident neighbours, which then come non-leaf first under "internal_first").
    truncate = arrays.max_degree > K
    rank = np.full(E2, K, np.int64)
    for i in range(N):
        mine = [e for e in range(E2) if src[e] == i]  # edge index order: the last tie-break
        if truncate:
            mine = sorted(mine, key=lambda e: (vis_key[e], ang[e]))[:K]
        mine = sorted(mine, key=lambda e: (ang[e], dist[e]))  # stable: full ties keep order
        for r, e in enumerate(mine):
            rank[e] = r
            slots[i, r] = dst[e]
    for i in range(N):
        for r in range(K):
            if slots[i, r] < N:
                e = next(e for e in range(E2) if src[e] == i and dst[e] == slots[i, r])
                back[i, r] = rank[(e + E2 // 2) % E2]  # K: i is hidden from that neighbour
    return slots, back


def build(
    layout: ObservationLayout,
    positions: np.ndarray,
    slots: np.ndarray,
    back: np.ndarray,
    degrees: np.ndarray,
    locked: np.ndarray,
    task: np.ndarray,
    R_range: float,
) -> np.ndarray:
    """Observations of all robots, ``(N, size)`` float32, as :meth:`ObservationLayout.build`."""
    N, K = slots.shape
    sl = layout._sl
    hop2 = two_hop_slots(slots, back)
    M = K * (K - 1)
    out = np.empty((N, layout.size), np.float32)
    # One table row per robot, [present, enc(degree), locked, leaf]; the sentinel row N is all
    # zero, so empty slots read as absent.
    tab = np.zeros((N + 1, 4), np.float32)
    tab[:N, 0] = 1.0
    tab[:N, 1] = _encode(degrees, K, layout._self_code)
    tab[:N, 2] = locked
    tab[:N, 3] = degrees == 1
    out[:, sl["self_degree"].start : sl["self_leaf"].stop] = tab[:N, 1:4]
    out[:, sl["self_hidden"]] = _encode(np.maximum(degrees - K, 0), K, layout._self_code)[:, None]

    # Relative positions in complex128 (x + iy); empty slots gather the observer itself, which
    # gives an exact zero.
    z = np.empty(N, np.complex128)
    z.real = positions[:, 0]
    z.imag = positions[:, 1]
    z *= 1.0 / R_range
    me = np.arange(N)[:, None]

    nb = tab[slots]  # (N, K, 4)
    a = sl["nbr_present"].start
    out[:, a : a + 4 * K].reshape(N, 4, K)[...] = nb.transpose(0, 2, 1)
    rel = z[np.where(slots == N, me, slots)] - z[:, None]
    out[:, sl["nbr_rel_pos"]] = rel.view(np.float64)

    h2 = hop2.reshape(N, M)
    h = tab[h2]  # (N, M, 4)
    b = sl["hop2_present"].start
    out[:, b : b + 3 * M].reshape(N, 3, M)[...] = h[:, :, :3].transpose(0, 2, 1)
    rel2 = z[np.where(h2 == N, me, h2)] - z[:, None]
    out[:, sl["hop2_rel_pos"]] = rel2.view(np.float64)

    if layout._enc_code == 2:
        # d / (d + s) per observer; the sentinel's degree 0 gives an exact 0 for empty slots.
        dext = np.zeros(N + 1, np.float64)
        dext[:N] = degrees
        s = np.maximum(dext[:N], 1.0)[:, None]
        dn = dext[slots]
        out[:, sl["nbr_degree"]] = dn / (dn + s)
        dh = dext[h2]
        out[:, sl["hop2_degree"]] = dh / (dh + s)
    out[:, sl["task"]] = task
    return out
