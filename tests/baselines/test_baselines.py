"""Tests of the baseline policies (``baselines/``): protocol, locality, legality, and that each
rule reaches its topology -- including degenerate swarms -- with the operation counts its
docstring claims. Episodes use ``illegal_action="raise"``, so a masked-out request fails the test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import spider_of, tree_and_legal_operation, trees

from baselines.base import DecentralisedPolicy, LocalView, Policy
from baselines.line import LinePolicy
from baselines.planner import PlannerPolicy, decompose, detour, resolve_target, to_action
from baselines.simple import NoOpPolicy, RandomPolicy
from baselines.star import StarPolicy, beats
from swarm_env.registry import paper_distances
from swarm_env.topology.bounds import excess_degree, internal_nodes
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.prufer import prufer_sequence, tree_from_prufer
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env

DECENTRALISED = (StarPolicy, LinePolicy, RandomPolicy, NoOpPolicy)


def make_env(n: int, target: str = "max", **kw):
    kw.setdefault("max_steps", 600)
    return parallel_env(n_robots=n, target=target, illegal_action="raise", **kw)


def run(env, policy, seed: int, options=None, cap: int | None = None):
    """Run to the env's end; return (terminated, the commits of every step with the tree before)."""
    obs, _ = env.reset(seed=seed, options=options)
    policy.reset(seed)
    history = []
    terminated = False
    steps = 0
    while env.agents and (cap is None or steps < cap):
        before = env.tree
        obs, _, term, _, _ = env.step(policy.act(obs))
        history.append((before, env.last_commits))
        terminated = any(term.values())
        steps += 1
    return terminated, history


def replay(history):
    """Each committed operation with the tree it was applied to, in commit order."""
    out = []
    for before, commits in history:
        t = before
        for op in commits:
            out.append((op, t))
            t = op.apply(t)
    return out


def is_star(t: Tree) -> bool:
    return t.n <= 2 or int(t.degrees().max()) == t.n - 1


def is_path(t: Tree) -> bool:
    return t.n <= 2 or int(t.degrees().max()) <= 2


# ---------------------------------------------------------------------------- protocol
@pytest.mark.parametrize("cls", DECENTRALISED)
def test_decentralised_policies_follow_the_protocol(cls):
    env = make_env(6)
    policy = cls.for_env(env)
    assert isinstance(policy, Policy) and isinstance(policy, DecentralisedPolicy)
    assert policy.centralised is False and policy.name == cls.name
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    actions = policy.act(obs)
    assert set(actions) == set(obs)
    for a, act in actions.items():
        assert isinstance(act, int) and obs[a]["action_mask"][act] == 1


def test_planner_is_labelled_centralised():
    env = make_env(6)
    policy = PlannerPolicy(env, "path")
    assert isinstance(policy, Policy) and policy.centralised is True and policy.name == "planner"


def test_constructor_arguments_are_validated():
    env = make_env(5)
    with pytest.raises(ValueError, match="probe_after"):
        StarPolicy.for_env(env, probe_after=0)
    with pytest.raises(ValueError, match="max_neighbors"):
        StarPolicy(max_neighbors=4, layout=env.layout)
    with pytest.raises(TypeError, match="ObservationLayout"):
        LinePolicy(max_neighbors=env.K, layout="layout")
    with pytest.raises(ValueError, match="window"):
        PlannerPolicy(env, "star", window=0)
    with pytest.raises(ValueError, match="target"):
        PlannerPolicy(env, "ring")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="7 nodes"):
        resolve_target(Tree.path(7), env.tree)
    with pytest.raises(TypeError, match="target"):
        resolve_target(3.5, env.tree)


def test_local_view_decodes_by_name_and_rejects_bad_input():
    env = make_env(7, initial_tree="star")
    obs, _ = env.reset(seed=1)
    policy = StarPolicy.for_env(env)
    centre = int(np.argmax(env.tree.degrees()))
    v = policy.view(obs[f"robot_{centre}"])
    assert isinstance(v, LocalView)
    assert v.degree == 6 and v.hidden == 0 and not v.locked
    assert int(v.present.sum()) == 6 and set(v.nbr_degree[v.present].tolist()) == {1}
    slots = env.slots[centre]
    rel = env.positions[slots[:6]] - env.positions[centre]
    np.testing.assert_allclose(v.rel[:6], rel / env.config.R_range, rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        policy.view({"observation": np.zeros(3, np.float32), "action_mask": v.mask})
    with pytest.raises(TypeError, match="observation"):
        policy.view(np.zeros(3))


@pytest.mark.parametrize("encoding", ["linear", "saturating", "relative"])
def test_batched_decoding_equals_decoding_each_robot_alone(encoding):
    # act() decodes every robot in one batch; each view must be the one decode() gives alone,
    # field by field (the batch shares array work only).
    env = make_env(40, degree_encoding=encoding, max_neighbors=4)
    obs, _ = env.reset(seed=5)
    star = StarPolicy.for_env(env)
    star.reset(5)
    for _ in range(3):  # some robots locked in operations
        obs, *_ = env.step(star.act(obs))
    agents = list(obs)
    batch = LocalView.decode_many([obs[a] for a in agents], env.layout)
    assert len(batch) == len(agents) and LocalView.decode_many([], env.layout) == []
    for a, v in zip(agents, batch, strict=True):
        alone = LocalView.decode(obs[a], env.layout)
        for f in LocalView.__slots__:
            x, y = getattr(v, f), getattr(alone, f)
            assert type(x) is type(y), f
            np.testing.assert_array_equal(x, y, err_msg=f)
    assert max(v.degree for v in batch) > 4  # hidden neighbours are in the sample
    assert any(v.locked for v in batch) and not all(v.locked for v in batch)
    d, hidden, nbr, hop2 = env.layout.degrees(np.stack([obs[a]["observation"] for a in agents]))
    assert d.tolist() == [v.degree for v in batch] and hidden.tolist() == [v.hidden for v in batch]
    np.testing.assert_array_equal(hop2, np.stack([v.hop2_degree for v in batch]))
    bad = [obs[agents[0]], {"observation": np.zeros(3, np.float32), "action_mask": batch[0].mask}]
    with pytest.raises(ValueError, match=r"shape .*observation 1"):
        LocalView.decode_many(bad, env.layout)
    with pytest.raises(TypeError, match="observation 0"):
        LocalView.decode_many([np.zeros(3)], env.layout)


def test_act_decodes_in_a_batch_and_acts_as_robot_by_robot():
    env = make_env(30)
    obs, _ = env.reset(seed=2)
    batched, single = LinePolicy.for_env(env), LinePolicy.for_env(env)
    batched.reset(2)
    single.reset(2)
    for _ in range(25):
        a = batched.act(obs)
        b = {x: single.act_one(o, single.memory(x)) for x, o in obs.items()}  # raw dicts
        assert a == b
        obs, *_ = env.step(a)


# ---------------------------------------------------------------------------- locality
class _Spy(StarPolicy):
    """Records exactly what each act_one call receives."""

    def reset(self, seed=None):
        super().reset(seed)
        self.seen = []

    def act_one(self, observation, memory):
        self.seen.append((observation, memory))
        return super().act_one(observation, memory)


def test_act_one_receives_only_its_own_observation_and_memory():
    env = make_env(9)
    obs, _ = env.reset(seed=3)
    spy = _Spy.for_env(env)
    spy.reset(3)
    spy.act(obs)
    assert len(spy.seen) == len(obs)
    for (o, mem), agent in zip(spy.seen, obs, strict=True):
        # The observation arrives wrapped with its batch-decoded view; it reads as the robot's
        # own dict, array for array, and its view is the one decoded from that dict alone.
        assert set(o) == set(obs[agent]) and all(o[k] is obs[agent][k] for k in obs[agent])
        assert spy.view(o).degree == LocalView.decode(obs[agent], env.layout).degree
        assert mem is spy.memory(agent)
    assert len({id(m) for _, m in spy.seen}) == len(obs)


@pytest.mark.parametrize("cls", (StarPolicy, LinePolicy, RandomPolicy))
def test_a_robots_action_depends_on_its_own_observations_only(cls):
    """Run a swarm; a twin policy that sees only robot_0's observations (each step) and others'
    observations scrambled must choose robot_0's actions identically."""
    env = make_env(12, target="max" if cls is StarPolicy else "min")
    obs, _ = env.reset(seed=5)
    policy, twin = cls.for_env(env), cls.for_env(env)
    policy.reset(5)
    twin.reset(5)
    rng = np.random.default_rng(0)
    for _ in range(12):
        if not env.agents:
            break
        actions = policy.act(obs)
        scrambled = {
            a: {"observation": rng.permutation(o["observation"]), "action_mask": o["action_mask"]}
            for a, o in obs.items()
            if a != "robot_0"
        }
        alone = twin.act({"robot_0": obs["robot_0"]})
        twin.act(scrambled)  # others' robots act on garbage; robot_0's memory must not notice
        assert alone["robot_0"] == actions["robot_0"]
        obs, *_ = env.step(actions)


def test_act_does_not_depend_on_the_order_of_agents():
    env = make_env(10)
    obs, _ = env.reset(seed=2)
    a, b = RandomPolicy.for_env(env), RandomPolicy.for_env(env)
    a.reset(11)
    b.reset(11)
    forward = a.act(obs)
    backward = b.act(dict(reversed(list(obs.items()))))
    assert forward == backward


# ---------------------------------------------------------------------------- simple
def test_random_policy_is_seeded_and_legal():
    env = make_env(10, objective="coverage", max_steps=30)
    first, _ = run(env, RandomPolicy.for_env(env), seed=4)
    t1 = env.tree
    run(env, RandomPolicy.for_env(env), seed=4)
    assert env.tree == t1  # same seed, same episode (illegal requests would have raised)
    policy = RandomPolicy.for_env(env)
    obs, _ = env.reset(seed=4)
    policy.reset(1)
    x = policy.act(obs)
    policy.reset(2)
    y = policy.act(obs)
    assert x != y


def test_noop_policy_keeps_the_initial_tree():
    env = make_env(8, objective="coverage", max_steps=20)
    obs, _ = env.reset(seed=6)
    t0 = env.tree
    policy = NoOpPolicy.for_env(env)
    policy.reset()
    while env.agents:
        actions = policy.act(obs)
        assert set(actions.values()) == {0}
        obs, *_ = env.step(actions)
    assert env.tree == t0


# ---------------------------------------------------------------------------- star
def test_beats_is_antisymmetric_and_a_total_order_on_keys():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        pj = rng.normal(size=2) * 3
        pk = pj + np.round(rng.normal(size=2), int(rng.integers(0, 3)))
        if np.array_equal(pj, pk):
            continue
        dj, dk = (int(x) for x in rng.integers(1, 4, size=2))
        # As observed: float32 of (p_other - p_self) / R_range.
        rel_jk = ((pk - pj) / 2.5).astype(np.float32)
        rel_kj = ((pj - pk) / 2.5).astype(np.float32)
        a, b = beats(dk, rel_jk, dj), beats(dj, rel_kj, dk)
        assert a != b
        assert a == ((dk, pk[0], pk[1]) > (dj, pj[0], pj[1]))


def test_neighbours_agree_on_who_wins_in_real_observations():
    env = make_env(30, initial_tree="random")
    obs, _ = env.reset(seed=8)
    policy = StarPolicy.for_env(env)
    slots = env.slots
    for j, k in env.tree.edges():
        sj, sk = list(slots[j]).index(k), list(slots[k]).index(j)
        vj, vk = policy.view(obs[f"robot_{j}"]), policy.view(obs[f"robot_{k}"])
        assert beats(int(vj.nbr_degree[sj]), vj.rel[sj], vj.degree) != beats(
            int(vk.nbr_degree[sk]), vk.rel[sk], vk.degree
        )


def _star_counts(history):
    """(leafizations onto internal robots, relocations onto leaves), checking every commit is L."""
    useful = relocations = 0
    for op, t in replay(history):
        assert isinstance(op, Leafization)
        if t.degree(op.k) == 1:
            relocations += 1
        else:
            useful += 1
    return useful, relocations


@pytest.mark.parametrize(
    ("n", "initial"), [(2, "random"), (3, "random"), (3, "path"), (6, "star"), (9, "star")]
)
def test_star_policy_on_degenerate_swarms_does_nothing(n, initial):
    env = make_env(n, initial_tree=initial)
    terminated, history = run(env, StarPolicy.for_env(env), seed=0)
    assert terminated and is_star(env.tree)
    assert not replay(history) and len(history) == 1


@pytest.mark.parametrize("n", [4, 6, 9])
def test_star_policy_from_a_path_uses_exactly_the_lower_bound(n):
    env = make_env(n, initial_tree="path")
    terminated, history = run(env, StarPolicy.for_env(env), seed=1)
    assert terminated and is_star(env.tree)
    assert _star_counts(history) == (n - 3, 0)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(4, 9))
def test_star_commits_equal_internal_nodes_minus_one_without_hidden_neighbours(seed, n):
    # n <= K + 1: no robot ever has a hidden neighbour, so rule 3 never fires.
    env = make_env(n)
    obs, _ = env.reset(seed=seed)
    bound = internal_nodes(env.tree) - 1
    terminated, history = run(env, StarPolicy.for_env(env), seed=seed)
    assert terminated and is_star(env.tree)
    assert _star_counts(history) == (bound, 0)


@pytest.mark.parametrize(("n", "seed"), [(15, 0), (15, 1), (15, 2), (30, 0), (30, 1)])
def test_star_policy_reaches_a_star_from_random_trees(n, seed):
    env = make_env(n, max_steps=1000)
    env.reset(seed=seed)
    bound = internal_nodes(env.tree) - 1
    terminated, history = run(env, StarPolicy.for_env(env), seed=seed)
    assert terminated and is_star(env.tree)
    useful, relocations = _star_counts(history)
    assert useful == bound  # every non-relocation commit removed one internal robot


@pytest.mark.parametrize(("n", "seed"), [(60, 3), (120, 4)])
def test_star_policy_at_large_n_uses_exactly_the_bound(n, seed):
    # With the internal-first slots (env v1) rules 1-2 alone suffice: no relocation, however
    # crowded the hubs get.
    env = make_env(n, max_steps=2000)
    env.reset(seed=seed)
    bound = internal_nodes(env.tree) - 1
    terminated, history = run(env, StarPolicy.for_env(env), seed=seed)
    assert terminated and is_star(env.tree)
    assert _star_counts(history) == (bound, 0)


@pytest.mark.parametrize(("cls", "target"), [(StarPolicy, "max"), (LinePolicy, "min")])
def test_rules_act_alike_under_every_degree_encoding(cls, target):
    # The rules decode degrees through the env's layout, so the encoding must not change a
    # single action: the same commits, step for step, on a swarm with hubs above K.
    runs = []
    for encoding in ("linear", "saturating", "relative"):
        env = make_env(30, target=target, degree_encoding=encoding)
        terminated, history = run(env, cls.for_env(env), seed=3)
        runs.append((terminated, [commits for _, commits in history], env.positions.copy()))
    assert all(r[0] for r in runs) and any(runs[0][1])
    for other in runs[1:]:
        assert other[1] == runs[0][1]
        np.testing.assert_array_equal(other[2], runs[0][2])


def test_star_policy_waits_rather_than_tugging_a_chain():
    # Path 0-1-...-6; L(5, 6) pending locks 4, 5, 6. Robot 2 leafizing onto 1 would move 3,
    # whose other neighbour 4 is locked: tugged. Onto 3 it would move 1 (neighbour 0 free).
    # A straight path with 2 m links: the moved robot 4 is 4 m from 6, several steps away.
    pos = np.array([(2.0 * i, 0.0) for i in range(7)])
    env = make_env(7, initial_tree="path", positions=pos)
    obs, _ = env.reset(seed=0)
    slot_of = {int(r): k for k, r in enumerate(env.slots[5]) if r < 7}
    act = {a: 0 for a in env.agents}
    act["robot_5"] = env.codec.encode("L", slot_of[6])
    obs, *_ = env.step(act)
    assert env.locked[[4, 5, 6]].all() and env.pending
    policy = StarPolicy.for_env(env)
    v = policy.view(obs["robot_2"])
    slot_of = {int(r): k for k, r in enumerate(env.slots[2]) if r < 7}
    assert policy.tugged(v, slot_of[1]) and not policy.tugged(v, slot_of[3])


def test_star_policy_backoff_is_validated_and_seeded():
    env = make_env(30, max_steps=600)
    with pytest.raises(ValueError, match="backoff"):
        StarPolicy.for_env(env, backoff=-1)
    with pytest.raises(ValueError, match="backoff"):
        StarPolicy.for_env(env, backoff=True)
    runs = []
    for _ in range(2):
        env.reset(seed=5)
        runs.append(run(env, StarPolicy.for_env(env), seed=5)[1])
    assert runs[0] == runs[1]


# ---------------------------------------------------------------------------- line
def _line_counts(history):
    """(transfers onto a leaf, other transfers), checking every commit is LT/SLT from deg >= 3."""
    progress = pushes = 0
    for op, t in replay(history):
        assert isinstance(op, LeafTransfer | SuperLeafTransfer)
        assert t.degree(op.j) >= 3
        if t.degree(op.k) == 1:
            progress += 1
        else:
            pushes += 1
    return progress, pushes


@pytest.mark.parametrize(
    ("n", "initial"), [(2, "random"), (3, "random"), (3, "star"), (5, "path"), (12, "path")]
)
def test_line_policy_on_degenerate_swarms_does_nothing(n, initial):
    env = make_env(n, target="min", initial_tree=initial)
    terminated, history = run(env, LinePolicy.for_env(env), seed=0)
    assert terminated and is_path(env.tree)
    assert not replay(history) and len(history) == 1


@pytest.mark.parametrize("n", [4, 7, 9])
def test_line_policy_from_a_star(n):
    env = make_env(n, target="min", initial_tree="star")
    terminated, history = run(env, LinePolicy.for_env(env), seed=2)
    assert terminated and is_path(env.tree)
    # A star's centre always has leaves: every commit is progress, exactly the lower bound.
    assert _line_counts(history) == (n - 3, 0)


@pytest.mark.parametrize(("n", "seed"), [(15, 0), (15, 1), (15, 2), (30, 0), (30, 1)])
def test_line_policy_reaches_a_path_from_random_trees(n, seed):
    env = make_env(n, target="min", max_steps=1000)
    env.reset(seed=seed)
    bound = excess_degree(env.tree)
    terminated, history = run(env, LinePolicy.for_env(env), seed=seed)
    assert terminated and is_path(env.tree)
    progress, _ = _line_counts(history)
    assert progress == bound  # excess falls by one exactly at each transfer onto a leaf


@pytest.mark.parametrize("seed", [0, 1])
def test_line_policy_walks_a_long_spider_without_backtracking(seed):
    # Three legs of 5: no leaf within two hops of the centre, so the branching must walk down a
    # leg: 4 pushes to the robot beside the leg's leaf, then one transfer onto that leaf.
    env = make_env(16, target="min", initial_tree=spider_of(3, 5))
    terminated, history = run(env, LinePolicy.for_env(env), seed=seed)
    assert terminated and is_path(env.tree)
    assert _line_counts(history) == (1, 4)


class _Forgetful(LinePolicy):
    """LinePolicy without its sender memory."""

    def _update_memory(self, v, memory):
        return None


def test_the_sender_memory_is_what_stops_the_walk_from_cycling():
    env = make_env(16, target="min", initial_tree=spider_of(3, 5), max_steps=150)
    terminated, history = run(env, _Forgetful.for_env(env), seed=0)
    assert not terminated and not is_path(env.tree)
    assert _line_counts(history)[1] > 20


# ---------------------------------------------------------------------------- planner
@settings(max_examples=25, deadline=None)
@given(data=tree_and_legal_operation(min_n=3, max_n=30, kinds=(SuperLeafization,)))
def test_super_leafization_decomposes_into_transfers_with_the_same_result(data):
    tree, op = data
    parts = decompose(op, tree)
    t = tree
    for part in parts:
        assert not (isinstance(part, SuperLeafization) and len(part.keep) != 1)
        t = part.apply(t)
    assert t == op.apply(tree)
    if len(op.keep) >= 2:
        moved = set(tree.neighbors(op.j)) - set(op.keep) - {op.k}
        assert len(parts) == len(moved)
        assert all(isinstance(p, LeafTransfer | SuperLeafTransfer) for p in parts)
        assert {p.l for p in parts} == moved and {(p.j, p.k) for p in parts} == {(op.j, op.k)}
    elif not op.keep:
        assert parts == [Leafization(op.j, op.k)]


@settings(max_examples=25, deadline=None)
@given(data=tree_and_legal_operation(min_n=3, max_n=30))
def test_decompose_keeps_every_operation_and_leaf_moves_become_leaf_transfers(data):
    tree, op = data
    parts = decompose(op, tree)
    t = tree
    for part in parts:
        if isinstance(part, SuperLeafTransfer):
            assert tree.degree(part.l) >= 2
        t = part.apply(t)
    assert t == op.apply(tree)


@st.composite
def hub_operation(draw):
    """(tree, op by the hub 0 of degree > K, K, the hub's K visible neighbours)."""
    K = draw(st.integers(3, 6))
    d = draw(st.integers(K + 1, K + 6))
    extra = draw(st.integers(0, 10))
    edges = [(0, i) for i in range(1, d + 1)]
    edges += [(draw(st.integers(1, i - 1)), i) for i in range(d + 1, d + 1 + extra)]
    tree = Tree(1 + d + extra, edges)
    nb = list(tree.neighbors(0))
    kind = draw(st.sampled_from(["L", "LT", "SL", "SLT"]))
    k = draw(st.sampled_from(nb))
    other = draw(st.sampled_from([x for x in nb if x != k]))
    if kind == "L":
        op = Leafization(0, k)
    elif kind == "SL":
        op = SuperLeafization(0, k, (other,))
    else:
        op = decompose(SuperLeafTransfer(other, 0, k), tree)[0]
    visible = draw(st.permutations(nb))[:K]
    return tree, op, K, visible


@settings(max_examples=60, deadline=None)
@given(data=hub_operation())
def test_detour_reaches_the_same_tree_naming_only_visible_robots(data):
    tree, op, K, visible = data
    rewritten = detour(op, tree, visible, K)
    named = {x for x in (getattr(op, "k", None), getattr(op, "l", None), *getattr(op, "keep", ()))}
    if named - {None} <= set(visible):
        assert rewritten is None  # nothing hidden: nothing to rewrite
        return
    free = set(visible) - named
    fits = len(free) >= 2 and K > min(tree.degree(x) for x in free)
    assert (rewritten is not None) == fits
    if rewritten is None:
        return
    i = rewritten.index(op)
    assert i > 0
    t = tree
    for step, part in enumerate(rewritten):
        if step < i:  # the hub parks robots it sees on a robot it sees
            assert part.j == 0 and {part.l, part.k} <= set(visible) - named
        elif step > i:  # the receiver then has at most K neighbours, so it sees them all
            assert t.degree(part.j) <= K
        t = part.apply(t)
    assert t == op.apply(tree)
    # It parks as many as the receiver's room allows, up to the excess over K.
    w = rewritten[0].k
    assert i == min(tree.degree(0) - K, K - tree.degree(w), len(set(visible) - named) - 1)


def test_planner_reaches_random_targets_with_few_slots():
    rng = np.random.default_rng(1)
    for K, seed in ((3, 0), (3, 1), (4, 2)):
        env = make_env(10, objective="coverage", max_neighbors=K, max_steps=800)
        obs, _ = env.reset(seed=seed)
        seq = rng.integers(0, 10, size=8).tolist()
        policy = PlannerPolicy(env, seq)
        policy.reset()
        while env.agents and not policy.done:
            obs, *_ = env.step(policy.act(obs))
        assert policy.done and env.tree == tree_from_prufer(seq)


def test_to_action_round_trips_through_the_codec():
    env = make_env(10)
    env.reset(seed=3)
    tree, slots, codec = env.tree, env.slots, env.codec
    count = 0
    for j in range(tree.n):
        nb = tree.neighbors(j)
        ops = [Leafization(j, k) for k in nb] if len(nb) > 1 else []
        ops += [decompose(SuperLeafTransfer(l, j, k), tree)[0] for l in nb for k in nb if l != k]
        ops += [SuperLeafization(j, k, (m,)) for k in nb for m in nb if m != k and len(nb) >= 3]
        for op in ops:
            a = to_action(op, slots[j], codec)
            assert a is not None and codec.to_operation(j, a, slots[j], tree.n) == op
            count += 1
    assert count > 20
    with pytest.raises(ValueError, match="decompose"):
        to_action(SuperLeafization(0, 1, (2, 3)), slots[0], codec)


def _planner_episode(n, seed, target, window=16):
    env = make_env(n, objective="coverage", max_steps=800)
    obs, _ = env.reset(seed=seed)
    policy = PlannerPolicy(env, target, window=window)
    policy.reset(seed)
    while env.agents and not policy.done:
        obs, *_ = env.step(policy.act(obs))
    return env, policy


@pytest.mark.parametrize("n", [2, 3, 4, 7, 10, 15])
def test_planner_reaches_random_target_trees(n):
    rng = np.random.default_rng(n)
    for seed in range(2):
        seq = rng.integers(0, n, size=max(n - 2, 0)).tolist()
        env, policy = _planner_episode(n, seed, seq)
        assert policy.done and env.tree == tree_from_prufer(seq)
        assert policy.goal == tree_from_prufer(seq)


@pytest.mark.parametrize("target", ["star", "path"])
def test_planner_reaches_named_targets_and_stays_idle_there(target):
    env, policy = _planner_episode(12, 4, target)
    assert policy.done
    assert is_star(env.tree) if target == "star" else env.tree == Tree.path(12)
    obs, *_ = env.step({a: 0 for a in env.agents})
    assert set(policy.act(obs).values()) == {0}


def test_planner_given_the_current_tree_does_nothing():
    env = make_env(9, objective="coverage")
    obs, _ = env.reset(seed=1)
    policy = PlannerPolicy(env, env.tree)
    policy.reset()
    assert set(policy.act(obs).values()) == {0} and policy.done


def test_planner_runs_independent_operations_in_parallel():
    env, sequential = _planner_episode(15, 7, "star", window=1)
    t_one, tree_one = env.time, env.tree
    env, parallel = _planner_episode(15, 7, "star", window=16)
    assert sequential.done and parallel.done and env.tree == tree_one
    assert env.time < t_one  # disjoint operations shared steps


def test_planner_replans_after_an_abort():
    # Large distances and an op_timeout of one step abort the operations whose robots must
    # travel first; the planner re-plans after each and still gets there.
    env = make_env(10, objective="coverage", op_timeout=0.5, max_steps=1500, **paper_distances(60))
    obs, _ = env.reset(seed=0)
    goal = Tree.star(10, center=3)
    policy = PlannerPolicy(env, goal)
    policy.reset()
    aborted = 0
    while env.agents and not policy.done:
        obs, *_ = env.step(policy.act(obs))
        aborted += len(env.last_aborts)
    assert policy.done and env.tree == goal
    assert aborted > 0 and policy.replans >= 1


@settings(max_examples=10, deadline=None)
@given(tree=trees(min_n=2, max_n=12))
def test_resolve_target_accepts_trees_and_prufer_sequences(tree):
    n = tree.n
    assert resolve_target(tree, Tree.path(n)) == tree
    assert resolve_target(prufer_sequence(tree), Tree.path(n)) == tree
    assert resolve_target("path", tree) == Tree.path(n)
    star = resolve_target("star", tree)
    assert is_star(star) and (n <= 2 or star.degree(int(np.argmax(tree.degrees()))) == n - 1)
