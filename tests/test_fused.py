"""The ``"fused"`` physics: agreement with the reference world to rounding, the same guarantees,
its hand-backs (safety filter, bearing ties, pair rebuilds), the watch semantics of
``World.advance`` and the env's ``physics`` option.

The fused physics is not bit-identical to the reference (its modulus, ``atan2`` and complex
products are numba's), so agreement is asserted to a tolerance far below any physical length
(1e-9 m) and far above rounding; the guarantees (every tree edge within ``R_range``, speed limit,
collision guard) are asserted exactly, as for the reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.env.config import SwarmConfig
from swarm_env.env.parallel_env import parallel_env
from swarm_env.world.params import WorldParams
from swarm_env.world.placement import random_connected_positions, random_spanning_tree
from swarm_env.world.safety import edge_lengths
from swarm_env.world.world import World

P = WorldParams()


def _start(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = random_connected_positions(n, rng, P)
    tree = random_spanning_tree(pos, P.R_range, rng)
    return pos, np.asarray(tree.edge_array(), dtype=np.intp).reshape(-1, 2)


def _attraction(edges: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray | None:
    """A tether (along a tree edge) and, where possible, a pull toward a non-neighbour."""
    if n < 3:
        return None
    u, v = edges[0]
    linked = {tuple(e) for e in edges.tolist()} | {tuple(e[::-1]) for e in edges.tolist()}
    far = [(a, b) for a in range(n) for b in range(n) if a != b and (a, b) not in linked]
    rows = [(int(u), int(v))]
    if far:
        rows.append(far[int(rng.integers(len(far)))])
    return np.array(rows, dtype=np.intp)


def _pair(n: int, seed: int) -> tuple[World, World, np.ndarray | None]:
    pos, edges = _start(n, seed)
    att = _attraction(edges, n, np.random.default_rng(seed + 1))
    return World(P, pos, edges), World(P, pos, edges, physics="fused"), att


@pytest.mark.parametrize("n", [2, 5, 15, 60])
@pytest.mark.parametrize("seed", [0, 1])
def test_one_tick_agrees_with_the_reference_to_rounding(n: int, seed: int) -> None:
    ref, fus, att = _pair(n, seed)
    ref.tick(att)
    fus.tick(att)
    assert fus.ticks == ref.ticks == 1
    assert np.abs(fus.positions - ref.positions).max() <= 1e-13
    assert np.abs(fus.velocities - ref.velocities).max() <= 1e-12


@pytest.mark.parametrize("n", [5, 15, 60])
def test_trajectories_agree_over_many_ticks_and_the_pair_list_is_rebuilt(n: int) -> None:
    ref, fus, att = _pair(n, 7)
    for _ in range(200):
        ref.tick(att)
    assert fus.advance(200, att) == 200
    assert fus.ticks == 200
    assert np.abs(fus.positions - ref.positions).max() <= 1e-9
    assert fus._pairs.builds > 1  # REBUILD hand-backs happened and the list stayed right


@pytest.mark.parametrize("seed", range(4))
def test_guarantees_hold_at_every_tick(seed: int) -> None:
    """Edges within R_range, speeds within v_max, no pair closer than min(r_collision, start)."""
    n = 15
    pos, edges = _start(n, 100 + seed)
    w = World(P, pos, edges, physics="fused")
    rng = np.random.default_rng(seed)
    iu, ju = np.triu_indices(n, 1)

    def min_gap(p: np.ndarray) -> float:
        return float(np.hypot(*(p[iu] - p[ju]).T).min())

    floor = min(P.r_collision, min_gap(w.positions)) * (1 - 1e-12)
    for _ in range(300):
        # Random attraction (changing every tick) drives robots together and edges long.
        m = int(rng.integers(0, 4))
        att = np.array([rng.choice(n, 2, replace=False) for _ in range(m)]).reshape(-1, 2)
        w.tick(att if m else None)
        assert edge_lengths(w.positions, w.edges).max() <= P.R_range
        assert np.hypot(*w.velocities.T).max() <= P.v_max * (1 + 1e-12)
        assert min_gap(w.positions) >= floor


def _stretched() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot 1 sits at R_range from robot 0 and is pulled away by an attraction to robot 2."""
    r = P.R_range * (1 - 1e-12)
    pos = np.array([[0.0, 0.0], [r, 0.0], [r + 1.8, 0.0], [-1.4, 0.0], [r + 1.0, 1.2]])
    edges = np.array([[0, 1], [1, 4], [4, 2], [0, 3]])
    att = np.array([[1, 2], [0, 3]])  # 1 pulled away from 0 (no tree edge); 0 tethered to 3
    return pos, edges, att


def test_a_stretched_edge_goes_through_the_reference_safety_filter() -> None:
    pos, edges, att = _stretched()
    ref, fus = World(P, pos, edges), World(P, pos, edges, physics="fused")
    calls: list[int] = []
    original = World._finish_tick

    def spy(self: World, v: np.ndarray, old: np.ndarray | None) -> None:
        calls.append(self.ticks)
        original(self, v, old)

    World._finish_tick = spy  # type: ignore[method-assign]
    try:
        fus.tick(att)
    finally:
        World._finish_tick = original  # type: ignore[method-assign]
    ref.tick(att)
    assert calls == [0]  # the kernel handed this tick back before moving
    assert ref.last_slowed > 0 and fus.last_slowed == ref.last_slowed
    assert edge_lengths(fus.positions, edges).max() <= P.R_range
    assert np.abs(fus.positions - ref.positions).max() <= 1e-13


@pytest.mark.parametrize("attract", [None, [[3, 2]], [[1, 0], [3, 2]]])
def test_a_bearing_tie_runs_the_reference_tick_bit_for_bit(attract) -> None:
    """The tie's hand-back keeps the attraction (a tether 1 -> 0 and a pull 3 -> 2 here)."""
    # Robots 1 and 2 lie on the same ray from robot 0: equal bearings, so equal sort keys.
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.5]])
    edges = np.array([[0, 1], [0, 2], [0, 3]])
    att = None if attract is None else np.array(attract)
    ref, fus = World(P, pos, edges), World(P, pos, edges, physics="fused")
    ref.tick(att)
    fus.tick(att)
    assert np.array_equal(fus.positions, ref.positions)  # the reference itself ran this tick
    ref.tick(att)  # the attraction is still installed for the next tick
    fus.tick(att)
    assert np.abs(fus.positions - ref.positions).max() <= 1e-13


def test_advance_stops_after_the_tick_a_watched_group_becomes_ready() -> None:
    """A leaf transfer's pull: robot 3 is drawn to robot 2; the group is ready once the new link
    3-2 is within the limit. Both physics stop at that tick, and the reference does so at the
    first tick where the scheduler's test holds."""
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [0.0, 1.5]])
    edges = np.array([[0, 1], [1, 2], [0, 3]])
    att = np.array([[3, 2], [2, 0]])
    watch = np.array([[3, 2]], dtype=np.int64)
    owner = np.zeros(1, dtype=np.int64)
    limit2 = 1.2**2
    stops = []
    for physics in ("reference", "fused"):
        w = World(P, pos, edges, physics=physics)
        k = w.advance(10_000, att, watch, owner, 1, limit2)
        d = w.positions[3] - w.positions[2]
        assert d @ d <= limit2
        stops.append(k)
    probe = World(P, pos, edges)
    first = 0
    while True:
        probe.tick(att)
        first += 1
        d = probe.positions[3] - probe.positions[2]
        if d @ d <= limit2:
            break
    assert stops == [first, first]
    assert 1 < first < 10_000


def test_advance_validates_its_arguments() -> None:
    pos, edges = _start(5, 0)
    w = World(P, pos, edges, physics="fused")
    with pytest.raises(ValueError, match="max_ticks must be >= 0"):
        w.advance(-1)
    with pytest.raises(ValueError, match="watch must be"):
        w.advance(1, None, np.zeros((2, 3), np.int64), np.zeros(2, np.int64), 1, 1.0)
    assert w.advance(0) == 0 and w.ticks == 0


def test_physics_option_is_validated() -> None:
    assert SwarmConfig().physics == "reference"
    with pytest.raises(ValueError, match="physics"):
        SwarmConfig(physics="fast")


def _replay(physics: str, seed: int, actions: list[np.ndarray] | None, steps: int):
    env = parallel_env(n_robots=15, max_steps=steps, physics=physics)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    taken, positions, edges, counts = [], [], [], []
    for t in range(steps):
        if actions is None:
            masks = np.stack([obs[a]["action_mask"] for a in env.possible_agents])
            act = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        else:
            act = actions[t]
        taken.append(act)
        obs, *_ = env.step(dict(zip(env.possible_agents, act.tolist(), strict=True)))
        positions.append(env.unwrapped._world.positions.copy())
        edges.append(sorted(map(tuple, env.unwrapped.tree.edge_array().tolist())))
        counts.append(dict(env.unwrapped._counts))
        if not env.agents:
            break
    return taken, positions, edges, counts


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_env_steps_agree_with_the_reference_physics(seed: int) -> None:
    """Random legal actions, replayed on the fused physics: the same commits, aborts and trees
    at every step, positions within 1e-9 m, for 40 steps (200 ticks) with operations."""
    acts, pos_r, edges_r, counts_r = _replay("reference", seed, None, 40)
    _, pos_f, edges_f, counts_f = _replay("fused", seed, acts, 40)
    assert edges_f == edges_r
    assert counts_f == counts_r
    assert sum(c["committed"] for c in counts_r) > 5  # operations really happened
    assert max(np.abs(a - b).max() for a, b in zip(pos_f, pos_r, strict=True)) <= 1e-9


@pytest.fixture
def advance_log(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Count the ticks ``World.advance`` runs and check every tree edge after each call (the
    ticks inside one call are covered by the kernel's margined test, asserted above)."""
    log = {"ticks": 0, "switches": 0, "calls": 0}
    advance, set_edges = World.advance, World.set_edges

    def lengths(w: World) -> np.ndarray:
        e = w.edges
        return np.linalg.norm(w.positions[e[:, 0]] - w.positions[e[:, 1]], axis=1)

    def checked_advance(self, *args, **kwargs):
        k = advance(self, *args, **kwargs)
        assert lengths(self).max() <= self.params.R_range, "a tree edge exceeds R_range"
        log["ticks"] += k
        log["calls"] += 1
        return k

    def checked_set_edges(self, edges):
        set_edges(self, edges)
        assert lengths(self).max() <= self.params.R_range, "a new link is out of range"
        log["switches"] += 1

    monkeypatch.setattr(World, "advance", checked_advance)
    monkeypatch.setattr(World, "set_edges", checked_set_edges)
    return log


@pytest.mark.parametrize(
    ("n", "steps", "options"),
    [
        (7, 400, {"target": "min", "max_steps": 120}),
        (15, 600, {"op_timeout": 0.4, "target": "min"}),  # many aborts: timeouts end advances
        (15, 300, {"objective": "coverage", "max_steps": 150}),
        (60, 300, {"target": "min"}),
    ],
)
def test_env_invariants_under_random_play_with_fused_physics(n, steps, options, advance_log):
    """The invariant checks of ``tests/test_env_invariants.py`` (spanning tree, links = tree
    edges, locks = pending operations, commits explain the tree, counters, rewards, spaces), on
    the fused physics, where a step runs its ticks through ``World.advance``."""
    from test_env_invariants import play

    env = parallel_env(n_robots=n, physics="fused", **options)
    totals = play(env, steps, seed=n, log=advance_log)
    assert advance_log["ticks"] == steps * env.config.ticks_per_step
    assert totals["committed"] > 0 and advance_log["switches"] > 0
    # Several ticks per call on average: the fusion really happened.
    assert advance_log["calls"] < advance_log["ticks"]
    if options.get("op_timeout", 10) < 1:
        assert totals["aborted"] > 0


def test_a_copied_fused_world_continues_exactly_as_the_original() -> None:
    import copy
    import pickle

    _, fus, att = _pair(15, 3)
    fus.advance(30, att)
    twins = [copy.deepcopy(fus), pickle.loads(pickle.dumps(fus))]
    fus.advance(60, att)
    for w in twins:
        assert w.physics == "fused"
        w.advance(60, att)
        assert np.array_equal(w.positions, fus.positions) and w.ticks == fus.ticks
