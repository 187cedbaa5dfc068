"""Tests of the line rule (``baselines/line.py``) and of the lower bound it is measured against.

* :func:`~baselines.line.peel_bound`: 0 on a path, at least ``excess_degree``, and lowered by at
  most one by any legal operation of the four kinds (so it bounds the operations any sequence
  needs to reach a path).
* :class:`~baselines.line.LinePolicy` on small and structured trees: it reaches the path, every
  action it returns is unmasked (the env is built with ``illegal_action="raise"`` and every
  action is also checked against its mask here), every commit is a transfer by a branching robot
  (so the excess never grows), exactly ``excess_degree`` commits land on a leaf, and the total
  meets the bound where the rule's argument says it must.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import spider_of, tree_and_legal_operation, trees

from baselines.line import LinePolicy, peel_bound
from swarm_env.topology.bounds import excess_degree
from swarm_env.topology.operations import LeafTransfer, SuperLeafTransfer
from swarm_env.topology.prufer import tree_from_prufer
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env


def _run(tree: Tree | str, n: int, seed: int, max_steps: int = 400):
    """Run the rule to the end from ``tree``; return (initial tree, final tree, commits)."""
    env = parallel_env(
        n_robots=n,
        objective="lambda2",
        target="min",
        lambda2_tol=1e-9,
        initial_tree=tree,
        illegal_action="raise",
        max_steps=max_steps,
    )
    policy = LinePolicy.for_env(env)
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    start = env.tree
    commits = []
    terminated = False
    while env.agents:
        actions = policy.act(obs)
        for agent, a in actions.items():
            assert obs[agent]["action_mask"][a] == 1, f"{agent} returned masked action {a}"
        t = env.tree
        obs, _, term, _, _ = env.step(actions)
        for op in env.last_commits:
            commits.append((op, t))
            t = op.apply(t)
        terminated = any(term.values())
    env.close()
    assert terminated or start.n <= 2 or int(start.degrees().max()) <= 2
    return start, env.tree, commits


def _counts(commits) -> tuple[int, int]:
    """(commits onto a leaf, other commits), checking each is a transfer from degree >= 3."""
    onto_leaf = other = 0
    for op, t in commits:
        assert isinstance(op, LeafTransfer | SuperLeafTransfer)
        assert t.degree(op.j) >= 3
        if t.degree(op.k) == 1:
            onto_leaf += 1
        else:
            other += 1
    return onto_leaf, other


def _is_path(t: Tree) -> bool:
    return t.n <= 2 or int(t.degrees().max()) <= 2


def _caterpillar(spine: int, hairs: list[int]) -> Tree:
    """A spine ``0 .. spine-1`` with ``hairs[i]`` leaves on spine robot ``i``."""
    edges = [(i, i + 1) for i in range(spine - 1)]
    nxt = spine
    for i, h in enumerate(hairs):
        for _ in range(h):
            edges.append((i, nxt))
            nxt += 1
    return Tree(nxt, edges)


# ---------------------------------------------------------------------------- the bound
def test_peel_bound_on_known_trees():
    assert peel_bound(Tree.path(2)) == 0 and peel_bound(Tree.path(9)) == 0
    assert peel_bound(Tree.star(9)) == 6 == excess_degree(Tree.star(9))
    # Three bare legs of 5: the centre's one unit of excess needs a leaf, five hops away.
    assert excess_degree(spider_of(3, 5)) == 1 and peel_bound(spider_of(3, 5)) == 5
    # A caterpillar's internal robots form a path: the bound is the excess.
    cat = _caterpillar(6, [2, 0, 3, 1, 0, 2])
    assert peel_bound(cat) == excess_degree(cat) > 0


@settings(max_examples=200, deadline=None)
@given(t=trees(min_n=2, max_n=40))
def test_peel_bound_is_at_least_the_excess(t):
    assert peel_bound(t) >= excess_degree(t)
    assert (peel_bound(t) == 0) == _is_path(t)


@settings(max_examples=300, deadline=None)
@given(data=tree_and_legal_operation(min_n=3, max_n=30))
def test_every_operation_lowers_the_peel_bound_by_at_most_one(data):
    tree, op = data
    assert peel_bound(op.apply(tree)) >= peel_bound(tree) - 1


# ---------------------------------------------------------------------------- the rule
@pytest.mark.parametrize(("n", "tree"), [(2, "random"), (3, "random"), (3, "star"), (8, "path")])
def test_nothing_to_do_on_a_path(n, tree):
    start, end, commits = _run(tree, n, seed=0)
    assert _is_path(start) and end == start and not commits


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_four_robots(seed):
    start, end, commits = _run("random", 4, seed=seed)
    assert _is_path(end)
    assert len(commits) == excess_degree(start)  # 1 from the 4-star (its centre has leaves), else 0


@pytest.mark.parametrize("n", [5, 9, 14])
def test_a_star_takes_exactly_the_excess(n):
    # The centre always has leaves and no non-leaf neighbour but the ones it made: every commit
    # lands on a leaf.
    _, end, commits = _run("star", n, seed=1)
    assert _is_path(end) and _counts(commits) == (n - 3, 0)


@pytest.mark.parametrize("hairs", [[2, 0, 3, 1, 0, 2], [4, 4], [1, 3, 1, 3, 1]])
def test_a_caterpillar_takes_exactly_the_excess(hairs):
    # Every branching robot has leaves and at most two non-leaf neighbours: transfers onto its
    # leaves suffice, and the rule moves non-leaf branches first, so the spine stays a path.
    tree = _caterpillar(len(hairs), hairs)
    _, end, commits = _run(tree, tree.n, seed=3)
    assert _is_path(end) and _counts(commits) == (excess_degree(tree), 0)


@pytest.mark.parametrize(("legs", "length", "seed"), [(3, 3, 0), (3, 5, 1), (4, 2, 2)])
def test_a_spider_meets_the_peel_bound(legs, length, seed):
    # The centre has no leaf and no neighbour with a spare leaf: the excess walks down one leg
    # without backtracking (length - 1 pushes per unit) and lands on its leaf.
    tree = spider_of(legs, length)
    _, end, commits = _run(tree, tree.n, seed=seed)
    onto_leaf, pushes = _counts(commits)
    assert _is_path(end) and onto_leaf == excess_degree(tree)
    if legs == 3:
        assert onto_leaf + pushes == peel_bound(tree) == length


def test_a_spider_with_tufted_legs_exports_to_the_spare_leaves():
    # Centre 0 with three legs 0-i-(two leaves): each leg robot has a spare leaf, so the centre
    # hands one branch to a leg (one push) and the rest lands on leaves: exactly the peel bound.
    edges = [(0, 1), (0, 2), (0, 3), (1, 4), (1, 5), (2, 6), (2, 7), (3, 8), (3, 9)]
    tree = Tree(10, edges)
    _, end, commits = _run(tree, 10, seed=4)
    assert _is_path(end) and len(commits) == peel_bound(tree)


@settings(max_examples=12, deadline=None)
@given(
    seq=st.integers(6, 13).flatmap(
        lambda n: st.lists(st.integers(0, n - 1), min_size=n - 2, max_size=n - 2)
    ),
    seed=st.integers(0, 2**16),
)
def test_uniform_labelled_trees(seq, seed):
    tree = tree_from_prufer(seq)
    start, end, commits = _run(tree, tree.n, seed=seed)
    onto_leaf, pushes = _counts(commits)
    assert _is_path(end)
    assert onto_leaf == excess_degree(start)  # the excess falls by one exactly at these
    assert onto_leaf + pushes >= peel_bound(start)
    # Each push moves one unit of excess one hop along a non-backtracking walk, which reaches a
    # leaf within a diameter of hops: at most excess * (N - 3) pushes.
    assert pushes <= excess_degree(start) * (tree.n - 3)


def test_the_rule_is_deterministic_given_the_seed():
    runs = [_run("random", 12, seed=7)[2] for _ in range(2)]
    assert [op for op, _ in runs[0]] == [op for op, _ in runs[1]]
    assert np.all([isinstance(op, LeafTransfer | SuperLeafTransfer) for op, _ in runs[0]])
