"""The one integer check (``swarm_env._checks``) behind config fields, actions, seeds and shape
sizes: the same refusal of bools and non-integers everywhere, each naming its subject."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env._checks import as_int, int_at_least
from swarm_env.env.actions import ActionCodec
from swarm_env.env.config import SwarmConfig
from swarm_env.topology.shapes import make_shape
from swarm_env.topology_v2 import parallel_env


@pytest.mark.parametrize("value", [3, np.int64(3), np.array(3)])
def test_integers_pass(value: object) -> None:
    assert as_int(value, "x must be an integer") == 3 and type(as_int(value, "x")) is int


@pytest.mark.parametrize(
    ("call", "subject"),
    [
        (lambda v: SwarmConfig(n_robots=v), "n_robots must be an integer"),
        (lambda v: ActionCodec(8).check_index(v), "action must be an integer"),
        (lambda v: parallel_env(n_robots=4).reset(seed=v), "seed must be a non-negative integer"),
        (lambda v: make_shape("caterpillar", v), "n must be an integer"),
    ],
)
def test_every_caller_refuses_bools_and_non_integers_alike(call, subject: str) -> None:
    with pytest.raises(TypeError, match=rf"^{subject}.*, got the bool True$"):
        call(True)
    with pytest.raises(TypeError, match=rf"^{subject}.*, got 2\.5 of type float$"):
        call(2.5)


def test_minimum_names_the_field_and_bound() -> None:
    with pytest.raises(ValueError, match=r"^max_steps = 0 is invalid: max_steps must be >= 1$"):
        int_at_least("max_steps", 0, 1)
    with pytest.raises(ValueError, match=r"n_robots = 1 is invalid: n_robots must be >= 2"):
        SwarmConfig(n_robots=1)
