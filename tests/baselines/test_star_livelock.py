"""Regression tests of the star rule's livelock (issue 17) and of peeling on small trees.

The livelock: under the winner rules a robot with two internal neighbours leafizes onto a hub
and re-attaches an internal robot ``p`` whose other neighbour is held by the opposite hub. The
link goes taut at ``R_range``, the safety filter (which shrinks both endpoints of a stretching
link alike) zeroes the moves of both, and the operation times out, again and again. Peeling
(only ends of the internal subtree act) never moves a robot with a link outside its operation.
Episodes use ``illegal_action="raise"``, so a masked-out request fails the test.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.base import LocalView
from baselines.star import StarPolicy
from swarm_env.topology.bounds import internal_nodes
from swarm_env.topology.operations import Leafization
from swarm_env.topology.prufer import tree_from_prufer
from swarm_env.topology.shapes import make_shape
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env

H1, A, P, B, H2 = range(5)


def chain_between_hubs(m: int = 25, p_leaves: int = 2) -> tuple[Tree, np.ndarray]:
    """``H1 - a - p - b - H2`` on the x axis, hubs with ``m`` leaves each, ``p`` with
    ``p_leaves``: the chain is nearly taut (2.45 m links), the hubs' leaves point away from it."""
    pos = [(0.0, 0.0), (1.0, 0.0), (3.45, 0.0), (5.9, 0.0), (8.3, 0.0)]
    edges = [(H1, A), (A, P), (P, B), (B, H2)]

    def add(centre: int, r: float, ang: float) -> None:
        cx, cy = pos[centre]
        pos.append((cx + r * np.cos(ang), cy + r * np.sin(ang)))
        edges.append((centre, len(pos) - 1))

    for hub, away in ((H1, np.pi), (H2, 0.0)):
        for r, cnt in ((1.5, min(m, 16)), (2.1, m - min(m, 16))):
            for i in range(cnt):
                add(hub, r, away + (i - (cnt - 1) / 2) * 1.5 * np.pi / cnt)
    for i in range(p_leaves):
        add(P, 1.5, np.pi / 2 + np.pi * i)
    return Tree(len(pos), edges), np.array(pos)


def episode(tree: Tree, positions=None, *, peel=None, seed=0, max_steps=400, watch=None):
    """Run the star rule; return (env, commits, the most aborts of one operation in a row)."""
    env = parallel_env(
        n_robots=tree.n,
        target="max",
        max_steps=max_steps,
        illegal_action="raise",
        initial_tree=tree,
        positions=positions,
    )
    obs, _ = env.reset(seed=seed)
    policy = StarPolicy.for_env(env, peel=peel)
    policy.reset(seed)
    streak: dict = {}
    worst = commits = 0
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
        if watch is not None:
            watch(env)
        commits += len(env.last_commits)
        for op in env.last_commits:
            streak.pop(op, None)
        for op in env.last_aborts:
            streak[op] = streak.get(op, 0) + 1
            worst = max(worst, streak[op])
    return env, commits, worst


def is_star(t: Tree) -> bool:
    return t.n <= 2 or int(t.degrees().max()) == t.n - 1


def test_winner_rules_freeze_a_chain_between_two_hubs():
    # The mechanism, reproduced: L(a, H1) re-attaches p, whose link to b is held by H2 (and
    # L(b, H2) the mirror image). While it is pending, p and b stand still (the safety filter
    # zeroes both ends of the stretching link), with their link at R_range.
    tree, pos = chain_between_hubs()
    frozen = []

    def watch(env):
        x, v, R = env.positions, env.world.velocities, env.config.R_range
        for op, held in ((Leafization(A, H1), B), (Leafization(B, H2), A)):
            if op in env.pending:
                # p is drawn to the hub, its other chain neighbour ``held`` is not: both still.
                still = not np.any(v[P]) and not np.any(v[held])
                frozen.append(still and np.hypot(*(x[P] - x[held])) >= R - 1e-3)

    env, commits, worst = episode(tree, pos, peel=False, watch=watch)
    assert is_star(env.tree) and commits == internal_nodes(tree) - 1
    assert worst >= 3  # the same operation aborted three times or more
    # Frozen, in all, for longer than a whole timeout (op_timeout = 10 s = 20 steps).
    assert sum(frozen) >= env.config.timeout_ticks / env.config.ticks_per_step


def test_peeling_resolves_the_chain_without_repeated_aborts():
    tree, pos = chain_between_hubs()
    env, commits, worst = episode(tree, pos)
    assert is_star(env.tree)
    assert commits == internal_nodes(tree) - 1
    assert worst <= 2


def test_peeling_moves_only_leaves():
    # The livelock needs a moved robot with a link outside its operation; peeling never has one.
    rng = np.random.default_rng(7)
    n = 40
    tree = tree_from_prufer(rng.integers(0, n, size=n - 2).tolist(), n)
    seen = set()

    def watch(env):
        adj = env.tree.adjacency  # a pending operation's links are locked, as at acceptance
        for op in env.pending:
            if op not in seen:
                seen.add(op)
                assert isinstance(op, Leafization)
                moved = [m for m in adj[op.j] if m != op.k]
                assert moved and all(adj[m] == (op.j,) for m in moved), op

    env, commits, worst = episode(tree, max_steps=1200, watch=watch)
    assert seen and is_star(env.tree)
    assert commits == internal_nodes(tree) - 1 and worst <= 2


@pytest.mark.parametrize(
    "tree",
    [
        Tree.path(2),
        Tree.path(3),
        Tree.path(4),
        Tree.path(12),
        Tree.star(9),
        make_shape("spider", 13),
        make_shape("caterpillar", 14),
        make_shape("broom", 12),
    ],
    ids=["n2", "n3", "path4", "path12", "star9", "spider13", "caterpillar14", "broom12"],
)
def test_peeling_on_small_and_degenerate_trees(tree):
    env, commits, worst = episode(tree, max_steps=600)
    assert is_star(env.tree)
    assert commits == max(internal_nodes(tree) - 1, 0)
    assert worst <= 2


def _last_edge_view(deg_j: int, deg_k: int, rel_k: tuple[float, float], K: int = 8) -> LocalView:
    """Robot j on the last internal edge: k in slot 0, j's other neighbours leaves, and k
    listing only leaves besides j."""
    present = np.zeros(K, bool)
    present[: min(deg_j, K)] = True
    nbr_degree = np.where(present, 1, 0)
    nbr_degree[0] = deg_k
    rel = np.zeros((K, 2))
    rel[0] = rel_k
    for s in range(1, min(deg_j, K)):
        rel[s] = (0.6 * np.cos(s), 0.6 * np.sin(s))
    hop2_present = np.zeros((K, K - 1), bool)
    hop2_present[0, : min(deg_k - 1, K - 1)] = True
    hop2_degree = np.where(hop2_present, 1, 0)
    return LocalView(
        degree=deg_j,
        locked=False,
        hidden=max(deg_j - K, 0),
        present=present,
        rel=rel,
        nbr_degree=nbr_degree,
        nbr_locked=np.zeros(K, bool),
        hop2_present=hop2_present,
        hop2_rel=np.zeros((K, K - 1, 2)),
        hop2_degree=hop2_degree,
        hop2_locked=np.zeros((K, K - 1), bool),
        mask=np.ones(1, np.int8),
    )


def test_last_edge_roles_swap_after_every_two_aborts():
    small = _last_edge_view(4, 9, (0.3, 0.0))  # j of degree 4 beside k of degree 9: k beats j
    big = _last_edge_view(9, 4, (-0.3, 0.0))  # the same edge seen from k
    policy = StarPolicy(8)
    assert policy.last_edge(small) == 0 and policy.last_edge(big) == 0
    for aborts in range(8):
        swapped = (aborts // 2) % 2 == 1
        j_asks = policy.choose(small, aborts) == 0
        k_asks = policy.choose(big, aborts) == 0
        assert j_asks != k_asks  # exactly one end requests, whatever the count
        assert j_asks == (not swapped)


def test_peel_needs_internal_first_slots():
    with pytest.raises(ValueError, match="peel=True needs slot_visibility='internal_first'"):
        StarPolicy(8, slot_visibility="nearest", peel=True)
    with pytest.raises(ValueError, match="peel must be"):
        StarPolicy(8, peel=1)
    assert StarPolicy(8).peel and not StarPolicy(8, slot_visibility="nearest").peel
