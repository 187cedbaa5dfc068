"""Prüfer encoding/decoding and the constructive tree-to-tree planner.

Contract
--------
* :func:`prufer_sequence` maps a labelled tree on ``n >= 2`` nodes to its Prüfer sequence
  (length ``n - 2``; the smallest-leaf convention, identical to
  :func:`networkx.to_prufer_sequence`). O(n).
* :func:`tree_from_prufer` is its inverse (identical to :func:`networkx.from_prufer_sequence`).
  Every entry must be an integer in ``0 .. len(seq) + 1``; anything else raises ``ValueError``
  naming the offending position. O(n).
* :func:`plan` turns the paper's proof of completeness (Lemma "transformation of all trees")
  into an algorithm: it returns a list of local operations whose successive application to
  ``source`` yields exactly ``target``, every operation passing its own ``check`` on the tree it
  is applied to. See its docstring for the invariant that makes this true.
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
    """Prüfer sequence and the leaves removed at each step, in O(n).

    Parameters
    ----------
    n : int
        Number of nodes, ``n >= 2``.
    adj : sequence of collections of int
        Adjacency of a valid tree on ``0..n-1`` (not modified).

    Returns
    -------
    seq, leaves : list of int
        ``seq[m]`` is the neighbour of ``leaves[m]``, the smallest leaf of the tree left after
        removing ``leaves[:m]``.
    """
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
    """Prüfer sequence of a labelled tree.

    Parameters
    ----------
    tree : Tree
        A tree on ``n >= 2`` nodes.

    Returns
    -------
    list of int
        The ``n - 2`` labels of the neighbours of the successively removed smallest leaves
        (``[]`` for ``n = 2``). Equal to :func:`networkx.to_prufer_sequence`.

    Raises
    ------
    TypeError
        If ``tree`` is not a :class:`Tree`.
    ValueError
        If ``tree.n < 2`` (the sequence is undefined for a single node).
    """
    if not isinstance(tree, Tree):
        raise TypeError(f"prufer_sequence expects a Tree, got {type(tree).__name__}")
    if tree.n < 2:
        raise ValueError(f"Prüfer sequence needs n >= 2 nodes, tree has n = {tree.n}")
    seq, _ = _prufer_with_leaves(tree.n, tree.adjacency)
    return seq


def tree_from_prufer(seq: Sequence[int], n: int | None = None) -> Tree:
    """Decode a Prüfer sequence into its labelled tree.

    Parameters
    ----------
    seq : sequence of int
        Prüfer sequence; every entry an integer in ``0 .. len(seq) + 1``.
    n : int, optional
        Expected number of nodes; if given it must equal ``len(seq) + 2`` (a consistency check,
        not a way to pad or truncate).

    Returns
    -------
    Tree
        The unique tree on ``len(seq) + 2`` nodes with this sequence. Equal to
        :func:`networkx.from_prufer_sequence`.

    Raises
    ------
    ValueError
        If an entry is not an integer, lies outside ``0 .. len(seq) + 1``, or ``n`` disagrees
        with ``len(seq) + 2``.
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
    # The construction yields a tree by Prüfer's bijection, so validation would be wasted work
    # (the tests compare every decoded tree against networkx).
    return Tree._trusted(size, tuple(tuple(sorted(x)) for x in nbrs))


def plan(source: Tree, target: Tree) -> list[Operation]:
    """Local operations turning ``source`` into ``target`` (the paper's Prüfer construction).

    Let ``p_1..p_{N-2}`` be the Prüfer sequence of ``target`` and ``l_1..l_{N-2}`` the leaves
    removed at each step of its construction; call ``l_1..l_{m-1}`` *placed* before step m.
    Step m moves ``S = l_m`` plus the branches of its placed neighbours until ``l_m`` hangs off
    ``p_m``:

    1. If ``l_m`` has two or more neighbours outside S, it is super-leafized onto ``k``, the next
       node on the unique path from ``l_m`` toward ``p_m``, keeping its placed neighbours
       (:class:`Leafization` when there are none, :class:`SuperLeafization` otherwise).
    2. S is then moved hop by hop along that path to ``p_m``: from its one outside neighbour
       ``j`` to the next path node ``k ∈ N_j`` (:class:`LeafTransfer` when ``S = {l_m}``,
       :class:`SuperLeafTransfer` otherwise).

    Operations that would do nothing are not emitted.

    Invariant (holds before every step m): each placed node ``l_i`` is linked exactly to its
    target neighbours among ``{p_i} ∪ {l_h : h < i, p_h = l_i}``, i.e. the current tree contains
    the target edges ``(l_i, p_i)``, i < m, and no other edge at a placed node. Following
    ``p_i`` from a placed node reaches an unplaced node (``p_i`` is still present when ``l_i``
    is removed, so it is unplaced or removed later), hence the placed nodes form pendant
    subtrees, each hanging by one edge off an unplaced node. Consequences:

    * ``l_m`` is a leaf of the target minus ``l_1..l_{m-1}``, so its placed neighbours are
      exactly the ``l_i`` with ``p_i = l_m`` and S is ``l_m`` plus their (all placed) pendant
      subtrees; once ``l_m`` has a single outside neighbour ``j``, ``S = branch(l_m, j)``,
      the super-leaf that the transfers move.
    * The neighbours of ``l_m`` outside S are unplaced (there is at least one: at most
      ``m - 1 < N - 2`` nodes are placed, so S is not the whole tree), and a path between
      unplaced nodes never enters a pendant subtree; so every ``j``/``k`` above, every node
      re-attached by the super-leafization and ``l_m`` itself are unplaced: no operation
      touches a placed node's links. A super-leafization onto the path node ``k`` and a transfer
      from ``v_i`` to ``v_{i+1}`` only change edges at ``l_m``, so the rest of the path,
      ``k .. p_m``, stays intact and is found once per step.
    * After step m, ``l_m``'s links are its kept placed children and ``p_m``: the invariant
      holds for m + 1.

    After N - 2 steps the placed nodes carry exactly the N - 2 distinct target edges
    ``(l_i, p_i)``; the one remaining edge of the current tree joins the two unplaced nodes,
    which is the last edge of the target. Hence the result equals ``target``. When
    ``source == target`` every ``l_m`` already has ``p_m`` as its only outside neighbour, so the
    construction emits nothing (an O(n) equality test short-cuts this case anyway).

    Parameters
    ----------
    source, target : Tree
        Trees on the same number of nodes.

    Returns
    -------
    list of Operation
        Apply them in order with ``op.apply(tree)``; each passes ``op.check`` on the tree it
        meets. Empty when ``source == target`` or ``n <= 2``.

    Raises
    ------
    TypeError
        If either argument is not a :class:`Tree`.
    ValueError
        If the trees have different numbers of nodes.

    Notes
    -----
    Works on a mutable adjacency (a list of sets) and emits operation values without
    building or validating intermediate trees. Cost: O(n) for the target's Prüfer data, plus
    per step one bidirectional breadth-first search over unplaced nodes (which stops when the
    two searches meet), plus O(1) per edge change; the super-leafizations can re-attach
    Θ(n²) edges in total on adversarial pairs (e.g. star to path), which is the size of the
    change they describe.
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
    seen_a = [-1] * n
    seen_b = [-1] * n
    par_a = [0] * n
    par_b = [0] * n
    ops: list[Operation] = []

    for step, (lm, pm) in enumerate(zip(leaves, seq, strict=True)):
        nbrs = adj[lm]
        if pm in nbrs:
            path = [lm, pm]
        else:
            path = _path(adj, placed, lm, pm, step, seen_a, par_a, seen_b, par_b)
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
    adj: Sequence[set[int]],
    placed: bytearray,
    a: int,
    b: int,
    stamp: int,
    seen_a: list[int],
    par_a: list[int],
    seen_b: list[int],
    par_b: list[int],
) -> list[int]:
    """Unique path ``a .. b`` through unplaced nodes, by bidirectional breadth-first search.

    The side with the smaller frontier grows one level at a time; in a tree the first edge
    joining the two searched regions lies on the path. ``a`` and ``b`` are unplaced and the
    unplaced nodes induce a connected subtree, so the search always succeeds.
    """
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
