"""Spaces, seeding, determinism, locality, episode end, infos, state (stock PettingZoo tests:
test_pettingzoo_stock.py)."""

from __future__ import annotations

import importlib
import math
import warnings
from collections import deque

import numpy as np
import pytest

from swarm_env.env.actions import sample_masked
from swarm_env.env.observations import TreeArrays
from swarm_env.env.parallel_env import (
    ResetArrays,
    StepArrays,
    SwarmEnv,
    observe_swarm,
)
from swarm_env.tasks import TASK_DIM
from swarm_env.topology.operations import LeafTransfer, SuperLeafTransfer
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env

# ---------------------------------------------------------------------------- conformance
# PettingZoo's stock tests (parallel_api_test, api_test, seed, max_cycles, render, state) are
# in tests/env/test_pettingzoo_stock.py.


def test_metadata_agents_and_spaces() -> None:
    env = parallel_env(n_robots=4, max_neighbors=3)
    assert env.metadata["name"] == "swarm_topology_v2"
    assert env.metadata["is_parallelizable"] is True
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    assert env.metadata["render_fps"] == pytest.approx(2.0)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2", "robot_3"]
    K = 3
    A = 1 + K + 3 * K * (K - 1)
    D = 4 + 6 * K + 5 * K * (K - 1) + TASK_DIM
    for a in env.possible_agents:
        sp = env.observation_space(a)
        assert sp is env.observation_space(a) and env.action_space(a) is env.action_space(a)
        assert sp["observation"].shape == (D,) and sp["observation"].dtype == np.float32
        assert sp["action_mask"].shape == (A,) and sp["action_mask"].dtype == np.int8
        assert env.action_space(a).n == A
    assert env.layout.size == D and env.codec.n_actions == A
    with pytest.raises(KeyError, match=r"unknown agent 'robot_4'"):
        env.observation_space("robot_4")
    with pytest.raises(KeyError, match=r"unknown agent 'r0'"):
        env.action_space("r0")
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == set(env.agents)
    o = obs["robot_0"]
    assert o["observation"].dtype == np.float32 and o["action_mask"].dtype == np.int8


def test_calls_out_of_order_raise() -> None:
    env = parallel_env(n_robots=4)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step({})
    with pytest.raises(RuntimeError, match=r"has not been reset"):
        _ = env.tree
    with pytest.raises(RuntimeError, match=r"state\(\) called before reset\(\)"):
        env.state()


# ---------------------------------------------------------------------------- episode end


def test_termination_when_target_met_and_nothing_pending() -> None:
    env = parallel_env(n_robots=6, initial_tree="star", target="max")
    env.reset(seed=0)
    obs, rew, term, trunc, info = env.step({})
    assert all(term.values()) and not any(trunc.values())
    assert set(term) == set(env.possible_agents) and env.agents == []
    with pytest.raises(RuntimeError, match=r"after the episode ended"):
        env.step({})
    obs, _ = env.reset()
    assert env.agents == env.possible_agents


def test_no_termination_while_an_operation_is_pending() -> None:
    # A path of 4 is one leaf transfer away from the star; the move takes several steps.
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [4.5, 0.0]])
    env = parallel_env(n_robots=4, initial_tree="path", positions=pos, target="max")
    obs, _ = env.reset(seed=0)
    j = 1
    slots = env.slots[j]
    l_slot = int(np.flatnonzero(slots == 0)[0])
    k_slot = int(np.flatnonzero(slots == 2)[0])
    a = env.codec.encode("LT", l_slot, k_slot)
    assert obs["robot_1"]["action_mask"][a] == 1
    _, _, term, _, info = env.step({"robot_1": a})
    assert info["robot_1"]["accepted"]
    steps = 1
    while env.pending:
        assert not any(term.values())
        _, _, term, _, info = env.step({})
        steps += 1
    assert env.tree == LeafTransfer(0, 1, 2).apply(Tree.path(4))
    assert all(term.values()) and steps > 1


def test_truncation_at_max_steps() -> None:
    env = parallel_env(n_robots=6, initial_tree="path", target="max", max_steps=3)
    env.reset(seed=0)
    for t in range(3):
        _, _, term, trunc, info = env.step({})
        assert not any(term.values())
        assert all(trunc.values()) == (t == 2)
    assert env.agents == [] and info["robot_0"]["step"] == 3


# ---------------------------------------------------------------------------- determinism


def _canon(x):
    """A comparable, bit-exact representation (NaN equal to NaN, arrays by bytes)."""
    if isinstance(x, dict):
        return tuple(sorted((k, _canon(v)) for k, v in x.items()))
    if isinstance(x, tuple | list):
        return tuple(_canon(v) for v in x)
    if isinstance(x, np.ndarray):
        return (x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, float):
        return ("f", np.float64(x).tobytes())
    return x


def _trajectory(seed: int, steps: int, **kw) -> list:
    env = parallel_env(**kw)
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1000)
    out = [_canon(obs), _canon(infos)]
    for _ in range(steps):
        masks = np.stack([obs[a]["action_mask"] for a in env.agents])
        act = dict(zip(env.agents, sample_masked(rng, masks).tolist(), strict=True))
        obs, rew, term, trunc, infos = env.step(act)
        out.append(_canon((obs, rew, term, trunc, infos)))
        if not env.agents:
            obs, infos = env.reset()
            out.append(_canon((obs, infos)))
    out.append(_canon(env.positions))
    return out


def test_same_seed_bit_identical_different_seed_differs() -> None:
    kw = {"n_robots": 12, "target": "min", "info_metrics": "full", "max_steps": 150}
    a = _trajectory(7, 200, **kw)
    b = _trajectory(7, 200, **kw)
    assert a == b
    c = _trajectory(8, 200, **kw)
    assert a[0] != c[0] and a[-1] != c[-1]


def test_reset_seed_reproduces_and_unseeded_reset_continues() -> None:
    env = parallel_env(n_robots=10)
    o1, _ = env.reset(seed=3)
    p1 = env.positions
    o2, _ = env.reset()
    assert not np.array_equal(env.positions, p1)
    env.reset(seed=3)
    np.testing.assert_array_equal(env.positions, p1)
    assert env.tree is not None
    # The returned mask is a copy: writing into it cannot change what is legal.
    o3, _ = env.reset(seed=3)
    np.testing.assert_array_equal(o3["robot_0"]["observation"], o1["robot_0"]["observation"])
    o3["robot_0"]["action_mask"][:] = 1
    env2 = parallel_env(n_robots=10, illegal_action="raise")
    o4, _ = env2.reset(seed=3)
    illegal = int(np.flatnonzero(o4["robot_0"]["action_mask"] == 0)[0])
    o4["robot_0"]["action_mask"][:] = 1
    with pytest.raises(ValueError, match=r"robot_0: illegal action"):
        env2.step({"robot_0": illegal})


# ---------------------------------------------------------------------------- reset options


def test_reset_options_override_tree_and_positions() -> None:
    env = parallel_env(n_robots=5)
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [4.5, 0.0], [6.0, 0.0]])
    env.reset(seed=0, options={"initial_tree": "path", "positions": pos})
    assert env.tree == Tree.path(5)
    np.testing.assert_array_equal(env.positions, pos)
    broom = Tree(5, [(0, 1), (1, 2), (2, 3), (2, 4)])
    env.reset(seed=0, options={"initial_tree": broom})
    assert env.tree == broom
    d = np.linalg.norm(env.positions[:, None] - env.positions[None], axis=2)
    assert all(d[u, v] <= env.config.R_mission for u, v in broom.edges())
    with pytest.raises(ValueError, match=r"positions is invalid: shape must be"):
        env.reset(options={"positions": pos[:3]})
    # Unknown names are ignored without a warning (PettingZoo's tests pass some).
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0, options={"colour": "red", "initial_tree": "path"})
    assert env.tree == Tree.path(5)
    # The config itself is unchanged by per-episode options.
    assert env.config.initial_tree == "random" and env.config.positions is None


# ---------------------------------------------------------------------------- infos, state


def test_infos_basic_and_full() -> None:
    for mode in ("basic", "full"):
        env = parallel_env(n_robots=8, info_metrics=mode)
        env.reset(seed=2)
        _, _, _, _, infos = env.step({})
        i = infos["robot_3"]
        for key in (
            "lambda2_tree",
            "potential",
            "ops_started",
            "ops_committed",
            "ops_aborted",
            "ops_rejected",
            "ops_illegal",
            "ops_started_total",
            "n_pending",
            "degree_histogram",
            "time",
            "step",
            "accepted",
        ):
            assert key in i, key
        assert i["time"] == pytest.approx(env.config.step_duration) and i["step"] == 1
        hist = i["degree_histogram"]
        np.testing.assert_array_equal(hist, np.bincount(env.tree.degrees(), minlength=8))
        assert not hist.flags.writeable
        full = ("lambda2_graph", "coverage", "hull_area")
        if mode == "basic":
            # Not computed, so absent: never NaN (NaN != NaN breaks equality checks on infos).
            assert not any(k in i for k in full)
        else:
            assert all(math.isfinite(i[k]) and i[k] > 0 for k in full)
            # The disk graph contains the tree, so its λ2 is at least the tree's.
            assert i["lambda2_graph"] >= i["lambda2_tree"] - 1e-9
    cov = parallel_env(n_robots=8, objective="coverage")
    cov.reset(seed=2)
    info = cov.step({})[4]["robot_0"]
    assert math.isfinite(info["coverage"]) and info["coverage"] > 0
    assert "lambda2_graph" not in info and "hull_area" not in info


def test_state_vector() -> None:
    env = parallel_env(n_robots=7)
    env.reset(seed=4)
    s = env.state()
    N, K = 7, env.K
    assert s.dtype == np.float32 and s.shape == env.state_space.shape
    assert s.shape == (2 * N + N + N + 2 * (N - 1) + 2 + TASK_DIM,)
    assert env.state_space.contains(s)
    rel = env.positions - env.positions.mean(axis=0)
    np.testing.assert_allclose(s[: 2 * N], (rel / env.config.R_range).ravel(), rtol=1e-6)
    np.testing.assert_allclose(s[2 * N : 3 * N], env.tree.degrees() / K)
    e = s[4 * N : 4 * N + 2 * (N - 1)] * (N - 1)
    np.testing.assert_allclose(e.reshape(-1, 2), env.tree.edge_array(), atol=1e-4)


def test_render_rgb_array_and_no_mode() -> None:
    env = parallel_env(n_robots=5, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()
    plain = parallel_env(n_robots=5)
    plain.reset(seed=0)
    with pytest.warns(UserWarning, match=r"render\(\) called without a render_mode"):
        assert plain.render() is None


# ---------------------------------------------------------------------------- locality


def _hops(tree: Tree, i: int) -> np.ndarray:
    dist = np.full(tree.n, -1)
    dist[i] = 0
    q = deque([i])
    while q:
        x = q.popleft()
        for y in tree.neighbors(x):
            if dist[y] < 0:
                dist[y] = dist[x] + 1
                q.append(y)
    return dist


def _view(env: SwarmEnv, tree: Tree, pos: np.ndarray, locked: np.ndarray, i: int):
    _, mask, obs = observe_swarm(
        env.codec,
        env.layout,
        TreeArrays.from_tree(tree),
        pos,
        locked,
        env._task,
        env.config.R_range,
    )
    return obs[i], mask[i]


def test_locality_far_robots_cannot_change_an_observation() -> None:
    env = parallel_env(n_robots=40)
    env.reset(seed=11)
    tree, pos = env.tree, env.positions
    locked = np.zeros(tree.n, bool)
    rng = np.random.default_rng(0)
    checked_moves = checked_relinks = 0
    for i in range(tree.n):
        hops = _hops(tree, i)
        far = np.flatnonzero(hops >= 3)
        if len(far) < 4:
            continue
        obs0, mask0 = _view(env, tree, pos, locked, i)
        # Moving far robots (anywhere), and locking them.
        moved = pos.copy()
        moved[far] += rng.normal(0.0, 2.0, (len(far), 2))
        lk = locked.copy()
        lk[far[::2]] = True
        obs1, mask1 = _view(env, tree, moved, lk, i)
        np.testing.assert_array_equal(obs1, obs0)
        np.testing.assert_array_equal(mask1, mask0)
        checked_moves += 1
        # Relinking: a leaf or branch transfer among far robots only.
        for j in far:
            nj = [x for x in tree.neighbors(int(j)) if hops[x] >= 3]
            if len(nj) >= 2:
                l, k = nj[0], nj[1]
                op = (LeafTransfer if tree.degree(l) == 1 else SuperLeafTransfer)(l, int(j), k)
                assert all(hops[x] >= 3 for x in op.involved(tree))
                obs2, mask2 = _view(env, op.apply(tree), moved, lk, i)
                np.testing.assert_array_equal(obs2, obs0)
                np.testing.assert_array_equal(mask2, mask0)
                checked_relinks += 1
                break
        # Control: moving a 2-hop robot does change the observation.
        two = np.flatnonzero(hops == 2)
        if len(two):
            near = pos.copy()
            near[two[0]] += 0.3
            assert not np.array_equal(_view(env, tree, near, locked, i)[0], obs0)
    assert checked_moves > 10 and checked_relinks > 5


def test_locality_through_reset_with_moved_far_robots() -> None:
    env = parallel_env(n_robots=30)
    env.reset(seed=5)
    tree, pos = env.tree, env.positions
    i = 0
    far = np.flatnonzero(_hops(tree, i) >= 3)
    assert len(far) > 3
    obs0, _ = env.reset(seed=5, options={"initial_tree": tree, "positions": pos})
    # A rigid shift of the whole far part keeps every edge inside it; edges crossing into it
    # change length, so shift by a small amount and let the config validate.
    moved = pos.copy()
    moved[far] += np.array([0.05, -0.04])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs1, _ = env.reset(seed=5, options={"initial_tree": tree, "positions": moved})
    for key in ("observation", "action_mask"):
        np.testing.assert_array_equal(obs1["robot_0"][key], obs0["robot_0"][key])
    # Control: a robot two hops from 0 next to a moved robot does see the move.
    hops = _hops(tree, i)
    edge = next((u, v) for u, v in tree.edges() if {hops[u], hops[v]} == {2, 3})
    w = edge[0] if hops[edge[0]] == 2 else edge[1]
    a = f"robot_{w}"
    assert not np.array_equal(obs1[a]["observation"], obs0[a]["observation"])


# ---------------------------------------------------------------------------- slot order


def _ref_slots(tree: Tree, pos: np.ndarray, K: int, visibility: str) -> np.ndarray:
    """The documented slot rule, one robot at a time."""
    n = tree.n
    slots = np.full((n, K), n)
    first = visibility == "internal_first"
    for i in range(n):
        key = {}
        for p in tree.neighbors(i):
            d = pos[p] - pos[i]
            key[p] = (float(np.hypot(d[0], d[1])), float(np.arctan2(d[1], d[0]) % (2 * np.pi)))
        # Visible: (leaf last if internal_first, nearest, ties by bearing), the first K.
        nb = sorted(key, key=lambda p: (first and tree.degree(p) == 1, *key[p]))[:K]
        nb.sort(key=lambda p: (key[p][1], key[p][0]))  # by bearing, ties by distance
        slots[i, : len(nb)] = nb
    return slots


def _ref_hop2(slots: np.ndarray) -> np.ndarray:
    n, K = slots.shape
    out = np.full((n, K, K - 1), n)
    for i in range(n):
        for k in range(K):
            m = slots[i, k]
            if m == n:
                continue
            lst = [x for x in slots[m] if x != i][: K - 1]
            out[i, k, : len(lst)] = lst
    return out


@pytest.mark.parametrize("visibility", ["internal_first", "nearest"])
@pytest.mark.parametrize("K", [2, 3, 8])
def test_slots_follow_the_documented_rule(K: int, visibility: str) -> None:
    from oracles.env_observations import two_hop_slots
    from strategies import decode_prufer

    from swarm_env.env.observations import neighbor_slots

    rng = np.random.default_rng(K)
    for trial in range(12):
        n = int(rng.integers(2, 40))
        tree = Tree(n, decode_prufer(rng.integers(0, n, n - 2).tolist(), n))
        pos = rng.uniform(-5, 5, (n, 2))
        if trial % 2 == 0:
            # Exact ties: the hub's neighbours alternate between one ray (equal bearings,
            # distances 0.3, 0.6, ...) and the unit circle (equal distances).
            hub = int(np.argmax(tree.degrees()))
            for r, p in enumerate(tree.neighbors(hub)):
                if r % 2 == 0:
                    off = 0.3 * (r // 2 + 1) * np.array([1.0, 0.0])
                else:
                    a = 2 * np.pi * r / (tree.degree(hub) + 1)
                    off = np.array([np.cos(a), np.sin(a)])
                pos[p] = pos[hub] + off
        slots, back = neighbor_slots(TreeArrays.from_tree(tree), pos, K, visibility)
        np.testing.assert_array_equal(slots, _ref_slots(tree, pos, K, visibility))
        np.testing.assert_array_equal(two_hop_slots(slots, back), _ref_hop2(slots))


def _two_hubs(K: int) -> tuple[Tree, np.ndarray]:
    """Hubs 0 and 1, 2 m apart, each with K + 2 leaves on a 0.8 m circle around it."""
    edges = [(0, 1)]
    pos = [(0.0, 0.0), (2.0, 0.0)]
    for hub in (0, 1):
        for r in range(K + 2):
            a = 2 * np.pi * (r + 0.5) / (K + 2)
            edges.append((hub, len(pos)))
            pos.append((pos[hub][0] + 0.8 * np.cos(a), 0.8 * np.sin(a)))
    return Tree(len(pos), edges), np.array(pos)


@pytest.mark.parametrize("K", [2, 8])
def test_internal_first_shows_the_link_between_crowded_hubs(K: int) -> None:
    from swarm_env.env.observations import neighbor_slots

    tree, pos = _two_hubs(K)
    arrays = TreeArrays.from_tree(tree)
    near, _ = neighbor_slots(arrays, pos, K, "nearest")
    assert 1 not in near[0] and 0 not in near[1]  # the v0 rule hides the edge from both sides
    first, _ = neighbor_slots(arrays, pos, K, "internal_first")
    assert 1 in first[0] and 0 in first[1]
    # Everything else visible is a leaf, and the K - 1 nearest of them are shown.
    for hub, other in ((0, 1), (1, 0)):
        leaves = [p for p in first[hub] if p != other]
        assert len(leaves) == K - 1 and all(tree.degree(p) == 1 for p in leaves)


def test_slot_visibility_reaches_the_env_and_is_validated() -> None:
    from swarm_env.env.observations import neighbor_slots

    tree, pos = _two_hubs(8)
    for rule, sees in (("internal_first", True), ("nearest", False)):
        env = parallel_env(n_robots=tree.n, initial_tree=tree, positions=pos, slot_visibility=rule)
        env.reset(seed=0)
        assert (1 in env.slots[0]) is sees
    with pytest.raises(ValueError, match="slot_visibility"):
        parallel_env(slot_visibility="farthest")
    with pytest.raises(ValueError, match="visibility"):
        neighbor_slots(TreeArrays.from_tree(tree), pos, 8, "farthest")


@pytest.mark.parametrize("encoding", ["linear", "saturating", "relative"])
@pytest.mark.parametrize("K", [2, 3, 8])
def test_observation_kernel_equals_the_oracle(K: int, encoding: str) -> None:
    # Bit for bit (signed zeros included): the oracle does the kernel's IEEE operations,
    # vectorised instead of per robot.
    from oracles.env_observations import build
    from strategies import decode_prufer

    from swarm_env.env.actions import ActionCodec
    from swarm_env.env.observations import ObservationLayout, neighbor_slots

    rng = np.random.default_rng(K)
    codec, layout = ActionCodec(K), ObservationLayout(K, 3, encoding)
    task = np.array([0.2, -1.5, 3.0], np.float32)
    for _ in range(10):
        n = int(rng.integers(2, 60))
        tree = Tree(n, decode_prufer(rng.integers(0, n, n - 2).tolist(), n))
        pos = rng.uniform(-50, 50, (n, 2))
        locked = rng.random(n) < 0.3
        arrays = TreeArrays.from_tree(tree)
        slots, back = neighbor_slots(arrays, pos, K)
        got = layout.build(pos, slots, back, arrays.degrees, locked, task, 2.5)
        want = build(layout, pos, slots, back, arrays.degrees, locked, task, 2.5)
        assert got.dtype == want.dtype == np.float32
        assert got.tobytes() == want.tobytes()
        s2, _, o2 = observe_swarm(codec, layout, arrays, pos, locked, task, 2.5)
        np.testing.assert_array_equal(s2, slots)
        assert o2.tobytes() == got.tobytes()


@pytest.mark.parametrize("K", [2, 3, 8, 16])
@pytest.mark.parametrize("encoding", ["linear", "saturating"])
def test_degree_encoding_is_increasing_and_decodes_exactly(K: int, encoding: str) -> None:
    from swarm_env.env.observations import ObservationLayout

    layout = ObservationLayout(K, 3, encoding)
    d = np.arange(4000)
    f = layout.encode_degree(d)
    assert f.dtype == np.float32
    assert np.all(np.diff(f.astype(np.float64)) > 0)
    np.testing.assert_array_equal(layout.decode_degree(f), d)
    if encoding == "saturating":
        assert f[-1] < 1.0
        if K % 2 == 0:
            assert f[K // 2] == np.float32(0.5)  # d = K/2 encodes to one half
        with pytest.raises(ValueError, match="< 1"):
            layout.decode_degree(np.array([1.0], np.float32))
    else:
        np.testing.assert_array_equal(f, (d / K).astype(np.float32))


def test_relative_degrees_decode_exactly() -> None:
    from swarm_env.env.observations import ObservationLayout

    layout = ObservationLayout(8, 3, "relative")
    own, other = np.meshgrid(np.arange(1, 2000), np.arange(1, 2000), indexing="ij")
    x = (other / (other + own)).astype(np.float32).astype(np.float64)  # as build() stores it
    np.testing.assert_array_equal(np.rint(own * x / (1.0 - x)), other)
    # Through a whole observation: the observer's degree first, then the others' against it.
    tree, pos = _two_hubs(8)
    env = parallel_env(n_robots=tree.n, initial_tree=tree, positions=pos,
                       degree_encoding="relative")  # fmt: skip
    obs, _ = env.reset(seed=0)
    from oracles.env_observations import two_hop_slots

    from swarm_env.env.observations import neighbor_slots

    slots, back = neighbor_slots(TreeArrays.from_tree(tree), env.positions, 8)
    deg_ext = np.append(tree.degrees(), 0)  # the sentinel N has degree 0
    hop2_deg = deg_ext[two_hop_slots(slots, back)]
    for i in range(tree.n):
        vec = obs[f"robot_{i}"]["observation"]
        d, hidden, nbr, hop2 = env.layout.degrees(vec)
        assert (d, hidden) == (tree.degree(i), max(tree.degree(i) - 8, 0))
        for k, n in enumerate(env.slots[i]):
            expect = tree.degree(int(n)) if n < tree.n else 0
            assert nbr[k] == expect
            assert env.layout.get(vec, "nbr_degree")[k] == np.float32(expect / (expect + d))
        np.testing.assert_array_equal(hop2, hop2_deg[i])
    with pytest.raises(ValueError, match="< 1"):
        layout.degrees(np.full(layout.size, 1.0, np.float32))


def test_saturating_degrees_reach_the_observation_and_its_bounds() -> None:
    tree, pos = _two_hubs(8)  # two adjacent hubs, each with more than K neighbours
    obs_by = {}
    for encoding in ("linear", "saturating"):
        env = parallel_env(
            n_robots=tree.n, initial_tree=tree, positions=pos, degree_encoding=encoding
        )
        obs, _ = env.reset(seed=0)
        space = env.observation_space("robot_0")["observation"]
        assert all(space.contains(o["observation"]) for o in obs.values())
        obs_by[encoding] = (env.layout, obs["robot_0"]["observation"])
    deg = tree.degree(0)
    assert deg > 8
    for encoding, (layout, vec) in obs_by.items():
        assert layout.degree_encoding == encoding
        assert layout.decode_degree(layout.get(vec, "self_degree")) == deg
        assert layout.decode_degree(layout.get(vec, "self_hidden")) == deg - 8
    lin, sat = (float(obs_by[e][1][0]) for e in ("linear", "saturating"))
    assert lin == pytest.approx(deg / 8) and sat == pytest.approx(deg / (deg + 4)) and sat < 1
    high = SwarmEnv(n_robots=200, degree_encoding="saturating").observation_space("robot_0")
    assert float(high["observation"].high[0]) == pytest.approx(999 / 1003)  # N-free: N <= 1000
    with pytest.raises(ValueError, match="degree_encoding"):
        parallel_env(degree_encoding="log")


def test_observations_do_not_depend_on_robot_ids() -> None:
    """Relabelling the robots permutes the observation rows and nothing else."""
    env = parallel_env(n_robots=25)
    env.reset(seed=9)
    tree, pos = env.tree, env.positions
    locked = np.random.default_rng(1).random(25) < 0.3
    perm = np.random.default_rng(2).permutation(25)  # robot i becomes perm[i]
    tree2 = Tree(25, [(int(perm[u]), int(perm[v])) for u, v in tree.edges()])
    pos2 = np.empty_like(pos)
    pos2[perm] = pos
    lk2 = np.empty_like(locked)
    lk2[perm] = locked
    args = (env.codec, env.layout)
    rest = (env._task, env.config.R_range)
    _, m1, o1 = observe_swarm(*args, TreeArrays.from_tree(tree), pos, locked, *rest)
    _, m2, o2 = observe_swarm(*args, TreeArrays.from_tree(tree2), pos2, lk2, *rest)
    np.testing.assert_array_equal(o2[perm], o1)
    np.testing.assert_array_equal(m2[perm], m1)


# ---------------------------------------------------------------------------- array fast path


def _assert_infos_equal(got: dict, want: dict) -> None:
    """Same keys in the same order, equal values of the same types (NaN equal to NaN)."""
    assert list(got) == list(want)
    for key, value in want.items():
        assert type(got[key]) is type(value), key
        np.testing.assert_array_equal(got[key], value, err_msg=key)


def _assert_rows_are_dicts(res, obs: dict, agents: list[str]) -> None:
    """The array result's observation and mask rows are the dict result's, in robot order."""
    assert res.observations.dtype == np.float32 and res.action_masks.dtype == np.int8
    for field, key in (("observations", "observation"), ("action_masks", "action_mask")):
        want = np.stack([obs[a][key] for a in agents])
        np.testing.assert_array_equal(getattr(res, field), want, err_msg=field)


@pytest.mark.parametrize("illegal_action", ["noop", "raise"])
def test_step_arrays_is_step_with_arrays(illegal_action: str) -> None:
    """Same seeds and actions: ``step_arrays`` returns ``step``'s results, as arrays."""
    n = 8
    kw = {"n_robots": n, "max_steps": 25, "illegal_action": illegal_action}
    ref, fast = parallel_env(**kw), parallel_env(**kw)
    agents = ref.possible_agents
    rng = np.random.default_rng(4)
    seen = dict.fromkeys(("accepted", "committed", "illegal", "refused", "ended"), 0)
    for episode in range(3):
        obs, _ = ref.reset(seed=episode)
        fast.reset(seed=episode)
        masks = np.stack([obs[a]["action_mask"] for a in agents])
        while ref.agents:
            act = sample_masked(rng, masks)
            act[rng.random(n) < 0.5] = 0
            if rng.random() < 0.3:  # one masked-out request
                i = int(rng.integers(n))
                act[i] = int(rng.choice(np.flatnonzero(masks[i] == 0)))
            given = act.copy()
            try:
                o, r, te, tr, inf = ref.step(dict(zip(agents, act.tolist(), strict=True)))
            except ValueError as e:
                assert illegal_action == "raise"
                with pytest.raises(ValueError) as raised:
                    fast.step_arrays(act)
                assert str(raised.value) == str(e)
                seen["refused"] += 1
                continue  # nothing was stepped; both envs go on from the same state
            res = fast.step_arrays(act)
            np.testing.assert_array_equal(act, given)  # the caller's array is not written into
            assert isinstance(res, StepArrays)
            _assert_rows_are_dicts(res, o, agents)
            assert type(res.reward) is float and r == dict.fromkeys(agents, res.reward)
            assert type(res.terminated) is bool and te == dict.fromkeys(agents, res.terminated)
            assert type(res.truncated) is bool and tr == dict.fromkeys(agents, res.truncated)
            assert fast.agents == ref.agents
            assert list(inf) == agents
            for a, row in zip(agents, fast.robot_infos(res.info, res.accepted), strict=True):
                _assert_infos_equal(row, inf[a])
            np.testing.assert_array_equal(fast.state(), ref.state())
            seen["accepted"] += int(res.accepted.sum())
            seen["committed"] += res.info["ops_committed"]
            seen["illegal"] += res.info["ops_illegal"]
            seen["ended"] += res.terminated or res.truncated
            masks = res.action_masks.copy()
            # A copy: zeroing it (no-op included) must not make the next step's actions illegal.
            res.action_masks[:] = 0
    assert seen["ended"] == 3 and seen["accepted"] > 0 and seen["committed"] > 0
    if illegal_action == "noop":
        assert seen["illegal"] > 0 and seen["refused"] == 0
    else:
        assert seen["refused"] > 0 and seen["illegal"] == 0


def test_reset_arrays_is_reset_with_arrays() -> None:
    """Same seeds and options: ``reset_arrays`` is ``reset`` (state, draws, infos), as arrays."""
    kw = {"n_robots": 9, "max_steps": 3}
    ref, fast = parallel_env(**kw), parallel_env(**kw)
    agents = ref.possible_agents
    calls = [
        {"seed": 5},
        {},  # continues the seeded stream
        {"options": {"initial_tree": "path"}},
        {"seed": 7, "options": {"initial_tree": Tree.star(9)}},
        {},
    ]
    for kwargs in calls:
        obs, infos = ref.reset(**kwargs)
        res = fast.reset_arrays(**kwargs)
        assert isinstance(res, ResetArrays)
        _assert_rows_are_dicts(res, obs, agents)
        none = np.zeros(len(agents), bool)
        for a, row in zip(agents, fast.robot_infos(res.info, none), strict=True):
            _assert_infos_equal(row, infos[a])
        assert fast.tree == ref.tree and fast.agents == ref.agents
        np.testing.assert_array_equal(fast.positions, ref.positions)
        # The masks are a copy: zeroing them must not make a no-op illegal.
        res.action_masks[:] = 0
        r1 = ref.step_arrays(np.zeros(len(agents), np.int64))
        r2 = fast.step_arrays(np.zeros(len(agents), np.int64))
        np.testing.assert_array_equal(r1.observations, r2.observations)
        assert r1.info["ops_illegal"] == r2.info["ops_illegal"] == 0
    # Unknown option names are ignored silently, as by reset.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = fast.reset_arrays(seed=1, options={"colour": 1})
    obs, _ = ref.reset(seed=1)
    _assert_rows_are_dicts(res, obs, agents)


def test_compiled_request_gathers_match_the_mask_and_the_codec() -> None:
    # The module itself (the package's attribute of that name is the factory function).
    pe = importlib.import_module("swarm_env.env.parallel_env")
    rng = np.random.default_rng(3)
    env = parallel_env(n_robots=12)
    codec = env.codec
    n_bad = n_req = 0
    for episode in range(20):
        env.reset(seed=episode)
        masks = env._mask
        act = sample_masked(rng, masks.astype(bool))
        wild = rng.random(12) < 0.3  # any action, legal or not
        act[wild] = rng.integers(0, codec.n_actions, int(wild.sum()))
        legal = masks[np.arange(12), act] != 0
        n_bad += int(np.sum(~legal))
        act[~legal] = 0
        req = rng.permutation(np.flatnonzero(act))
        got = pe._request_args(req, act, env._slots, codec.kind, codec.first, codec.second)
        # Against the codec's own decoding: the kind and the robots in the addressed slots
        # (L has no second slot: its y is the sentinel N).
        for t, r in enumerate(req.tolist()):
            a = int(act[r])
            assert got[0][t] == codec.kind[a]
            assert got[1][t] == env._slots[r, codec.first[a]]
            if codec.second[a] >= 0:
                assert got[2][t] == env._slots[r, codec.second[a]]
            else:
                assert got[2][t] == 12
        n_req += len(req)
    assert n_bad > 0 and n_req > 0


def test_step_arrays_rejects_bad_actions_naming_the_fault() -> None:
    env = parallel_env(n_robots=6, max_steps=2)
    zeros = np.zeros(6, np.int64)
    with pytest.raises(RuntimeError, match=r"step_arrays\(\) called before reset\(\)"):
        env.step_arrays(zeros)
    env.reset(seed=0)
    A = env.codec.n_actions
    cases = [
        (np.zeros(5, np.int64), ValueError, r"shape \(6,\) \(one per robot.*got \(5,\)"),
        (np.zeros((6, 1), np.int64), ValueError, r"got \(6, 1\)"),
        (np.int64(0), ValueError, r"got \(\)"),
        (np.zeros(6), TypeError, "integer array, got dtype float64"),
        (np.zeros(6, bool), TypeError, "integer array, got dtype bool"),
        (np.array([0, 0, -1, 0, 0, 0]), ValueError, rf"robot_2: action -1 .* 0\.\.{A - 1}"),
        (np.array([0, A, 0, 0, 0, 0], np.uint8), ValueError, rf"robot_1: action {A} is out"),
    ]
    for bad, error, match in cases:
        with pytest.raises(error, match=match):
            env.step_arrays(bad)
    # The range message is the dict step's.
    with pytest.raises(ValueError) as raised:
        env.step({"robot_2": -1})
    assert "robot_2: action -1 is out of range" in str(raised.value)
    # Refused input steps nothing.
    ref = parallel_env(n_robots=6, max_steps=2)
    ref.reset(seed=0)
    res = env.step_arrays(zeros.astype(np.int32))
    o, *_ = ref.step(dict.fromkeys(ref.agents, 0))
    assert res.info["step"] == 1
    np.testing.assert_array_equal(
        res.observations, np.stack([o[a]["observation"] for a in ref.possible_agents])
    )
    assert env.step_arrays(zeros).truncated
    with pytest.raises(RuntimeError, match=r"step_arrays\(\) called after the episode ended"):
        env.step_arrays(zeros)


@pytest.mark.parametrize("encoding", ["linear", "saturating", "relative"])
def test_spaces_do_not_depend_on_the_swarm_size(encoding: str) -> None:
    # Up to MAX_SUPPORTED_ROBOTS the spaces are the same at every N, so a model trained at one
    # size resumes and fine-tunes at another; above it the degree bounds grow with N.
    def space(n: int):
        return SwarmEnv(n_robots=n, degree_encoding=encoding).observation_space("robot_0")

    assert all(space(n) == space(15) for n in (2, 8, 60, 250, 1000))
    with pytest.warns(UserWarning):
        big = space(1500)
    assert big != space(15) and big["observation"].shape == space(15)["observation"].shape
    env = SwarmEnv(n_robots=60, degree_encoding=encoding)
    obs, _ = env.reset(seed=1)
    assert all(space(15).contains(o) for o in obs.values())
