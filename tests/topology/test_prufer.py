"""Tests of Prüfer encoding/decoding (swarm_env.topology.prufer) against networkx and Cayley."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import decode_prufer, trees

from swarm_env.topology.prufer import prufer_sequence, tree_from_prufer
from swarm_env.topology.tree import Tree

SETTINGS = settings(max_examples=80, deadline=None)


@st.composite
def prufer_sequences(draw: st.DrawFn, max_n: int = 200) -> list[int]:
    n = draw(st.integers(2, max_n))
    return draw(st.lists(st.integers(0, n - 1), min_size=n - 2, max_size=n - 2))


# ---------------------------------------------------------------------------- encode
@SETTINGS
@given(trees(min_n=2, max_n=200))
def test_encode_matches_networkx(t: Tree) -> None:
    seq = prufer_sequence(t)
    assert seq == nx.to_prufer_sequence(t.to_networkx())
    assert len(seq) == t.n - 2
    assert all(type(x) is int for x in seq)


@SETTINGS
@given(trees(min_n=2, max_n=200))
def test_encode_then_decode_round_trips(t: Tree) -> None:
    assert tree_from_prufer(prufer_sequence(t)) == t
    assert tree_from_prufer(prufer_sequence(t), n=t.n) == t


def test_two_nodes_have_the_empty_sequence() -> None:
    assert prufer_sequence(Tree(2, [(0, 1)])) == []
    assert tree_from_prufer([]) == Tree(2, [(1, 0)])


@pytest.mark.parametrize("n", [3, 10, 2000])
def test_closed_forms_for_path_and_star(n: int) -> None:
    # Path 0-1-...: leaf i is removed at step i and hangs off i + 1.
    assert prufer_sequence(Tree.path(n)) == list(range(1, n - 1))
    for center in (0, n // 2, n - 1):
        assert prufer_sequence(Tree.star(n, center)) == [center] * (n - 2)
        assert tree_from_prufer([center] * (n - 2)) == Tree.star(n, center)
    assert tree_from_prufer(list(range(1, n - 1))) == Tree.path(n)


def test_encode_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match=r"n >= 2 .* n = 1"):
        prufer_sequence(Tree(1, []))
    with pytest.raises(TypeError, match="expects a Tree"):
        prufer_sequence(nx.path_graph(4))  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- decode
@SETTINGS
@given(prufer_sequences())
def test_decode_matches_networkx_and_independent_decoder(seq: list[int]) -> None:
    t = tree_from_prufer(seq)
    n = len(seq) + 2
    assert t.n == n
    assert t == Tree.from_networkx(nx.from_prufer_sequence(seq))
    assert t == Tree(n, decode_prufer(seq, n))
    assert prufer_sequence(t) == seq


def test_decode_accepts_numpy_integers() -> None:
    seq = np.array([3, 3, 0, 5], dtype=np.int64)
    assert tree_from_prufer(seq) == tree_from_prufer([3, 3, 0, 5])
    assert tree_from_prufer([np.int32(1)], n=np.int64(3)) == Tree.path(3)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7])
def test_cayley_bijection_exhaustively(n: int) -> None:
    # Every sequence gives a distinct tree (n^(n-2) of them, Cayley) and encodes back to itself.
    decoded = {}
    for seq in itertools.product(range(n), repeat=n - 2):
        t = tree_from_prufer(seq)
        assert prufer_sequence(t) == list(seq)
        decoded[t] = seq
    assert len(decoded) == n ** (n - 2)


@pytest.mark.parametrize(
    ("seq", "kwargs", "match"),
    [
        ([0, 4], {}, r"position 1 is 4, outside 0\.\.3"),
        ([-1], {}, r"position 0 is -1, outside 0\.\.2"),
        ([2, 1.5], {}, r"position 1 is not an integer: 1\.5"),
        (["a"], {}, r"position 0 is not an integer"),
        ([True], {}, r"position 0 is a bool"),
        ([0, 1], {"n": 5}, r"length 2 encodes a tree on 4 nodes, not n = 5"),
        ([], {"n": 1}, r"length 0 encodes a tree on 2 nodes, not n = 1"),
    ],
)
def test_decode_rejects_bad_input(seq: list[object], kwargs: dict[str, int], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        tree_from_prufer(seq, **kwargs)  # type: ignore[arg-type]
