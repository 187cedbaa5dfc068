"""The operation lower bounds: definitions, closed forms, and the argument behind them.

The argument (module docstring of :mod:`swarm_env.topology.bounds`) is that every operation
lowers exactly one degree, its initiator ``j``'s, and raises exactly one, ``k``'s. It is tested on
random legal operations, and exhaustively on every labelled tree with 6 nodes, where the true
minimum number of operations to a star and to a path is found by breadth-first search over all
legal operations and compared with the bounds.
"""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from strategies import decode_prufer, tree_and_legal_operation, trees

from swarm_env.topology.bounds import excess_degree, internal_nodes
from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.tree import Tree


def leaves(t: Tree) -> int:
    return sum(1 for i in range(t.n) if t.degree(i) == 1)


# ---------------------------------------------------------------------------- definitions
@settings(max_examples=100, deadline=None)
@given(t=trees(min_n=1, max_n=200))
def test_match_the_definitions(t: Tree) -> None:
    internal = internal_nodes(t)
    excess = excess_degree(t)
    assert type(internal) is int and type(excess) is int
    assert internal == sum(1 for i in range(t.n) if len(t.neighbors(i)) >= 2)
    assert excess == sum(max(0, len(t.neighbors(i)) - 2) for i in range(t.n))


@settings(max_examples=100, deadline=None)
@given(t=trees(min_n=2, max_n=200))
def test_excess_is_leaves_minus_two(t: Tree) -> None:
    assert excess_degree(t) == leaves(t) - 2
    assert internal_nodes(t) == t.n - leaves(t)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 10, 500])
def test_paths_and_stars(n: int) -> None:
    path, star = Tree.path(n), Tree.star(n, center=n - 1)
    assert excess_degree(path) == 0
    assert internal_nodes(path) == max(0, n - 2)
    assert excess_degree(star) == max(0, n - 3)
    assert internal_nodes(star) == (1 if n >= 3 else 0)


# ---------------------------------------------------------------------------- the argument
def degree_changes(before: Tree, after: Tree) -> tuple[list[int], list[int]]:
    d = np.asarray(after.degrees()) - np.asarray(before.degrees())
    return np.flatnonzero(d < 0).tolist(), np.flatnonzero(d > 0).tolist()


def check_one_step(t: Tree, op: Operation) -> Tree:
    u = op.apply(t)
    down, up = degree_changes(t, u)
    assert down == [op.j], f"{op}: degrees fell at {down}"
    assert up == [op.k], f"{op}: degrees rose at {up}"  # type: ignore[attr-defined]
    assert u.degree(op.j) >= 1
    assert internal_nodes(u) >= internal_nodes(t) - 1
    assert leaves(u) >= leaves(t) - 1
    assert excess_degree(u) >= excess_degree(t) - 1
    return u


@settings(max_examples=150, deadline=None)
@given(case=tree_and_legal_operation(min_n=3, max_n=80))
def test_each_operation_lowers_only_j_and_raises_only_k(case: tuple[Tree, Operation]) -> None:
    check_one_step(*case)


# ---------------------------------------------------------------------------- exhaustive, n = 6
def all_trees(n: int) -> list[Tree]:
    return [Tree(n, decode_prufer(seq, n)) for seq in itertools.product(range(n), repeat=n - 2)]


def legal_operations(t: Tree) -> list[Operation]:
    """Every legal operation on ``t``, of all four types (each filtered by its own check)."""
    candidates: list[Operation] = []
    for j in range(t.n):
        nj = t.neighbors(j)
        for k in nj:
            candidates.append(Leafization(j, k))
            others = [x for x in nj if x != k]
            for r in range(len(others)):  # keep leaves at least one neighbour to move
                for keep in itertools.combinations(others, r):
                    candidates.append(SuperLeafization(j, k, keep))
            for l in others:
                candidates.append(LeafTransfer(l, j, k))
                candidates.append(SuperLeafTransfer(l, j, k))
    legal = []
    for op in candidates:
        try:
            op.check(t)
        except InvalidOperationError:
            continue
        legal.append(op)
    return legal


def distances_to(targets: set[Tree], succ: dict[Tree, set[Tree]]) -> dict[Tree, int]:
    pred: dict[Tree, list[Tree]] = {t: [] for t in succ}
    for t, nxt in succ.items():
        for u in nxt:
            pred[u].append(t)
    dist = dict.fromkeys(targets, 0)
    queue = deque(targets)
    while queue:
        u = queue.popleft()
        for t in pred[u]:
            if t not in dist:
                dist[t] = dist[u] + 1
                queue.append(t)
    return dist


def test_bounds_hold_against_exact_distances_on_six_nodes() -> None:
    n = 6
    everything = all_trees(n)
    assert len(everything) == n ** (n - 2)
    succ: dict[Tree, set[Tree]] = {}
    for t in everything:
        succ[t] = {check_one_step(t, op) for op in legal_operations(t)}
    stars = {t for t in everything if internal_nodes(t) == 1}
    paths = {t for t in everything if excess_degree(t) == 0}
    assert len(stars) == n and len(paths) == 360  # n and n!/2 labelled ones
    to_star = distances_to(stars, succ)
    to_path = distances_to(paths, succ)
    assert len(to_star) == len(to_path) == len(everything)  # completeness, as a by-product
    for t in everything:
        assert to_star[t] >= internal_nodes(t) - 1
        assert to_path[t] >= excess_degree(t)
    # and the bounds are not vacuous: some trees need exactly that many operations
    assert any(to_star[t] == internal_nodes(t) - 1 > 0 for t in everything)
    assert any(to_path[t] == excess_degree(t) > 0 for t in everything)
