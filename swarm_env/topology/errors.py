"""Exceptions raised by the tree algebra.

Every message names the fault and the offending edge, node or precondition, so that a caller
(the environment's scheduler, a planner, a test) can report it without re-deriving it.

* :class:`InvalidTreeError` -- the edges handed to :class:`~swarm_env.topology.tree.Tree` do not
  form a labelled spanning tree on ``0..n-1``.
* :class:`InvalidNodeError` -- a node argument to a query on a valid tree (``neighbors``,
  ``degree``, ``branch``, ...) is not an integer label ``0 <= i < n``. It is both an
  :class:`IndexError` and a :class:`ValueError`, so either ``except`` clause catches it.
* :class:`InvalidOperationError` -- an operation's precondition fails on the given tree.
"""

from __future__ import annotations

__all__ = ["InvalidNodeError", "InvalidOperationError", "InvalidTreeError"]


class InvalidTreeError(ValueError):
    """The given edges (or ``n``) do not describe a labelled spanning tree on ``0..n-1``."""


class InvalidNodeError(IndexError, ValueError):
    """A node argument is not an integer label of the tree (``0 <= i < n``)."""


class InvalidOperationError(ValueError):
    """A topology operation's precondition fails on the tree it is checked against."""
