"""Oracles of the world: the control law robot by robot, the controller's tables, the safety filter.

Written for clarity, not speed, and independently of the kernels' arithmetic: the command here
sums the terms in another order and measures with ``hypot`` and ``atan2``, so it agrees with
the compiled command (:func:`swarm_env.world._kernels.command`) to rounding, not bit for bit.
The tables are integer work and constants, and the safety filter exact halvings decided by the
world's metric (``np.hypot``, re-measuring everything each pass), so those agree exactly.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_env.world.params import WorldParams

TWO_PI = 2 * math.pi


def command(
    params: WorldParams,
    pos: np.ndarray,
    edges: np.ndarray,
    attract: np.ndarray | None,
    tie_break: int = 1,
) -> np.ndarray:
    """The control law of :mod:`swarm_env.world.controller`, robot by robot, as ``(N, 2)``.

    Neighbours with exactly the same bearing around a robot are ordered by index, ascending
    (``tie_break=1``) or descending (``-1``): the law leaves that order open.
    """
    n = pos.shape[0]
    edges = np.asarray(edges).reshape(-1, 2)
    attract = np.zeros((0, 2), int) if attract is None else np.asarray(attract).reshape(-1, 2)
    v = np.zeros((n, 2))
    nbrs: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges.tolist():
        nbrs[a].append(b)
        nbrs[b].append(a)
    edge_set = {frozenset(x) for x in edges.tolist()}
    tethers = {frozenset(x) for x in attract.tolist() if frozenset(x) in edge_set}
    for a, b in edges.tolist():
        d = pos[b] - pos[a]
        L = float(np.hypot(*d))
        if frozenset((a, b)) in tethers:
            s = max(L - params.R_transfer, 0.0)
        else:
            s = L - params.R_mission
        v[a] += params.k_spring * s * d / L
        v[b] -= params.k_spring * s * d / L
    for i in range(n):
        if len(nbrs[i]) < 2:
            continue
        th = {q: math.atan2(*(pos[q] - pos[i])[::-1]) for q in nbrs[i]}
        ring = sorted(nbrs[i], key=lambda q: (th[q], tie_break * q))
        k = len(ring)
        for m, q in enumerate(ring):
            a, b = th[ring[m - 1]], th[ring[(m + 1) % k]]
            gap = TWO_PI if k == 2 else (b - a) % TWO_PI
            err = (a + gap / 2 - th[q] + math.pi) % TWO_PI - math.pi
            d = pos[q] - pos[i]
            gain = params.k_bearing * params.R_mission * err
            push = gain * np.array([-d[1], d[0]]) / np.hypot(*d)
            v[q] += push
            v[i] -= push
    for a, c in attract.tolist():
        d = pos[c] - pos[a]
        L = float(np.hypot(*d))
        v[a] += params.k_attract * max(L - params.attract_target, 0.0) * d / L

    def clip(v: np.ndarray) -> np.ndarray:
        sp = np.hypot(v[:, 0], v[:, 1])
        return v * (params.v_max / np.maximum(sp, params.v_max))[:, None]

    close = close_pairs(pos, params.r_repulsion)
    if close:
        v = clip(v)
        for i, j in close:
            d = pos[i] - pos[j]
            L = float(np.hypot(*d))
            mag = (
                params.k_repulsion
                * (params.r_repulsion - L)
                / (params.r_repulsion - params.r_collision)
            )
            v[i] += mag * d / L
            v[j] -= mag * d / L
    return clip(v)


def close_pairs(pos: np.ndarray, r: float) -> list[tuple[int, int]]:
    """Every pair ``i < j`` closer than ``r`` (``hypot``), in row-major order."""
    n = pos.shape[0]
    i, j = np.triu_indices(n, 1)
    d = np.hypot(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1])
    keep = d < r
    return list(zip(i[keep].tolist(), j[keep].tolist(), strict=True))


def half_edge_tables(n: int, edges: np.ndarray) -> dict[str, np.ndarray]:
    """The controller's half-edge tables (:class:`swarm_env.world.controller.EdgeTables`).

    Half-edges ``(c, q)`` sorted by centre then far end; ``twin`` the index of ``(q, c)``;
    ``gbounds`` each centre's run's first index, then the count.
    """
    half = sorted({(c, q) for a, b in np.asarray(edges).reshape(-1, 2).tolist()
                   for c, q in ((a, b), (b, a))})  # fmt: skip
    h = len(half)
    index = {x: k for k, x in enumerate(half)}
    runs: dict[int, list[int]] = {}
    for k, (c, _) in enumerate(half):
        runs.setdefault(c, []).append(k)
    return {
        "hkey": np.array([c * n + q for c, q in half], dtype=np.int64),
        "hc": np.array([c for c, _ in half], dtype=np.intp),
        "hcat": np.array([q for _, q in half] + [c for c, _ in half], dtype=np.intp),
        "twin": np.array([index[q, c] for c, q in half], dtype=np.intp),
        "gbounds": np.array([ks[0] for ks in runs.values()] + [h], dtype=np.intp),
    }


def attraction_tables(
    params: WorldParams, n: int, edges: np.ndarray, attract: np.ndarray
) -> dict[str, np.ndarray | None]:
    """Which attraction rows are tethers (tree edges) and the gains and floors that follow.

    ``ha``: the half-edge ``robot -> anchor`` of each row on a tree edge, in row order; ``kt``
    and ``floor`` per half-edge: ``k_spring * R_transfer`` and 0 on those half-edges and their
    twins, ``k_spring * R_mission`` and ``-inf`` elsewhere; ``pull``: the other rows as
    ``[robots, anchors]``.
    """
    t = half_edge_tables(n, edges)
    index = {int(key): k for k, key in enumerate(t["hkey"])}
    h = t["hkey"].size
    kt = np.full(h, params.k_spring * params.R_mission)
    floor = np.full(h, -np.inf)
    ha, robots, anchors = [], [], []
    for a, c in np.asarray(attract).reshape(-1, 2).tolist():
        k = index.get(a * n + c)
        if k is None:
            robots.append(a)
            anchors.append(c)
            continue
        ha.append(k)
        for x in (k, int(t["twin"][k])):
            kt[x] = params.k_spring * params.R_transfer
            floor[x] = 0.0
    return {
        "ha": np.array(ha, dtype=np.intp),
        "kt": kt,
        "floor": floor,
        "pull": np.array(robots + anchors, dtype=np.intp),
    }


def safety_filter(
    z: np.ndarray,
    v: np.ndarray,
    ecat: np.ndarray,
    R: float,
    dt: float,
    pcat: np.ndarray,
    r_min: float,
    max_halvings: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """The safety filter with collision guard, re-integrating and re-measuring everything each
    pass (complex ``z`` and ``v``; ``ecat`` / ``pcat`` as ``[firsts, seconds]``).

    Returns the filtered velocities, the accepted positions and how many robots were slowed.
    """
    v = v.copy()
    e, c = ecat.size // 2, pcat.size // 2

    def lengths(x: np.ndarray, cat: np.ndarray) -> np.ndarray:
        m = cat.size // 2
        d = x[cat[:m]] - x[cat[m:]]
        return np.hypot(d.real, d.imag)

    def step(v: np.ndarray) -> np.ndarray:
        # x + (v_x * dt) per real component, as positions + velocities * dt on (N, 2) arrays.
        out = z.view(np.float64) + v.view(np.float64) * dt
        return out.view(np.complex128)

    old = lengths(z, pcat)
    slowed = np.zeros(z.size, dtype=bool)
    halvings = 0
    while True:
        new = step(v)
        mark = np.zeros(z.size, dtype=bool)
        bad = ~(lengths(new, ecat) <= R)
        mark[ecat[:e][bad]] = mark[ecat[e:][bad]] = True
        nd = lengths(new, pcat)
        hit = ~(nd >= r_min) & ~(nd >= old)
        mark[pcat[:c][hit]] = mark[pcat[c:][hit]] = True
        if not mark.any():
            return v, new, int(slowed.sum())
        slowed |= mark
        if halvings < max_halvings:
            v.view(np.float64).reshape(-1, 2)[mark] *= 0.5  # each component, exactly
            halvings += 1
        else:
            if not v[mark].any():
                raise AssertionError("oracle filter: a violation with both ends standing still")
            v[mark] = 0.0
