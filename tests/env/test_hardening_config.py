"""Issue 16: configuration errors name the option that was set and the rule it broke; presets
keep their defining options; the supported swarm size; coordinates float64 can resolve."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pettingzoo
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env  # noqa: F401  (registers the ids)
from swarm_env.env.config import MAX_SUPPORTED_ROBOTS, SwarmConfig
from swarm_env.registry import ENV_IDS, PRESETS, paper_preset
from swarm_env.world.params import COORDINATE_RESOLUTION, DERIVED_LENGTHS, WorldParams


# ---------------------------------------------------------------------------- derived lengths
@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        # R_transfer below R_range / 2 = 1.25 but above (R_range - 0.05 R_range) / 2 = 1.1875.
        (
            {"R_transfer": 1.19},
            r"^R_transfer = 1\.19 is invalid: R_transfer must be < \(R_range - commit_margin\) "
            r"/ 2 = 0\.475 \* R_range = 1\.1875 \(R_range = 2\.5, commit_margin = 0\.05 \* "
            r"R_range = 0\.125 \(derived\)\)",
        ),
        (
            {"R_transfer": 1.2},
            r"^R_transfer = 1\.2 is invalid: R_transfer must be < .* = 1\.1875",
        ),
        # The user shrank R_range; R_transfer kept its default: the rule is stated for R_range.
        (
            {"R_range": 2.1, "R_mission": 1.5},
            r"^R_range = 2\.1 is invalid: R_range must be > 2 \* R_transfer / 0\.95 = 2\.10526",
        ),
        (
            {"v_max": 1.0},
            r"^v_max \* dt = 0\.1 \(v_max = 1\.0, dt = 0\.1\) is invalid: v_max \* dt must be < "
            r"\(r_repulsion - r_collision\) / 2 = 0\.075 \* R_transfer = 0\.075",
        ),
        (
            {"dt": 0.2},
            r"^v_max \* dt = 0\.1 \(v_max = 0\.5, dt = 0\.2\) is invalid: v_max \* dt must be < "
            r"\(r_repulsion - r_collision\) / 2 = 0\.075 \* R_transfer = 0\.075",
        ),
        (
            {"R_transfer": 0.5},
            r"^R_transfer = 0\.5 is invalid: R_transfer must be > v_max \* dt / 0\.075 = "
            r"0\.666667 \(v_max = 0\.5, dt = 0\.1, r_repulsion = 0\.4 \* R_transfer = 0\.2 "
            r"\(derived\), r_collision = 0\.25 \* R_transfer = 0\.125 \(derived\)\)",
        ),
        # v_max * dt is fine (0.07 < 0.075); the fixed k_repulsion = 1 m/s is what breaks.
        (
            {"v_max": 1.4, "dt": 0.05},
            r"^v_max = 1\.4 is invalid: v_max must be < k_repulsion \(1\.0, its default\)",
        ),
        # An overridden length is the user's, and its rule is stated for it.
        (
            {"world_options": {"commit_margin": 0.6}},
            r"^commit_margin = 0\.6 is invalid: commit_margin must be < R_range - 2 \* "
            r"R_transfer \(0\.5; R_range = 2\.5, R_transfer = 1\.0\)",
        ),
        (
            {"world_options": {"r_collision": 0.35}},
            r"^r_collision = 0\.35 is invalid: r_collision must be < r_repulsion - 2 \* v_max "
            r"\* dt \(0\.3; r_repulsion = 0\.4 \* R_transfer = 0\.4 \(derived\)",
        ),
        (
            {"world_options": {"r_repulsion": 0.3}},
            r"^r_repulsion = 0\.3 is invalid: r_repulsion must be > r_collision \+ 2 \* v_max "
            r"\* dt \(0\.35; r_collision = 0\.25 \* R_transfer = 0\.25 \(derived\)",
        ),
        (
            {"world_options": {"attract_ratio": 0.3}},
            r"^attract_ratio = 0\.3 is invalid: attract_ratio must be > r_repulsion / R_transfer "
            r"\(0\.4; r_repulsion = 0\.4 \* R_transfer = 0\.4 \(derived\)",
        ),
        (
            {"world_options": {"k_repulsion": 0.4}},
            r"^k_repulsion = 0\.4 is invalid: k_repulsion must be > v_max \(0\.5\)",
        ),
    ],
    ids=lambda x: str(x) if isinstance(x, dict) else "",
)
def test_a_broken_rule_names_the_option_set(kwargs: dict, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        SwarmConfig(**kwargs)


def test_no_message_leads_with_a_derived_length_the_user_never_set() -> None:
    for kwargs in ({"R_transfer": 1.19}, {"v_max": 1.0}, {"dt": 0.2}, {"R_transfer": 0.6}):
        with pytest.raises(ValueError) as info:
            SwarmConfig(**kwargs)
        lead = str(info.value).split(" is invalid")[0]
        assert not any(name in lead for name in DERIVED_LENGTHS), str(info.value)
        assert any(key in lead for key in kwargs), str(info.value)


def _user_rules(R: float, Rm: float, Rt: float, v: float, dt: float) -> bool:
    """The documented constraints of SwarmConfig without world_options (its docstring)."""
    return Rm < R and Rt < 0.475 * R and v * dt < 0.075 * Rt and v < 1.0


@settings(max_examples=300, deadline=None)
@given(
    R=st.floats(0.5, 20.0),
    m=st.floats(0.05, 1.2),
    t=st.floats(0.05, 0.6),
    v=st.floats(0.05, 2.0),
    dt=st.floats(0.01, 0.5),
)
def test_the_documented_constraints_are_the_real_ones(R, m, t, v, dt) -> None:
    """Accepted exactly when the documented user-term rules hold (away from rounding ties)."""
    Rm, Rt = m * R, t * R
    margins = (R - Rm, 0.475 * R - Rt, 0.075 * Rt - v * dt, 1.0 - v)
    if min(abs(x) for x in margins) < 1e-9:
        return
    # Placement needs R_mission > r_repulsion without positions: give positions, R_range / 2
    # apart (a tree edge within R_range, beyond r_collision = 0.25 R_transfer < 0.15 R_range).
    pos = np.array([[0.0, 0.0], [R / 2, 0.0]])
    try:
        SwarmConfig(
            n_robots=2,
            R_range=R,
            R_mission=Rm,
            R_transfer=Rt,
            v_max=v,
            dt=dt,
            op_timeout=max(10.0, dt),
            positions=pos,
            initial_tree="path",
        )
        ok = True
    except ValueError:
        ok = False
    assert ok == _user_rules(R, Rm, Rt, v, dt)


def test_from_ranges_reports_in_its_arguments_and_checks_what_the_constructor_checks() -> None:
    with pytest.raises(ValueError, match=r"^R_transfer = 1\.2 is invalid: .* 0\.475 \* R_range"):
        WorldParams.from_ranges(2.5, 1.5, 1.2)
    # Construction with every field given states the field rule (no derived lengths there).
    with pytest.raises(ValueError, match=r"^commit_margin = 0\.125 is invalid"):
        WorldParams(R_transfer=1.2)
    with pytest.raises(ValueError, match=r"^v_max \* dt = 0\.1 \(v_max = 1\.0"):
        WorldParams(v_max=1.0)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (
            {"R_mission": 0.3},
            r"^R_mission = 0\.3 is invalid: with initial_tree = 'random' and no positions, "
            r"R_mission must be > r_repulsion = 0\.4 \* R_transfer = 0\.4 \(derived\)",
        ),
        (
            {"R_mission": 0.2, "initial_tree": "path"},
            r"^R_mission = 0\.2 is invalid: with initial_tree = 'path' and no positions, "
            r"R_mission must be > r_collision = 0\.25 \* R_transfer = 0\.25 \(derived\)",
        ),
        (
            {"R_mission": 0.5, "world_options": {"r_repulsion": 0.6}},
            r"^R_mission = 0\.5 is invalid: .* R_mission must be > r_repulsion = 0\.6 "
            r"\(world_options\)",
        ),
    ],
)
def test_a_starting_placement_that_cannot_exist_is_refused_up_front(kwargs, pattern) -> None:
    with pytest.raises(ValueError, match=pattern):
        SwarmConfig(**kwargs)


def test_small_r_mission_is_fine_with_positions_and_realisable_without() -> None:
    pos = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]])
    assert SwarmConfig(n_robots=3, R_mission=0.3, positions=pos, initial_tree="path")
    cfg = SwarmConfig(n_robots=6, R_mission=0.3, initial_tree="path")
    from swarm_env.topology.tree import Tree
    from swarm_env.world.placement import realise_tree

    realise_tree(Tree.path(6), np.random.default_rng(0), cfg.world_params())


# ---------------------------------------------------------------------------- presets
def test_star_refuses_a_different_objective() -> None:
    with pytest.raises(
        ValueError,
        match=r"^SwarmTopo/Star-v2 fixes objective = 'lambda2'; got objective = 'coverage'",
    ):
        pettingzoo.make("parallel", "SwarmTopo/Star-v2", objective="coverage")
    with pytest.raises(ValueError, match=r"SwarmTopo/Star-v2 fixes target = 'max'; got target"):
        pettingzoo.make("aec", "SwarmTopo/Star-v2", target="min")


@pytest.mark.parametrize("env_id", [i for i in ENV_IDS if PRESETS[i]])
def test_every_preset_refuses_overrides_and_accepts_its_own_values(env_id: str) -> None:
    preset = dict(PRESETS[env_id])
    env = pettingzoo.make("parallel", env_id, n_robots=4, **preset)
    for key, value in preset.items():
        assert getattr(env.config, key) == value
    other = {"objective": "coverage" if preset["objective"] == "lambda2" else "lambda2"}
    with pytest.raises(ValueError, match=rf"^{re.escape(env_id)} fixes objective"):
        pettingzoo.make("parallel", env_id, **other)


def test_star_scaled_fixes_its_distances() -> None:
    with pytest.raises(
        ValueError,
        match=r"^SwarmTopo/StarScaled-v2 fixes R_range = 2\.5 \(paper_preset\(n_robots = 15\)\); "
        r"got R_range = 3",
    ):
        pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2", R_range=3)
    with pytest.raises(ValueError, match=r"fixes R_mission = 6\.0 .*n_robots = 60.*got R_mission"):
        pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2", n_robots=60, R_mission=5.0)
    with pytest.raises(ValueError, match=r"fixes op_timeout = 20\.0 .*got op_timeout = 5"):
        pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2", n_robots=30, op_timeout=5)
    with pytest.raises(ValueError, match=r"fixes world_options\['r_repulsion'\] = 0\.4 .*got 0\.5"):
        pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2", world_options={"r_repulsion": 0.5})
    # Its own values, and world options it does not fix, are accepted (and merged).
    cfg = pettingzoo.make(
        "parallel",
        "SwarmTopo/StarScaled-v2",
        n_robots=30,
        R_range=5.0,
        world_options={"k_spring": 2.0, "r_collision": 0.25},
    ).config
    assert (cfg.R_range, cfg.R_transfer, cfg.R_mission) == (5.0, 2.0, 3.0)
    assert dict(cfg.world_options) == {**paper_preset(30)["world_options"], "k_spring": 2.0}


def test_topology_v2_stays_fully_configurable() -> None:
    cfg = pettingzoo.make(
        "parallel", "SwarmTopo/Topology-v2", objective="coverage", R_range=3.0
    ).config
    assert (cfg.objective, cfg.R_range) == ("coverage", 3.0)


# ---------------------------------------------------------------------------- swarm size
def test_supported_sizes_are_silent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        SwarmConfig(n_robots=MAX_SUPPORTED_ROBOTS)
        SwarmConfig(n_robots=2)
    assert MAX_SUPPORTED_ROBOTS == 1000


def test_a_size_above_the_supported_range_warns() -> None:
    with pytest.warns(
        UserWarning, match=r"^n_robots = 100000 is outside the supported range 2\.\.1000: "
    ) as record:
        SwarmConfig(n_robots=10**5)
    assert len(record) == 1
    # The warning points at the caller's line, not at the dataclass machinery.
    assert record[0].filename == __file__


def test_the_warning_comes_before_the_expensive_work() -> None:
    """As an error, the warning stops ``parallel_env`` before it allocates anything per robot
    (building the 100000-robot env takes about 0.8 GB)."""
    import tracemalloc

    from swarm_env.topology_v2 import parallel_env

    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        tracemalloc.start()
        try:
            with pytest.raises(UserWarning, match=r"n_robots = 100000 .* 2\.\.1000"):
                parallel_env(n_robots=10**5)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    assert peak < 5e6


# ---------------------------------------------------------------------------- coordinates
def test_max_coordinate_is_where_float64_stops_resolving_the_dynamics() -> None:
    p = WorldParams()
    assert p.resolution_length == 0.05 and p.max_coordinate == 2.0**28
    s = COORDINATE_RESOLUTION * p.resolution_length
    assert np.spacing(np.nextafter(p.max_coordinate, 0.0)) <= s < np.spacing(p.max_coordinate)


@given(st.floats(1e-6, 1e6))
def test_max_coordinate_bound_is_exact_for_any_resolution(length: float) -> None:
    p = WorldParams.from_ranges(
        40 * length, 20 * length, 10 * length, v_max=0.5 * length, dt=0.1, k_repulsion=length
    )
    assert p.resolution_length == pytest.approx(0.05 * length)
    s = COORDINATE_RESOLUTION * p.resolution_length
    m = p.max_coordinate
    assert math.log2(m).is_integer()
    assert np.spacing(np.nextafter(m, 0.0)) <= s < np.spacing(m)


@pytest.mark.parametrize("offset", [1e15, 2.0**28, -3e9])
def test_unresolvable_coordinates_are_refused(offset: float) -> None:
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]]) + offset
    with pytest.raises(
        ValueError,
        match=r"^positions is invalid: robot \d has a coordinate of magnitude .* not below "
        r"max_coordinate = 2\.684e\+08 m: there float64 spacing is .* coarser than "
        r"9\.54e-07 \* resolution_length = .*min\(v_max \* dt, commit_margin, r_collision\) = "
        r"0\.05 m",
    ):
        SwarmConfig(n_robots=3, positions=pos, initial_tree="path")


def test_resolvable_offsets_are_accepted_and_reset_options_are_checked_alike() -> None:
    line = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]])
    near = line + (2.0**28 - 4.0)  # the last robot at 2**28 - 1
    assert SwarmConfig(n_robots=3, positions=near, initial_tree="path").positions is not None
    from swarm_env.topology_v2 import parallel_env

    env = parallel_env(n_robots=3, initial_tree="path")
    with pytest.raises(ValueError, match=r"^positions is invalid: robot 2 has a coordinate"):
        env.reset(seed=0, options={"positions": line + 1e15})


def test_placement_names_its_default_separation() -> None:
    from swarm_env.world.placement import random_connected_positions

    params = WorldParams(R_mission=0.3)
    with pytest.raises(
        ValueError,
        match=r"^min_separation must be in \[r_collision, R_mission\) = \[0\.25, 0\.3\), got the "
        r"default r_repulsion = 0\.4$",
    ):
        random_connected_positions(4, np.random.default_rng(0), params)


def test_from_ranges_leaves_unknown_fields_to_the_constructor() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'gain'"):
        WorldParams.from_ranges(2.5, 1.5, 1.0, gain=1.0)
