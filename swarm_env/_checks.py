"""The one integer check of public inputs (config fields, actions, seeds, shape sizes): bools are
refused (``True`` as a seed is a bug, not 1), numpy integers pass via ``operator.index``, and
each message starts with the caller's subject."""

from __future__ import annotations

import operator
from typing import Any

import numpy as np

__all__ = ["as_int", "int_at_least"]


def as_int(value: Any, what: str) -> int:
    """``value`` as an ``int``; ``TypeError`` starting with ``what`` for a bool or non-integer."""
    if isinstance(value, bool | np.bool_):
        raise TypeError(f"{what}, got the bool {value!r}")
    try:
        return operator.index(value)
    except TypeError:
        raise TypeError(f"{what}, got {value!r} of type {type(value).__name__}") from None


def int_at_least(name: str, value: Any, minimum: int) -> int:
    """``value`` as an ``int`` >= ``minimum`` (else ``ValueError`` naming ``name``, the bound)."""
    v = as_int(value, f"{name} must be an integer")
    if v < minimum:
        raise ValueError(f"{name} = {v} is invalid: {name} must be >= {minimum}")
    return v
