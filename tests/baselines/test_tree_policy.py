"""Tests of the decentralised tree executor ``baselines.tree.TreePolicy``.

Every episode runs in the real env (physics, locks, aborts); it must end on exactly the target
tree, with every action the policy returns unmasked and no link loss (the env raises on one).
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from strategies import decode_prufer

from baselines.planner import PlannerPolicy
from baselines.tree import (
    BeaconChannel,
    TargetRouting,
    TreePolicy,
    centre,
    match_all,
    match_slots,
)
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env


def random_tree(n: int, rng: np.random.Generator) -> Tree:
    if n <= 2:
        return Tree.path(n)
    return Tree(n, decode_prufer(rng.integers(0, n, size=n - 2).tolist(), n))


def run(policy_of, n: int, seed: int, goal: Tree, initial: Tree | None = None, cap: int = 600):
    """Run to the target; return (reached, steps, committed ops, masked actions)."""
    env = parallel_env(
        n_robots=n, objective="coverage", target="max", max_steps=cap, illegal_action="raise"
    )
    obs, _ = env.reset(seed=seed, options=None if initial is None else {"initial_tree": initial})
    policy = policy_of(env, goal)
    policy.reset(seed)
    ops = masked = 0
    for step in range(cap):
        if env.tree == goal and not env.pending:
            return True, step, ops, masked
        actions = policy.act(obs)
        masked += sum(1 for a, x in actions.items() if not obs[a]["action_mask"][x])
        obs, *_ = env.step(actions)
        ops += len(env.last_commits)
    return env.tree == goal and not env.pending, cap, ops, masked


def tree_policy(env, goal):
    return TreePolicy.for_env(env, target=goal)


# ---------------------------------------------------------------------------- reaching the target
@pytest.mark.parametrize("n", range(2, 11))
def test_reaches_random_targets_from_disk_graph_trees(n: int) -> None:
    rng = np.random.default_rng(n)
    for seed in range(3):
        goal = random_tree(n, rng)
        ok, steps, _ops, masked = run(tree_policy, n, 100 * n + seed, goal)
        assert ok, f"n={n} seed={seed}: target not reached in {steps} steps"
        assert masked == 0


@pytest.mark.parametrize("n", [3, 5, 8, 10])
def test_reaches_random_targets_from_uniform_trees(n: int) -> None:
    rng = np.random.default_rng(1000 + n)
    for seed in range(3):
        goal, initial = random_tree(n, rng), random_tree(n, rng)
        ok, steps, _ops, masked = run(tree_policy, n, seed, goal, initial)
        assert ok, f"n={n} seed={seed}: target not reached in {steps} steps"
        assert masked == 0


@pytest.mark.parametrize("n", [4, 7, 10])
@pytest.mark.parametrize("shape", ["path", "star", "star_at_leaf"])
def test_degenerate_targets(n: int, shape: str) -> None:
    goal = {
        "path": Tree.path(n),
        "star": Tree.star(n),
        "star_at_leaf": Tree.star(n, center=n - 1),
    }[shape]
    for seed in range(2):
        ok, steps, _ops, masked = run(tree_policy, n, seed, goal)
        assert ok, f"{shape} n={n} seed={seed}: not reached in {steps} steps"
        assert masked == 0


@pytest.mark.parametrize("n", [2, 6, 10])
def test_target_equal_to_initial_needs_no_operation(n: int) -> None:
    initial = random_tree(n, np.random.default_rng(n))
    for policy_of in (tree_policy, lambda env, goal: PlannerPolicy(env, goal)):
        ok, steps, ops, masked = run(policy_of, n, 3, initial, initial)
        assert ok and steps == 0 and ops == 0 and masked == 0


def test_policy_stays_idle_on_the_target() -> None:
    n = 8
    goal = random_tree(n, np.random.default_rng(5))
    env = parallel_env(n_robots=n, objective="coverage", target="max", max_steps=50)
    obs, _ = env.reset(seed=1, options={"initial_tree": goal})
    policy = TreePolicy.for_env(env, target=goal)
    policy.reset(1)
    for _ in range(20):
        actions = policy.act(obs)
        assert all(a == 0 for a in actions.values())
        obs, *_ = env.step(actions)
    assert env.tree == goal


def test_ops_against_the_planner_on_small_pairs() -> None:
    # Both reach the same target; the executor's extra operations are its price for locality
    # (it routes robots hop by hop through the settled part), bounded here to catch regressions.
    rng = np.random.default_rng(77)
    for n in (6, 9):
        goal = random_tree(n, rng)
        ok_t, _, ops_t, _ = run(tree_policy, n, 11, goal)
        ok_p, _, ops_p, _ = run(lambda env, g: PlannerPolicy(env, g), n, 11, goal)
        assert ok_t and ok_p
        assert ops_t <= 4 * max(ops_p, n)


# ---------------------------------------------------------------------------- the pieces
def test_beacon_channel_reads_only_positions_and_range() -> None:
    # A stand-in with nothing but positions and R_range: the channel cannot see a tree.
    p = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 3.0]])
    stub = types.SimpleNamespace(positions=p, config=types.SimpleNamespace(R_range=2.0))
    rel, heard = BeaconChannel(stub).heard()
    np.testing.assert_allclose(rel[0, 1], [0.5, 0.0])
    assert heard.tolist() == [[False, True, False], [True, False, False], [False, False, False]]


def test_match_slots_by_relative_position() -> None:
    rel_heard = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, -0.5], [0.5, 1e-6]])
    heard = np.array([False, True, True, True])
    present = np.array([True, True, False])
    rel_obs = np.array([[0.0, -0.5], [0.5, 0.0], [0.0, 0.0]], dtype=np.float32).astype(float)
    # Slot 1 lies within tolerance of two beacons (1 and 3): ambiguous, left unlabelled.
    assert match_slots(present, rel_obs, rel_heard, heard).tolist() == [2, -1, -1]
    heard[3] = False
    assert match_slots(present, rel_obs, rel_heard, heard).tolist() == [2, 1, -1]


def match_oracle(present, rel_obs, rel_heard, heard) -> list[int]:
    """match_slots, slot by slot and beacon by beacon: the one beacon within tolerance."""
    out = []
    for k in range(len(present)):
        senders = [
            j
            for j in range(len(heard))
            if present[k]
            and heard[j]
            and max(abs(rel_heard[j][0] - rel_obs[k][0]), abs(rel_heard[j][1] - rel_obs[k][1]))
            <= 1e-5
        ]
        out.append(senders[0] if len(senders) == 1 else -1)
    return out


@pytest.mark.parametrize("M", [1, 6, 130])
def test_match_all_is_the_per_slot_oracle_for_every_robot(M: int) -> None:
    rng = np.random.default_rng(9 + M)
    K, N = 4, 7
    rel_heard = rng.uniform(-1, 1, (M, N, 2)).round(1)  # coarse: ties and near-ties happen
    heard = rng.random((M, N)) < 0.7
    present = rng.random((M, K)) < 0.8
    rel_obs = rel_heard[:, rng.integers(0, N, K), :] + rng.choice([0.0, 1e-6, 0.1], (M, K, 2))
    got = match_all(present, rel_obs, rel_heard, heard)
    assert got.shape == (M, K) and got.dtype == np.int64
    labelled = ambiguous = 0
    for i in range(M):
        want = match_oracle(present[i], rel_obs[i], rel_heard[i], heard[i])
        assert got[i].tolist() == want
        assert match_slots(present[i], rel_obs[i], rel_heard[i], heard[i]).tolist() == want
        labelled += sum(x >= 0 for x in want)
        ambiguous += sum(1 for k in range(K) if present[i, k] and want[k] < 0)
    assert labelled > 0 and (M == 1 or ambiguous > 0)  # both outcomes were exercised


def test_next_hop_follows_the_target_path() -> None:
    rng = np.random.default_rng(3)
    for n in (2, 5, 12):
        tree = random_tree(n, rng)
        for root in range(n):
            r = TargetRouting(tree, root)
            for u in range(n):
                for z in range(n):
                    if u != z:
                        assert r.next_hop(u, z) == tree.path_between(u, z)[1]


def test_centre_minimises_eccentricity() -> None:
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 9, 20):
        tree = random_tree(n, rng) if n > 1 else Tree(1, [])

        def ecc(v: int, tree: Tree = tree) -> int:
            return max(len(tree.path_between(v, w)) - 1 for w in range(tree.n))

        best = min(ecc(v) for v in range(n))
        assert ecc(centre(tree)) == best
        assert centre(tree) == min(v for v in range(n) if ecc(v) == best)


def test_bad_arguments_are_named() -> None:
    env = parallel_env(n_robots=5)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="root"):
        TreePolicy.for_env(env, target=Tree.path(5), root=5)
    with pytest.raises(TypeError, match="target"):
        TreePolicy.for_env(env, target="star")
    with pytest.raises(TypeError, match="target="):
        TreePolicy.for_env(env)
    with pytest.raises(ValueError, match="backoff"):
        TreePolicy.for_env(env, target=Tree.path(5), backoff=-1)
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="stack_hold"):
            TreePolicy.for_env(env, target=Tree.path(5), stack_hold=bad)
    policy = TreePolicy.for_env(env, target=[0, 1, 2])
    assert policy.target == Tree(5, decode_prufer([0, 1, 2], 5))
    with pytest.raises(ValueError, match="robot_9"):
        policy.memory("robot_9")
    with pytest.raises(ValueError, match="not of the form"):
        policy.memory("drone")


# ---------------------------------------------------------------------------- the stack/peel cycle
def test_a_top_does_not_peel_back_a_branch_its_hub_stacked_on_it() -> None:
    # The livelock that ended 5 of 20 uniform-initial pairs at N = 120: a full settled hub u
    # stacks a waiting branch x on a waiting top j (rule S), which frees a slot of u, and j
    # peels x straight back under the "room" clause of rule C, for ever. u's beacon now names
    # what it stacked; j hands such a branch back only once u can route it at once.
    K = 8
    target = Tree(6, [(0, 1), (1, 2), (0, 3), (3, 4), (4, 5)])  # rooted at 0
    policy = TreePolicy(K, target, types.SimpleNamespace(heard=None), root=0)
    labels = np.array([0, 4] + [-1] * (K - 2))  # j = 2 sees the settled root u = 0 and x = 4
    view = types.SimpleNamespace(
        nbr_degree=np.array([3, 2] + [0] * (K - 2)),  # u has room (3 < K); x is a branch
        mask=np.ones(policy.codec.n_actions, bool),
        hidden=0,
        degree=2,
    )
    bits = np.array([True] + [False] * (K - 1))
    attached = np.zeros(K, bool)
    peel_back = policy._transfer(view, 1, 0)  # T(x, j, u)

    def candidates(kin_u: frozenset[int], stacked_u: frozenset[int]) -> list[int]:
        kin = [kin_u] + [frozenset()] * (K - 1)
        stacked = [stacked_u] + [frozenset()] * (K - 1)
        return policy._candidates(view, 2, labels, bits, kin, attached, stacked, False, {})

    assert candidates(frozenset(), frozenset()) == [peel_back]  # a branch, and u has room
    assert candidates(frozenset(), frozenset({4})) == []  # u stacked it: it waits with j
    # Once u can route it (its next hop toward x, robot 3, is settled beside u), it goes back.
    assert candidates(frozenset({3}), frozenset({4})) == [peel_back]


def test_a_stacking_hub_announces_what_it_stacked_and_the_pair_that_cycled_is_reached() -> None:
    # With K = 4 hubs are full early and stack often. On this pair the rule before the stack
    # record cycled until the cap (3000 steps); now it reaches the target (109 steps). Every
    # label a settled robot announces was its neighbour when it stacked it, or has left it.
    n, K, seed = 30, 4, 0
    rng = np.random.default_rng(77)
    goal, initial = random_tree(n, rng), random_tree(n, rng)
    env = parallel_env(
        n_robots=n,
        max_neighbors=K,
        objective="coverage",
        target="max",
        max_steps=3000,
        illegal_action="raise",
    )
    obs, _ = env.reset(seed=seed, options={"initial_tree": initial})
    policy = tree_policy(env, goal)
    policy.reset(seed)
    announced = 0
    for _ in range(3000):
        if env.tree == goal and not env.pending:
            break
        actions = policy.act(obs)
        for agent in obs:
            mem = policy.memory(agent)
            for x, away in mem["stacked"].items():
                assert mem["settled"] and 0 <= x < n and -1 <= away < policy.stack_hold
                assert away >= 0 or x in env.tree.neighbors(mem["label"])  # -1: not left yet
            announced += len(mem["stacked"])
        obs, *_ = env.step(actions)
    assert env.tree == goal and not env.pending
    assert announced > 0  # the episode did stack (else this test shows nothing)
