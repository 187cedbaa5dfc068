"""Prüfer encoding/decoding and the constructive tree-to-tree planner.

* :func:`prufer_sequence` maps a labelled tree on ``n >= 2`` nodes to its Prüfer sequence (length
  ``n - 2``, smallest-leaf convention, identical to :func:`networkx.to_prufer_sequence`). O(n).
* :func:`tree_from_prufer` is its inverse (identical to :func:`networkx.from_prufer_sequence`).
  O(n).
* :func:`plan` turns the paper's proof of completeness (Lemma "transformation of all trees") into
  an algorithm: local operations whose successive application to ``source`` yields exactly
  ``target``, each passing its own ``check`` on the tree it meets (invariant and cost:
  docs/topology.md).
"""

from __future__ import annotations

import operator
from collections.abc import Collection, Sequence

from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.tree import Tree

__all__ = ["plan", "prufer_sequence", "tree_from_prufer"]


def _prufer_with_leaves(n: int, adj: Sequence[Collection[int]]) -> tuple[list[int], list[int]]:
    """Prüfer sequence of the tree with adjacency ``adj`` (not modified) and the leaves removed
    at each step, in O(n): ``seq[m]`` is the neighbour of ``leaves[m]``, the smallest leaf of the
    tree left after removing ``leaves[:m]``."""
    # Root at n-1: it is never removed (with >= 3 nodes left there are >= 2 leaves, so the
    # smallest one is not n-1), hence a removed leaf's only remaining neighbour is its parent.
    parent = [-1] * n
    parent[n - 1] = n - 1
    stack = [n - 1]
    while stack:
        u = stack.pop()
        for w in adj[u]:
            if parent[w] == -1:
                parent[w] = u
                stack.append(w)
    degree = [len(a) for a in adj]
    seq: list[int] = []
    leaves: list[int] = []
    # `index` scans forward for the next fresh leaf; a parent that becomes a leaf below `index`
    # is the smallest leaf at once, so it is taken immediately (the classic linear algorithm).
    index = 0
    while degree[index] != 1:
        index += 1
    leaf = index
    for _ in range(n - 2):
        p = parent[leaf]
        seq.append(p)
        leaves.append(leaf)
        degree[p] -= 1
        if degree[p] == 1 and p < index:
            leaf = p
        else:
            index += 1
            while degree[index] != 1:
                index += 1
            leaf = index
    return seq, leaves


def prufer_sequence(tree: Tree) -> list[int]:
    """Prüfer sequence of a :class:`Tree` on ``n >= 2`` nodes (``[]`` for ``n = 2``).

    Raises ``TypeError`` if ``tree`` is not a :class:`Tree`, ``ValueError`` if ``tree.n < 2``.
    """
    if not isinstance(tree, Tree):
        raise TypeError(f"prufer_sequence expects a Tree, got {type(tree).__name__}")
    if tree.n < 2:
        raise ValueError(f"Prüfer sequence needs n >= 2 nodes, tree has n = {tree.n}")
    seq, _ = _prufer_with_leaves(tree.n, tree.adjacency)
    return seq


def tree_from_prufer(seq: Sequence[int], n: int | None = None) -> Tree:
    """The unique tree on ``len(seq) + 2`` nodes with Prüfer sequence ``seq``.

    ``n``, if given, must equal ``len(seq) + 2`` (a consistency check, not padding). Raises
    ``ValueError`` naming the position if an entry is not an integer or lies outside
    ``0 .. len(seq) + 1``, or if ``n`` disagrees.
    """
    entries: list[int] = []
    m = len(seq)
    size = m + 2
    for pos, raw in enumerate(seq):
        if isinstance(raw, bool):
            raise ValueError(f"Prüfer entry at position {pos} is a bool ({raw!r}), not a label")
        try:
            value = operator.index(raw)
        except TypeError:
            raise ValueError(f"Prüfer entry at position {pos} is not an integer: {raw!r}") from None
        if not 0 <= value < size:
            raise ValueError(
                f"Prüfer entry at position {pos} is {value}, outside 0..{size - 1} "
                f"(a sequence of length {m} encodes a tree on {size} nodes)"
            )
        entries.append(value)
    if n is not None:
        n = operator.index(n)
        if n != size:
            raise ValueError(
                f"a Prüfer sequence of length {m} encodes a tree on {size} nodes, not n = {n}"
            )
    degree = [1] * size
    for value in entries:
        degree[value] += 1
    nbrs: list[list[int]] = [[] for _ in range(size)]
    index = 0
    while degree[index] != 1:
        index += 1
    leaf = index
    for value in entries:
        nbrs[leaf].append(value)
        nbrs[value].append(leaf)
        degree[leaf] -= 1  # removed: never a leaf candidate again
        degree[value] -= 1
        if degree[value] == 1 and value < index:
            leaf = value
        else:
            index += 1
            while degree[index] != 1:
                index += 1
            leaf = index
    # Exactly two nodes of degree one remain: `leaf` and n-1 (n-1 is never removed).
    nbrs[leaf].append(size - 1)
    nbrs[size - 1].append(leaf)
    # A tree by Prüfer's bijection (the tests compare every decoded tree with networkx).
    return Tree._trusted(size, tuple(tuple(sorted(x)) for x in nbrs))


def plan(source: Tree, target: Tree) -> list[Operation]:
    """Local operations turning ``source`` into ``target`` (the paper's Prüfer construction).

    With ``p_m`` the target's Prüfer sequence and ``l_m`` the leaves removed in its construction,
    step m moves ``l_m`` (with the branches of its already placed neighbours) until it hangs off
    ``p_m``: a (super) leafization onto the next node of the path toward ``p_m`` if ``l_m`` has two
    or more neighbours outside that set, then (super) leaf transfers hop by hop along the path.
    Operations that would do nothing are not emitted.

    ``source`` and ``target`` are Trees on the same number of nodes. Returns the operations, to
    apply in order with ``op.apply(tree)``; empty when ``source == target`` or ``n <= 2``. Raises
    ``TypeError`` if either argument is not a :class:`Tree`, ``ValueError`` if the node counts
    differ. Works on a mutable adjacency without building intermediate trees: O(n) plus one
    bidirectional search per step plus O(1) per edge change (docs/topology.md).
    """
    if not isinstance(source, Tree) or not isinstance(target, Tree):
        raise TypeError(
            f"plan expects two Trees, got {type(source).__name__} and {type(target).__name__}"
        )
    n = source.n
    if target.n != n:
        raise ValueError(f"source has n = {n} nodes but target has n = {target.n}")
    if n <= 2 or source == target:
        return []
    return _construct(source, target)


def _construct(source: Tree, target: Tree) -> list[Operation]:
    """The construction of :func:`plan` without its argument checks and early exit."""
    n = source.n
    if n <= 2:
        return []
    seq, leaves = _prufer_with_leaves(n, target.adjacency)
    adj = [set(a) for a in source.adjacency]
    placed = bytearray(n)
    # Per-step stamps let the two searches reuse their arrays without an O(n) reset.
    search = ([-1] * n, [0] * n, [-1] * n, [0] * n)  # seen_a, par_a, seen_b, par_b
    ops: list[Operation] = []

    for step, (lm, pm) in enumerate(zip(leaves, seq, strict=True)):
        nbrs = adj[lm]
        if pm in nbrs:
            path = [lm, pm]
        else:
            path = _path(adj, placed, lm, pm, step, search)
        keep = tuple(sorted(q for q in nbrs if placed[q]))
        k = path[1]
        if len(nbrs) - len(keep) >= 2:
            ops.append(SuperLeafization(lm, k, keep) if keep else Leafization(lm, k))
            moved = [q for q in nbrs if not placed[q] and q != k]
            adj_k = adj[k]
            for q in moved:
                nbrs.discard(q)
                adj_q = adj[q]
                adj_q.discard(lm)
                adj_q.add(k)
                adj_k.add(q)
        transfer = SuperLeafTransfer if keep else LeafTransfer
        for i in range(1, len(path) - 1):
            j = path[i]
            k = path[i + 1]
            ops.append(transfer(lm, j, k))
            nbrs.discard(j)
            nbrs.add(k)
            adj[j].discard(lm)
            adj[k].add(lm)
        placed[lm] = 1
    return ops


def _path(
    adj: Sequence[set[int]], placed: bytearray, a: int, b: int, stamp: int, search: tuple
) -> list[int]:
    """Unique path ``a .. b`` through unplaced nodes, by bidirectional breadth-first search.

    The side with the smaller frontier grows one level at a time; in a tree the first edge
    joining the two searched regions lies on the path. ``a`` and ``b`` are unplaced and the
    unplaced nodes induce a connected subtree, so the search always succeeds. ``search`` holds
    the reused arrays ``(seen_a, par_a, seen_b, par_b)``; ``seen == stamp`` marks this search.
    """
    seen_a, par_a, seen_b, par_b = search
    seen_a[a] = stamp
    seen_b[b] = stamp
    front_a = [a]
    front_b = [b]
    while True:
        grow_a = len(front_a) <= len(front_b)
        front, seen, par, seen_other = (
            (front_a, seen_a, par_a, seen_b) if grow_a else (front_b, seen_b, par_b, seen_a)
        )
        nxt: list[int] = []
        for u in front:
            for w in adj[u]:
                if placed[w] or seen[w] == stamp:
                    continue
                if seen_other[w] == stamp:
                    # Edge (u, w) joins the two regions; orient it as (a-side, b-side).
                    x, y = (u, w) if grow_a else (w, u)
                    left = [x]
                    while x != a:
                        x = par_a[x]
                        left.append(x)
                    left.reverse()
                    while y != b:
                        left.append(y)
                        y = par_b[y]
                    left.append(b)
                    return left
                seen[w] = stamp
                par[w] = u
                nxt.append(w)
        if grow_a:
            front_a = nxt
        else:
            front_b = nxt
        if not nxt:
            raise AssertionError(f"no path between {a} and {b} among unplaced nodes (bug)")
