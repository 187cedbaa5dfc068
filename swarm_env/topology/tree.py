"""The :class:`Tree` value type: an immutable labelled spanning tree on nodes ``0..n-1``.

* A ``Tree`` is a value: equality and hash by ``(n, edge set)``, no setters, every derived array
  read-only; operations return new trees. Storage: ``adjacency[i]`` is the sorted tuple of
  ``i``'s neighbours, a canonical form, so ``==`` and ``hash`` never sort.
* ``Tree(n, edges)`` and ``Tree.from_networkx(g)`` validate their input and raise
  :class:`~swarm_env.topology.errors.InvalidTreeError` naming the fault (non-integer ``n`` or
  ``n < 1``, an edge that is not a pair, a non-integer or out-of-range label, a self-loop, a
  duplicate edge in either orientation, a wrong edge count, a cycle, a disconnected graph) and
  the offending edge or node.
* Node arguments of the queries must be integers ``0 <= i < n`` (Python or numpy; ``bool`` and
  negative indices refused); otherwise :class:`~swarm_env.topology.errors.InvalidNodeError`.
* ``Tree._trusted(n, adjacency)`` skips validation, for callers that construct a tree by a
  rewiring known to preserve it (the operations, Prüfer decoding, Wilson's algorithm).
"""

from __future__ import annotations

import operator
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm_env.topology.errors import InvalidNodeError, InvalidTreeError

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["Tree"]

Adjacency = tuple[tuple[int, ...], ...]


def _as_label(x: Any) -> int:
    """Return ``x`` as a Python int if it is an integer (not a bool), else raise ``TypeError``."""
    if isinstance(x, bool | np.bool_):
        raise TypeError("bool is not a node label")
    return operator.index(x)


def _rebuild(n: int, adjacency: Adjacency) -> Tree:
    """Unpickling hook (module level so that pickle can find it)."""
    return Tree._trusted(n, adjacency)


class Tree:
    """Immutable labelled spanning tree on ``n >= 1`` nodes ``0..n-1``, from its ``n - 1``
    undirected ``edges`` (pairs in any order and orientation, or an ``(n - 1, 2)`` int array).
    Raises :class:`InvalidTreeError` naming the fault and the offending edge or node.

    >>> t = Tree(5, [(1, 0), (1, 2), (2, 3), (2, 4)])
    >>> t.edges()
    ((0, 1), (1, 2), (2, 3), (2, 4))
    >>> t.neighbors(2), t.degree(1), t.is_leaf(4)
    ((1, 3, 4), 2, True)
    >>> sorted(t.branch(2, 1)), t.path_between(0, 4)
    ([2, 3, 4], [0, 1, 2, 4])
    >>> t == Tree(5, [(4, 2), (3, 2), (2, 1), (0, 1)])
    True
    """

    __slots__ = ("_n", "_adj", "_edges", "_edge_array", "_degrees", "_hash")

    _n: int
    _adj: Adjacency
    _edges: tuple[tuple[int, int], ...] | None
    _edge_array: np.ndarray | None
    _degrees: np.ndarray | None
    _hash: int | None

    def __init__(self, n: int, edges: Iterable[Any]) -> None:
        n = self._validate_n(n)
        nbrs: list[list[int]] = [[] for _ in range(n)]
        seen: set[tuple[int, int]] = set()
        pairs: list[tuple[int, int]] = []
        for raw in edges:
            try:
                a, b = raw
            except (TypeError, ValueError):
                raise InvalidTreeError(f"edge {raw!r} is not a pair of node labels") from None
            try:
                u, v = _as_label(a), _as_label(b)
            except TypeError:
                raise InvalidTreeError(
                    f"non-integer label in edge {raw!r}: labels must be integers 0..{n - 1}"
                ) from None
            for x in (u, v):
                if not 0 <= x < n:
                    raise InvalidTreeError(
                        f"label out of range: node {x} in edge {(u, v)} is not in 0..{n - 1}"
                    )
            if u == v:
                raise InvalidTreeError(f"self-loop: edge {(u, v)} joins node {u} to itself")
            key = (u, v) if u < v else (v, u)
            if key in seen:
                raise InvalidTreeError(
                    f"duplicate edge: {(u, v)} repeats edge {key} ((u, v) and (v, u) are the same)"
                )
            seen.add(key)
            pairs.append((u, v))
            nbrs[u].append(v)
            nbrs[v].append(u)

        m = len(pairs)
        cycle_edge, lost = self._cycle_and_lost(n, pairs)
        if m != n - 1:
            if cycle_edge is not None:
                detail = f"; edge {cycle_edge} closes a cycle"
            else:
                detail = f"; disconnected: node {lost} is not connected to node 0"
            raise InvalidTreeError(
                f"wrong edge count: got {m} edges for {n} nodes, a tree needs {n - 1}{detail}"
            )
        if cycle_edge is not None:
            # n - 1 edges with a cycle leave at least two components.
            raise InvalidTreeError(
                f"cycle: edge {cycle_edge} closes a cycle, so the graph is disconnected "
                f"(node {lost} is not connected to node 0)"
            )
        self._init(n, tuple(tuple(sorted(x)) for x in nbrs))

    @staticmethod
    def _validate_n(n: Any) -> int:
        try:
            n = _as_label(n)
        except TypeError:
            raise InvalidTreeError(f"n must be an integer, got {n!r}") from None
        if n < 1:
            raise InvalidTreeError(f"n must be >= 1, got n = {n}")
        return n

    @staticmethod
    def _cycle_and_lost(
        n: int, pairs: list[tuple[int, int]]
    ) -> tuple[tuple[int, int] | None, int | None]:
        """The first edge (in input order) that closes a cycle and, unless the edges form a
        tree, the smallest node not connected to node 0 (``None`` if none), by union-find."""
        parent = list(range(n))

        def find(x: int) -> int:
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        cycle_edge = None
        for u, v in pairs:
            ru, rv = find(u), find(v)
            if ru != rv:
                parent[ru] = rv
            elif cycle_edge is None:
                cycle_edge = (u, v)
        if cycle_edge is None and len(pairs) == n - 1:
            return None, None
        r0 = find(0)
        lost = next((x for x in range(n) if find(x) != r0), None)
        return cycle_edge, lost

    def _init(self, n: int, adjacency: Adjacency) -> None:
        setattr_ = object.__setattr__
        setattr_(self, "_n", n)
        setattr_(self, "_adj", adjacency)
        setattr_(self, "_edges", None)
        setattr_(self, "_edge_array", None)
        setattr_(self, "_degrees", None)
        setattr_(self, "_hash", None)

    @classmethod
    def _trusted(cls, n: int, adjacency: Adjacency) -> Tree:
        """Build a tree without validation (internal): ``adjacency`` has ``n`` entries, each a
        sorted tuple of Python ints, together a spanning tree (symmetric, no loops)."""
        self = object.__new__(cls)
        self._init(n, adjacency)
        return self

    @classmethod
    def from_networkx(cls, g: nx.Graph) -> Tree:
        """Tree of an undirected networkx graph whose nodes are exactly ``0..n-1``;
        :class:`InvalidTreeError` if ``g`` is directed, empty, has other nodes or is no tree."""
        if g.is_directed():
            raise InvalidTreeError("graph is directed: a Tree needs an undirected graph")
        n = g.number_of_nodes()
        if n < 1:
            raise InvalidTreeError("graph has no nodes: n must be >= 1")
        bad = [
            x
            for x in g.nodes
            if isinstance(x, bool | np.bool_)
            or not isinstance(x, int | np.integer)
            or not 0 <= x < n
        ]
        if bad:
            raise InvalidTreeError(
                f"graph nodes must be exactly the integers 0..{n - 1}; offending node {bad[0]!r}"
            )
        return cls(n, g.edges())

    @classmethod
    def path(cls, n: int) -> Tree:
        """The path ``0 - 1 - ... - (n-1)``."""
        n = cls._validate_n(n)
        adj = tuple(tuple(x for x in (i - 1, i + 1) if 0 <= x < n) for i in range(n))
        return cls._trusted(n, adj)

    @classmethod
    def star(cls, n: int, center: int = 0) -> Tree:
        """The star on ``n`` nodes with every other node a leaf of ``center``."""
        n = cls._validate_n(n)
        try:
            c = _as_label(center)
        except TypeError:
            raise InvalidTreeError(
                f"Tree.star: star center must be an integer, got {center!r}"
            ) from None
        if not 0 <= c < n:
            raise InvalidTreeError(f"Tree.star: star center {c} is not in 0..{n - 1}")
        hub = tuple(i for i in range(n) if i != c)
        leaf = (c,)
        return cls._trusted(n, tuple(hub if i == c else leaf for i in range(n)))

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Tree is immutable")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Tree is immutable")

    def __reduce__(self) -> tuple[Any, tuple[int, Adjacency]]:
        return (_rebuild, (self._n, self._adj))

    def __copy__(self) -> Tree:
        return self

    def __deepcopy__(self, memo: dict[int, Any]) -> Tree:
        return self

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Tree):
            return NotImplemented
        # Sorted adjacency tuples are a canonical form of the edge set.
        return self is other or (self._n == other._n and self._adj == other._adj)

    def __hash__(self) -> int:
        h = self._hash
        if h is None:
            h = hash((self._n, self._adj))
            object.__setattr__(self, "_hash", h)
        return h

    def __repr__(self) -> str:
        return f"Tree({self._n}, {list(self.edges())})"

    def _node(self, i: Any, query: str, what: str = "node") -> int:
        """Validate the node argument ``what`` of the query ``query`` and return it as an int."""
        if type(i) is not int:
            try:
                i = _as_label(i)
            except TypeError:
                raise InvalidNodeError(
                    f"Tree.{query}: {what} {i!r} is not an integer node label"
                ) from None
        if not 0 <= i < self._n:
            raise InvalidNodeError(f"Tree.{query}: {what} {i} is out of range 0..{self._n - 1}")
        return i

    @property
    def n(self) -> int:
        """Number of nodes."""
        return self._n

    @property
    def adjacency(self) -> Adjacency:
        """``adjacency[i]`` is the sorted tuple of ``i``'s neighbours (immutable)."""
        return self._adj

    def edges(self) -> tuple[tuple[int, int], ...]:
        """All ``n - 1`` edges as ``(u, v)`` with ``u < v``, sorted lexicographically (cached)."""
        e = self._edges
        if e is None:
            e = tuple((u, v) for u, nb in enumerate(self._adj) for v in nb if v > u)
            object.__setattr__(self, "_edges", e)
        return e

    def edge_array(self) -> np.ndarray:
        """The edges as a read-only ``(n - 1, 2)`` int64 array, in ``edges()`` order (cached)."""
        a = self._edge_array
        if a is None:
            a = np.array(self.edges(), dtype=np.int64).reshape(-1, 2)
            a.setflags(write=False)
            object.__setattr__(self, "_edge_array", a)
        return a

    def neighbors(self, i: int) -> tuple[int, ...]:
        """Sorted tuple of the neighbours of ``i``."""
        return self._adj[self._node(i, "neighbors")]

    def degree(self, i: int) -> int:
        """Number of neighbours of ``i``."""
        return len(self._adj[self._node(i, "degree")])

    def degrees(self) -> np.ndarray:
        """Read-only int64 array of all node degrees (cached)."""
        d = self._degrees
        if d is None:
            d = np.fromiter(map(len, self._adj), dtype=np.int64, count=self._n)
            d.setflags(write=False)
            object.__setattr__(self, "_degrees", d)
        return d

    def is_leaf(self, i: int) -> bool:
        """Whether ``i`` has exactly one neighbour (the single node of ``n = 1`` is no leaf)."""
        return len(self._adj[self._node(i, "is_leaf")]) == 1

    def has_edge(self, u: int, v: int) -> bool:
        """Whether ``(u, v)`` is an edge of the tree."""
        u = self._node(u, "has_edge")
        v = self._node(v, "has_edge")
        return v in self._adj[u]

    def branch(self, root: int, away_from: int) -> frozenset[int]:
        """Nodes on ``root``'s side of the edge ``root - away_from`` (``root`` included): the
        branch S_root of the paper, in O(size of the branch). :class:`InvalidNodeError` for a bad
        node, :class:`InvalidTreeError` if ``root - away_from`` is not an edge."""
        root = self._node(root, "branch", "root")
        away_from = self._node(away_from, "branch", "away_from")
        adj = self._adj
        if away_from not in adj[root]:
            raise InvalidTreeError(f"({root}, {away_from}) is not an edge of the tree")
        seen = {root, away_from}
        stack = [root]
        while stack:
            for y in adj[stack.pop()]:
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        seen.discard(away_from)
        return frozenset(seen)

    def path_between(self, a: int, b: int) -> list[int]:
        """The unique path from ``a`` to ``b`` as a list of nodes ``[a, ..., b]``."""
        a = self._node(a, "path_between", "a")
        b = self._node(b, "path_between", "b")
        if a == b:
            return [a]
        adj = self._adj
        # Search from b so that following parents from a walks the path in a..b order.
        parent = {b: b}
        stack = [b]
        while a not in parent:
            x = stack.pop()
            for y in adj[x]:
                if y not in parent:
                    parent[y] = x
                    stack.append(y)
        path = [a]
        while a != b:
            a = parent[a]
            path.append(a)
        return path

    def to_networkx(self) -> nx.Graph:
        """A new ``networkx.Graph`` with nodes ``0..n-1`` (in order) and the tree's edges."""
        import networkx as nx

        g = nx.Graph()
        g.add_nodes_from(range(self._n))
        g.add_edges_from(self.edges())
        return g
