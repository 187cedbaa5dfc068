"""Hypothesis strategies for labelled trees and legal topology operations, shared by the suite.

Import them as ``from strategies import trees, tree_and_legal_operation`` (pytest's default
``prepend`` import mode puts ``tests/`` on ``sys.path``; the directory is not a package).

* :func:`trees` draws a uniformly random labelled tree for the drawn ``n`` by decoding a random
  Prüfer sequence (every sequence in ``range(n) ** (n - 2)`` is one tree, Cayley's bijection).
  The decoder is written here, independently of ``swarm_env.topology.prufer``, so tests of that
  module do not test it against itself.
* :func:`legal_operation` draws an operation legal on a given tree, and
  :func:`tree_and_legal_operation` draws such a tree and an operation of one of the four types
  that is legal on it, with the arguments spread over the whole tree (any initiator that admits
  the type, any neighbours, any admissible ``keep``).
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence

from hypothesis import strategies as st

from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.tree import Tree

__all__ = [
    "ALL_OPERATION_TYPES",
    "decode_prufer",
    "legal_operation",
    "tree_and_legal_operation",
    "trees",
]

ALL_OPERATION_TYPES: tuple[type[Operation], ...] = (
    Leafization,
    LeafTransfer,
    SuperLeafization,
    SuperLeafTransfer,
)


def decode_prufer(seq: Sequence[int], n: int) -> list[tuple[int, int]]:
    """Edges of the tree on ``n >= 2`` nodes with Prüfer sequence ``seq`` (length ``n - 2``)."""
    if len(seq) != n - 2:
        raise ValueError(f"a Prüfer sequence for n = {n} has length {n - 2}, got {len(seq)}")
    remaining = [1] * n
    for x in seq:
        remaining[x] += 1
    leaves = [i for i in range(n) if remaining[i] == 1]
    heapq.heapify(leaves)
    edges = []
    for x in seq:
        leaf = heapq.heappop(leaves)
        edges.append((leaf, x))
        remaining[x] -= 1
        if remaining[x] == 1:
            heapq.heappush(leaves, x)
    edges.append((heapq.heappop(leaves), heapq.heappop(leaves)))
    return edges


@st.composite
def trees(draw: st.DrawFn, min_n: int = 2, max_n: int = 200) -> Tree:
    """A random labelled tree with ``min_n <= n <= max_n`` nodes (``min_n >= 1``)."""
    if not 1 <= min_n <= max_n:
        raise ValueError(f"need 1 <= min_n <= max_n, got min_n = {min_n}, max_n = {max_n}")
    n = draw(st.integers(min_n, max_n))
    if n == 1:
        return Tree(1, [])
    seq = draw(st.lists(st.integers(0, n - 1), min_size=n - 2, max_size=n - 2))
    return Tree(n, decode_prufer(seq, n))


# One drawing rule per operation type: (tree) -> candidate initiators, (draw, tree, j) -> op.
def _internal(t: Tree) -> list[int]:
    return [j for j in range(t.n) if t.degree(j) >= 2]


def _with_leaf_neighbour(t: Tree) -> list[int]:
    return [j for j in _internal(t) if any(t.is_leaf(x) for x in t.neighbors(j))]


def _draw_l(draw: st.DrawFn, t: Tree, j: int) -> Operation:
    return Leafization(j, draw(st.sampled_from(t.neighbors(j))))


def _draw_lt(draw: st.DrawFn, t: Tree, j: int) -> Operation:
    nj = t.neighbors(j)
    l = draw(st.sampled_from([x for x in nj if t.is_leaf(x)]))
    return LeafTransfer(l, j, draw(st.sampled_from([x for x in nj if x != l])))


def _draw_sl(draw: st.DrawFn, t: Tree, j: int) -> Operation:
    nj = t.neighbors(j)
    k = draw(st.sampled_from(nj))
    others = [x for x in nj if x != k]
    # At least one neighbour besides k must stay outside keep.
    keep = draw(st.lists(st.sampled_from(others), unique=True, max_size=len(nj) - 2))
    return SuperLeafization(j, k, keep)


def _draw_slt(draw: st.DrawFn, t: Tree, j: int) -> Operation:
    nj = t.neighbors(j)
    l = draw(st.sampled_from(nj))
    return SuperLeafTransfer(l, j, draw(st.sampled_from([x for x in nj if x != l])))


_RULES: dict[
    type[Operation],
    tuple[Callable[[Tree], list[int]], Callable[[st.DrawFn, Tree, int], Operation]],
] = {
    Leafization: (_internal, _draw_l),
    LeafTransfer: (_with_leaf_neighbour, _draw_lt),
    SuperLeafization: (_internal, _draw_sl),
    SuperLeafTransfer: (_internal, _draw_slt),
}


@st.composite
def legal_operation(
    draw: st.DrawFn, tree: Tree, kinds: Sequence[type[Operation]] = ALL_OPERATION_TYPES
) -> Operation:
    """An operation of one of ``kinds`` that is legal on the given ``tree`` (``tree.n >= 3``)."""
    if tree.n < 3:
        raise ValueError(f"no operation is legal on fewer than 3 nodes; got n = {tree.n}")
    kind = draw(st.sampled_from(list(kinds)))
    initiators, draw_op = _RULES[kind]
    j = draw(st.sampled_from(initiators(tree)))
    return draw_op(draw, tree, j)


@st.composite
def tree_and_legal_operation(
    draw: st.DrawFn,
    min_n: int = 3,
    max_n: int = 200,
    kinds: Sequence[type[Operation]] = ALL_OPERATION_TYPES,
) -> tuple[Tree, Operation]:
    """A random tree and an operation of one of ``kinds`` that is legal on it.

    ``min_n >= 3``: on one or two nodes no operation is legal. Every tree with ``n >= 3`` admits
    all four types (it has an internal node with a leaf neighbour), so ``kinds`` is never empty
    after filtering.
    """
    if min_n < 3:
        raise ValueError(f"no operation is legal on fewer than 3 nodes; got min_n = {min_n}")
    t = draw(trees(min_n, max_n))
    return t, draw(legal_operation(t, kinds))


# ------------------------------------------------------------------ fixed trees for tests
def caterpillar(spine: int, legs: int) -> Tree:
    """A path of ``spine`` nodes with ``legs`` leaves on every spine node."""
    edges = [(i, i + 1) for i in range(spine - 1)]
    k = spine
    for i in range(spine):
        for _ in range(legs):
            edges.append((i, k))
            k += 1
    return Tree(k, edges)


def spider_of(legs: int, length: int) -> Tree:
    """A centre 0 with ``legs`` bare legs of ``length`` robots each."""
    edges = []
    for leg in range(legs):
        first = 1 + leg * length
        edges.append((0, first))
        edges += [(first + i, first + i + 1) for i in range(length - 1)]
    return Tree(1 + legs * length, edges)
