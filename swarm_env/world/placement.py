"""Seeded initial states: connected random placements, random spanning trees, realised trees.

Every function draws from the ``numpy.random.Generator`` it is given only, so the same generator
state gives bit-identical results. Bad arguments, and a placement not found within its bounded
tries, raise ``ValueError`` saying what failed and what to change. Results are ``(N, 2)``
float64 arrays (m) or :class:`Tree` values. The sampling details and the capacity bound of
:func:`realise_tree` (``4 R (R + s) / s**2`` neighbours of one robot, ``R = R_mission``, ``s =
min_separation``) are in docs/topology.md.
"""

from __future__ import annotations

import math
import operator
from collections import deque

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist

from swarm_env.topology.tree import Tree
from swarm_env.world.controller import close_pairs
from swarm_env.world.params import WorldParams
from swarm_env.world.safety import _as_points, pair_lengths

__all__ = ["random_connected_positions", "random_spanning_tree", "realise_tree"]

_BATCH = 8  # candidates drawn and tested together


def _check_common(n: object, rng: object, params: object) -> int:
    if isinstance(n, bool):
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    try:
        n = operator.index(n)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"n must be an integer >= 1, got {n!r}") from None
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    _check_rng(rng)
    if not isinstance(params, WorldParams):
        raise ValueError(f"params must be a WorldParams, got {type(params).__name__}")
    return n


def _check_rng(rng: object) -> None:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")


def _separation(
    value: float | None, default: float, params: WorldParams, default_name: str = "default"
) -> float:
    """``value`` or ``default``, checked to lie in ``[r_collision, R_mission)``; a failing
    default is reported as ``default_name`` (the ``params`` field it comes from) and its value."""
    s = default if value is None else float(value)
    if not (math.isfinite(s) and params.r_collision <= s < params.R_mission):
        got = f"the default {default_name} = {s!r}" if value is None else repr(value)
        raise ValueError(
            f"min_separation must be in [r_collision, R_mission) = "
            f"[{params.r_collision}, {params.R_mission}), got {got}"
        )
    return s


class _Grid:
    """Placed points hashed into square cells of side ``s`` (the separation); each point is filed
    under the 3 x 3 cells around its own, so a separation test reads one cell."""

    def __init__(self, s: float) -> None:
        self.s = s
        self.s2 = s * s
        self.cells: dict[tuple[int, int], list[tuple[float, float]]] = {}

    def add(self, x: float, y: float) -> None:
        cx, cy = math.floor(x / self.s), math.floor(y / self.s)
        cells = self.cells
        pt = (x, y)
        for i in (cx - 1, cx, cx + 1):
            for j in (cy - 1, cy, cy + 1):
                cell = cells.get((i, j))
                if cell is None:
                    cells[i, j] = [pt]
                else:
                    cell.append(pt)

    def free(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` is at squared distance ``>= s**2`` from every point added."""
        cell = self.cells.get((math.floor(x / self.s), math.floor(y / self.s)))
        if cell is not None:
            s2 = self.s2
            for px, py in cell:
                dx = x - px
                dy = y - py
                if dx * dx + dy * dy < s2:
                    return False
        return True


def random_connected_positions(
    n: int,
    rng: np.random.Generator,
    params: WorldParams,
    *,
    min_separation: float | None = None,
    max_tries: int = 2000,
) -> NDArray[np.float64]:
    """Random connected placement of ``n >= 1`` robots (robot 0 at the origin), each within
    ``params.R_mission`` of an earlier one and at least ``min_separation`` (in
    ``[r_collision, R_mission)``, default ``params.r_repulsion``) from all others: the disk graph
    of radius ``R_mission`` is connected. ``ValueError`` on bad arguments or if a robot cannot be
    placed within ``max_tries`` candidates.
    """
    n = _check_common(n, rng, params)
    s = _separation(min_separation, params.r_repulsion, params, "r_repulsion")
    if isinstance(max_tries, bool) or not isinstance(max_tries, int) or max_tries < 1:
        raise ValueError(f"max_tries must be an integer >= 1, got {max_tries!r}")
    R = params.R_mission
    RR = R * R
    r_max = R * (1 - 1e-9)  # margin: the squared test below agrees with any distance formula
    two_pi = 2 * np.pi
    xs = [0.0] * n
    ys = [0.0] * n
    grid = _Grid(s)
    grid.add(0.0, 0.0)
    integers, random = rng.integers, rng.random
    sqrt, cos, sin = math.sqrt, np.cos, np.sin
    for i in range(1, n):
        tries = 0
        while True:
            if tries >= max_tries:
                raise ValueError(
                    f"could not place robot {i} of {n} within R_mission = {R} of an earlier robot "
                    f"and >= min_separation = {s} from all others after {max_tries} tries; "
                    "lower min_separation or raise max_tries"
                )
            b = min(_BATCH, max_tries - tries)
            tries += b
            # Parents, then one random(2 b): radii from the first b, angles from the last b.
            parent = integers(0, i, size=b).tolist()
            u = random(2 * b)
            phi = u[b:] * two_pi
            ur = u.tolist()  # radii from the first b
            c = cos(phi).tolist()  # numpy's trigonometry, which may differ from libm's
            sn = sin(phi).tolist()
            for k in range(b):
                p = parent[k]
                bx = xs[p]
                by = ys[p]
                r = r_max * sqrt(ur[k])
                x = bx + r * c[k]
                y = by + r * sn[k]
                dx = x - bx
                dy = y - by
                if dx * dx + dy * dy <= RR and grid.free(x, y):
                    xs[i] = x
                    ys[i] = y
                    grid.add(x, y)
                    break
            else:
                continue
            break
    pos = np.empty((n, 2))
    pos[:, 0] = xs
    pos[:, 1] = ys
    return pos


def random_spanning_tree(positions: ArrayLike, radius: float, rng: np.random.Generator) -> Tree:
    """Uniformly random spanning tree of the disk graph of ``positions`` (``(N, 2)``, ``N >= 1``;
    robots at distance ``<= radius`` are adjacent), by Wilson's algorithm: every spanning tree is
    equally likely, and every edge is ``<= radius`` in the world's metric
    (:func:`swarm_env.world.safety.pair_lengths`). ``ValueError`` on bad arguments or if the disk
    graph is disconnected (the message counts components and names a robot unreachable from 0).
    """
    pos = _as_points("positions", positions)
    n = pos.shape[0]
    if n < 1:
        raise ValueError("positions must hold at least one robot (N >= 1)")
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be finite and > 0, got {radius!r}")
    _check_rng(rng)
    if n == 1:
        return Tree(1, [])
    # Candidates with a little slack, then the exact test in the world's own metric, so that every
    # returned edge passes the world's check at this radius (pdist may round the other way).
    pairs = close_pairs(pos, float(radius) * (1 + 1e-12))
    z = pos.view(np.complex128)[:, 0]
    pairs = pairs[pair_lengths(z, np.ascontiguousarray(pairs.T).reshape(-1)) <= radius]
    indptr, indices, reached = _graph(pairs, n)
    if not reached.all():
        adj = csr_matrix((np.ones(indices.size, dtype=np.int8), indices, indptr), shape=(n, n))
        raise ValueError(
            f"disk graph of radius {radius} is disconnected "
            f"({connected_components(adj, directed=False)[0]} components; robot "
            f"{int(np.argmin(reached))} is not connected to robot 0): no spanning tree exists"
        )
    root = int(rng.integers(n))
    in_tree = np.zeros(n, dtype=np.bool_)
    in_tree[root] = True
    nxt = np.full(n, -1, dtype=np.int64)
    buf = np.empty(0)  # the kernel asks for the first block when it first needs a number
    start = u = k = 0
    while True:
        start, u, k = _walk(indptr, indices, in_tree, nxt, buf, start, u, k)
        if start == n:
            break
        buf = rng.random(_WALK_BLOCK)
        k = 0
    child = np.flatnonzero(np.arange(n) != root)
    ptr, ind, _ = _graph(np.stack((child, nxt[child]), axis=1), n)
    p = ptr.tolist()
    v = ind.tolist()
    # A spanning tree by construction: Tree's validation would only repeat what Wilson proves.
    return Tree._trusted(n, tuple(tuple(v[p[i] : p[i + 1]]) for i in range(n)))


# The walk's uniforms come in blocks of _WALK_BLOCK draws, each drawn when the walk first needs
# a number past the previous block (so a call consumes whole blocks, in the order it needs them).
_WALK_BLOCK = 4096


@njit(cache=True)
def _graph(
    pairs: NDArray[np.intp], n: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """CSR ``(indptr, indices)`` of the undirected graph with edges ``pairs`` (no duplicates),
    neighbours in increasing order (the arrays of scipy's ``coo_matrix(...).tocsr()``, which the
    walk indexes), and which robots a search from robot 0 reaches."""
    m = pairs.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    for k in range(m):
        indptr[pairs[k, 0] + 1] += 1
        indptr[pairs[k, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    fill = indptr[:n].copy()
    indices = np.empty(2 * m, dtype=np.int64)
    for k in range(m):
        a = pairs[k, 0]
        b = pairs[k, 1]
        indices[fill[a]] = b
        fill[a] += 1
        indices[fill[b]] = a
        fill[b] += 1
    for i in range(n):
        indices[indptr[i] : indptr[i + 1]].sort()
    seen = np.zeros(n, dtype=np.bool_)
    seen[0] = True
    stack = np.empty(n, dtype=np.int64)
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        u = stack[top]
        for p in range(indptr[u], indptr[u + 1]):
            w = indices[p]
            if not seen[w]:
                seen[w] = True
                stack[top] = w
                top += 1
    return indptr, indices, seen


@njit(cache=True)
def _walk(
    indptr: NDArray[np.int64],
    indices: NDArray[np.int64],
    in_tree: NDArray[np.bool_],
    nxt: NDArray[np.int64],
    buf: NDArray[np.float64],
    start: int,
    u: int,
    k: int,
) -> tuple[int, int, int]:
    """Wilson's walks from ``start`` on (the current one at ``u``), reading ``buf[k:]``:
    ``(n, 0, k)`` when every robot is in the tree, else ``(start, u, k)`` with ``k == buf.size``
    (the caller draws a new block and calls again). The neighbour index ``int(r * deg)`` stays
    below ``deg`` because ``r <= 1 - 2**-53``."""
    n = in_tree.shape[0]
    nb = buf.shape[0]
    while start < n:
        while not in_tree[u]:
            if k == nb:
                return start, u, k
            lo = indptr[u]
            w = indices[lo + int(buf[k] * (indptr[u + 1] - lo))]
            k += 1
            nxt[u] = w
            u = w
        u = start
        while not in_tree[u]:
            in_tree[u] = True
            u = nxt[u]
        start += 1
        u = start
    return n, 0, k


def realise_tree(
    tree: Tree,
    rng: np.random.Generator,
    params: WorldParams,
    *,
    min_separation: float | None = None,
    max_restarts: int = 20,
    tries_per_robot: int = 256,
) -> NDArray[np.float64]:
    """Seeded positions (``(n, 2)``) realising ``tree``: tree edges ``<= params.R_mission``, robots
    at least ``min_separation`` apart (in ``[r_collision, R_mission)``, default
    ``params.r_collision``).

    Breadth-first from a node of maximum degree (at the origin), each node's children spread
    evenly with its parent around it (concentric rings for a crowded hub), ``tries_per_robot``
    candidates per robot, the whole placement restarted at most ``max_restarts`` times.
    ``ValueError`` on bad arguments, at once if a node's degree exceeds the capacity bound
    (module docstring), or when the restarts run out.
    """
    if not isinstance(tree, Tree):
        raise ValueError(f"tree must be a Tree, got {type(tree).__name__}")
    n = _check_common(tree.n, rng, params)
    s = _separation(min_separation, params.r_collision, params, "r_collision")
    for name, val in (("max_restarts", max_restarts), ("tries_per_robot", tries_per_robot)):
        if isinstance(val, bool) or not isinstance(val, int) or val < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {val!r}")
    R = params.R_mission
    degrees = tree.degrees()
    kmax = int(degrees.max()) if n > 1 else 0
    root = int(np.argmax(degrees))
    cap = 4 * R * (R + s) / (s * s)
    if kmax > cap:
        raise ValueError(
            f"tree cannot be realised: node {root} has degree {kmax}, but at most "
            f"4 R (R + s) / s^2 = {cap:.1f} robots fit within R_mission = {R} of one robot at "
            f"pairwise distance >= min_separation = {s}"
        )
    for _ in range(max_restarts):
        pos = _try_realise(tree, root, rng, R, s, tries_per_robot)
        if pos is not None:
            _verify(tree, pos, R, s)
            return pos
    raise ValueError(
        f"could not realise the tree (n = {n}, max degree {kmax}) with edges <= R_mission = {R} "
        f"and separation >= {s} after {max_restarts} restarts; lower min_separation, raise "
        "R_mission, or raise max_restarts / tries_per_robot"
    )


def _ring_slots(k_needed: int, R: float, s: float) -> NDArray[np.float64]:
    """Polar slots ``(radius, angle)`` on concentric rings inside ``0.97 R``, outermost first,
    stepping inward by ``1.05 s`` down to ``s``; ``floor(2 pi r / (1.05 s))`` slots per ring,
    alternate rings staggered by half a slot (chords are slightly shorter than ``1.05 s``, so the
    caller checks every distance)."""
    out = []
    r = 0.97 * R
    j = 0
    while r >= s and sum(len(x) for x in out) < 4 * k_needed:
        m = int(2 * np.pi * r / (1.05 * s))
        if m >= 1:
            ang = (np.arange(m) + 0.5 * (j % 2)) * (2 * np.pi / m)
            out.append(np.stack((np.full(m, r), ang), axis=1))
        r -= 1.05 * s
        j += 1
    return np.concatenate(out) if out else np.zeros((0, 2))


def _try_realise(
    tree: Tree, root: int, rng: np.random.Generator, R: float, s: float, tries: int
) -> NDArray[np.float64] | None:
    n = tree.n
    pos = np.zeros((n, 2))
    grid = _Grid(s)
    grid.add(0.0, 0.0)
    placed = np.zeros(n, dtype=bool)
    placed[root] = True
    parent = [-1] * n
    queue = deque([root])
    while queue:
        c = queue.popleft()
        children = [q for q in tree.neighbors(c) if not placed[q]]
        if not children:
            continue
        k = len(children)
        pc = pos[c]
        slots = k + (parent[c] >= 0)  # the parent takes one of the evenly spread directions
        if 2 * 0.8 * R * math.sin(math.pi / slots) >= 1.2 * s:
            # One ring: the children spread evenly with the parent around c, jittered.
            spacing = 2 * np.pi / slots
            if parent[c] < 0:
                phi0 = rng.random() * 2 * np.pi + spacing * np.arange(k)
            else:
                d = pos[parent[c]] - pc
                phi0 = math.atan2(d[1], d[0]) + spacing * np.arange(1, k + 1)
            r0 = np.full(k, np.nan)  # radius drawn per try
            jit_phi = 0.25 * spacing
        else:
            # Crowded hub: concentric rings, randomly rotated; slots near the parent are skipped.
            ring = _ring_slots(k + 8, R, s)
            rot = rng.random() * 2 * np.pi
            if parent[c] >= 0:
                ang = ring[:, 1] + rot
                xy = pc + ring[:, :1] * np.stack((np.cos(ang), np.sin(ang)), axis=1)
                dp = xy - pos[parent[c]]
                ring = ring[(dp[:, 0] * dp[:, 0] + dp[:, 1] * dp[:, 1]) >= s * s]
            if ring.shape[0] < k:
                return None
            r0 = ring[:k, 0]
            phi0 = ring[:k, 1] + rot
            jit_phi = 0.02 * s / R
        for idx, q in enumerate(children):
            for attempt in range(0, tries, _BATCH):
                b = min(_BATCH, tries - attempt)
                if attempt < tries // 2:
                    phi = phi0[idx] + jit_phi * (2 * rng.random(b) - 1)
                    if np.isnan(r0[idx]):
                        r = R * (0.8 + 0.17 * rng.random(b))
                    else:
                        r = r0[idx] + 0.02 * s * (2 * rng.random(b) - 1)
                else:
                    phi = rng.random(b) * 2 * np.pi
                    lo = (s / R) ** 2
                    r = R * np.sqrt(lo + (0.97**2 - lo) * rng.random(b))
                cand = pc + np.stack((r * np.cos(phi), r * np.sin(phi)), axis=1)
                dc = cand - pc
                cand = cand[np.hypot(dc[:, 0], dc[:, 1]) <= R]
                xy = next((xy for xy in cand.tolist() if grid.free(*xy)), None)
                if xy is not None:
                    pos[q] = xy
                    grid.add(*xy)
                    break
            else:
                return None
            placed[q] = True
            parent[q] = c
            queue.append(q)
    return pos


def _verify(tree: Tree, pos: NDArray[np.float64], R: float, s: float) -> None:
    """Final exact check of the two placement guarantees (a failure would be a bug here)."""
    d = pos[tree.edge_array()[:, 0]] - pos[tree.edge_array()[:, 1]]
    if not (np.hypot(d[:, 0], d[:, 1]) <= R).all():
        raise AssertionError("realise_tree produced a tree edge longer than R_mission")
    if not (pdist(pos) >= s).all():
        raise AssertionError("realise_tree produced two robots closer than min_separation")
