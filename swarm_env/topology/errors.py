"""Exceptions raised by the tree algebra; every message names the fault and the offending edge,
node or precondition, so that a caller can report it without re-deriving it."""

from __future__ import annotations

__all__ = ["InvalidNodeError", "InvalidOperationError", "InvalidTreeError"]


class InvalidTreeError(ValueError):
    """The given edges (or ``n``) do not describe a labelled spanning tree on ``0..n-1``."""


class InvalidNodeError(IndexError, ValueError):
    """A node argument is not an integer label of the tree (``0 <= i < n``); both an
    ``IndexError`` and a ``ValueError``, so either ``except`` clause catches it."""


class InvalidOperationError(ValueError):
    """A topology operation's precondition fails on the tree it is checked against."""
