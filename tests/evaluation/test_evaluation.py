"""Tests of evaluation/: measurement functions on hand-built cases, the runner, the benchmark."""

from __future__ import annotations

import csv
import itertools
import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluation import runner as runner_mod
from evaluation.benchmark import main as benchmark_main
from evaluation.metrics import (
    SERIES,
    ArrangementCriteria,
    EpisodeRecorder,
    Target,
    bearing_gaps,
    degree_counts,
    disk_graph_connected,
    disk_graph_lambda2,
    evenness_error,
    link_losses,
    operation_rounds,
    path_lower_bound,
    settled,
    spread_error,
    star_lower_bound,
    straightness_error,
)
from evaluation.runner import (
    PolicyEntry,
    register_prefix,
    resolve_policy,
    run_policy,
    settle_step,
)
from evaluation.summary import Stat, markdown_table, summarise
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env

ALL_POLICIES = ["star", "line", "planner", "random", "noop"]


def polar(center: tuple[float, float], angles_deg: list[float], r: float = 1.0) -> np.ndarray:
    a = np.radians(angles_deg)
    return np.c_[center[0] + r * np.cos(a), center[1] + r * np.sin(a)]


class MaskedRandom:
    """A uniformly random policy over unmasked actions (local to the tests)."""

    name = "test-random"
    centralised = False

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observations):
        return {
            a: int(self.rng.choice(np.flatnonzero(o["action_mask"])))
            for a, o in observations.items()
        }


class Idle:
    name = "test-idle"
    centralised = False

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observations):
        return dict.fromkeys(observations, 0)


# ---------------------------------------------------------------------------- geometry
def test_straightness_of_a_straight_and_a_bent_path():
    tree = Tree.path(4)
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.5, 0.0]])
    assert straightness_error(tree, line) == pytest.approx(0.0, abs=1e-9)
    # Robot 2's angle is 150°: its third neighbour is turned 30° off the line.
    bent = line.copy()
    bent[3] = [2.0 + math.cos(math.radians(30)), math.sin(math.radians(30))]
    assert straightness_error(tree, bent) == pytest.approx(30.0)
    # A fold back (angle 0) is the worst case.
    folded = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0], [3.0, 3.0]])
    assert straightness_error(tree, folded) == pytest.approx(180.0)
    assert straightness_error(Tree.path(2), line[:2]) == 0.0


def test_straightness_rejects_a_non_path():
    with pytest.raises(ValueError, match="path"):
        straightness_error(Tree.star(4), polar((0, 0), [0, 90, 180, 270]))


def test_evenness_of_even_and_uneven_stars():
    n = 7
    even = np.vstack([[0.0, 0.0], polar((0, 0), [60.0 * i + 5 for i in range(6)], 1.5)])
    assert evenness_error(Tree.star(n), even) == pytest.approx(0.0, abs=1e-9)
    # Move one leaf by 15°: its two gaps become 45° and 75°, i.e. ±25 % of the ideal 60°.
    uneven = even.copy()
    uneven[3] = polar((0, 0), [60.0 * 2 + 5 + 15], 1.5)[0]
    assert evenness_error(Tree.star(n), uneven) == pytest.approx(0.25)
    # The hub need not be robot 0; the leaves' radius does not matter.
    t = Tree.star(n, center=4)
    pos = np.empty((n, 2))
    pos[4] = [2.0, -1.0]
    radii = np.array([1.0, 2.0, 1.0, 3.0, 1.0, 1.5])[:, None]
    a = np.radians(60.0 * np.arange(6))
    pos[[0, 1, 2, 3, 5, 6]] = pos[4] + radii * np.c_[np.cos(a), np.sin(a)]
    assert evenness_error(t, pos) == pytest.approx(0.0, abs=1e-9)


def test_evenness_rejects_a_non_star():
    with pytest.raises(ValueError, match="star"):
        evenness_error(Tree.path(5), np.arange(10.0).reshape(5, 2))


def test_bearing_gaps_against_sorted_angles():
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]])
    gaps = bearing_gaps(pos, 0, [3, 1, 2])
    # bearings sorted: robot 3 at -135°, robot 1 at 0°, robot 2 at 90°
    assert gaps == pytest.approx([3 * math.pi / 4, math.pi / 2, 3 * math.pi / 4])
    assert bearing_gaps(pos, 0, [2]) == pytest.approx([2 * math.pi])
    with pytest.raises(ValueError, match="no neighbours"):
        bearing_gaps(pos, 0, [])


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(3, 12),
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["star", "path"]),
)
def test_spread_error_generalises_straightness_and_evenness(n, seed, kind):
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(n, 2)) * 3
    tree = Tree.star(n, center=int(rng.integers(n))) if kind == "star" else Tree.path(n)
    spread = spread_error(tree, pos)
    gaps = [bearing_gaps(pos, i, tree.neighbors(i)) for i in range(n) if tree.degree(i) >= 2]
    assert all(g.sum() == pytest.approx(2 * math.pi) for g in gaps)
    if kind == "star":
        assert spread == pytest.approx(evenness_error(tree, pos))
    else:
        assert spread == pytest.approx(straightness_error(tree, pos) / 180.0)


# ---------------------------------------------------------------------------- targets
def test_target_reached_and_lower_bounds():
    star, path = Target("star"), Target("path")
    assert star.reached(Tree.star(6, center=3)) and not star.reached(Tree.path(6))
    assert path.reached(Tree.path(6)) and not path.reached(Tree.star(6))
    assert star.reached(Tree.path(3)) and path.reached(Tree.star(3))  # N = 3: both
    given_tree = Tree(5, [(0, 1), (1, 2), (1, 3), (3, 4)])
    t = Target("tree", given_tree)
    assert t.reached(Tree(5, [(3, 4), (1, 3), (0, 1), (1, 2)]))
    assert not t.reached(Tree.path(5))
    with pytest.raises(ValueError, match="needs the target tree"):
        Target("tree")
    with pytest.raises(ValueError, match="invalid"):
        Target("ring")
    with pytest.raises(ValueError, match="not a star"):
        Target("star", Tree.path(5))
    # Lower bounds: a path on 6 nodes has 4 internal robots; a 6-star has 5 leaves.
    assert star_lower_bound(Tree.path(6)) == 3
    assert path_lower_bound(Tree.star(6)) == 3
    assert star_lower_bound(Tree.star(6)) == 0 and path_lower_bound(Tree.path(6)) == 0
    assert star.lower_bound(given_tree) == 1 and path.lower_bound(given_tree) == 1
    assert t.lower_bound(given_tree) is None
    assert degree_counts(given_tree) == (3, 1, 2, 1)


def test_settled_window():
    assert not settled([1.0, 1.0], window=2, eps=0.01)  # too short
    assert settled([5.0, 1.0, 1.0, 1.005], window=2, eps=0.01)
    assert not settled([1.0, 1.0, 1.02, 1.0], window=2, eps=0.01)
    assert not settled([1.0, 1.0, 0.0], window=2, eps=0.01)
    with pytest.raises(ValueError):
        settled([1.0] * 5, window=0, eps=0.01)
    with pytest.raises(ValueError):
        settled([1.0] * 5, window=2, eps=0.0)


# ---------------------------------------------------------------------------- rounds
def test_operation_rounds_on_a_constructed_event_list():
    events = [{0, 1}, {2, 3}, {1, 2}, {4, 5}, {0, 5}, {5, 2, 6}, {7}]
    # {0, 5} waits for {0, 1} and {4, 5} (both round 1); {5, 2, 6} for {0, 5} and {1, 2}.
    assert operation_rounds(events).tolist() == [1, 1, 2, 1, 2, 3, 1]
    assert operation_rounds([]).tolist() == []
    with pytest.raises(ValueError, match="empty"):
        operation_rounds([{1}, set()])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.sets(st.integers(0, 9), min_size=1, max_size=4), max_size=25),
    st.lists(st.integers(0, 25), max_size=4),
)
def test_operation_rounds_continue_across_batches(events, cuts):
    # Counting in batches with the carried state (as EpisodeRecorder.add_commits does each step)
    # equals counting the whole sequence at once.
    bounds = [0, *sorted(min(c, len(events)) for c in cuts), len(events)]
    last: dict[int, int] = {}
    parts = [operation_rounds(events[a:b], last) for a, b in itertools.pairwise(bounds)]
    np.testing.assert_array_equal(np.concatenate(parts), operation_rounds(events))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sets(st.integers(0, 9), min_size=1, max_size=4), max_size=25))
def test_operation_rounds_equal_longest_dependency_chain(events):
    # Brute force: longest path in the DAG "i before j and they share a robot".
    g = nx.DiGraph()
    g.add_nodes_from(range(len(events)))
    for j, b in enumerate(events):
        for i in range(j):
            if events[i] & b:
                g.add_edge(i, j)
    rounds = operation_rounds(events)
    for j in range(len(events)):
        longest = nx.dag_longest_path_length(g.subgraph(nx.ancestors(g, j) | {j}))
        assert rounds[j] == longest + 1


# ---------------------------------------------------------------------------- graphs
def test_link_loss_detection():
    pos = np.array([[0.0, 0.0], [2.5, 0.0], [2.5, 2.6], [5.0, 2.6]])
    edges = [(0, 1), (1, 2), (2, 3)]
    assert link_losses(pos, edges, 2.5) == 1  # (1, 2) is 2.6 m > 2.5; (0, 1) at exactly 2.5 is in
    assert link_losses(pos, edges, 2.6) == 0
    assert link_losses(pos, edges, 1.0) == 3
    assert not disk_graph_connected(pos, 2.5)
    assert disk_graph_lambda2(pos, 2.5) == 0.0
    assert disk_graph_connected(pos, 2.6)
    with pytest.raises(ValueError, match="outside"):
        link_losses(pos, [(0, 4)], 2.5)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 25), seed=st.integers(0, 2**32 - 1), radius=st.floats(0.5, 4.0))
def test_disk_graph_lambda2_against_networkx(n, seed, radius):
    pos = np.random.default_rng(seed).uniform(0, 6, size=(n, 2))
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(
        (i, j) for i in range(n) for j in range(i + 1, n) if np.hypot(*(pos[i] - pos[j])) <= radius
    )
    connected = nx.is_connected(g)
    assert disk_graph_connected(pos, radius) == connected
    ref = nx.algebraic_connectivity(g, method="tracemin_lu", tol=1e-12) if connected else 0.0
    assert disk_graph_lambda2(pos, radius) == pytest.approx(ref, rel=1e-7, abs=1e-9)


def test_recorder_metrics_match_env_infos():
    env = parallel_env(n_robots=12, info_metrics="full", objective="coverage")
    _, infos = env.reset(seed=3)
    policy = MaskedRandom()
    policy.reset(3)
    obs = env.reset(seed=3)[0]
    cfg = env.config
    rec = EpisodeRecorder(None, cfg.R_range, cfg.r_sense, cfg.step_duration)
    for step in range(1, 12):
        obs, _, _, _, infos = env.step(policy.act(obs))
        info = infos["robot_0"]
        rec.record(
            time=env.time,
            step=step,
            tree=env.tree,
            positions=env.positions,
            counters={
                k: info[f"ops_{k}_total"]
                for k in ("started", "committed", "aborted", "rejected", "illegal")
            },
            n_pending=len(env.pending),
        )
        s = rec._rows
        assert s["lambda2_tree"][-1] == pytest.approx(info["lambda2_tree"], rel=1e-9)
        assert s["lambda2_graph"][-1] == pytest.approx(info["lambda2_graph"], rel=1e-7)
        assert s["coverage"][-1] == pytest.approx(info["coverage"], rel=1e-9)
        assert s["hull_area"][-1] == pytest.approx(info["hull_area"], rel=1e-9)
        hist = info["degree_histogram"]
        assert s["deg1"][-1] == hist[1] and s["deg2"][-1] == hist[2]
        assert s["deg_ge3"][-1] == hist[3:].sum()


def test_recorder_finds_topology_then_arrangement_after_the_settle_window():
    crit = ArrangementCriteria(straight_tol_deg=5.0, settle_window_s=1.0, settle_eps=1e-3)
    rec = EpisodeRecorder(
        Target("path"), R_range=2.5, r_sense=0.5, step_duration=0.5, criteria=crit
    )
    zero = dict.fromkeys(("started", "committed", "aborted", "rejected", "illegal"), 0)
    star = Tree.star(4)
    star_pos = np.vstack([[0.0, 0.0], polar((0, 0), [0, 120, 240], 1.5)])
    path = Tree.path(4)
    bent = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [2.25, 1.3]])  # 3 is 1.5 m from 1
    straight = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [4.5, 0.0]])
    samples = [(star, star_pos), (path, bent), (path, straight), (path, straight), (path, straight)]
    for k, (tree, pos) in enumerate(samples):
        if k == 1:  # the leafization that made the path: robots 0, 2, 3 touched
            rec.add_commits([{0, 2, 3}])
        rec.record(time=0.5 * k, step=k, tree=tree, positions=pos, counters=zero, n_pending=0)
        if k == 1:
            assert rec.topology_index == 1 and rec.arrangement_index is None
    # Straight from sample 2, but the disk graph changed at sample 2 (robots 2-3 came closer):
    # the 2-step window [2, 4] is first clean at sample 4.
    assert rec.arrangement_index == 4
    assert rec.rest_index == 4  # nobody moved over samples 2-4 either
    r = rec.finish({"policy": "x"})
    assert r.measures["topology_step"] == 1 and r.measures["topology_time"] == 0.5
    assert r.measures["arrangement_step"] == 4 and r.measures["topology_rounds"] == 1
    assert r.measures["success"] == 1.0 and r.measures["link_losses"] == 0
    assert r.measures["lower_bound"] == 1  # excess degree of the 4-star
    assert r.measures["ops_ratio"] == 1.0
    assert list(r.series) == list(SERIES)
    assert np.isnan(r.series["formation_error"][0]) and r.series["target_reached"].tolist() == [
        0,
        1,
        1,
        1,
        1,
    ]


# ---------------------------------------------------------------------------- runner
def test_settle_step_equals_noop_steps():
    kw = dict(n_robots=8, initial_tree="star", objective="coverage")
    a, b = parallel_env(**kw), parallel_env(**kw)
    a.reset(seed=5)
    b.reset(seed=5)
    for _ in range(6):
        a.step(dict.fromkeys(a.agents, 0))
        settle_step(b)
    assert a.time == b.time
    np.testing.assert_array_equal(a.positions, np.asarray(b.world.positions))


def test_runner_tiny_random_episode():
    env = parallel_env(n_robots=6, objective="coverage", max_steps=60)
    rec = run_policy(
        env,
        MaskedRandom(),
        None,
        seed=1,
        max_steps=60,
        record_trajectory=True,
        meta={"policy": "rnd"},
    )
    m = rec.measures
    assert rec.meta["policy"] == "rnd" and rec.meta["policy_name"] == "test-random"
    assert m["steps"] == 60 and len(rec.series["time"]) == 61
    assert m["ops_committed"] == len(rec.op_rounds) > 0
    assert m["rounds_total"] == rec.op_rounds.max() <= m["ops_committed"]
    assert m["link_losses"] == 0 and m["min_lambda2_tree"] > 0
    assert np.isnan(m["success"]) and np.isnan(m["topology_time"])
    assert rec.trajectory.shape == (61, 6, 2)
    np.testing.assert_allclose(rec.trajectory[-1], rec.final_positions, atol=1e-6)
    assert Tree(6, rec.final_edges.tolist()) == env.tree
    # Cumulative counters never decrease; sampled time advances by one step each sample.
    assert np.all(np.diff(rec.series["committed"]) >= 0)
    np.testing.assert_allclose(np.diff(rec.series["time"]), env.config.step_duration)


def test_runner_keeps_stepping_after_the_env_terminates():
    env = parallel_env(
        n_robots=7, initial_tree="star", objective="lambda2", target="max", max_steps=200
    )
    rec = run_policy(env, Idle(), Target("star"), seed=2)
    m = rec.measures
    assert rec.meta["env_terminated_step"] == 1  # the star is already there
    assert m["topology_step"] == 0 and m["success"] == 1.0
    assert m["arrangement_step"] >= ArrangementCriteria().window_steps(0.5)
    # It stops once the formation is also at rest, which is after the arrangement here.
    assert m["rest_time"] >= m["arrangement_time"]
    assert m["steps"] == max(m["arrangement_step"], m["rest_time"] / 0.5)
    traj_free = rec.series["formation_error"]
    assert np.all(np.isfinite(traj_free)) and traj_free[-1] == m["final_formation_error"]
    assert rec.series["formation_error"][-1] <= ArrangementCriteria().even_tol_rel


def test_sampling_geometry_at_the_ends_only_changes_nothing_else():
    from baselines.line import LinePolicy
    from evaluation.metrics import GEOMETRY_SERIES

    recs = []
    for sample in (True, False):
        env = parallel_env(n_robots=12, objective="lambda2", target="min", max_steps=300)
        recs.append(
            run_policy(
                env,
                lambda ctx: LinePolicy.for_env(ctx.env),
                Target("path"),
                seed=4,
                stop_at="topology",
                sample_geometry=sample,
            )
        )
    full, light = recs
    assert full.measures["success"] == 1.0 and full.measures["steps"] > 2
    for k, v in full.series.items():
        if k in GEOMETRY_SERIES:  # first and last sample kept, NaN between
            np.testing.assert_array_equal(light.series[k][[0, -1]], v[[0, -1]])
            assert np.isnan(light.series[k][1:-1]).all()
        else:
            np.testing.assert_array_equal(light.series[k], v, err_msg=k)
    for k, v in full.measures.items():
        if k in ("min_lambda2_graph", "disconnected_samples"):
            assert math.isnan(light.measures[k])
        elif k != "wall_time":
            assert light.measures[k] == v or (math.isnan(v) and math.isnan(light.measures[k])), k
    with pytest.raises(ValueError, match="sample_geometry"):
        run_policy(env, Idle(), Target("path"), seed=0, sample_geometry=False)


def test_runner_rejects_a_cap_beyond_the_env_horizon():
    env = parallel_env(n_robots=4, max_steps=10)
    with pytest.raises(ValueError, match="max_steps"):
        run_policy(env, Idle(), None, seed=0, max_steps=11)


def test_policy_lookup_and_prefixes():
    assert resolve_policy("star")[1] == ""
    with pytest.raises(KeyError, match="unknown policy"):
        resolve_policy("nope")
    # A missing model is a bad argument (ValueError naming the path), not an OS error.
    with pytest.raises(ValueError, match="no model file at 'runs/no-such-model.zip'"):
        resolve_policy("ppo:runs/no-such-model.zip")
    entry = PolicyEntry(lambda o: "star", lambda ctx: Idle())
    register_prefix("dummy", lambda arg: entry)
    try:
        assert resolve_policy("dummy:abc") == (entry, "abc")
    finally:
        runner_mod.PREFIX_HANDLERS.pop("dummy")
    with pytest.raises(ValueError):
        register_prefix("a:b", lambda arg: entry)


def test_summary_ignores_undefined_values():
    rows = [
        {"policy": "p", "n": 5, "target": "star", "success": 1.0, "topology_time": 3.0},
        {"policy": "p", "n": 5, "target": "star", "success": 0.0, "topology_time": math.nan},
        {"policy": "p", "n": 5, "target": "star", "success": 1.0, "topology_time": 5.0},
    ]
    (g,) = summarise(rows)
    assert g["topology_time"] == Stat(4.0, math.sqrt(2.0), 2)
    assert g["success"].mean == pytest.approx(2 / 3)
    table = markdown_table([g])
    assert "| p | star | 5 | 3 | 2/3 |" in table and "4.0 ± 1.4" in table


# ---------------------------------------------------------------------------- benchmark
def test_benchmark_smoke(tmp_path, capsys):
    out = tmp_path / "res"
    status = benchmark_main(
        [
            "--policies",
            *ALL_POLICIES,
            "--sizes",
            "4",
            "6",
            "--seeds",
            "1",
            "--workers",
            "1",
            "--max-steps",
            "40",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert status == 0
    printed = capsys.readouterr().out
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(ALL_POLICIES) * 2
    for col in (
        "policy",
        "n",
        "seed",
        "target",
        "success",
        "arranged",
        "topology_time",
        "topology_step",
        "topology_rounds",
        "arrangement_time",
        "ops_committed",
        "ops_started",
        "ops_aborted",
        "ops_rejected",
        "lower_bound",
        "ops_ratio",
        "final_lambda2_tree",
        "final_lambda2_graph",
        "final_coverage",
        "link_losses",
        "min_lambda2_tree",
        "error",
    ):
        assert col in rows[0], col
    assert {r["policy"] for r in rows} == set(ALL_POLICIES)
    assert all(r["error"] == "" and r["link_losses"] == "0" for r in rows)
    summary = (out / "summary.md").read_text()
    for p in ALL_POLICIES:
        for n in (4, 6):
            line = f"| {p} | "
            assert any(ln.startswith(line) and f" | {n} | " in ln for ln in summary.splitlines())
    pngs = sorted((out / "plots").glob("*.png"))
    names = {p.name for p in pngs}
    assert {
        "times.png",
        "trajectories_n4.png",
        "trajectories_n6.png",
        "lambda2_coverage_star.png",
        "degrees_line.png",
    } <= names
    import matplotlib.image as mpimg

    for p in pngs:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
        assert img[..., :3].std() > 0.01, p  # not a blank canvas
        assert str(p) in printed
    assert "| policy |" in printed


def test_benchmark_initial_tree_broom(tmp_path, capsys):
    from swarm_env.topology import broom, excess_degree, internal_nodes

    out = tmp_path / "broom"
    argv = ["--policies", "star", "line", "--sizes", "8", "--seeds", "1", "--workers", "1"]
    argv += ["--initial-tree", "broom", "--stop-at", "topology", "--no-plots", "--no-progress"]
    assert benchmark_main([*argv, "--out", str(out)]) == 0
    with open(out / "results.csv", newline="") as f:
        rows = {r["policy"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"star", "line"}
    # The episodes started from the broom, not from the env's random tree: the bounds are its.
    tree = broom(8)
    assert float(rows["star"]["lower_bound"]) == internal_nodes(tree) - 1
    assert float(rows["line"]["lower_bound"]) == excess_degree(tree)
    for r in rows.values():
        assert r["initial_tree"] == "broom" and r["error"] == ""
        assert r["success"] == "1.0" and r["link_losses"] == "0"
    assert "initial tree broom" in (out / "summary.md").read_text()
    assert not (out / "plots").exists()
    capsys.readouterr()
    # An unknown shape is refused by the parser (exit status 2), before anything runs.
    with pytest.raises(SystemExit) as exc:
        benchmark_main([*argv[:-6], "--initial-tree", "spiral", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2 and "spiral" in capsys.readouterr().err
    from evaluation.benchmark import run_benchmark

    with pytest.raises(ValueError, match="initial_tree = 'spiral'"):
        run_benchmark(["star"], [8], 1, tmp_path / "y", initial_tree="spiral")


def test_benchmark_initial_tree_uniform_draws_one_labelled_tree_per_seed(tmp_path, capsys):
    from evaluation.runner import random_target_tree, uniform_initial_tree
    from swarm_env.topology import internal_nodes

    out = tmp_path / "uniform"
    argv = ["--policies", "star", "--sizes", "12", "--seeds", "3", "--workers", "1"]
    argv += ["--initial-tree", "uniform", "--stop-at", "topology", "--no-plots", "--no-progress"]
    assert benchmark_main([*argv, "--out", str(out)]) == 0
    capsys.readouterr()
    with open(out / "results.csv", newline="") as f:
        rows = {int(r["seed"]): r for r in csv.DictReader(f)}
    assert sorted(rows) == [0, 1, 2]
    trees = {s: uniform_initial_tree(12, s) for s in rows}
    for s, r in rows.items():
        assert r["initial_tree"] == "uniform" and r["error"] == "" and r["success"] == "1.0"
        assert float(r["lower_bound"]) == internal_nodes(trees[s]) - 1  # this seed's tree
    edges = {s: {tuple(sorted(e)) for e in t.edges()} for s, t in trees.items()}
    assert len({frozenset(e) for e in edges.values()}) == 3  # one tree per seed
    # Its stream is not the random target's: a tree-building policy has work to do.
    assert all(
        edges[s] != {tuple(sorted(e)) for e in random_target_tree(12, s).edges()} for s in rows
    )


def test_planner_reaches_a_random_labelled_target():
    rec = runner_mod.run_episode(
        runner_mod.EpisodeSpec("planner", 7, 3, planner_target="random", max_steps=300)
    )
    goal = runner_mod.random_target_tree(7, 3)
    assert rec.meta["target"] == "tree" and rec.meta["centralised"] is True
    assert rec.measures["success"] == 1.0 and Tree(7, rec.final_edges.tolist()) == goal
    assert np.isnan(rec.measures["lower_bound"])  # no bound is known for a given tree


def test_process_pool_gives_the_same_rows_as_in_process(tmp_path):
    from evaluation.benchmark import run_benchmark

    kw = dict(seeds=2, max_steps=30, plots=False, progress=False)
    one = run_benchmark(["random", "star"], [5], out=tmp_path / "a", workers=1, **kw)
    two = run_benchmark(["random", "star"], [5], out=tmp_path / "b", workers=2, **kw)

    def strip(rows):  # repr: NaN == NaN, and 1 != 1.0
        return [{k: repr(v) for k, v in r.items() if k != "wall_time"} for r in rows]

    assert strip(one.rows) == strip(two.rows)
    assert not one.errors and not two.errors


def test_stop_at_topology_ends_when_the_env_terminates():
    full = runner_mod.run_episode(runner_mod.EpisodeSpec(policy="star", n=8, seed=3, max_steps=300))
    short = runner_mod.run_episode(
        runner_mod.EpisodeSpec(policy="star", n=8, seed=3, max_steps=300, stop_at="topology")
    )
    # Same seed, same policy: the same operations reach the star at the same step ...
    assert short.measures["topology_step"] == full.measures["topology_step"]
    assert short.measures["ops_committed_to_topology"] == full.measures["ops_committed_to_topology"]
    # ... but the short run stops there, before the formation is arranged.
    assert short.meta["env_terminated_step"] == len(short.series["time"]) - 1
    assert len(short.series["time"]) < len(full.series["time"])
    capped = runner_mod.run_episode(
        runner_mod.EpisodeSpec(policy="star", n=8, seed=3, max_steps=120, stop_at="cap")
    )
    assert capped.measures["steps"] == 120
    assert capped.measures["topology_step"] == full.measures["topology_step"]
    with pytest.raises(ValueError, match="stop_at"):
        runner_mod.run_episode(runner_mod.EpisodeSpec(policy="star", n=8, seed=3, stop_at="never"))


def test_paper_preset_reaches_the_episode_env(monkeypatch) -> None:
    built = []
    real = runner_mod.parallel_env

    def spy(**kw):
        env = real(**kw)
        built.append(env.config)
        return env

    monkeypatch.setattr(runner_mod, "parallel_env", spy)
    spec = runner_mod.EpisodeSpec(policy="noop", n=30, seed=1, max_steps=2, distances="paper")
    runner_mod.run_episode(spec)
    (cfg,) = built
    assert (cfg.R_range, cfg.R_transfer, cfg.R_mission, cfg.op_timeout) == (5.0, 2.0, 3.0, 20.0)
    assert cfg.world_params().r_repulsion == 0.4  # the robots keep their size
    assert runner_mod.preset_options(30, "default") == {}
    with pytest.raises(ValueError, match="distances"):
        runner_mod.preset_options(30, "huge")


def test_benchmark_env_options_reach_every_episode(tmp_path) -> None:
    out = tmp_path / "b"
    rc = benchmark_main(
        ["--policies", "noop", "--sizes", "6", "--seeds", "1", "--max-steps", "3",
         "--no-plots", "--no-progress", "--workers", "1", "--out", str(out),
         "--env", "r_sense=1.25", "--env", 'slot_visibility="nearest"']
    )  # fmt: skip
    assert rc == 0
    (row,) = list(csv.DictReader(open(out / "results.csv")))
    assert row["env_options"] == repr({"r_sense": 1.25, "slot_visibility": "nearest"})
    # Coverage is measured with the env's r_sense: one robot covers at most pi r^2.
    assert float(row["final_coverage"]) <= 6 * math.pi * 1.25**2 + 1e-9
    assert float(row["final_coverage"]) > 6 * math.pi * 0.75**2  # more than the default r


@pytest.mark.parametrize(
    ("opt", "match"),
    [("n_robots=5", "set by the benchmark"), ("warp=1", "not a SwarmConfig field"),
     ("r_sense=-1", "r_sense"), ("oops", "KEY=VALUE")],
)  # fmt: skip
def test_benchmark_rejects_bad_env_options(tmp_path, opt, match, capsys) -> None:
    args = ["--policies", "noop", "--sizes", "6", "--seeds", "1", "--out", str(tmp_path),
            "--env", opt]  # fmt: skip
    if match == "KEY=VALUE":
        with pytest.raises(SystemExit):
            benchmark_main(args)
        assert match in capsys.readouterr().err
    else:
        assert benchmark_main(args) == 2
        assert match in capsys.readouterr().err


def test_tree_policy_reaches_the_planners_random_target_by_name():
    """'tree' (TreePolicy) pursues the same labelled goal as 'planner' on a random target."""
    for policy in ("tree", "planner"):
        rec = runner_mod.run_episode(
            runner_mod.EpisodeSpec(
                policy=policy,
                n=8,
                seed=5,
                max_steps=400,
                stop_at="topology",
                planner_target="random",
            )
        )
        assert rec.meta["target"] == "tree"
        assert rec.measures["success"] == 1.0
        assert Tree(8, rec.final_edges.tolist()) == runner_mod.random_target_tree(8, 5)
        assert rec.meta["centralised"] is (policy == "planner")


def test_star_winner_is_the_unpeeled_star_rule():
    env = parallel_env(n_robots=9)
    env.reset(seed=2)
    ctx = runner_mod.PolicyContext(env, None, 2)
    assert runner_mod.POLICIES["star-winner"].make(ctx).peel is False
    assert runner_mod.POLICIES["star"].make(ctx).peel is True
    rec = runner_mod.run_episode(
        runner_mod.EpisodeSpec(policy="star-winner", n=9, seed=2, max_steps=300, stop_at="topology")
    )
    assert rec.measures["success"] == 1.0
    assert rec.measures["ops_committed"] == rec.measures["lower_bound"]
