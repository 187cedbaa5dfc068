"""The safety filter: local shrinking of commanded moves so that no tree edge exceeds ``R_range``.

Contract
--------
Given positions ``x`` with every tree edge ``<= R_range`` and any finite velocities ``v``, the
filter (:func:`swarm_env.world._kernels.safety_filter`, run inside every tick; validated for
outside callers by :func:`safety_filter`) returns velocities ``v'`` such that after the step
``x + v' * dt`` every tree edge is still ``<= R_range``. It is *local*: only robots on a
violating edge are slowed, each joined by tree edges between slowed robots to an endpoint of an
edge the unfiltered command violates.

Algorithm: halve the moves of both endpoints of every violating edge and re-integrate, up to
``max_halvings`` times; then set them to zero, until none violates (at most ``N`` passes: an
edge with both endpoints still keeps its length exactly). The collision guard is the same for
guarded pairs (the world's Verlet candidates), which violate when they end closer than both
``r_min`` and their current distance. Distances are :func:`pair_lengths`' (``hypot``); NaN
counts as a violation. The proof is in docs/architecture.md (world).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.world import _kernels
from swarm_env.world._kernels import MAX_HALVINGS

__all__ = ["MAX_HALVINGS", "ConnectivityViolation", "pair_lengths", "safety_filter"]

_NO_PAIRS = np.zeros((0, 2), dtype=np.intp)


class ConnectivityViolation(AssertionError):
    """A tree edge is longer than ``R_range``: connectivity was lost. It is always a bug."""


def pair_lengths(z: NDArray[np.complex128], cat: NDArray[np.intp]) -> NDArray[np.float64]:
    """Distances ``|z[a_k] - z[b_k]|`` for ``cat = [a_0..a_{m-1}, b_0..b_{m-1}]``: *the* distance
    of the world, ``np.hypot`` of the coordinate differences (what the kernels compute)."""
    m = cat.size // 2
    zz = z.take(cat)
    d = zz[:m] - zz[m:]
    return np.hypot(d.real, d.imag)


def long_edge(z: NDArray[np.complex128], ecat: NDArray[np.intp], R: float) -> str | None:
    """``None`` if every edge of ``ecat`` is ``<= R`` at ``z``, else the first longer one."""
    if _kernels.edges_within(z, ecat, float(R)):
        return None
    d = pair_lengths(z, ecat)
    k = int(np.argmax(~(d <= R)))
    return (
        f"edge {[int(ecat[k]), int(ecat[d.size + k])]} has length {float(d[k])!r} > R_range = {R!r}"
    )


def _as_points(name: str, a: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(a)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise ValueError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    return arr


def as_index_pairs(name: str, a: ArrayLike, n: int) -> NDArray[np.intp]:
    """Validate an ``(E, 2)`` array of robot indices in ``0..n-1`` without self-pairs."""
    arr = np.asarray(a)
    # The world's own per-step arrays (int64, C order) pass through one compiled scan; anything
    # else, and every failure (for its message), takes the general path below.
    if (
        arr.dtype == np.intp
        and arr.ndim == 2
        and arr.shape[1] == 2
        and arr.flags.c_contiguous
        and _kernels.pairs_valid(arr, n)
    ):
        return arr
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.intp)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (E, 2), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array, got dtype {arr.dtype}")
    if arr.min() < 0 or arr.max() >= n:
        bad = arr[((arr < 0) | (arr >= n)).any(axis=1)][0]
        raise ValueError(f"{name}: pair {bad.tolist()} has an index outside 0..{n - 1}")
    loops = arr[:, 0] == arr[:, 1]
    if loops.any():
        raise ValueError(f"{name}: pair {arr[loops][0].tolist()} joins a robot to itself")
    return np.ascontiguousarray(arr, dtype=np.intp)


def safety_filter(
    positions: ArrayLike,
    velocities: ArrayLike,
    edges: ArrayLike,
    R_range: float,
    dt: float,
    *,
    max_halvings: int = MAX_HALVINGS,
    pairs: ArrayLike = _NO_PAIRS,
    r_min: float = 0.0,
) -> tuple[NDArray[np.float64], int]:
    """Shrink commanded velocities so that no tree edge exceeds ``R_range`` after ``dt``.

    ``positions``, ``velocities``: ``(N, 2)`` (m, m/s), finite, every edge ``<= R_range`` now;
    ``edges`` and ``pairs`` (guarded, floor ``r_min`` m): ``(E, 2)`` robot index pairs.
    Returns the new velocities -- ``positions + result * dt`` keeps every edge ``<= R_range``
    and no guarded pair closer than ``min(r_min, its distance now)``; rows of robots never on a
    violating edge or pair are the input bit for bit, the others the input times ``2**-k``,
    ``k <= max_halvings``, or zero -- and how many robots were slowed. ``ValueError`` on
    malformed input or if an edge is longer than ``R_range`` already (the precondition).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    >>> v = np.array([[-10.0, 0.0], [0.0, 0.0], [0.1, 0.0]])
    >>> safety_filter(x, v, [[0, 1], [1, 2]], R_range=2.5, dt=0.1)
    (array([[-5. ,  0. ],
           [ 0. ,  0. ],
           [ 0.1,  0. ]]), 2)
    """
    pos = _as_points("positions", positions)
    vel = _as_points("velocities", velocities)
    if vel.shape != pos.shape:
        raise ValueError(f"velocities shape {vel.shape} differs from positions shape {pos.shape}")
    n = pos.shape[0]
    ecat = np.ascontiguousarray(as_index_pairs("edges", edges, n).T).reshape(-1)
    pcat = np.ascontiguousarray(as_index_pairs("pairs", pairs, n).T).reshape(-1)
    for name, val in (("R_range", R_range), ("dt", dt)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be finite and > 0, got {val!r}")
    if not (np.isfinite(r_min) and r_min >= 0):
        raise ValueError(f"r_min must be finite and >= 0, got {r_min!r}")
    if isinstance(max_halvings, bool) or not isinstance(max_halvings, int | np.integer):
        raise ValueError(f"max_halvings must be an integer, got {max_halvings!r}")
    if max_halvings < 0:
        raise ValueError(f"max_halvings must be >= 0, got {max_halvings}")
    z = pos.view(np.complex128)[:, 0]
    long = long_edge(z, ecat, R_range)
    if long is not None:
        raise ValueError(f"precondition failed: {long} before the step")
    v = vel.copy().view(np.complex128)[:, 0]
    zz = z.take(pcat)
    dp = zz[: pcat.size // 2] - zz[pcat.size // 2 :]
    old_sq = dp.real * dp.real + dp.imag * dp.imag
    slowed = _kernels.safety_filter(
        z, v, ecat, pcat, old_sq, float(R_range), float(r_min), float(dt),
        int(max_halvings), np.empty_like(z), np.empty(n, dtype=np.intp),
    )  # fmt: skip
    if slowed < 0:  # cannot happen: the precondition was checked above
        raise ConnectivityViolation("safety filter: stuck although the precondition held")
    return v.view(np.float64).reshape(-1, 2), slowed
