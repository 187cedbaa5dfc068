"""The safety filter: local shrinking of commanded moves so that no tree edge exceeds ``R_range``.

Contract
--------
Given positions ``x`` with every tree edge ``<= R_range`` and any finite velocities ``v``,
:func:`safety_filter` returns velocities ``v'`` such that after the step ``x + v' * dt`` every
tree edge is still ``<= R_range``. It is *local*: only robots on a violating edge are slowed, so
one stretched edge does not freeze the swarm.

Algorithm
---------
1. Integrate tentatively and find the violating edges.
2. Halve the moves of both endpoints of every violating edge; re-integrate; repeat up to
   ``max_halvings`` times.
3. Then set the moves of both endpoints of every still-violating edge to exactly zero, and repeat
   until no edge violates.

Why it terminates and why it is correct: moves only shrink. An edge whose two endpoints both
stand still keeps its previous length exactly (``x + 0.0 * dt == x`` in floating point), which was
``<= R_range`` by the precondition, so it cannot violate; hence every pass of step 3 zeroes at
least one robot that still moved, and step 3 ends after at most ``N`` passes. The final test is
the very computation the world's own check uses (the complex modulus of :func:`pair_lengths` on
the accepted positions ``x + v' * dt``, integrated per real component), so a filtered step can
never fail that check.

A robot is slowed only when it is on an edge that violates at that pass; an edge that violates
at a later pass but not at the first has an endpoint slowed before. So every slowed robot is joined
by tree edges between slowed robots to an endpoint of an edge violated by the unfiltered command.

Collision guard (in :func:`filter_inplace`, used by the world): ``pcat`` lists candidate pairs
and ``r_min`` a floor; a pair *violates* when its new distance is below ``r_min`` and below its
current distance. Standing still keeps the distance, so the same argument covers both
constraints at once: no listed pair ends a step closer than ``min(current distance, r_min)``.

Distances are numpy's complex modulus of the difference (:func:`pair_lengths`); it can differ
from ``np.hypot(dx, dy)`` in the last bit, which is why the filter and the world's check share
one function. :func:`edge_lengths` gives the same numbers for ``(N, 2)`` inputs.

NaN never passes a test here (comparisons are written so that NaN counts as a violation).

Cost: :func:`filter_inplace` measures the edges and the guarded pairs together (one compiled
integration, one modulus); when nothing violates, that is all. Otherwise each pass re-integrates
and re-measures only the slowed robots and the edges and pairs touching them (the index work in
the kernels of :mod:`swarm_env.world._kernels`, the halvings and moduli in numpy).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.world import _kernels

__all__ = [
    "ConnectivityViolation",
    "edge_lengths",
    "edges_within",
    "filter_inplace",
    "join_pairs",
    "pair_lengths",
    "safety_filter",
]

#: Default number of halvings before the moves of robots on violating edges are set to zero.
MAX_HALVINGS = 8

_NO_PAIRS = np.zeros(0, dtype=np.intp)


class ConnectivityViolation(AssertionError):
    """A tree edge is longer than ``R_range``: connectivity was lost. It is always a bug."""


def pair_lengths(z: NDArray[np.complex128], cat: NDArray[np.intp]) -> NDArray[np.float64]:
    """Distances ``|z[a_k] - z[b_k]|`` for ``cat = [a_0..a_{m-1}, b_0..b_{m-1}]``.

    This is *the* distance of the world: numpy's complex modulus of the difference (it may
    differ from ``np.hypot(dx, dy)`` in the last bit). Every check uses it.
    """
    m = cat.size // 2
    zz = z.take(cat)
    return np.abs(zz[:m] - zz[m:])


def edge_lengths(positions: ArrayLike, edges: ArrayLike) -> NDArray[np.float64]:
    """Lengths of ``edges`` at ``positions`` (``(N, 2)``), exactly as the world measures them."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    e = np.asarray(edges, dtype=np.intp).reshape(-1, 2)
    return pair_lengths(pos.view(np.complex128)[:, 0], np.ascontiguousarray(e.T).reshape(-1))


def edges_within(z: NDArray[np.complex128], cat: NDArray[np.intp], R: float) -> bool:
    """Whether every edge in ``cat`` is ``<= R`` long (NaN fails). The world's check is this."""
    if cat.size == 0:
        return True
    return bool(pair_lengths(z, cat).max() <= R)


def join_pairs(ecat: NDArray[np.intp], pcat: NDArray[np.intp]) -> NDArray[np.intp]:
    """``ecat`` and ``pcat`` as one list ``[eu, pu, ev, pv]`` (see :func:`filter_inplace`)."""
    e = ecat.size // 2
    c = pcat.size // 2
    return np.concatenate((ecat[:e], pcat[:c], ecat[e:], pcat[c:]))


def filter_inplace(
    z: NDArray[np.complex128],
    v: NDArray[np.complex128],
    ecat: NDArray[np.intp],
    R: float,
    dt: float,
    new: NDArray[np.complex128],
    *,
    pcat: NDArray[np.intp] = _NO_PAIRS,
    old_pair_dist: NDArray[np.float64] | None = None,
    r_min: float = 0.0,
    max_halvings: int = MAX_HALVINGS,
    joined: NDArray[np.intp] | None = None,
) -> int:
    """Core of :func:`safety_filter` on complex arrays, without input validation.

    ``ecat`` holds the edges' first endpoints then their second endpoints; ``pcat`` likewise the
    collision-guard pairs, with ``old_pair_dist`` their current distances (computed here if not
    given). Shrinks ``v`` in place, writes the accepted next positions ``z + v * dt`` (per real
    component) into ``new`` and returns how many robots were on a violating edge or pair. The
    caller guarantees the precondition (every edge of ``z`` is ``<= R``); if a violation persists
    with both ends standing still, :class:`ConnectivityViolation` is raised.

    ``joined`` is ``join_pairs(ecat, pcat)`` if the caller keeps it (it is built here
    otherwise): edges and pairs are measured together. After the first pass, a pass costs
    O(robots slowed + constraints touching them): only those are re-integrated, re-measured and
    re-tested (no other constraint can change).
    """
    e = ecat.size // 2
    c = pcat.size // 2
    if joined is None:
        joined = join_pairs(ecat, pcat)
    ec = e + c
    if c and old_pair_dist is None:
        old_pair_dist = pair_lengths(z, pcat)
    # The lengths of the edges, then the pairs, at the tentative positions.
    offsets = np.empty(ec, dtype=np.complex128)
    _kernels.advance_offsets(z, v, dt, new, joined, offsets)
    lengths = np.abs(offsets)
    if _kernels.within_bounds(lengths, e, R, r_min):
        return 0  # the common case: nothing to do

    n = z.shape[0]
    # One test for both kinds: an edge violates when not (length <= R), i.e. not (-length >= -R);
    # a pair when not (d >= r_min) and not (d >= old), i.e. not (d >= fmin(old, r_min)) (fmin
    # ignores a NaN old as the two-test form does). Negation is exact, so this is the same test.
    sign = np.ones(ec)
    sign[:e] = -1.0
    bound = np.empty(ec)
    bound[:e] = -R
    if c:
        np.fmin(old_pair_dist, r_min, out=bound[e:])
    lo, hi = joined[:ec], joined[ec:]
    start, items = _kernels.incidence(lo, hi, n)
    mark = np.zeros(n, dtype=bool)
    slowed = np.zeros(n, dtype=bool)
    idx = np.empty(n, dtype=np.intp)
    stamp = np.full(ec, -1, dtype=np.intp)
    kbuf = np.empty(ec, dtype=np.intp)
    dbuf = np.empty(ec, dtype=np.complex128)
    cand = np.arange(ec)
    cnt = 0
    halvings = 0
    zero_passes = 0
    while True:
        cnt = _kernels.mark_violations(lengths, sign, bound, lo, hi, cand, mark, slowed, idx, cnt)
        if not cnt:
            return int(np.count_nonzero(slowed))
        sel = idx[:cnt]
        if halvings < max_halvings:
            v[sel] *= 0.5
            halvings += 1
        else:
            if not v[sel].any():
                # Everyone on a violating edge already stands still: the state itself violates.
                raise ConnectivityViolation(
                    "safety filter precondition failed: a tree edge (or a guarded pair) violates "
                    "its bound with both endpoints standing still; robots "
                    f"{sel.tolist()[:16]}"
                )
            v[sel] = 0.0
            zero_passes += 1
            if zero_passes > n + 1:  # cannot happen (see module docstring); never loop forever
                raise ConnectivityViolation("safety filter did not converge")
        m = _kernels.remeasure(
            z, v, dt, new, sel, lo, hi, start, items, stamp, zero_passes + halvings, kbuf, dbuf
        )
        cand = kbuf[:m]
        lengths[cand] = np.abs(dbuf[:m])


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
) -> NDArray[np.float64]:
    """Shrink commanded velocities locally so that no tree edge exceeds ``R_range`` after ``dt``.

    Parameters
    ----------
    positions : array_like, shape (N, 2)
        Current positions (m); every edge must be ``<= R_range`` now.
    velocities : array_like, shape (N, 2)
        Commanded velocities (m/s), any finite values.
    edges : array_like, shape (E, 2)
        Tree edges as robot index pairs.
    R_range : float
        Communication range (m).
    dt : float
        Step length (s).
    max_halvings : int, optional
        Halvings before the moves of robots still on violating edges are set to zero.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        New velocities: ``positions + result * dt`` keeps every edge ``<= R_range``. Rows of robots
        that were never on a violating edge are bit-identical to the input; the others are the
        input times ``2**-k`` for some ``k <= max_halvings``, or zero.

    Raises
    ------
    ValueError
        On malformed input (shape, dtype, non-finite values, bad indices, ``R_range`` or ``dt``
        not positive), or if an edge is longer than ``R_range`` already (the precondition).

    Notes
    -----
    See the module docstring for the algorithm and the proof that it terminates. The precondition
    and the final test use :func:`edges_within`, the world's own check.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    >>> v = np.array([[-10.0, 0.0], [0.0, 0.0], [0.1, 0.0]])
    >>> safety_filter(x, v, [[0, 1], [1, 2]], R_range=2.5, dt=0.1)
    array([[-5. ,  0. ],
           [ 0. ,  0. ],
           [ 0.1,  0. ]])
    """
    pos = _as_points("positions", positions)
    vel = _as_points("velocities", velocities)
    if vel.shape != pos.shape:
        raise ValueError(f"velocities shape {vel.shape} differs from positions shape {pos.shape}")
    e = as_index_pairs("edges", edges, pos.shape[0])
    for name, val in (("R_range", R_range), ("dt", dt)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be finite and > 0, got {val!r}")
    if isinstance(max_halvings, bool) or not isinstance(max_halvings, int | np.integer):
        raise ValueError(f"max_halvings must be an integer, got {max_halvings!r}")
    if max_halvings < 0:
        raise ValueError(f"max_halvings must be >= 0, got {max_halvings}")
    z = pos.view(np.complex128)[:, 0]
    v = vel.copy().view(np.complex128)[:, 0]
    ecat = np.ascontiguousarray(e.T).reshape(-1)
    R = float(R_range)
    if not edges_within(z, ecat, R):
        d = pair_lengths(z, ecat)
        k = int(np.argmax(~(d <= R)))
        raise ValueError(
            f"precondition failed: edge {e[k].tolist()} has length {float(d[k])!r} > "
            f"R_range = {R_range!r} before the step"
        )
    new = np.empty_like(z)
    filter_inplace(z, v, ecat, R, float(dt), new, max_halvings=int(max_halvings))
    return v.view(np.float64).reshape(-1, 2)
