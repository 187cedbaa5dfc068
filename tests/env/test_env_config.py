"""SwarmConfig: defaults, every validation rule (with its message), derived values, factory."""

from __future__ import annotations

import dataclasses
import math
import re

import networkx as nx
import numpy as np
import pytest

from swarm_env.env.config import SwarmConfig
from swarm_env.env.parallel_env import SwarmEnv
from swarm_env.tasks.lambda2 import star_lambda2
from swarm_env.topology.spectral import path_lambda2
from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env


def test_defaults_are_the_documented_ones() -> None:
    c = SwarmConfig()
    assert (c.n_robots, c.R_range, c.R_mission, c.R_transfer) == (15, 2.5, 1.5, 1.0)
    assert (c.v_max, c.dt, c.ticks_per_step, c.max_neighbors) == (0.5, 0.1, 5, 8)
    assert (c.op_timeout, c.max_steps, c.objective, c.target) == (10.0, 500, "lambda2", "max")
    assert (c.initial_tree, c.positions, c.illegal_action, c.render_mode) == (
        "random",
        None,
        "noop",
        None,
    )
    assert c.info_metrics == "basic"
    assert c.r_sense == c.R_mission / 2
    assert c.step_duration == pytest.approx(0.5)
    assert c.timeout_ticks == 100
    p = c.world_params()
    assert (p.R_range, p.R_mission, p.R_transfer, p.v_max, p.dt) == (2.5, 1.5, 1.0, 0.5, 0.1)


# (kwargs, exception type, regex the message must match: field name and rule)
BAD = [
    ({"n_robots": 1}, ValueError, r"n_robots = 1 is invalid: n_robots must be >= 2"),
    ({"n_robots": True}, TypeError, r"n_robots must be an integer, got the bool"),
    ({"n_robots": 3.0}, TypeError, r"n_robots must be an integer"),
    ({"R_range": 0.0}, ValueError, r"R_range = 0.0 is invalid: R_range must be > 0"),
    ({"R_range": math.inf}, ValueError, r"R_range = inf is invalid: R_range must be finite"),
    ({"R_range": "2"}, TypeError, r"R_range must be a real number"),
    ({"R_mission": 2.5}, ValueError, r"R_mission = 2.5 is invalid: R_mission must be < R_range"),
    (
        {"R_transfer": 1.3},
        ValueError,
        r"R_transfer = 1.3 is invalid: R_transfer must be < \(R_range - commit_margin\) / 2 = "
        r"0.475 \* R_range = 1.1875",
    ),
    ({"R_mission": -1.0}, ValueError, r"R_mission = -1.0 is invalid: R_mission must be > 0"),
    ({"v_max": 0}, ValueError, r"v_max = 0.0 is invalid: v_max must be > 0"),
    ({"dt": -0.1}, ValueError, r"dt = -0.1 is invalid: dt must be > 0"),
    ({"dt": math.nan}, ValueError, r"dt = nan is invalid: dt must be finite"),
    (
        {"ticks_per_step": 0},
        ValueError,
        r"ticks_per_step = 0 is invalid: ticks_per_step must be >= 1",
    ),
    ({"max_neighbors": 1}, ValueError, r"max_neighbors = 1 is invalid: max_neighbors must be >= 2"),
    ({"max_steps": 0}, ValueError, r"max_steps = 0 is invalid: max_steps must be >= 1"),
    ({"op_timeout": 0.05}, ValueError, r"op_timeout = 0.05 is invalid: op_timeout must be >= dt"),
    ({"op_timeout": 0.0}, ValueError, r"op_timeout = 0.0 is invalid: op_timeout must be > 0"),
    (
        {"objective": "speed"},
        ValueError,
        r"objective = 'speed' is invalid: objective must be one of",
    ),
    ({"target": "median"}, ValueError, r"target = 'median' is invalid: for objective 'lambda2'"),
    ({"target": 1.5}, ValueError, r"target = 1.5 is invalid: a λ2 target for N = 15 must lie in"),
    ({"target": 0.01}, ValueError, r"target = 0.01 is invalid: a λ2 target for N = 15 must lie in"),
    ({"target": True}, TypeError, r"target must be a real number"),
    (
        {"objective": "coverage", "target": "min"},
        ValueError,
        r"target = 'min' is invalid: for objective 'coverage' target must be one of \('max',\)",
    ),
    (
        {"objective": "coverage", "target": 0.5},
        ValueError,
        r"target = 0.5 is invalid: objective 'coverage' only takes target 'max'",
    ),
    ({"lambda2_tol": 0.0}, ValueError, r"lambda2_tol = 0.0 is invalid: lambda2_tol must be > 0"),
    ({"lambda2_tol": 1.0}, ValueError, r"lambda2_tol = 1.0 is invalid: lambda2_tol must be < 1"),
    ({"r_sense": -0.5}, ValueError, r"r_sense = -0.5 is invalid: r_sense must be > 0"),
    ({"initial_tree": "caterpillar"}, ValueError, r"initial_tree = 'caterpillar' is invalid"),
    (
        {"initial_tree": Tree.path(5)},
        ValueError,
        r"initial_tree is invalid: it has 5 nodes but n_robots = 15",
    ),
    (
        {"n_robots": 4, "initial_tree": [(0, 1), (1, 2), (2, 0)]},
        ValueError,
        r"initial_tree is invalid: not a spanning tree of robots 0..3: .*cycle",
    ),
    (
        {"n_robots": 4, "initial_tree": nx.cycle_graph(4)},
        ValueError,
        r"initial_tree is invalid: not a spanning tree of robots 0..3",
    ),
    ({"initial_tree": 17}, TypeError, r"initial_tree must be 'random', 'path', 'star', a Tree"),
    ({"illegal_action": "ignore"}, ValueError, r"illegal_action = 'ignore' is invalid"),
    ({"render_mode": "ansi"}, ValueError, r"render_mode = 'ansi' is invalid"),
    ({"op_cost": -0.1}, ValueError, r"op_cost = -0.1 is invalid: op_cost must be >= 0"),
    (
        {"reject_cost": math.inf},
        ValueError,
        r"reject_cost = inf is invalid: reject_cost must be finite",
    ),
    (
        {"illegal_cost": -1},
        ValueError,
        r"illegal_cost = -1.0 is invalid: illegal_cost must be >= 0",
    ),
    ({"abort_cost": -1}, ValueError, r"abort_cost = -1.0 is invalid: abort_cost must be >= 0"),
    (
        {"potential_scale": 0},
        ValueError,
        r"potential_scale = 0.0 is invalid: potential_scale must be > 0",
    ),
    ({"info_metrics": "some"}, ValueError, r"info_metrics = 'some' is invalid"),
    (
        {"world_options": {"gain": 1.0}},
        ValueError,
        r"world_options\['gain'\] is invalid: not a WorldParams field",
    ),
    (
        {"world_options": {"dt": 0.2}},
        ValueError,
        r"world_options\['dt'\] is invalid: set dt as a SwarmConfig field",
    ),
    (
        {"world_options": {"commit_margin": 0.6}},
        ValueError,
        r"commit_margin = 0.6 is invalid: commit_margin must be < R_range - 2 \* R_transfer",
    ),
    ({"world_options": [1]}, TypeError, r"world_options must be a mapping"),
]


@pytest.mark.parametrize(("kwargs", "exc", "pattern"), BAD, ids=[str(b[0]) for b in BAD])
def test_bad_values_raise_naming_field_and_rule(kwargs, exc, pattern) -> None:
    with pytest.raises(exc, match=pattern):
        SwarmConfig(**kwargs)


def test_target_interval_is_path_to_star_inclusive() -> None:
    for n in (2, 3, 15, 60):
        lo, hi = path_lambda2(n), star_lambda2(n)
        assert SwarmConfig(n_robots=n, target=lo).target == lo
        assert SwarmConfig(n_robots=n, target=hi).target == hi
    assert SwarmConfig(n_robots=15, target=0.5).target == 0.5
    # N = 2: the single edge has λ2 = 2, which is both ends of the interval.
    assert star_lambda2(2) == path_lambda2(2) == pytest.approx(2.0)
    with pytest.raises(ValueError, match=r"target = 1.0 is invalid"):
        SwarmConfig(n_robots=2, target=1.0)


def test_explicit_trees_and_conversions() -> None:
    t = Tree(4, [(0, 1), (1, 2), (1, 3)])
    assert SwarmConfig(n_robots=4, initial_tree=t).initial_tree is t
    assert SwarmConfig(n_robots=4, initial_tree=t.to_networkx()).initial_tree == t
    assert SwarmConfig(n_robots=4, initial_tree=[(3, 1), (2, 1), (1, 0)]).initial_tree == t


def _line(n: int, gap: float) -> np.ndarray:
    return np.column_stack([np.arange(n) * gap, np.zeros(n)])


def test_positions_rules() -> None:
    with pytest.raises(
        ValueError,
        match=r"positions is invalid: shape must be \(n_robots, 2\) = \(4, 2\), got \(3, 2\)",
    ):
        SwarmConfig(n_robots=4, positions=_line(3, 1.0))
    bad = _line(4, 1.0)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"positions is invalid: every coordinate must be finite"):
        SwarmConfig(n_robots=4, positions=bad)
    with pytest.raises(
        ValueError, match=r"positions is invalid: must be an \(N, 2\) array of real"
    ):
        SwarmConfig(n_robots=2, positions=[["a", "b"], ["c", "d"]])
    close = _line(4, 1.0)
    close[3] = close[2] + [0.1, 0.0]
    with pytest.raises(
        ValueError, match=r"robots 2 and 3 are 0.1 m apart, closer than the collision distance"
    ):
        SwarmConfig(n_robots=4, positions=close)
    with pytest.raises(ValueError, match=r"tree edge \(0, 1\) is 3 m long, beyond R_range = 2.5"):
        SwarmConfig(n_robots=4, positions=_line(4, 3.0), initial_tree="path")
    # A star on a line: the hub reaches robot 3 at 3 m.
    with pytest.raises(ValueError, match=r"tree edge \(0, 3\) is 3 m long, beyond R_range"):
        SwarmConfig(n_robots=4, positions=_line(4, 1.0), initial_tree="star")
    with pytest.raises(
        ValueError,
        match=r"the R_range disk graph must be connected, but robot 3 cannot reach robot 0",
    ):
        SwarmConfig(n_robots=4, positions=np.vstack([_line(3, 2.0), [[10.0, 0.0]]]))
    ok = SwarmConfig(n_robots=4, positions=_line(4, 2.0), initial_tree="path")
    assert ok.positions.dtype == np.float64 and not ok.positions.flags.writeable
    np.testing.assert_array_equal(ok.positions, _line(4, 2.0))


def test_value_semantics_and_replace_revalidates() -> None:
    a = SwarmConfig(n_robots=4, positions=_line(4, 2.0), initial_tree="path")
    b = SwarmConfig(n_robots=4, positions=_line(4, 2.0), initial_tree="path")
    c = SwarmConfig(n_robots=4, positions=_line(4, 2.1), initial_tree="path")
    assert a == b and hash(a) == hash(b) and a != c
    with pytest.raises(ValueError, match=r"R_transfer = 2.0 is invalid"):
        dataclasses.replace(a, R_transfer=2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.n_robots = 5  # type: ignore[misc]
    w = SwarmConfig(world_options={"commit_margin": 0.2})
    assert w.world_params().commit_margin == 0.2
    with pytest.raises(TypeError):
        w.world_options["commit_margin"] = 0.3  # type: ignore[index]


def test_factory_builds_config_and_rejects_unknown_options() -> None:
    env = parallel_env(n_robots=6, target="min", max_steps=7)
    assert isinstance(env, SwarmEnv)
    assert env.config == SwarmConfig(n_robots=6, target="min", max_steps=7)
    cfg = SwarmConfig(n_robots=6)
    env2 = parallel_env(config=cfg, max_steps=9)
    assert env2.config == dataclasses.replace(cfg, max_steps=9)
    assert parallel_env(config=cfg).config is cfg
    with pytest.raises(TypeError, match=re.escape("unknown SwarmConfig option(s) ['n_robot']")):
        parallel_env(n_robot=6)
    with pytest.raises(TypeError, match=re.escape("unknown SwarmConfig option(s) ['speed']")):
        parallel_env(config=cfg, speed=2)
    with pytest.raises(TypeError, match=r"config must be a SwarmConfig"):
        SwarmEnv({"n_robots": 3})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"n_robots = 1 is invalid"):
        parallel_env(n_robots=1)


def test_config_pickles_and_copies() -> None:
    import copy
    import pickle

    c = SwarmConfig(
        n_robots=4,
        positions=_line(4, 2.0),
        initial_tree="path",
        world_options={"commit_margin": 0.2},
    )
    for d in (pickle.loads(pickle.dumps(c)), copy.deepcopy(c)):
        assert d == c and d.world_params() == c.world_params()
