"""The paper's four local topology operations, as values.

Each operation is a frozen, hashable dataclass subclassing :class:`Operation`. Its **initiator**
is the middle node ``j``: the node whose neighbour set changes and whose own neighbours are all
the other arguments, which is what makes the operation local. For every operation ``op`` and
tree ``t``:

* ``op.check(t)`` returns ``None`` or raises
  :class:`~swarm_env.topology.errors.InvalidOperationError` naming the failed precondition.
* ``op.apply(t)`` calls ``check`` and returns the new :class:`~swarm_env.topology.tree.Tree` (a
  spanning tree on the same nodes); ``t`` is unchanged. Only the involved nodes are rewired:
  O(degrees involved + one copy of the adjacency tuple), no O(n) re-validation.
* ``op.removed_edges(t)`` / ``op.added_edges(t)`` (each calls ``check``) are frozensets of sorted
  pairs, exactly ``E(t) - E(op.apply(t))`` and ``E(op.apply(t)) - E(t)``.
* ``op.involved(t)`` is the frozenset of every endpoint of a removed or added edge (no edge is
  both), i.e. every node whose link set changes.
* Constructor arguments must be integers (Python or numpy; ``bool`` refused) and are stored as
  Python ints; ``SuperLeafization.keep`` is stored sorted without duplicates. Range and adjacency
  are checked by ``check``.

Examples use the 5-node tree ``0 - 1 - 3 - 4`` with ``2`` hanging off ``1``.
"""

from __future__ import annotations

import operator
from abc import ABC, abstractmethod
from bisect import bisect_left
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.tree import Tree

__all__ = ["Leafization", "LeafTransfer", "Operation", "SuperLeafTransfer", "SuperLeafization"]

Edge = tuple[int, int]


def _label(op: Operation, x: Any, name: str) -> int:
    """``x`` as a Python int; ``op`` (being constructed) names the operation in the message."""
    if not isinstance(x, bool | np.bool_):
        try:
            return operator.index(x)
        except TypeError:
            pass
    raise InvalidOperationError(f"{op}: {name} must be an integer node label, got {x!r}")


def _store_labels(op: Operation, *names: str) -> None:
    for name in names:
        x = getattr(op, name)
        if type(x) is not int:  # plain ints (the env's requests) are stored already
            object.__setattr__(op, name, _label(op, x, name))


def _in_range(op: Operation, tree: Tree, *names: str) -> None:
    for name in names:
        x = getattr(op, name)
        if not 0 <= x < tree.n:
            raise InvalidOperationError(
                f"{op}: node out of range: {name} = {x} is not in 0..{tree.n - 1}"
            )


def _adjacent(nbrs: tuple[int, ...], v: int) -> bool:
    """Membership in a sorted neighbour tuple, O(log deg) so hubs stay cheap."""
    i = bisect_left(nbrs, v)
    return i < len(nbrs) and nbrs[i] == v


def _rewire(tree: Tree, removed: Iterable[Edge], added: Iterable[Edge]) -> Tree:
    """New tree with ``removed`` edges dropped and ``added`` edges inserted (no validation)."""
    adj = tree.adjacency
    touched: dict[int, set[int]] = {}
    for edges, change in ((removed, set.remove), (added, set.add)):
        for u, v in edges:
            for a, b in ((u, v), (v, u)):
                s = touched.get(a)
                if s is None:
                    s = touched[a] = set(adj[a])
                change(s, b)
    new = list(adj)
    for a, s in touched.items():
        new[a] = tuple(sorted(s))
    return Tree._trusted(tree.n, tuple(new))


def _check_move(op: LeafTransfer | SuperLeafTransfer, tree: Tree, what: str) -> None:
    """The transfers' shared preconditions: ``l`` adjacent to ``j``, ``k != l`` a neighbour of
    ``j``; ``what`` ("leaf" or "branch") names what moves."""
    l, j, k = op.l, op.j, op.k
    nj = tree.adjacency[j]
    if not _adjacent(nj, l):
        raise InvalidOperationError(f"{op}: l = {l} is not adjacent to j = {j}")
    if k == l:
        raise InvalidOperationError(f"{op}: k == l = {l}; the {what} must move to another node")
    if not _adjacent(nj, k):
        raise InvalidOperationError(f"{op}: k = {k} is not a neighbour of j = {j}")


class Operation(ABC):
    """A local topology operation: subclasses implement :meth:`check` and :meth:`_rewiring`,
    from which the base class derives the rest of the contract (module docstring)."""

    __slots__ = ()

    j: int

    @property
    def initiator(self) -> int:
        """The middle node ``j``, whose neighbour set the operation changes."""
        return self.j

    @abstractmethod
    def check(self, tree: Tree) -> None:
        """Raise :class:`InvalidOperationError` naming the first failed precondition on ``tree``."""

    @abstractmethod
    def _rewiring(self, tree: Tree) -> tuple[list[Edge], list[Edge]]:
        """``(removed, added)`` edges on a tree that passed :meth:`check` (pairs in any order)."""

    def apply(self, tree: Tree) -> Tree:
        """Check the preconditions and return the resulting tree (``tree`` is unchanged)."""
        self.check(tree)
        removed, added = self._rewiring(tree)
        return _rewire(tree, removed, added)

    def removed_edges(self, tree: Tree) -> frozenset[Edge]:
        """Edges of ``tree`` that the operation deletes, as sorted pairs."""
        self.check(tree)
        return frozenset((u, v) if u < v else (v, u) for u, v in self._rewiring(tree)[0])

    def added_edges(self, tree: Tree) -> frozenset[Edge]:
        """Edges the operation creates, as sorted pairs."""
        self.check(tree)
        return frozenset((u, v) if u < v else (v, u) for u, v in self._rewiring(tree)[1])

    def involved(self, tree: Tree) -> frozenset[int]:
        """Every node whose link set changes (the endpoints of removed and added edges)."""
        self.check(tree)
        removed, added = self._rewiring(tree)
        return frozenset(x for e in (*removed, *added) for x in e)


@dataclass(frozen=True, slots=True)
class Leafization(Operation):
    """Leafization L(j, k): every edge ``(j, p)``, ``p`` in ``N_j \\ {k}``, becomes ``(k, p)``,
    turning the non-leaf ``j`` into a leaf of its neighbour ``k``.

    Preconditions: ``j`` and ``k`` are nodes of the tree, ``k`` is a neighbour of ``j``,
    ``deg(j) > 1``. Involved: ``{j, k} | (N_j \\ {k})``.

    >>> t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    >>> op = Leafization(j=1, k=3)
    >>> op.apply(t).edges()
    ((0, 3), (1, 3), (2, 3), (3, 4))
    >>> sorted(op.removed_edges(t)), sorted(op.added_edges(t)), sorted(op.involved(t))
    ([(0, 1), (1, 2)], [(0, 3), (2, 3)], [0, 1, 2, 3])
    """

    j: int
    k: int

    def __post_init__(self) -> None:
        _store_labels(self, "j", "k")

    def check(self, tree: Tree) -> None:
        j, k = self.j, self.k
        _in_range(self, tree, "j", "k")
        nj = tree.adjacency[j]
        if not _adjacent(nj, k):
            raise InvalidOperationError(f"{self}: k = {k} is not a neighbour of j = {j}")
        if len(nj) <= 1:
            raise InvalidOperationError(
                f"{self}: leafization needs deg(j) > 1, but j = {j} has degree {len(nj)}"
            )

    def _rewiring(self, tree: Tree) -> tuple[list[Edge], list[Edge]]:
        j, k = self.j, self.k
        moved = [p for p in tree.adjacency[j] if p != k]
        return [(j, p) for p in moved], [(k, p) for p in moved]


@dataclass(frozen=True, slots=True)
class LeafTransfer(Operation):
    """Leaf transfer LT(l, j, k): the leaf ``l`` of ``j`` moves to ``j``'s neighbour ``k``
    (edge ``(l, j)`` becomes ``(l, k)``).

    Preconditions: ``l``, ``j``, ``k`` are nodes of the tree, ``l`` is a leaf adjacent to ``j``,
    ``k != l`` is a neighbour of ``j``. Involved: ``{l, j, k}``.

    >>> t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    >>> op = LeafTransfer(l=0, j=1, k=3)
    >>> op.apply(t).edges()
    ((0, 3), (1, 2), (1, 3), (3, 4))
    >>> op.initiator, sorted(op.involved(t))
    (1, [0, 1, 3])
    """

    l: int
    j: int
    k: int

    def __post_init__(self) -> None:
        _store_labels(self, "l", "j", "k")

    def check(self, tree: Tree) -> None:
        _in_range(self, tree, "l", "j", "k")
        deg = len(tree.adjacency[self.l])
        if deg != 1:
            raise InvalidOperationError(
                f"{self}: l = {self.l} is not a leaf (degree {deg}); "
                "use SuperLeafTransfer to move a branch"
            )
        _check_move(self, tree, "leaf")

    def _rewiring(self, tree: Tree) -> tuple[list[Edge], list[Edge]]:
        return [(self.l, self.j)], [(self.l, self.k)]


@dataclass(frozen=True, slots=True)
class SuperLeafization(Operation):
    """Super leafization SL(S_j, k): every edge ``(j, p)``, ``p`` in ``N_j \\ (S_j | {k})``,
    becomes ``(k, p)``, so that S_j hangs from ``k`` as a super-leaf. S_j is ``j`` plus the
    branches (away from ``j``) of the neighbours listed in ``keep``.

    Preconditions: all nodes in range, ``keep`` is a subset of ``N_j``, ``k`` is a neighbour of
    ``j`` not in ``keep``, and ``j`` has at least 2 neighbours outside ``keep``. Involved:
    ``{j, k}`` plus the moved neighbours. With ``keep = ()`` this is :class:`Leafization`.

    >>> t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    >>> op = SuperLeafization(j=1, k=3, keep=[0])
    >>> op.keep, op.apply(t).edges()
    ((0,), ((0, 1), (1, 3), (2, 3), (3, 4)))
    >>> SuperLeafization(1, 3).apply(t) == Leafization(1, 3).apply(t)
    True
    """

    j: int
    k: int
    keep: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        _store_labels(self, "j", "k")
        if isinstance(self.keep, str | bytes) or not isinstance(self.keep, Iterable):
            raise InvalidOperationError(
                f"{self}: keep must be an iterable of node labels, got {self.keep!r}"
            )
        keep = [_label(self, x, "keep node") for x in self.keep]
        unique = sorted(set(keep))
        if len(unique) != len(keep):
            dup = next(x for x in unique if keep.count(x) > 1)
            raise InvalidOperationError(f"{self}: keep lists node {dup} more than once")
        object.__setattr__(self, "keep", tuple(unique))

    def check(self, tree: Tree) -> None:
        j, k, keep = self.j, self.k, self.keep
        _in_range(self, tree, "j", "k")
        for x in keep:
            if not 0 <= x < tree.n:
                raise InvalidOperationError(
                    f"{self}: node out of range: keep node = {x} is not in 0..{tree.n - 1}"
                )
        nj = tree.adjacency[j]
        for x in keep:
            if not _adjacent(nj, x):
                raise InvalidOperationError(
                    f"{self}: keep is not a subset of N_j: {x} is not a neighbour of j = {j}"
                )
        if not _adjacent(nj, k):
            raise InvalidOperationError(f"{self}: k = {k} is not a neighbour of j = {j}")
        if _adjacent(keep, k):
            raise InvalidOperationError(f"{self}: k = {k} is in keep; k must lie outside S_j")
        outside = len(nj) - len(keep)
        if outside < 2:
            raise InvalidOperationError(
                f"{self}: j = {j} has {outside} neighbour(s) outside keep; needs at least 2"
            )

    def _rewiring(self, tree: Tree) -> tuple[list[Edge], list[Edge]]:
        j, k, keep = self.j, self.k, self.keep
        moved = [p for p in tree.adjacency[j] if p != k and not _adjacent(keep, p)]
        return [(j, p) for p in moved], [(k, p) for p in moved]


@dataclass(frozen=True, slots=True)
class SuperLeafTransfer(Operation):
    """Super leaf transfer SLT(S_l, j, k): the branch ``S_l = tree.branch(l, j)`` moves from
    ``j`` to ``j``'s neighbour ``k`` (edge ``(l, j)`` becomes ``(l, k)``; the rest of S_l comes
    along unchanged, and since ``k`` is on ``j``'s side the result is a tree).

    Preconditions: all nodes in range, ``l`` is adjacent to ``j``, ``k != l`` is a neighbour of
    ``j``. ``l`` need not be a leaf; on a leaf this is :class:`LeafTransfer`. Involved:
    ``{l, j, k}``.

    >>> t = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    >>> SuperLeafTransfer(l=3, j=1, k=0).apply(t).edges()
    ((0, 1), (0, 3), (1, 2), (3, 4))
    """

    l: int
    j: int
    k: int

    def __post_init__(self) -> None:
        _store_labels(self, "l", "j", "k")

    def check(self, tree: Tree) -> None:
        _in_range(self, tree, "l", "j", "k")
        _check_move(self, tree, "branch")

    def _rewiring(self, tree: Tree) -> tuple[list[Edge], list[Edge]]:
        return [(self.l, self.j)], [(self.l, self.k)]
