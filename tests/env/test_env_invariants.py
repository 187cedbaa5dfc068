"""Invariants of the environment under random masked play, checked at every step and tick.

* the tree is a spanning tree at every step, and the world's links are exactly its edges;
* every tree edge is within ``R_range`` after every world call and after every edge switch;
* the locked set is exactly the union of the pending operations' involved sets, which are
  disjoint, and every pending operation is still valid (its involved set unchanged);
* every committed operation is ``Operation.apply`` on the tree before it (the step's commits,
  applied in order to the tree before the step, give the tree after it);
* counters, rewards, terminations and observation bounds are consistent.
"""

from __future__ import annotations

import math
from functools import reduce

import networkx as nx
import numpy as np
import pytest

from swarm_env.env.actions import sample_masked
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env
from swarm_env.world.world import World


@pytest.fixture
def tick_log(monkeypatch):
    """Check every tree edge after every ``World.advance`` call (the env's ticks; inside a call
    the world checks every tick itself, tests/world/test_world.py) and edge switch; count both."""
    log = {"ticks": 0, "switches": 0}
    advance, set_edges = World.advance, World.set_edges

    def lengths(w: World) -> np.ndarray:
        e = w.edges
        return np.linalg.norm(w.positions[e[:, 0]] - w.positions[e[:, 1]], axis=1)

    def checked_advance(self, *args):
        k = advance(self, *args)
        assert lengths(self).max() <= self.params.R_range, "a tree edge exceeds R_range"
        log["ticks"] += k
        return k

    def checked_set_edges(self, edges):
        set_edges(self, edges)
        assert lengths(self).max() <= self.params.R_range, "a new link is out of range"
        log["switches"] += 1

    monkeypatch.setattr(World, "advance", checked_advance)
    monkeypatch.setattr(World, "set_edges", checked_set_edges)
    return log


def check_step_invariants(env, tree_before: Tree) -> None:
    n = env.n
    tree = env.tree
    # A spanning tree: re-validated from scratch, and by networkx.
    assert Tree(n, tree.edges()) == tree
    assert nx.is_tree(tree.to_networkx()) and tree.n == n
    world_edges = {tuple(sorted(map(int, e))) for e in env.world.edges}
    assert world_edges == set(tree.edges())
    # The commits of the step, applied in order, explain the new tree.
    assert reduce(lambda t, op: op.apply(t), env.last_commits, tree_before) == tree
    # Locks are exactly the union of the pending operations' (disjoint) involved sets.
    sched = env._scheduler
    union: set[int] = set()
    for p, op in enumerate(sched.pending):
        # The scheduler's rows of operation p: one attraction row per involved robot, and its
        # removed and added edges.
        rows = sched._rows
        inv = rows.attract[rows.att_owner == p, 0].tolist()
        removed = set(map(tuple, rows.removed[rows.add_owner == p].tolist()))
        added = set(map(tuple, rows.added[rows.add_owner == p].tolist()))
        assert not set(inv) & union, "two pending operations share a robot"
        union |= set(inv)
        # Still valid on the current tree, with the same robots and edges as at acceptance.
        assert op.involved(tree) == frozenset(inv) and len(inv) == len(set(inv))
        assert op.added_edges(tree) == frozenset(added)
        assert op.removed_edges(tree) == frozenset(removed)
    assert set(np.flatnonzero(env.locked).tolist()) == union
    assert tuple(sched.pending) == env.pending


def play(env, steps: int, seed: int, log) -> dict[str, int]:
    """Random masked play with all checks; returns totals over the episodes played."""
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    space = env.observation_space(env.agents[0])
    totals = {"started": 0, "committed": 0, "aborted": 0, "rejected": 0, "episodes": 1}
    totals["steps_with_pending"] = 0
    potential = infos[env.agents[0]]["potential"]
    cfg = env.config
    for t in range(steps):
        masks = np.stack([obs[a]["action_mask"] for a in env.agents])
        act = sample_masked(rng, masks)
        before = env.tree
        ticks0 = log["ticks"]
        obs, rew, term, trunc, infos = env.step(dict(zip(env.agents, act.tolist(), strict=True)))
        assert log["ticks"] - ticks0 == cfg.ticks_per_step
        check_step_invariants(env, before)

        agents = list(infos)
        i0 = infos[agents[0]]
        # One shared reward, termination and truncation for the team.
        assert len(set(rew.values())) == 1 and len(set(term.values())) == 1
        assert len(set(trunc.values())) == 1
        expected = cfg.potential_scale * (i0["potential"] - potential) - (
            cfg.op_cost * i0["ops_started"]
            + cfg.reject_cost * i0["ops_rejected"]
            + cfg.illegal_cost * i0["ops_illegal"]
            + cfg.abort_cost * i0["ops_aborted"]
        )
        assert rew[agents[0]] == pytest.approx(expected, rel=1e-12, abs=1e-12)
        potential = i0["potential"]
        assert i0["ops_illegal"] == 0  # masked play is never illegal
        assert sum(infos[a]["accepted"] for a in agents) == i0["ops_started"]
        assert i0["ops_started"] + i0["ops_rejected"] == int(np.count_nonzero(act))
        assert (
            i0["ops_started_total"] - i0["ops_committed_total"] - i0["ops_aborted_total"]
            == i0["n_pending"]
            == len(env.pending)
        )
        assert len(env.last_commits) == i0["ops_committed"]
        assert i0["lambda2_tree"] > 0 and math.isfinite(i0["lambda2_tree"])
        assert i0["degree_histogram"].sum() == env.n
        assert i0["step"] == (t + 1 if totals["episodes"] == 1 else i0["step"])
        if t % 7 == 0:
            for a in agents:
                assert space.contains(obs[a]), a
        for k in ("started", "committed", "aborted", "rejected"):
            totals[k] += i0[f"ops_{k}"]
        totals["steps_with_pending"] += bool(env.pending)
        if term[agents[0]]:
            assert env.pending == () and env.agents == []
        if not env.agents:
            obs, infos = env.reset()
            potential = infos[env.agents[0]]["potential"]
            totals["episodes"] += 1
    return totals


@pytest.mark.parametrize(
    ("n", "steps", "options"),
    [
        (2, 200, {}),
        (3, 300, {"target": "min"}),
        (7, 500, {"target": "min", "max_steps": 120}),
        (7, 400, {"max_neighbors": 2}),  # hidden neighbours on every hub
        (15, 600, {"op_timeout": 0.4, "target": "min"}),  # many aborts
        (15, 400, {"objective": "coverage", "max_steps": 150}),
        (60, 500, {"target": "min"}),
    ],
)
def test_invariants_under_random_masked_play(n, steps, options, tick_log) -> None:
    env = parallel_env(n_robots=n, **options)
    totals = play(env, steps, seed=n, log=tick_log)
    assert tick_log["ticks"] == steps * env.config.ticks_per_step
    if n >= 3:
        # The run exercised what it claims to check.
        assert totals["committed"] > 0 and tick_log["switches"] > 0
    if n >= 7:
        assert totals["rejected"] > 0
        if env.config.op_timeout > env.config.step_duration:
            assert totals["steps_with_pending"] > 0
    if options.get("op_timeout", 10) < 1:
        assert totals["aborted"] > 0
    if n == 2:
        assert totals["started"] == 0  # no operation exists on a single edge
