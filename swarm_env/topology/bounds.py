"""Lower bounds on the number of topology operations needed to reach a star or a path.

* :func:`internal_nodes` ``(tree)``: the number of nodes of degree ``>= 2``; reaching a star (one
  internal node, ``n >= 3``) takes at least ``internal_nodes(tree) - 1`` operations.
* :func:`excess_degree` ``(tree)``: ``Σ_v max(0, deg(v) - 2)``; reaching a path takes at least
  ``excess_degree(tree)`` operations.
* :func:`peel_bound` ``(tree)``: ``excess_degree`` summed over the successive leaf-strippings of
  the tree, a sharper path bound (checked on random trees, not proved). O(n * depth).

The first two read only ``tree.degrees()`` and cost O(n); all three return Python ints. Why
they bound (every operation lowers exactly one degree and raises exactly one):
docs/topology.md.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["excess_degree", "internal_nodes", "peel_bound"]


class _HasDegrees(Protocol):
    def degrees(self) -> np.ndarray: ...


class _HasNeighbors(Protocol):
    n: int

    def neighbors(self, v: int) -> tuple[int, ...]: ...


def internal_nodes(tree: _HasDegrees) -> int:
    """Number of internal nodes (degree ``>= 2``) of ``tree`` (anything with ``.degrees()``):
    ``0`` for ``n <= 2``, ``n - 2`` for a path and ``1`` for a star (``n >= 3``)."""
    return int(np.count_nonzero(np.asarray(tree.degrees()) >= 2))


def excess_degree(tree: _HasDegrees) -> int:
    """Excess degree ``Σ_v max(0, deg(v) - 2)`` of ``tree`` (anything with ``.degrees()``):
    ``0`` for a path (and for ``n <= 2``), ``n - 3`` for a star with ``n >= 3``."""
    deg = np.asarray(tree.degrees(), dtype=np.int64)
    return int(np.maximum(deg - 2, 0).sum())


def peel_bound(tree: _HasNeighbors) -> int:
    """``Σ_i excess_degree(T_i)`` over the peeling ``T_0 = tree``, ``T_{i+1} = T_i`` without its
    leaves, while ``T_i`` has at least three nodes: ``>= excess_degree`` (equal when the internal
    nodes already form a path), ``0`` on a path. ``tree`` is anything with ``.n`` and
    ``.neighbors(v)``."""
    adj = {v: set(tree.neighbors(v)) for v in range(tree.n)}
    total = 0
    while len(adj) >= 3:
        deg = {v: len(a) for v, a in adj.items()}
        total += sum(max(0, d - 2) for d in deg.values())
        keep = {v for v, d in deg.items() if d >= 2}
        adj = {v: adj[v] & keep for v in keep}
    return total
