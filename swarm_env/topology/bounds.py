"""Lower bounds on the number of topology operations needed to reach a star or a path.

Contract
--------
* :func:`internal_nodes` ``(tree)`` is the number of nodes of degree ``>= 2``; reaching a star
  (one internal node, ``n >= 3``) takes at least ``internal_nodes(tree) - 1`` operations.
* :func:`excess_degree` ``(tree)`` is ``Σ_v max(0, deg(v) - 2)``; reaching a path takes at least
  ``excess_degree(tree)`` operations.
* Both read only ``tree.degrees()`` and cost O(n). They are exact integers (Python ``int``).
* :func:`peel_bound` ``(tree)`` is a sharper path bound: ``excess_degree`` summed over the
  successive leaf-strippings of the tree (a branch must be carried hop by hop to a leaf, one
  operation per hop). ``excess_degree`` is not attainable on the mean: ``peel_bound`` is
  1.3-2.2 times it on random trees of 15-120 nodes. O(n * depth).

The argument behind both (checked for the four operations of
:mod:`swarm_env.topology.operations`, each with initiator ``j`` and receiving neighbour ``k``):

* ``Leafization(j, k)``: every ``p ∈ N_j \\ {k}`` swaps ``(p, j)`` for ``(p, k)``; ``deg(j)``
  becomes 1, ``deg(k)`` grows by the number moved.
* ``LeafTransfer(l, j, k)``: ``(l, j)`` becomes ``(l, k)``; ``deg(j) - 1``, ``deg(k) + 1``.
* ``SuperLeafization(j, k, keep)``: every ``p ∈ N_j \\ (keep ∪ {k})`` swaps ``(p, j)`` for
  ``(p, k)``; ``deg(j)`` becomes ``|keep| + 1``, ``deg(k)`` grows by the number moved.
* ``SuperLeafTransfer(l, j, k)``: ``(l, j)`` becomes ``(l, k)`` (``l``'s branch comes along
  unchanged); ``deg(j) - 1``, ``deg(k) + 1``.

Each re-attached node (``p``, or ``l``) swaps one link for another and keeps its degree; every
other node is untouched; at least one node is moved (``deg(j) > 1`` for a leafization,
``|N_j \\ keep| >= 2`` for a super leafization). So **every operation lowers exactly one degree,
``j``'s (to at least 1), and raises exactly one, ``k``'s.** Hence:

* a node becomes a leaf only by losing links, so at most one node (``j``) turns from internal
  to leaf per operation, and the number of internal nodes drops by at most one;
* a node stops being a leaf only by gaining links, so at most one node (``k``) does per
  operation, and the number of leaves drops by at most one. For ``n >= 2``, ``Σ deg = 2(n - 1)``
  gives ``excess_degree = #leaves - 2``, and a path has exactly two leaves.
  (Argued through the leaves because a degree-by-degree view hides it: a leafization takes all
  of ``j``'s excess away, but ``k`` gains the same amount.)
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
    """Number of internal nodes (degree ``>= 2``) of a tree.

    Lower bound: reaching a star, which has exactly one internal node (``n >= 3``), takes at
    least ``internal_nodes(tree) - 1`` operations, because an operation lowers the degree of its
    initiator ``j`` only (every other node keeps or gains links), so at most one node turns into
    a leaf per operation.

    Parameters
    ----------
    tree : Tree
        Any object with ``.degrees()`` (the node degrees), normally a
        :class:`~swarm_env.topology.tree.Tree`.

    Returns
    -------
    int
        ``0`` for ``n <= 2``; ``n - 2`` for a path and ``1`` for a star (``n >= 3``).
    """
    return int(np.count_nonzero(np.asarray(tree.degrees()) >= 2))


def excess_degree(tree: _HasDegrees) -> int:
    """Excess degree ``Σ_v max(0, deg(v) - 2)`` of a tree.

    Lower bound: reaching a path takes at least ``excess_degree(tree)`` operations. For
    ``n >= 2`` the excess equals ``#leaves - 2`` (from ``Σ deg = 2(n - 1)``), a path has two
    leaves, and an operation raises the degree of one node only (``k``, the one receiving
    links; every other node keeps or loses links), so at most one leaf stops being a leaf per
    operation.

    Parameters
    ----------
    tree : Tree
        Any object with ``.degrees()``, normally a :class:`~swarm_env.topology.tree.Tree`.

    Returns
    -------
    int
        ``0`` for a path (and for ``n <= 2``); ``n - 3`` for a star with ``n >= 3``.
    """
    deg = np.asarray(tree.degrees(), dtype=np.int64)
    return int(np.maximum(deg - 2, 0).sum())


def peel_bound(tree: _HasNeighbors) -> int:
    """A lower bound on the operations that turn ``tree`` into a path: ``Σ_i excess_degree(T_i)``
    over the peeling ``T_0 = tree``, ``T_{i+1} = T_i`` without its leaves, while ``T_i`` has at
    least three nodes (so ``peel_bound >= excess_degree``, with equality when the internal
    robots already form a path; ``0`` on a path).

    Why it bounds (checked, not proved: ``tests/test_line_rule.py`` applies legal operations of
    all four kinds to random trees, and every one lowers it by at most one; a path has 0; a
    centralised greedy and, at ``n = 8``, an exhaustive search reach the path in exactly this
    many operations on every tree tried, so it looks tight where ``excess_degree`` is not): an
    operation onto a leaf lowers ``excess_degree(T_0)`` by one but only subdivides or grows
    ``T_1``; a transfer between internal robots leaves ``T_0``'s excess alone and is, in
    ``T_1``, the same kind of move one level up.

    ``tree`` is anything with ``.n`` and ``.neighbors(v)``, normally a
    :class:`~swarm_env.topology.tree.Tree`.
    """
    adj = {v: set(tree.neighbors(v)) for v in range(tree.n)}
    total = 0
    while len(adj) >= 3:
        deg = {v: len(a) for v, a in adj.items()}
        total += sum(max(0, d - 2) for d in deg.values())
        keep = {v for v, d in deg.items() if d >= 2}
        adj = {v: adj[v] & keep for v in keep}
    return total
