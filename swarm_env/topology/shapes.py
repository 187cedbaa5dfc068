"""Named structured trees on nodes ``0..n-1``, as initial trees that are not random ones.

Every function returns a validated :class:`~swarm_env.topology.tree.Tree`; ``n`` (and ``legs``)
must be integers (``TypeError`` otherwise, ``bool`` refused), ``n >= 2`` and ``legs >= 1``
(``ValueError`` otherwise). :data:`SHAPES` maps each name to its function; :func:`make_shape`
``(name, n)`` looks one up (defaults only).

>>> broom(6).edges()
((0, 1), (1, 2), (2, 3), (2, 4), (2, 5))
>>> spider(8, legs=3).degree(0)
3
"""

from __future__ import annotations

from collections.abc import Callable

from swarm_env._checks import int_at_least
from swarm_env.topology.tree import Tree

__all__ = ["SHAPES", "binary", "broom", "caterpillar", "make_shape", "spider"]


def caterpillar(n: int) -> Tree:
    """Spine path ``0 .. s-1``, ``s = n // 2``, with legs ``(i % s, s + i)`` for ``i < n - s``:
    one leaf on every spine node (two on node 0 for odd ``n``); the leaves are ``s .. n-1``."""
    n = int_at_least("n", n, 2)
    spine = n // 2
    legs = [(i % spine, spine + i) for i in range(n - spine)]
    return Tree(n, [(i, i + 1) for i in range(spine - 1)] + legs)


def broom(n: int) -> Tree:
    """Handle path ``0 .. h-1``, ``h = n // 2``, with bristles ``(h-1, j)`` for ``h <= j < n``."""
    n = int_at_least("n", n, 2)
    h = n // 2
    return Tree(n, [(i, i + 1) for i in range(h - 1)] + [(h - 1, j) for j in range(h, n)])


def binary(n: int) -> Tree:
    """Complete-ish binary tree in heap order: node ``i``'s parent is ``(i - 1) // 2`` (maximum
    degree 3)."""
    n = int_at_least("n", n, 2)
    return Tree(n, [((i - 1) // 2, i) for i in range(1, n)])


def spider(n: int, legs: int = 3) -> Tree:
    """``legs`` paths from centre 0 whose lengths differ by at most one (the first
    ``(n-1) % legs`` are one longer), each on consecutive labels after the previous one's; the
    centre has degree ``min(legs, n - 1)``."""
    n = int_at_least("n", n, 2)
    legs = int_at_least("legs", legs, 1)
    base, extra = divmod(n - 1, legs)
    edges: list[tuple[int, int]] = []
    nxt = 1
    for k in range(legs):
        prev = 0
        for _ in range(base + (1 if k < extra else 0)):
            edges.append((prev, nxt))
            prev, nxt = nxt, nxt + 1
    return Tree(n, edges)


#: Shape name -> function of ``n`` (keyword defaults only).
SHAPES: dict[str, Callable[[int], Tree]] = {
    "caterpillar": caterpillar,
    "broom": broom,
    "binary": binary,
    "spider": spider,
}


def make_shape(name: str, n: int) -> Tree:
    """The tree of shape ``name`` on ``n`` nodes; ``ValueError`` for an unknown ``name`` (listing
    the known ones) or ``n < 2``, ``TypeError`` for a non-integer ``n``."""
    if name not in SHAPES:
        raise ValueError(f"unknown shape {name!r}; known: {sorted(SHAPES)}")
    return SHAPES[name](n)
