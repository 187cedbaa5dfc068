"""Seeded initial states: connected random placements, random spanning trees, realised trees.

Contract
--------
Every function takes a ``numpy.random.Generator`` and draws from it only, so the same generator
state gives bit-identical results. Bad arguments raise ``ValueError`` naming the fault; a
placement that cannot be found within its bounded tries raises ``ValueError`` saying what failed
and what to change. Results are ``(N, 2)`` float64 arrays (m) or :class:`Tree` values.

* :func:`random_connected_positions` -- robot ``i`` lands uniformly in the disk of radius
  ``R_mission`` around a uniformly chosen earlier robot, at least ``min_separation`` (default
  ``r_repulsion = 2 * r_collision``, so no robot starts inside another's repulsion) from all
  others; rejection sampling with a bounded number of candidates per robot.
* :func:`random_spanning_tree` -- a uniformly random spanning tree of the disk graph of a radius
  (Wilson's algorithm: loop-erased random walks).
* :func:`realise_tree` -- positions realising a given tree: every tree edge ``<= R_mission``, no
  two robots closer than ``min_separation`` (default ``r_collision``).

Capacity rule of :func:`realise_tree`: the neighbours of a node lie within ``R = R_mission`` of it,
at least ``s = min_separation`` from it and from each other, so disks of radius ``s / 2`` around
the node and its ``k`` neighbours are disjoint and inside the disk of radius ``R + s / 2``:
``k <= 4 R (R + s) / s**2`` (168 with the defaults). A tree with a node of higher degree is
rejected at once; below the bound the sampler may still fail for very crowded hubs (random
sequential packing fills about half the area), which raises after its retries.
"""

from __future__ import annotations

import math
import operator
from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist

from swarm_env.topology.tree import Tree
from swarm_env.world.controller import close_pairs
from swarm_env.world.params import WorldParams
from swarm_env.world.safety import _as_points

__all__ = ["random_connected_positions", "random_spanning_tree", "realise_tree"]

_BATCH = 32  # candidates drawn and tested together (vectorised rejection sampling)


def _check_common(n: object, rng: object, params: object) -> int:
    if isinstance(n, bool):
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    try:
        n = operator.index(n)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"n must be an integer >= 1, got {n!r}") from None
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not isinstance(params, WorldParams):
        raise ValueError(f"params must be a WorldParams, got {type(params).__name__}")
    return n


def _separation(value: float | None, default: float, params: WorldParams) -> float:
    s = default if value is None else float(value)
    if not (math.isfinite(s) and params.r_collision <= s < params.R_mission):
        raise ValueError(
            f"min_separation must be in [r_collision, R_mission) = "
            f"[{params.r_collision}, {params.R_mission}), got {value!r}"
        )
    return s


def _first_free(cand: NDArray[np.float64], placed: NDArray[np.float64], s2: float) -> int:
    """Index of the first candidate at squared distance ``>= s2`` from every placed point, or -1."""
    d = cand[:, None, :] - placed[None, :, :]
    ok = ((d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) >= s2).all(axis=1)
    hit = np.flatnonzero(ok)
    return int(hit[0]) if hit.size else -1


def random_connected_positions(
    n: int,
    rng: np.random.Generator,
    params: WorldParams,
    *,
    min_separation: float | None = None,
    max_tries: int = 2000,
) -> NDArray[np.float64]:
    """Random connected placement: each robot within ``R_mission`` of an earlier one.

    Parameters
    ----------
    n : int
        Number of robots, ``>= 1``. Robot 0 is at the origin.
    rng : numpy.random.Generator
        Source of randomness (the only one).
    params : WorldParams
        ``R_mission`` and the collision distances.
    min_separation : float, optional
        Minimum distance (m) between any two robots, in ``[r_collision, R_mission)``; default
        ``params.r_repulsion``.
    max_tries : int, optional
        Candidates drawn per robot before giving up.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Positions whose disk graph of radius ``R_mission`` is connected, pairwise distances
        ``>= min_separation``.

    Raises
    ------
    ValueError
        On bad arguments, or if a robot cannot be placed within ``max_tries`` candidates.
    """
    n = _check_common(n, rng, params)
    s = _separation(min_separation, params.r_repulsion, params)
    if isinstance(max_tries, bool) or not isinstance(max_tries, int) or max_tries < 1:
        raise ValueError(f"max_tries must be an integer >= 1, got {max_tries!r}")
    R = params.R_mission
    pos = np.zeros((n, 2))
    s2 = s * s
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
            parent = rng.integers(0, i, size=b)
            r = (R * (1 - 1e-9)) * np.sqrt(rng.random(b))  # margin: any distance formula agrees
            phi = rng.random(b) * (2 * np.pi)
            cand = pos[parent] + np.stack((r * np.cos(phi), r * np.sin(phi)), axis=1)
            dp = cand - pos[parent]
            inside = np.hypot(dp[:, 0], dp[:, 1]) <= R  # exact check, not the sampled radius
            k = _first_free(cand[inside], pos[:i], s2)
            if k >= 0:
                pos[i] = cand[inside][k]
                break
    return pos


def random_spanning_tree(positions: ArrayLike, radius: float, rng: np.random.Generator) -> Tree:
    """Uniformly random spanning tree of the disk graph of ``positions`` (Wilson's algorithm).

    Parameters
    ----------
    positions : array_like, shape (N, 2)
        Robot positions (m), ``N >= 1``.
    radius : float
        Two robots are adjacent in the disk graph when their distance is ``<= radius``.
    rng : numpy.random.Generator
        Source of randomness (the only one).

    Returns
    -------
    Tree
        Every spanning tree of the disk graph is returned with equal probability; every edge is
        ``<= radius`` long.

    Raises
    ------
    ValueError
        On bad arguments or if the disk graph is disconnected (the message counts components and
        names a robot unreachable from robot 0).

    Notes
    -----
    Wilson (1996): starting from a random root, each robot not yet in the tree starts a random
    walk that stops on hitting the tree; the walk's loop erasure joins the tree. Keeping only the
    last exit from each vertex (``nxt``) performs the loop erasure implicitly. Expected cost: the
    mean hitting time of the walk, about ``N log N`` steps on well-connected disk graphs.
    """
    pos = _as_points("positions", positions)
    n = pos.shape[0]
    if n < 1:
        raise ValueError("positions must hold at least one robot (N >= 1)")
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be finite and > 0, got {radius!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if n == 1:
        return Tree(1, [])
    pairs = close_pairs(pos, float(radius))
    a = np.concatenate((pairs[:, 0], pairs[:, 1]))
    b = np.concatenate((pairs[:, 1], pairs[:, 0]))
    adj = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(n, n)).tocsr()
    ncomp, labels = connected_components(adj, directed=False)
    if ncomp > 1:
        lost = int(np.flatnonzero(labels != labels[0])[0])
        raise ValueError(
            f"disk graph of radius {radius} is disconnected ({ncomp} components; robot {lost} "
            "is not connected to robot 0): no spanning tree exists"
        )
    indptr = adj.indptr.tolist()
    indices = adj.indices.tolist()
    deg = np.diff(adj.indptr).tolist()
    root = int(rng.integers(n))
    in_tree = [False] * n
    in_tree[root] = True
    nxt = [-1] * n
    buf: list[float] = []
    pos_in_buf = 0
    for start in range(n):
        u = start
        while not in_tree[u]:
            if pos_in_buf == len(buf):
                buf = rng.random(4096).tolist()
                pos_in_buf = 0
            r = buf[pos_in_buf]
            pos_in_buf += 1
            w = indices[indptr[u] + int(r * deg[u])]
            nxt[u] = w
            u = w
        u = start
        while not in_tree[u]:
            in_tree[u] = True
            u = nxt[u]
    return Tree(n, [(i, nxt[i]) for i in range(n) if i != root])


def realise_tree(
    tree: Tree,
    rng: np.random.Generator,
    params: WorldParams,
    *,
    min_separation: float | None = None,
    max_restarts: int = 20,
    tries_per_robot: int = 256,
) -> NDArray[np.float64]:
    """Seeded positions realising ``tree``: tree edges ``<= R_mission``, robots kept apart.

    Breadth-first from a node of maximum degree (placed at the origin): a node's unplaced
    neighbours are spread evenly with the node's parent around it (the even star the controller
    holds), at radius ``0.8..0.97 * R_mission`` with random jitter of angle and radius; a
    candidate that is too close to a placed robot is redrawn, first near its nominal direction,
    then anywhere in the annulus ``[min_separation, 0.97 * R_mission]`` around the node. If a
    robot cannot be placed the whole placement restarts (same generator, so still seeded).

    Parameters
    ----------
    tree : Tree
        The tree to realise (``Tree(n, edges)``; any shape: path, star, caterpillar, broom, ...).
    rng : numpy.random.Generator
        Source of randomness (the only one).
    params : WorldParams
        ``R_mission`` and the collision distance.
    min_separation : float, optional
        Minimum distance (m) between any two robots, in ``[r_collision, R_mission)``; default
        ``params.r_collision``.
    max_restarts : int, optional
        Whole-placement restarts before giving up.
    tries_per_robot : int, optional
        Candidates per robot per attempt.

    Returns
    -------
    numpy.ndarray, shape (n, 2)

    Raises
    ------
    ValueError
        On bad arguments; at once if a node's degree exceeds the capacity bound of the module
        docstring; or if the placement fails ``max_restarts`` times.
    """
    if not isinstance(tree, Tree):
        raise ValueError(f"tree must be a Tree, got {type(tree).__name__}")
    n = _check_common(tree.n, rng, params)
    s = _separation(min_separation, params.r_collision, params)
    for name, val in (("max_restarts", max_restarts), ("tries_per_robot", tries_per_robot)):
        if isinstance(val, bool) or not isinstance(val, int) or val < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {val!r}")
    R = params.R_mission
    degrees = tree.degrees()
    kmax = int(degrees.max()) if n > 1 else 0
    cap = 4 * R * (R + s) / (s * s)
    if kmax > cap:
        hub = int(np.argmax(degrees))
        raise ValueError(
            f"tree cannot be realised: node {hub} has degree {kmax}, but at most "
            f"4 R (R + s) / s^2 = {cap:.1f} robots fit within R_mission = {R} of one robot at "
            f"pairwise distance >= min_separation = {s}"
        )
    root = int(np.argmax(degrees))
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


def _try_realise(
    tree: Tree, root: int, rng: np.random.Generator, R: float, s: float, tries: int
) -> NDArray[np.float64] | None:
    n = tree.n
    pos = np.zeros((n, 2))
    placed = np.zeros(n, dtype=bool)
    placed[root] = True
    order = [root]  # placed robots in placement order; pos[order] are the obstacles
    parent = [-1] * n
    s2 = s * s
    queue = deque([root])
    while queue:
        c = queue.popleft()
        children = [q for q in tree.neighbors(c) if not placed[q]]
        if not children:
            continue
        k = len(children)
        if parent[c] < 0:
            base = rng.random() * 2 * np.pi
            spacing = 2 * np.pi / k
            nominal = base + spacing * np.arange(k)
        else:
            d = pos[parent[c]] - pos[c]
            spacing = 2 * np.pi / (k + 1)
            nominal = math.atan2(d[1], d[0]) + spacing * np.arange(1, k + 1)
        for q, phi0 in zip(children, nominal, strict=True):
            obstacles = pos[order]
            got = False
            for attempt in range(0, tries, _BATCH):
                b = min(_BATCH, tries - attempt)
                if attempt < tries // 2:
                    phi = phi0 + spacing * 0.25 * (2 * rng.random(b) - 1)
                    r = R * (0.8 + 0.17 * rng.random(b))
                else:
                    phi = rng.random(b) * 2 * np.pi
                    lo = (s / R) ** 2
                    r = R * np.sqrt(lo + (0.97**2 - lo) * rng.random(b))
                cand = pos[c] + np.stack((r * np.cos(phi), r * np.sin(phi)), axis=1)
                dc = cand - pos[c]
                inside = np.hypot(dc[:, 0], dc[:, 1]) <= R
                j = _first_free(cand[inside], obstacles, s2)
                if j >= 0:
                    pos[q] = cand[inside][j]
                    got = True
                    break
            if not got:
                return None
            placed[q] = True
            parent[q] = c
            order.append(q)
            queue.append(q)
    return pos


def _verify(tree: Tree, pos: NDArray[np.float64], R: float, s: float) -> None:
    """Final exact check of the two placement guarantees (a failure would be a bug here)."""
    e = tree.edge_array()
    if e.shape[0]:
        d = pos[e[:, 0]] - pos[e[:, 1]]
        if not (np.hypot(d[:, 0], d[:, 1]) <= R).all():
            raise AssertionError("realise_tree produced a tree edge longer than R_mission")
    if tree.n > 1 and not (pdist(pos) >= s).all():
        raise AssertionError("realise_tree produced two robots closer than min_separation")
