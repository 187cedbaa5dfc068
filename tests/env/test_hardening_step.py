"""Bad step and reset inputs raise a clear exception naming the fault, and lose nothing.

Actions (bools, sequences), reset ``options`` and ``seed``, a reset that fails, the
``max_cycles`` alias, ``render(mode)`` and silently ignored reset option names.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env.topology.tree import Tree
from swarm_env.topology_v2 import parallel_env

N = 6


def _env(**kw):
    env = parallel_env(n_robots=N, **kw)
    env.reset(seed=0)
    return env


def _noops(env) -> dict:
    return dict.fromkeys(env.possible_agents, 0)


def _assert_untouched(env, before_step: int) -> None:
    """A refused step changed nothing: the next good step is step ``before_step + 1``."""
    assert env.step(_noops(env))[4]["robot_0"]["step"] == before_step + 1


# ---------------------------------------------------------------------------- 1, 2: actions

BAD_VALUES = [
    (True, "got the bool True"),
    (False, "got the bool False"),
    (np.bool_(True), "got the bool"),
    ([1], r"got \[1\] of type list"),
    ((0,), r"got \(0,\) of type tuple"),
    (np.array([1]), r"got array\(\[1\]\) of type ndarray"),
    (np.array([0, 1]), r"got array\(\[0, 1\]\) of type ndarray"),
    (1.0, "got 1.0 of type float"),
    (None, "got None of type NoneType"),
    ("1", "got '1' of type str"),
]


@pytest.mark.parametrize(("value", "said"), BAD_VALUES)
@pytest.mark.parametrize("full", [True, False], ids=["every-agent", "one-agent"])
def test_a_non_integer_action_is_a_type_error_naming_the_robot(value, said, full) -> None:
    env = _env()
    actions = {**_noops(env), "robot_1": value} if full else {"robot_1": value}
    with pytest.raises(TypeError, match=rf"^robot_1: action must be an integer, {said}"):
        env.step(actions)
    _assert_untouched(env, 0)


@settings(max_examples=30, deadline=None)
@given(
    robot=st.integers(0, N - 1),
    bad=st.sampled_from([True, False, np.bool_(False), [0], np.array([2]), [[1]]]),
    ints=st.lists(st.integers(0, 8), min_size=N, max_size=N),
    numpy_ints=st.booleans(),
)
def test_one_bad_value_among_integers_names_its_robot(robot, bad, ints, numpy_ints) -> None:
    env = _env()
    actions = {
        a: (np.int64(v) if numpy_ints else v)
        for a, v in zip(env.possible_agents, ints, strict=True)
    }
    actions[f"robot_{robot}"] = bad
    with pytest.raises(TypeError, match=rf"^robot_{robot}: action must be an integer"):
        env.step(actions)


@pytest.mark.parametrize(
    "as_type",
    [np.int64, np.int32, np.uint8, np.array, lambda a: np.array(a, np.int16)],
    ids=["int64", "int32", "uint8", "0-d int64", "0-d int16"],
)
@pytest.mark.parametrize("full", [True, False], ids=["every-agent", "one-agent"])
def test_numpy_integers_and_0d_integer_arrays_are_integers(as_type, full) -> None:
    env, ref = _env(), _env()
    # A robot with a legal operation, and that operation (not the no-op).
    j = int(np.flatnonzero(env._mask[:, 1:].any(axis=1))[0])
    a = int(np.flatnonzero(env._mask[j])[-1])
    robot = f"robot_{j}"
    value = as_type(a)
    actions = {**_noops(env), robot: value} if full else {robot: value}
    o, _, _, _, infos = env.step(actions)
    o_ref, _, _, _, infos_ref = ref.step({**_noops(ref), robot: a})
    assert infos[robot]["ops_illegal"] == 0 and infos[robot]["accepted"]
    assert infos[robot]["ops_started"] == infos_ref[robot]["ops_started"] == 1
    for r in env.possible_agents:
        np.testing.assert_array_equal(o[r]["observation"], o_ref[r]["observation"])


def test_an_integer_beyond_int64_is_out_of_range_naming_the_robot() -> None:
    env = _env()
    with pytest.raises(ValueError, match=rf"^robot_4: action {2**70} is out of range 0\.\.176"):
        env.step({**_noops(env), "robot_4": 2**70})


def test_step_arrays_refuses_bool_arrays() -> None:
    env = _env()
    with pytest.raises(TypeError, match="actions must be an integer array, got dtype bool"):
        env.step_arrays(np.ones(N, bool))
    _assert_untouched(env, 0)


# ---------------------------------------------------------------------------- 3: options


@pytest.mark.parametrize(
    ("options", "type_name"),
    [(["initial_tree"], "list"), ("star", "str"), (("positions",), "tuple"), (3, "int")],
)
def test_reset_options_must_be_a_mapping(options, type_name) -> None:
    env = _env(max_steps=5)
    env.step(_noops(env))
    with pytest.raises(TypeError, match=rf"^options must be a mapping .* or None; got {type_name}"):
        env.reset(options=options)
    # Refused arguments change nothing: the episode goes on.
    assert env.agents == env.possible_agents
    _assert_untouched(env, 1)
    with pytest.raises(TypeError, match=rf"options must be a mapping .* got {type_name}"):
        env.reset_arrays(options=options)


def test_reset_options_none_and_empty_mapping_are_the_config() -> None:
    a, b, c = parallel_env(n_robots=N), parallel_env(n_robots=N), parallel_env(n_robots=N)
    a.reset(seed=4)
    b.reset(seed=4, options=None)
    c.reset(seed=4, options={})
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.positions, c.positions)
    assert a.tree == b.tree == c.tree


# ---------------------------------------------------------------------------- 4: seeds


@pytest.mark.parametrize(
    ("seed", "error", "said"),
    [
        (True, TypeError, "got the bool True"),
        (False, TypeError, "got the bool False"),
        (np.bool_(True), TypeError, "got the bool"),
        (1.0, TypeError, "got 1.0 of type float"),
        ("3", TypeError, "got '3' of type str"),
        ([3], TypeError, r"got \[3\] of type list"),
        (-1, ValueError, "got -1"),
        (np.int64(-2), ValueError, "got -2"),
    ],
)
def test_bad_seeds_raise_naming_seed(seed, error, said) -> None:
    env = _env(max_steps=5)
    env.step(_noops(env))
    with pytest.raises(error, match=rf"^seed must be a non-negative integer or None, {said}"):
        env.reset(seed=seed)
    assert env.agents == env.possible_agents
    _assert_untouched(env, 1)


def test_numpy_integer_seeds_are_the_int_seed() -> None:
    a, b = parallel_env(n_robots=N), parallel_env(n_robots=N)
    a.reset(seed=7)
    b.reset(seed=np.int64(7))
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.tree == b.tree


# ---------------------------------------------------------------------------- 5: failed reset


def test_a_failed_reset_ends_the_episode_until_a_good_reset() -> None:
    # 150 robots cannot hold a star at the default distances: the placement gives up.
    env = parallel_env(n_robots=150)
    env.reset(seed=0)
    env.step({})
    assert env.agents
    with pytest.raises(ValueError, match=r"could not realise the tree \(n = 150, max degree 149\)"):
        env.reset(seed=0, options={"initial_tree": "star"})
    assert env.agents == []
    failed = r"after a failed reset\(\) \(ValueError: could not realise the tree"
    with pytest.raises(RuntimeError, match=rf"^step\(\) called {failed}.*call reset\(\) again"):
        env.step({})
    with pytest.raises(RuntimeError, match=rf"^step_arrays\(\) called {failed}"):
        env.step_arrays(np.zeros(150, np.int64))
    with pytest.raises(RuntimeError, match=rf"^state\(\) called {failed}"):
        env.state()
    with pytest.raises(RuntimeError, match=rf"^the episode state was read {failed}"):
        _ = env.tree
    # A good reset is a fresh episode.
    obs, infos = env.reset(seed=1)
    assert env.agents == env.possible_agents and infos["robot_0"]["step"] == 0
    assert env.step({})[4]["robot_0"]["step"] == 1


def test_a_failed_first_reset_says_so() -> None:
    env = parallel_env(n_robots=150, initial_tree="star")
    with pytest.raises(RuntimeError, match=r"^step\(\) called before reset\(\)"):
        env.step({})
    with pytest.raises(ValueError, match="could not realise the tree"):
        env.reset(seed=0)
    with pytest.raises(RuntimeError, match=r"^step\(\) called after a failed reset\(\)"):
        env.step({})
    env.reset(seed=0, options={"initial_tree": "path"})
    assert env.tree == Tree.path(150)


def test_a_refused_option_value_keeps_the_episode() -> None:
    # Bad values are refused while the arguments are checked, before the old episode ends.
    env = _env()
    with pytest.raises(ValueError, match=r"positions is invalid: shape must be"):
        env.reset(options={"positions": np.zeros((3, 2))})
    assert env.agents == env.possible_agents
    _assert_untouched(env, 0)


# ---------------------------------------------------------------------------- 6: max_cycles


def test_max_cycles_is_an_alias_of_max_steps() -> None:
    assert parallel_env(max_cycles=7).config.max_steps == 7
    assert parallel_env(max_cycles=7, max_steps=7).config.max_steps == 7
    base = parallel_env(n_robots=N).config
    assert parallel_env(config=base, max_cycles=3).config.max_steps == 3
    env = parallel_env(n_robots=N, max_cycles=2)
    env.reset(seed=0)
    assert not any(env.step({})[3].values())
    assert all(env.step({})[3].values()) and env.agents == []


@pytest.mark.parametrize("with_config", [False, True])
def test_max_cycles_and_max_steps_disagreeing_is_an_error_naming_both(with_config) -> None:
    cfg = parallel_env(n_robots=N).config if with_config else None
    with pytest.raises(ValueError, match=r"^max_cycles = 4 and max_steps = 5 disagree"):
        parallel_env(config=cfg, max_cycles=4, max_steps=5)


def test_max_cycles_is_validated_as_max_steps() -> None:
    with pytest.raises(ValueError, match="max_steps"):
        parallel_env(max_cycles=0)


# ---------------------------------------------------------------------------- 8: render(mode)


def test_render_accepts_its_own_mode_or_none() -> None:
    env = parallel_env(n_robots=N, render_mode="rgb_array")
    env.reset(seed=0)
    frames = (env.render(), env.render(None), env.render("rgb_array"), env.render(mode="rgb_array"))
    for frame in frames:
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    np.testing.assert_array_equal(env.render("rgb_array"), env.render())
    env.close()


@pytest.mark.parametrize(("configured", "asked"), [("rgb_array", "human"), (None, "rgb_array")])
def test_render_with_another_mode_names_both(configured, asked) -> None:
    env = parallel_env(n_robots=N, render_mode=configured)
    env.reset(seed=0)
    said = rf"^render\(mode='{asked}'\) differs from the env's render_mode={configured!r}"
    with pytest.raises(ValueError, match=said):
        env.render(asked)


# ---------------------------------------------------------------------------- 9: reset options


def test_unknown_reset_option_names_are_ignored_silently() -> None:
    env, ref = parallel_env(n_robots=N), parallel_env(n_robots=N)
    ref.reset(seed=2, options={"initial_tree": "path"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=2, options={"options": 1, "initial_tree": "path", 5: "x"})
    assert env.tree == ref.tree == Tree.path(N)
    np.testing.assert_array_equal(env.positions, ref.positions)
