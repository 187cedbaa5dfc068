"""Lower bounds on the number of topology operations needed to reach a star or a path.

Contract
--------
* :func:`internal_nodes` ``(tree)`` is the number of nodes of degree ``>= 2``; reaching a star
  (one internal node, ``n >= 3``) takes at least ``internal_nodes(tree) - 1`` operations.
* :func:`excess_degree` ``(tree)`` is ``Σ_v max(0, deg(v) - 2)``; reaching a path takes at least
  ``excess_degree(tree)`` operations.
* Both read only ``tree.degrees()`` and cost O(n). They are exact integers (Python ``int``).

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

__all__ = ["excess_degree", "internal_nodes"]


class _HasDegrees(Protocol):
    def degrees(self) -> np.ndarray: ...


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
