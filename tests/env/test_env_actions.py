"""Action encoding, the vectorised mask against a brute-force topology oracle, illegal actions."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles.env_actions import masks as oracle_masks
from strategies import trees

from swarm_env.env.actions import KIND_NAMES, ActionCodec, sample_masked
from swarm_env.env.observations import TreeArrays, neighbor_slots
from swarm_env.env.scheduler import _footprint
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env

# ---------------------------------------------------------------------------- encoding


@pytest.mark.parametrize("K", [2, 3, 5, 8])
def test_segment_sizes_and_round_trip(K: int) -> None:
    c = ActionCodec(K)
    P = K * (K - 1)
    assert c.n_actions == 1 + K + 3 * P
    assert c.offsets == {"noop": 0, "L": 1, "LT": 1 + K, "SL": 1 + K + P, "SLT": 1 + K + 2 * P}
    seen = set()
    for a in range(c.n_actions):
        kind, f, s = c.decode(a)
        args = [x for x in (f, s) if x is not None]
        assert c.encode(kind, *args) == a
        seen.add((kind, f, s))
    assert len(seen) == c.n_actions
    # Documented pair order: row-major over the first slot, diagonal skipped.
    ranks = [c.pair_index(x, y) for x in range(K) for y in range(K) if x != y]
    assert ranks == list(range(P))
    for x in range(K):
        for y in range(K):
            if x != y:
                assert c.pair_index(x, y) == x * (K - 1) + (y if y < x else y - 1)


def test_decode_tables_and_descriptions() -> None:
    c = ActionCodec(8)
    assert c.decode(0) == ("noop", None, None)
    assert c.decode(1 + 3) == ("L", 3, None)
    assert c.decode(c.offsets["SLT"]) == ("SLT", 0, 1)
    assert c.decode(c.n_actions - 1) == ("SLT", 7, 6)
    assert c.describe(c.encode("LT", 2, 5)) == "LT(l=slot 2, k=slot 5)"
    assert c.describe(c.encode("SL", 4, 0)) == "SL(m=slot 4, k=slot 0)"
    assert c.describe(c.encode("L", 6)) == "L(k=slot 6)"
    for a in range(c.n_actions):
        assert KIND_NAMES[c.kind[a]] == c.decode(a)[0]


def test_codec_errors() -> None:
    c = ActionCodec(4)
    with pytest.raises(TypeError, match=r"action must be an integer, got the bool True"):
        c.check_index(True)
    with pytest.raises(TypeError, match=r"action must be an integer, got 1.0 of type float"):
        c.check_index(1.0)
    with pytest.raises(ValueError, match=r"action 41 is out of range 0..40"):
        c.check_index(41)
    with pytest.raises(ValueError, match=r"action -1 is out of range"):
        c.check_index(-1)
    assert c.check_index(np.int16(5)) == 5
    with pytest.raises(ValueError, match=r"slot pair \(2, 2\) must be two different slots"):
        c.encode("LT", 2, 2)
    with pytest.raises(ValueError, match=r"unknown action kind 'XX'"):
        c.encode("XX", 0, 1)
    with pytest.raises(ValueError, match=r"L takes exactly one slot argument"):
        c.encode("L", 0, 1)
    with pytest.raises(ValueError, match=r"max_neighbors must be >= 2"):
        ActionCodec(1)
    z = np.zeros((2, 3), np.int64)
    with pytest.raises(ValueError, match=r"slot array has 3 columns, the codec 4"):
        c.masks(z, np.ones(2, np.int64), np.zeros(2, bool), np.zeros(2, np.int64))


def test_to_operation_maps_slots_to_the_documented_operations() -> None:
    c = ActionCodec(3)
    slots = np.array([7, 4, 9])
    n = 10
    assert c.to_operation(2, c.encode("L", 1), slots, n) == Leafization(2, 4)
    assert c.to_operation(2, c.encode("LT", 0, 2), slots, n) == LeafTransfer(7, 2, 9)
    assert c.to_operation(2, c.encode("SL", 0, 2), slots, n) == SuperLeafization(2, 9, (7,))
    assert c.to_operation(2, c.encode("SLT", 2, 1), slots, n) == SuperLeafTransfer(9, 2, 4)
    assert c.to_operation(2, 0, slots, n) is None
    with pytest.raises(ValueError, match=r"neighbour slot 2 is empty"):
        c.to_operation(2, c.encode("LT", 0, 2), np.array([7, 4, n]), n)


# ---------------------------------------------------------------------------- mask oracle


def _state(draw: st.DrawFn, min_n: int, max_n: int) -> tuple[Tree, np.ndarray, np.ndarray]:
    tree = draw(trees(min_n, max_n))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-3, 3, (tree.n, 2))
    locked = rng.random(tree.n) < draw(st.sampled_from([0.0, 0.15, 0.4]))
    return tree, pos, locked


@st.composite
def states(draw: st.DrawFn, min_n: int = 2, max_n: int = 12):
    return _state(draw, min_n, max_n)


def _masks(codec: ActionCodec, tree: Tree, pos: np.ndarray, locked: np.ndarray):
    """Slots and the compiled mask."""
    arrays = TreeArrays.from_tree(tree)
    slots, _ = neighbor_slots(arrays, pos, codec.K)
    n_locked = np.bincount(arrays.src[locked[arrays.dst]], minlength=tree.n)
    mask = codec.masks(slots, arrays.degrees, locked, n_locked)
    assert mask.dtype == np.int8 and mask.shape == (tree.n, codec.n_actions)
    return slots, mask


@pytest.mark.parametrize("K", [2, 3, 8])
@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_mask_equals_topology_oracle(K: int, data: st.DataObject) -> None:
    # Small K on larger trees exercises hidden neighbours (degree > K).
    tree, pos, locked = data.draw(states(2, 9 if K == 8 else 16))
    codec = ActionCodec(K)
    slots, mask = _masks(codec, tree, pos, locked)
    assert mask.dtype == np.int8
    np.testing.assert_array_equal(mask, oracle_masks(codec, tree, slots, locked))


@pytest.mark.parametrize("K", [3, 8])
def test_mask_equals_oracle_on_larger_random_states(K: int) -> None:
    from strategies import decode_prufer

    rng = np.random.default_rng(K)
    codec = ActionCodec(K)
    legal_ops = 0
    for n in (20, 40):
        tree = Tree(n, decode_prufer(rng.integers(0, n, n - 2).tolist(), n))
        pos = rng.uniform(-5, 5, (n, 2))
        for p_lock in (0.0, 0.1, 0.3):
            locked = rng.random(n) < p_lock
            slots, mask = _masks(codec, tree, pos, locked)
            np.testing.assert_array_equal(mask, oracle_masks(codec, tree, slots, locked))
            legal_ops += int(mask[:, 1:].sum())
    assert legal_ops > 100  # the comparison is not vacuous


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_refusal_reason_and_footprint_agree_with_mask(data: st.DataObject) -> None:
    tree, pos, locked = data.draw(states(2, 14))
    codec = ActionCodec(3)
    slots, mask = _masks(codec, tree, pos, locked)
    for j in range(tree.n):
        for a in range(codec.n_actions):
            reason = codec.refusal_reason(a, j, slots[j], tree, locked)
            assert (reason is None) == bool(mask[j, a]), (j, codec.describe(a), reason)
            if a and mask[j, a]:
                op = codec.to_operation(j, a, slots[j], tree.n)
                f, s = codec.first[a], codec.second[a]
                arrays = TreeArrays.from_tree(tree)
                inv, rem, add = (
                    np.empty(tree.n, np.int64),
                    np.empty((tree.n, 2), np.int64),
                    np.empty((tree.n, 2), np.int64),
                )
                c = _footprint(
                    arrays.indptr,
                    arrays.nbrs,
                    int(codec.kind[a]),
                    j,
                    int(slots[j, f]),
                    int(slots[j, s]),
                    inv,
                    rem,
                    add,
                )
                inv = inv[:c].tolist()
                removed = list(map(tuple, rem[: c - 2].tolist()))
                added = list(map(tuple, add[: c - 2].tolist()))
                assert inv[0] == j and inv[1] == op.k
                assert frozenset(inv) == op.involved(tree) and len(set(inv)) == len(inv)
                assert frozenset(added) == op.added_edges(tree) and len(added) == len(set(added))
                assert frozenset(removed) == op.removed_edges(tree)
                assert len(removed) == len(set(removed)) == len(added)
                # Row-by-row replacement of removed[i] by added[i] gives the new tree.
                rows = {e: i for i, e in enumerate(tree.edges())}
                new = list(tree.edges())
                for r, ad in zip(removed, added, strict=True):
                    new[rows[r]] = ad
                assert Tree(tree.n, new) == op.apply(tree)


def test_hidden_neighbours_are_not_addressable_but_block_leafization() -> None:
    # A star with 5 leaves and K = 2: the hub sees its two nearest leaves only.
    tree = Tree.star(6)
    pos = np.array([[0, 0], [1, 0], [0, 1.1], [-1.2, 0], [0, -1.3], [1.4, 1.4]], float)
    codec = ActionCodec(2)
    locked = np.zeros(6, bool)
    slots, mask = _masks(codec, tree, pos, locked)
    assert slots[0].tolist() == [1, 2]  # nearest two, by bearing: 0 rad then pi/2
    assert mask[0, codec.encode("L", 0)] == 1
    locked[5] = True  # hidden from the hub, but leafization moves it too
    _, mask = _masks(codec, tree, pos, locked)
    assert mask[0, codec.encode("L", 0)] == 0
    assert mask[0, codec.encode("LT", 0, 1)] == 1  # LT involves only hub, slot 0, slot 1
    assert mask[0, codec.encode("SL", 0, 1)] == 0  # moves robot 5


def test_sample_masked_draws_only_and_all_legal_actions() -> None:
    rng = np.random.default_rng(3)
    masks = (rng.random((50, 30)) < 0.2).astype(np.int8)
    masks[:, 0] = 1
    counts = np.zeros_like(masks, dtype=np.int64)
    for _ in range(400):
        a = sample_masked(rng, masks)
        assert masks[np.arange(50), a].all()
        counts[np.arange(50), a] += 1
    assert (counts[masks == 1] > 0).all()
    # Uniform among legal actions: each row's counts are close to 400 / (number legal).
    expected = 400 / masks.sum(axis=1)
    got = counts.sum(axis=1) / masks.sum(axis=1)
    np.testing.assert_allclose(got, expected)


# ---------------------------------------------------------------------------- through the env


def _played(seed: int, steps: int, **kw):
    env = parallel_env(**kw)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        masks = np.stack([obs[a]["action_mask"] for a in env.agents])
        act = sample_masked(rng, masks)
        obs, *_ = env.step(dict(zip(env.agents, act.tolist(), strict=True)))
        if not env.agents:
            obs, _ = env.reset()
    return env, obs


def test_every_masked_in_action_is_accepted_as_the_only_request() -> None:
    rng = np.random.default_rng(0)
    checked = 0
    for seed in range(3):
        env, obs = _played(seed, 6, n_robots=9, target="min")
        for j, agent in enumerate(env.agents):
            legal = np.flatnonzero(obs[agent]["action_mask"])[1:]
            for a in rng.choice(legal, size=min(3, len(legal)), replace=False):
                e = copy.deepcopy(env)
                op = e.codec.to_operation(j, int(a), e.slots[j], e.n)
                before = e.tree
                _, _, _, _, info = e.step({agent: int(a)})
                assert info[agent]["accepted"] and info[agent]["ops_started"] == 1
                assert info[agent]["ops_rejected"] == 0 and info[agent]["ops_illegal"] == 0
                # Either still pending or committed within the step, as that very operation.
                assert op in e.pending or (e.last_commits == (op,) and e.tree == op.apply(before))
                checked += 1
    assert checked > 20


def test_masked_out_action_raises_with_robot_action_and_reason() -> None:
    env = parallel_env(n_robots=7, illegal_action="raise", initial_tree="path")
    obs, _ = env.reset(seed=1)
    codec = env.codec
    # On a path every robot has <= 2 neighbours: slot 2 is always empty.
    a = codec.encode("LT", 0, 2)
    assert obs["robot_3"]["action_mask"][a] == 0
    with pytest.raises(
        ValueError,
        match=re.escape(f"robot_3: illegal action {a} = LT(l=slot 0, k=slot 2): ")
        + r"neighbour slot 2 \(k\) is empty",
    ):
        env.step({"robot_3": a})
    # An end of the path has degree 1: leafization is refused with its reason.
    end = next(i for i in range(7) if env.tree.degree(i) == 1)
    with pytest.raises(
        ValueError,
        match=rf"Leafization\(j={end}, k=\d+\): leafization needs deg\(j\) > 1, "
        rf"but j = {end} has degree 1",
    ):
        env.step({f"robot_{end}": codec.encode("L", 0)})


def test_masked_out_action_as_noop_is_counted_and_charged() -> None:
    env = parallel_env(n_robots=7, initial_tree="path", illegal_cost=0.5, op_cost=0.0)
    env.reset(seed=1)
    a = env.codec.encode("LT", 0, 2)
    _, rew, _, _, info = env.step({"robot_3": a, "robot_4": a})
    i = info["robot_3"]
    assert i["ops_illegal"] == 2 and i["ops_started"] == 0 and not i["accepted"]
    assert i["ops_illegal_total"] == 2
    # No operation started, so the potential of the unchanged path is unchanged.
    assert rew["robot_0"] == pytest.approx(-1.0)
    assert env.pending == ()


def test_bad_action_values_and_agents_always_raise() -> None:
    for mode in ("noop", "raise"):
        env = parallel_env(n_robots=5, illegal_action=mode)
        env.reset(seed=0)
        with pytest.raises(
            ValueError, match=r"unknown agent 'robot_5'; agents are robot_0 .. robot_4"
        ):
            env.step({"robot_5": 0})
        with pytest.raises(ValueError, match=r"unknown agent 3"):
            env.step({3: 0})
        with pytest.raises(TypeError, match=r"robot_1: action must be an integer, got 0.5"):
            env.step({"robot_0": 0, "robot_1": 0.5})
        with pytest.raises(TypeError, match=r"robot_2: action must be an integer, got the bool"):
            env.step({"robot_2": True})
        with pytest.raises(
            ValueError, match=rf"robot_4: action {env.codec.n_actions} is out of range"
        ):
            env.step({"robot_4": env.codec.n_actions})
        with pytest.raises(ValueError, match=r"robot_0: action -2 is out of range"):
            env.step({a: (-2 if a == "robot_0" else 0) for a in env.agents})
        with pytest.raises(TypeError, match=r"actions must be a dict"):
            env.step([0] * 5)  # type: ignore[arg-type]
        # Missing agents do nothing; numpy integers are fine.
        _, _, _, _, info = env.step({"robot_1": np.int64(0)})
        assert info["robot_0"]["ops_started"] == 0 and info["robot_0"]["ops_illegal"] == 0


def test_every_refusal_reason_is_named() -> None:
    #        2
    #        |
    # 5-4-3--0--1     K = 3; robot 0's slots by bearing: [1 (0 rad), 2 (pi/2), 3 (pi)]
    tree = Tree(6, [(0, 1), (0, 2), (0, 3), (3, 4), (4, 5)])
    pos = np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [-2, 0], [-3, 0]], float)
    codec = ActionCodec(3)
    free = np.zeros(6, bool)
    slots, mask = _masks(codec, tree, pos, free)
    assert slots[0].tolist() == [1, 2, 3] and slots[3].tolist() == [0, 4, 6]
    busy = "locked in a pending operation; every robot the operation rewires must be free"

    def reason(j: int, kind: str, *args: int, locked=()) -> str | None:
        lk = free.copy()
        lk[list(locked)] = True
        a = codec.encode(kind, *args)
        s, m = _masks(codec, tree, pos, lk)
        r = codec.refusal_reason(a, j, s[j], tree, lk)
        assert (r is None) == bool(m[j, a])
        return r

    # The operation's own refusal is Operation.check's message, naming the robots.
    assert reason(1, "L", 0) == (
        "Leafization(j=1, k=0): leafization needs deg(j) > 1, but j = 1 has degree 1"
    )
    assert reason(1, "L", 1) == "neighbour slot 1 (k) is empty"
    assert reason(3, "LT", 0, 2) == "neighbour slot 2 (k) is empty"
    assert reason(0, "LT", 2, 0) == (
        "LeafTransfer(l=3, j=0, k=1): l = 3 is not a leaf (degree 2); "
        "use SuperLeafTransfer to move a branch"
    )
    assert reason(0, "SLT", 0, 1) == (
        "SuperLeafTransfer(l=1, j=0, k=2): l = 1 is a leaf; use LT to move a single leaf"
    )
    assert reason(3, "SL", 0, 1) == (
        "SuperLeafization(j=3, k=4, keep=(0,)): j = 3 has 1 neighbour(s) outside keep; "
        "needs at least 2"
    )
    # Locks: the locked robots of Operation.involved, by label.
    assert reason(0, "LT", 0, 2, locked=[3]) == f"LeafTransfer(l=1, j=0, k=3): robot(s) [3] {busy}"
    assert reason(0, "LT", 0, 1, locked=[1]) == f"LeafTransfer(l=1, j=0, k=2): robot(s) [1] {busy}"
    assert reason(0, "SLT", 2, 0, locked=[3]) == (
        f"SuperLeafTransfer(l=3, j=0, k=1): robot(s) [3] {busy}"
    )
    assert reason(0, "L", 0, locked=[2]) == f"Leafization(j=0, k=1): robot(s) [2] {busy}"
    assert reason(0, "L", 0, locked=[2, 3]) == f"Leafization(j=0, k=1): robot(s) [2, 3] {busy}"
    assert reason(0, "L", 0, locked=[4]) is None  # a 2-hop lock does not matter
    assert reason(0, "SL", 1, 0, locked=[2]) is None  # the kept branch may be busy
    assert reason(0, "SL", 1, 0, locked=[3]) == (
        f"SuperLeafization(j=0, k=1, keep=(2,)): robot(s) [3] {busy}"
    )
    assert reason(0, "LT", 0, 1, locked=[0]) == "the robot itself is locked in a pending operation"
    assert reason(0, "LT", 0, 1) is None and reason(0, "SLT", 2, 0) is None
    assert reason(0, "noop") is None

    # The same reasons reach the user through the env.
    env = parallel_env(
        n_robots=6, max_neighbors=3, initial_tree=tree, positions=pos, illegal_action="raise"
    )
    env.reset(seed=0)
    np.testing.assert_array_equal(env.slots, slots)
    a = codec.encode("SLT", 0, 1)
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"robot_0: illegal action {a} = SLT(l=slot 0, k=slot 1): "
            "SuperLeafTransfer(l=1, j=0, k=2): l = 1 is a leaf; use LT to move a single leaf"
        ),
    ):
        env.step({"robot_0": a})
