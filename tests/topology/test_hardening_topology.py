"""Issue 16: every bad-node message of the topology core names the operation or query it came
from (the operation's value, ``Tree.<query>``, or the spectral function)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_env.topology.errors import InvalidNodeError, InvalidOperationError, InvalidTreeError
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.spectral import algebraic_connectivity, tree_laplacian_inertia
from swarm_env.topology.tree import Tree

T3 = Tree.path(3)  # 0 - 1 - 2


@pytest.mark.parametrize(
    ("op", "message"),
    [
        (
            LeafTransfer(0, -1, 2),
            "LeafTransfer(l=0, j=-1, k=2): node out of range: j = -1 is not in 0..2",
        ),
        (
            LeafTransfer(3, 1, 2),
            "LeafTransfer(l=3, j=1, k=2): node out of range: l = 3 is not in 0..2",
        ),
        (Leafization(1, 7), "Leafization(j=1, k=7): node out of range: k = 7 is not in 0..2"),
        (
            SuperLeafization(1, 0, (5,)),
            "SuperLeafization(j=1, k=0, keep=(5,)): node out of range: keep node = 5 is not in "
            "0..2",
        ),
        (
            SuperLeafTransfer(0, 1, -4),
            "SuperLeafTransfer(l=0, j=1, k=-4): node out of range: k = -4 is not in 0..2",
        ),
    ],
)
def test_out_of_range_names_the_operation(op, message: str) -> None:
    for call in (op.check, op.apply, op.involved, op.removed_edges, op.added_edges):
        with pytest.raises(InvalidOperationError, match=f"^{re.escape(message)}$"):
            call(T3)


@given(
    kind=st.sampled_from([Leafization, LeafTransfer, SuperLeafTransfer]),
    nodes=st.lists(st.integers(-5, 8), min_size=3, max_size=3),
)
def test_every_out_of_range_message_starts_with_the_operation(kind, nodes) -> None:
    op = kind(*nodes[: 2 if kind is Leafization else 3])
    try:
        op.check(T3)
    except InvalidOperationError as e:
        assert str(e).startswith(f"{op}: "), str(e)
        if "out of range" in str(e):
            bad = [x for x in nodes[: len(op.__slots__)] if not 0 <= x <= 2]
            assert bad and f"= {bad[0]} is not in 0..2" in str(e)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: Leafization(1.0, 3),
            "Leafization(j=1.0, k=3): j must be an integer node label, got 1.0",
        ),
        (
            lambda: LeafTransfer(0, 1, True),
            "LeafTransfer(l=0, j=1, k=True): k must be an integer node label, got True",
        ),
        (
            lambda: SuperLeafization(1, 0, ("a",)),
            "SuperLeafization(j=1, k=0, keep=('a',)): keep node must be an integer node label, "
            "got 'a'",
        ),
        (
            lambda: SuperLeafization(1, 0, 3),
            "SuperLeafization(j=1, k=0, keep=3): keep must be an iterable of node labels, got 3",
        ),
        (
            lambda: SuperLeafization(1, 0, (2, 2)),
            "SuperLeafization(j=1, k=0, keep=(2, 2)): keep lists node 2 more than once",
        ),
    ],
)
def test_construction_errors_name_the_operation(build, message: str) -> None:
    with pytest.raises(InvalidOperationError, match=f"^{re.escape(message)}$"):
        build()


@pytest.mark.parametrize(
    ("query", "args", "message"),
    [
        ("neighbors", (5,), "Tree.neighbors: node 5 is out of range 0..2"),
        ("degree", (-1,), "Tree.degree: node -1 is out of range 0..2"),
        ("is_leaf", (3,), "Tree.is_leaf: node 3 is out of range 0..2"),
        ("has_edge", (0, 9), "Tree.has_edge: node 9 is out of range 0..2"),
        ("branch", (4, 1), "Tree.branch: root 4 is out of range 0..2"),
        ("branch", (1, -2), "Tree.branch: away_from -2 is out of range 0..2"),
        ("path_between", (0, 3), "Tree.path_between: b 3 is out of range 0..2"),
        ("degree", (1.5,), "Tree.degree: node 1.5 is not an integer node label"),
    ],
)
def test_tree_queries_name_themselves(query: str, args: tuple, message: str) -> None:
    with pytest.raises(InvalidNodeError, match=f"^{re.escape(message)}$"):
        getattr(T3, query)(*args)


def test_star_center_message_names_the_constructor() -> None:
    with pytest.raises(InvalidTreeError, match=r"^Tree\.star: star center 5 is not in 0\.\.4$"):
        Tree.star(5, center=5)


class _BadTree:
    """A tree-like value (the spectral functions' protocol) with a label out of range."""

    n = 3

    def edge_array(self) -> np.ndarray:
        return np.array([[0, 1], [1, 3]])


@pytest.mark.parametrize(
    ("func", "name"),
    [
        (algebraic_connectivity, "algebraic_connectivity"),
        (lambda t: tree_laplacian_inertia(t, 0.5), "tree_laplacian_inertia"),
    ],
)
def test_spectral_out_of_range_names_the_function_and_edge(func, name: str) -> None:
    with pytest.raises(
        ValueError, match=rf"^{name}: node out of range: edge \(1, 3\) has a label not in 0\.\.2$"
    ):
        func(_BadTree())
