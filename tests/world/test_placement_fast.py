"""The env-reset placement functions give the same bits as before their speed-up.

Every held-out benchmark seed is defined by :func:`random_connected_positions` and
:func:`random_spanning_tree`, so the faster versions must return bit-identical results for the
same generator state *and* leave the generator in the same state (same draws, same order, same
sizes). The ``_reference_*`` functions below are the implementations as they were before the
speed-up (commit e034f70), copied verbatim except for their names: the oracles every test
compares the current functions with.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env
from swarm_env.world import placement
from swarm_env.world.controller import close_pairs
from swarm_env.world.params import WorldParams
from swarm_env.world.placement import (
    _check_common,
    _separation,
    random_connected_positions,
    random_spanning_tree,
)
from swarm_env.world.safety import _as_points, pair_lengths

P = WorldParams()
parallel_env_module = importlib.import_module("swarm_env.env.parallel_env")

# ---------------------------------------------------------------- the pre-change implementations

_REFERENCE_BATCH = 8


class _ReferenceGrid:
    def __init__(self, s: float) -> None:
        self.s = s
        self.s2 = s * s
        self.cells: dict[tuple[int, int], list[tuple[float, float]]] = {}

    def add(self, x: float, y: float) -> None:
        key = (math.floor(x / self.s), math.floor(y / self.s))
        self.cells.setdefault(key, []).append((x, y))

    def free(self, x: float, y: float) -> bool:
        cx, cy = math.floor(x / self.s), math.floor(y / self.s)
        s2 = self.s2
        cells = self.cells
        for i in (cx - 1, cx, cx + 1):
            for j in (cy - 1, cy, cy + 1):
                for px, py in cells.get((i, j), ()):
                    dx = x - px
                    dy = y - py
                    if dx * dx + dy * dy < s2:
                        return False
        return True

    def first_free(self, cand: NDArray[np.float64]) -> int:
        for k, (x, y) in enumerate(cand.tolist()):
            if self.free(x, y):
                return k
        return -1


def _reference_random_connected_positions(
    n: int,
    rng: np.random.Generator,
    params: WorldParams,
    *,
    min_separation: float | None = None,
    max_tries: int = 2000,
) -> NDArray[np.float64]:
    n = _check_common(n, rng, params)
    s = _separation(min_separation, params.r_repulsion, params)
    if isinstance(max_tries, bool) or not isinstance(max_tries, int) or max_tries < 1:
        raise ValueError(f"max_tries must be an integer >= 1, got {max_tries!r}")
    R = params.R_mission
    pos = np.zeros((n, 2))
    grid = _ReferenceGrid(s)
    grid.add(0.0, 0.0)
    for i in range(1, n):
        tries = 0
        while True:
            if tries >= max_tries:
                raise ValueError(
                    f"could not place robot {i} of {n} within R_mission = {R} of an earlier robot "
                    f"and >= min_separation = {s} from all others after {max_tries} tries; "
                    "lower min_separation or raise max_tries"
                )
            b = min(_REFERENCE_BATCH, max_tries - tries)
            tries += b
            parent = rng.integers(0, i, size=b)
            r = (R * (1 - 1e-9)) * np.sqrt(rng.random(b))  # margin: any distance formula agrees
            phi = rng.random(b) * (2 * np.pi)
            base = pos[parent]
            off = np.empty((b, 2))
            np.multiply(r, np.cos(phi), out=off[:, 0])
            np.multiply(r, np.sin(phi), out=off[:, 1])
            cand = base + off
            dp = cand - base
            cand = cand[np.hypot(dp[:, 0], dp[:, 1]) <= R]  # exact check, not the sampled radius
            k = grid.first_free(cand)
            if k >= 0:
                pos[i] = cand[k]
                grid.add(*cand[k].tolist())
                break
    return pos


def _reference_csr_lists(
    a: NDArray[np.intp], b: NDArray[np.intp], n: int
) -> tuple[list, list, list]:
    counts = np.bincount(a, minlength=n)
    indptr = [0, *np.cumsum(counts).tolist()]
    return indptr, b[np.lexsort((b, a))].tolist(), counts.tolist()


def _reference_reached_from_0(indptr: list[int], indices: list[int], n: int) -> list[bool]:
    seen = [False] * n
    seen[0] = True
    stack = [0]
    while stack:
        u = stack.pop()
        for w in indices[indptr[u] : indptr[u + 1]]:
            if not seen[w]:
                seen[w] = True
                stack.append(w)
    return seen


def _reference_random_spanning_tree(
    positions: ArrayLike, radius: float, rng: np.random.Generator
) -> Tree:
    pos = _as_points("positions", positions)
    n = pos.shape[0]
    if n < 1:
        raise ValueError("positions must hold at least one robot (N >= 1)")
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be finite and > 0, got {radius!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if n == 1:
        return Tree(1, [])
    pairs = close_pairs(pos, float(radius) * (1 + 1e-12))
    z = pos.view(np.complex128)[:, 0]
    pairs = pairs[pair_lengths(z, np.ascontiguousarray(pairs.T).reshape(-1)) <= radius]
    a = np.concatenate((pairs[:, 0], pairs[:, 1]))
    b = np.concatenate((pairs[:, 1], pairs[:, 0]))
    indptr, indices, deg = _reference_csr_lists(a, b, n)
    reached = _reference_reached_from_0(indptr, indices, n)
    if not all(reached):
        adj = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(n, n)).tocsr()
        ncomp, _ = connected_components(adj, directed=False)
        lost = reached.index(False)
        raise ValueError(
            f"disk graph of radius {radius} is disconnected ({ncomp} components; robot {lost} "
            "is not connected to robot 0): no spanning tree exists"
        )
    root = int(rng.integers(n))
    in_tree = [False] * n
    in_tree[root] = True
    nxt = [-1] * n
    buf: list[float] = []
    pos_in_buf = 0
    for start in range(n):
        u = start
        while not in_tree[u]:
            if pos_in_buf == len(buf):
                buf = rng.random(4096).tolist()
                pos_in_buf = 0
            r = buf[pos_in_buf]
            pos_in_buf += 1
            w = indices[indptr[u] + int(r * deg[u])]
            nxt[u] = w
            u = w
        u = start
        while not in_tree[u]:
            in_tree[u] = True
            u = nxt[u]
    return Tree(n, [(i, nxt[i]) for i in range(n) if i != root])


# ---------------------------------------------------------------- helpers


def _twin_rngs(seed: int, kind: str = "pcg64", odd: bool = False):
    """Two generators in the same state; ``odd`` leaves half a 64-bit draw buffered (the
    ``has_uint32`` part of the state that bounded integer draws use)."""
    bg = {
        "pcg64": np.random.PCG64,
        "pcg64dxsm": np.random.PCG64DXSM,
        "mt19937": np.random.MT19937,
        "philox": np.random.Philox,
        "sfc64": np.random.SFC64,
    }[kind]
    out = []
    for _ in range(2):
        g = np.random.Generator(bg(seed))
        if odd:
            g.integers(0, 10, size=3)
        out.append(g)
    return out


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


def _same_state(r1: np.random.Generator, r2: np.random.Generator) -> bool:
    """Whether the two generators are in the same state (MT19937's holds an array)."""
    return _same(r1.bit_generator.state, r2.bit_generator.state)


def _assert_same_tree(t: Tree, ref: Tree) -> None:
    assert isinstance(t, Tree)
    assert t == ref
    assert t.n == ref.n and t.edges() == ref.edges()
    assert t._adj == ref._adj
    assert all(type(v) is int for row in t._adj for v in row)


def _run_both(fn, ref_fn, r1, r2, *args, **kwargs):
    """``(result, reference result)``, or the two ValueError messages."""
    try:
        got = fn(*args, rng=r1, **kwargs)
    except ValueError as e:
        got = ("ValueError", str(e))
    try:
        want = ref_fn(*args, rng=r2, **kwargs)
    except ValueError as e:
        want = ("ValueError", str(e))
    return got, want


def _rcp(n, rng, **kw):
    return random_connected_positions(n, rng, P, **kw)


def _ref_rcp(n, rng, **kw):
    return _reference_random_connected_positions(n, rng, P, **kw)


# ---------------------------------------------------------------- random_connected_positions

SIZES = [1, 2, 3, 5, 15, 40, 120, 200]


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("sep", [None, 0.25, 0.6, 1.2])
def test_positions_bit_identical(n: int, sep: float | None) -> None:
    for seed in range(40 if n <= 40 else 6):
        r1, r2 = _twin_rngs(seed, odd=seed % 2 == 1)
        got, want = _run_both(_rcp, _ref_rcp, r1, r2, n, min_separation=sep)
        assert not isinstance(want, tuple), want  # these settings all place every robot
        assert got.dtype == want.dtype and got.shape == want.shape == (n, 2)
        assert got.flags.c_contiguous
        assert np.array_equal(got, want), (n, sep, seed)
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))  # signs of zeros too
        assert _same_state(r1, r2), (n, sep, seed)


@pytest.mark.parametrize("kind", ["pcg64dxsm", "mt19937", "philox", "sfc64"])
def test_positions_bit_identical_other_bit_generators(kind: str) -> None:
    for seed in range(10):
        for n in (15, 60):
            r1, r2 = _twin_rngs(seed, kind, odd=seed % 2 == 0)
            got, want = _run_both(_rcp, _ref_rcp, r1, r2, n)
            assert np.array_equal(got, want) and _same_state(r1, r2), (kind, seed, n)


@pytest.mark.parametrize("max_tries", [1, 3, 8, 9, 20, 100])
def test_positions_failures_identical(max_tries: int) -> None:
    # Crowded settings where some seeds run out of tries: same message, same draws consumed.
    failures = 0
    for seed in range(12):
        r1, r2 = _twin_rngs(seed)
        got, want = _run_both(_rcp, _ref_rcp, r1, r2, 40, min_separation=1.4, max_tries=max_tries)
        if isinstance(want, tuple):
            failures += 1
            assert got == want
        else:
            assert np.array_equal(got, want)
        assert _same_state(r1, r2)
    assert failures > 0  # the test does exercise the failure path


def test_positions_disk_test_agrees_with_the_references_hypot() -> None:
    # The placement keeps the reference's margin (radius <= R (1 - 1e-9)) and decides the in-disk
    # test by the squared offset; the reference used np.hypot of the same offsets. Far from the
    # origin (where the offset's rounding is largest) both accept every candidate.
    rng = np.random.default_rng(3)
    R = P.R_mission
    r_max = R * (1 - 1e-9)
    m = 200_000
    base = rng.uniform(-1e4, 1e4, (m, 2))
    r = r_max * np.sqrt(np.concatenate((rng.random(m - 1000), np.ones(1000))))
    phi = rng.random(m) * 2 * np.pi
    cand = base + np.stack((r * np.cos(phi), r * np.sin(phi)), axis=1)
    dp = cand - base
    assert (dp[:, 0] * dp[:, 0] + dp[:, 1] * dp[:, 1] <= R * R).all()
    assert (np.hypot(dp[:, 0], dp[:, 1]) <= R).all()
    # and the squared test does reject what lies beyond R
    out = np.array([[R * (1 + 1e-12), 0.0], [R, 1e-6]])
    assert not (out[:, 0] * out[:, 0] + out[:, 1] * out[:, 1] <= R * R).any()


# ---------------------------------------------------------------- random_spanning_tree


def _line(n: int, step: float) -> NDArray[np.float64]:
    return np.stack((np.arange(n) * step, np.zeros(n)), axis=1)


@pytest.mark.parametrize("n", SIZES + [250])
@pytest.mark.parametrize("radius", [P.R_mission, P.R_range, 5.0])
def test_spanning_tree_bit_identical(n: int, radius: float) -> None:
    for seed in range(25 if n <= 40 else 5):
        pos = _reference_random_connected_positions(n, np.random.default_rng(10**6 + seed), P)
        r1, r2 = _twin_rngs(seed, odd=seed % 3 == 1)
        got = random_spanning_tree(pos, radius, r1)
        want = _reference_random_spanning_tree(pos, radius, r2)
        _assert_same_tree(got, want)
        assert _same_state(r1, r2), (n, radius, seed)


@pytest.mark.parametrize("kind", ["pcg64dxsm", "mt19937", "philox", "sfc64"])
def test_spanning_tree_bit_identical_other_bit_generators(kind: str) -> None:
    for seed in range(8):
        pos = _reference_random_connected_positions(30, np.random.default_rng(seed), P)
        r1, r2 = _twin_rngs(seed, kind, odd=seed % 2 == 1)
        _assert_same_tree(
            random_spanning_tree(pos, P.R_range, r1),
            _reference_random_spanning_tree(pos, P.R_range, r2),
        )
        assert _same_state(r1, r2)


@pytest.mark.parametrize("n", [40, 150])
def test_spanning_tree_long_walks_cross_blocks(n: int) -> None:
    # A path (robots 1 m apart on a line, radius R_mission) or a ladder has hitting times
    # ~ n**2, so at n = 150 the walk draws several 4096-number blocks.
    ladder = np.concatenate((_line(n // 2, 1.0), _line(n - n // 2, 1.0) + [0.0, 1.0]))
    for pos in (_line(n, 1.0), ladder):
        multi_block = 0
        for seed in range(4):
            r1, r2 = _twin_rngs(seed, odd=seed == 1)
            start = r2.bit_generator.state
            _assert_same_tree(
                random_spanning_tree(pos, P.R_mission, r1),
                _reference_random_spanning_tree(pos, P.R_mission, r2),
            )
            assert _same_state(r1, r2)
            probe = np.random.Generator(np.random.PCG64())
            probe.bit_generator.state = start
            probe.integers(n)
            probe.random(4096)
            multi_block += not _same_state(probe, r2)  # the walk used more than one block
        assert multi_block >= (1 if n == 150 else 0)


def test_spanning_tree_disconnected_identical() -> None:
    pos = np.concatenate((_line(5, 1.0), _line(4, 1.0) + [20.0, 0.0], [[0.0, 9.0]]))
    for radius in (1.5, 2.5):
        r1, r2 = _twin_rngs(0)
        got, want = _run_both(random_spanning_tree, _reference_random_spanning_tree, r1, r2,
                              pos, radius)  # fmt: skip
        assert isinstance(want, tuple) and got == want
        assert "3 components" in got[1] and "robot 5 is not connected" in got[1]
        assert _same_state(r1, r2)


def test_spanning_tree_bad_arguments_identical() -> None:
    for args in (
        (np.zeros((0, 2)), 1.0),
        (np.zeros((3, 3)), 1.0),
        (np.zeros((2, 2)), float("nan")),
        (np.array([[0.0, 0.0], [np.inf, 0.0]]), 1.0),
    ):
        r1, r2 = _twin_rngs(0)
        got, want = _run_both(random_spanning_tree, _reference_random_spanning_tree, r1, r2,
                              *args)  # fmt: skip
        assert isinstance(want, tuple) and got == want


def test_graph_kernel_is_csr_lists() -> None:
    # The walk indexes these arrays; they must be the reference's CSR lists entry for entry, and
    # the reach flags those of its list search, for any pair order (the k-d tree's is not sorted).
    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(1, 60))
        pairs = rng.integers(0, n, (int(rng.integers(0, 4 * n)), 2))
        pairs = np.unique(np.sort(pairs[pairs[:, 0] != pairs[:, 1]], axis=1), axis=0)
        rng.shuffle(pairs)
        pairs = np.ascontiguousarray(pairs, dtype=np.intp).reshape(-1, 2)
        if rng.random() < 0.5:
            pairs = np.ascontiguousarray(pairs[:, ::-1])
        a = np.concatenate((pairs[:, 0], pairs[:, 1]))
        b = np.concatenate((pairs[:, 1], pairs[:, 0]))
        indptr, indices, deg = _reference_csr_lists(a, b, n)
        gp, gi, reached = placement._graph(pairs, n)
        assert gp.tolist() == indptr and gi.tolist() == indices
        assert reached.tolist() == _reference_reached_from_0(indptr, indices, n)


# ---------------------------------------------------------------- the env reset


def test_env_reset_observations_identical(monkeypatch) -> None:
    def reset_all(seeds):
        env = parallel_env(n_robots=15)
        out = []
        for s in seeds:
            obs, infos = env.reset(seed=s)
            out.append((obs, env._world.positions.copy(), env.tree))
        return out

    seeds = range(12)
    new = reset_all(seeds)
    monkeypatch.setattr(
        parallel_env_module, "random_connected_positions", _reference_random_connected_positions
    )
    monkeypatch.setattr(
        parallel_env_module, "random_spanning_tree", _reference_random_spanning_tree
    )
    old = reset_all(seeds)
    assert parallel_env_module.random_spanning_tree is _reference_random_spanning_tree
    for (obs, pos, tree), (obs0, pos0, tree0) in zip(new, old, strict=True):
        assert np.array_equal(pos, pos0)
        _assert_same_tree(tree, tree0)
        assert obs.keys() == obs0.keys()
        for agent in obs:
            assert obs[agent].keys() == obs0[agent].keys()
            for key in obs[agent]:
                assert np.array_equal(obs[agent][key], obs0[agent][key]), (agent, key)


def test_state_comparison_sees_one_draw() -> None:
    # The state checks above are only as good as _same_state.
    for kind in ("pcg64", "mt19937", "philox", "sfc64"):
        r1, r2 = _twin_rngs(3, kind)
        assert _same_state(r1, r2)
        r2.integers(0, 10)  # half a 64-bit draw: only has_uint32 / the buffer changes
        assert not _same_state(r1, r2)


def test_realise_tree_unchanged_by_grid(monkeypatch) -> None:
    # realise_tree shares the separation grid; the one-cell lookup must decide as the 3 x 3 one.
    trees = [Tree.path(30), Tree.star(40), Tree.star(70)]
    for seed in range(6):
        pos = _reference_random_connected_positions(60, np.random.default_rng(seed), P)
        trees.append(_reference_random_spanning_tree(pos, P.R_range, np.random.default_rng(seed)))
    got = []
    for t in trees:
        rng = np.random.default_rng(7)
        got.append((placement.realise_tree(t, rng, P), rng.bit_generator.state))
    monkeypatch.setattr(placement, "_Grid", _ReferenceGrid)
    for t, (pos, state) in zip(trees, got, strict=True):
        rng = np.random.default_rng(7)
        assert np.array_equal(pos, placement.realise_tree(t, rng, P))
        assert state == rng.bit_generator.state
