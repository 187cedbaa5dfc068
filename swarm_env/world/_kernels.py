"""The world's compiled (numba) kernels: the tick, the control law, the safety filter, tables.

Over 450 lines because the whole tick is compiled in one place (one physics): splitting it would
only spread one computation over several files.

Contract
--------
* :func:`run_ticks` is the world's physics: whole ticks of the command (:func:`command`, the law
  of :mod:`swarm_env.world.controller`), the safety filter with collision guard
  (:func:`safety_filter`, :mod:`swarm_env.world.safety`) and the move, stopping early only with
  the statuses below.
* The world's lengths are ``math.hypot(dx, dy)`` (libm's, as ``np.hypot``; tested bit for bit),
  so :func:`swarm_env.world.safety.pair_lengths` measures what the filter and the check decide
  on; those decisions pre-test the squared length against the squared bound widened by
  ``_SQ_MARGIN`` and take ``hypot`` only within it. The control law uses ``sqrt(dx * dx + dy *
  dy)`` and ``math.atan2`` (a half-edge's twin takes the bearing ``+- pi``).
* Everything else is ``+ - * /`` and comparisons in a fixed order, no fast-math: the same inputs
  give the same bits on a given machine. The bearing sort is stable (ties keep index order).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: :func:`run_ticks`: every ``max_ticks`` tick ran.
DONE = 0
#: :func:`run_ticks`: stopped after a tick in which some watched group became ready.
READY = 1
#: :func:`run_ticks`: stopped before a tick: the pair list must be rebuilt first.
REBUILD = 2
#: :func:`run_ticks`: stopped before moving: the safety filter's precondition failed.
VIOLATION = 3
#: Halvings of the moves of robots on violating constraints before they are set to zero.
MAX_HALVINGS = 8
#: Groups up to this size are sorted by insertion, larger ones by a stable merge sort.
_INSERTION_MAX = 16
#: Relative margin of the squared-length pre-tests (see the module docstring).
_SQ_MARGIN = 1e-9


@njit(cache=True, inline="always")
def _dist(z: NDArray[np.complex128], a: int, b: int) -> float:
    """The world's distance between robots ``a`` and ``b``."""
    return math.hypot(z[a].real - z[b].real, z[a].imag - z[b].imag)


@njit(cache=True)
def edges_within(z: NDArray[np.complex128], cat: NDArray[np.intp], R: float) -> bool:
    """Whether every pair of ``cat = [firsts, seconds]`` is ``<= R`` apart (NaN fails)."""
    m = cat.size // 2
    for q in range(m):
        if not _dist(z, cat[q], cat[m + q]) <= R:
            return False
    return True


@njit(cache=True, inline="always")
def _sq(z: NDArray[np.complex128], a: int, b: int) -> float:
    dx = z[a].real - z[b].real
    dy = z[a].imag - z[b].imag
    return dx * dx + dy * dy


@njit(cache=True)
def _clip(v: NDArray[np.complex128], vmax: float) -> float:
    """Scale each entry down to modulus ``<= vmax`` (``hypot``; direction kept); return a bound
    on the largest modulus after clipping (exact up to the rounding of a square root)."""
    near = vmax * vmax * (1 - _SQ_MARGIN)
    top2 = 0.0
    for i in range(v.size):
        s2 = v[i].real * v[i].real + v[i].imag * v[i].imag
        if not s2 <= near:
            s = math.hypot(v[i].real, v[i].imag)
            if s > vmax:
                v[i] = v[i] * (vmax / s)
                s2 = vmax * vmax
        if s2 > top2:
            top2 = s2
    return min(math.sqrt(top2), vmax)


@njit(cache=True)
def _bearing_order(theta: NDArray[np.float64], gb: NDArray[np.intp], order: NDArray[np.intp]):
    """Each centre's half-edges ``gb[g]:gb[g + 1]`` by bearing, stably, into ``order``."""
    for g in range(gb.size - 1):
        lo = gb[g]
        hi = gb[g + 1]
        if hi - lo <= _INSERTION_MAX:
            for i in range(lo, hi):
                order[i] = i
            for i in range(lo + 1, hi):
                j = order[i]
                key = theta[j]
                m = i - 1
                while m >= lo and theta[order[m]] > key:
                    order[m + 1] = order[m]
                    m -= 1
                order[m + 1] = j
        else:
            sub = np.argsort(theta[lo:hi], kind="mergesort")
            for i in range(hi - lo):
                order[lo + i] = lo + sub[i]


@njit(cache=True)
def _scratch(h: int, c: int) -> tuple:  # type: ignore[type-arg]
    """Work arrays of :func:`_command` (named in its first line)."""
    f, z = np.empty, np.complex128
    return f(h, z), f(h), f(h), f(h), f(h, np.intp), f(h, z), f(c)


@njit(cache=True)
def _command(z, t, a, pcat, g, vel, s) -> float:  # type: ignore[no-untyped-def]
    """The command (see :func:`command`) with work arrays ``s = _scratch(h, c)``; the pairs'
    current squared lengths are left in ``s[6]``. Returns a bound on the top speed."""
    diff, inv, theta, berr, order, coef, pair_sq = s
    _, _, hc, hcat, twin, gbounds = t
    ha, kt, floor, pull = a
    k_spring, kw, c_att, k_att, r_rep, rep_gain, v_max, _, _, _, _ = g
    h = hc.size
    # A half-edge (c -> q) and its twin (q -> c) share the offset (negated) and the length.
    for k in range(h):
        j = twin[k]
        if j < k:
            diff[k] = -diff[j]
            inv[k] = inv[j]
            th = theta[j]
            theta[k] = th - math.pi if th > 0.0 else th + math.pi
        else:
            d = z[hcat[k]] - z[hcat[h + k]]
            diff[k] = d
            inv[k] = 1.0 / math.sqrt(d.real * d.real + d.imag * d.imag)
            theta[k] = math.atan2(d.imag, d.real)
    _bearing_order(theta, gbounds, order)
    # Twice each neighbour's angular error: its two angular neighbours' bearings (cyclic in
    # its centre's group) minus twice its own, unwrapped by -2 pi at the group's first position
    # and +2 pi at its last (0 for a leaf's single half-edge, whose error is then exactly 0);
    # times the gain over the distance.
    for gi in range(gbounds.size - 1):
        lo = gbounds[gi]
        hi = gbounds[gi + 1] - 1
        for j in range(lo, hi + 1):
            i = order[j]
            shift = (-2 * math.pi if j == lo else 0.0) + (2 * math.pi if j == hi else 0.0)
            e2 = theta[order[j - 1 if j > lo else hi]] + theta[order[j + 1 if j < hi else lo]]
            e2 = e2 - theta[i] * 2.0 + shift
            berr[i] = e2 * kw * inv[i]
    # Coefficient of the offset: real = spring (or tether), imaginary = the bearing pushes on
    # the far end's reaction and on the centre itself.
    for k in range(h):
        r = k_spring - kt[k] * inv[k]
        if r < floor[k]:
            r = floor[k]
        coef[k] = complex(r, berr[twin[k]] + berr[k])
    for q in range(ha.size):
        k = ha[q]
        f = inv[k] * c_att + k_att
        if f > 0.0:
            coef[k] += f
    for i in range(vel.size):
        vel[i] = 0.0
    for k in range(h):
        vel[hc[k]] += coef[k] * diff[k]
    m = pull.size // 2
    for q in range(m):
        r = pull[q]
        d = z[pull[m + q]] - z[r]
        f = c_att / math.sqrt(d.real * d.real + d.imag * d.imag) + k_att
        if f > 0.0:
            vel[r] += d * f
    c = pcat.size // 2
    near = r_rep * r_rep * (1 + _SQ_MARGIN)
    close = False
    for j in range(c):
        d2 = _sq(z, pcat[j], pcat[c + j])
        pair_sq[j] = d2
        if not d2 >= near:
            close = close or _dist(z, pcat[j], pcat[c + j]) < r_rep
    if close:
        # Repulsion comes after a first clip, so that near r_collision it outweighs the rest.
        _clip(vel, v_max)
        for j in range(c):
            if not pair_sq[j] >= near:
                p = pcat[j]
                q = pcat[c + j]
                d = _dist(z, p, q)
                if d < r_rep:
                    dz = (z[p] - z[q]) * ((r_rep - d) * rep_gain / d)
                    vel[p] += dz
                    vel[q] -= dz
    return _clip(vel, v_max)


@njit(cache=True)
def command(z, t, a, pcat, g, vel) -> float:  # type: ignore[no-untyped-def]
    """The controller's command at positions ``z`` into ``vel`` (speed ``<= g.v_max``).

    ``t``, ``a``, ``g``: :class:`~swarm_env.world.controller.EdgeTables`,
    :class:`~swarm_env.world.controller.Attraction` and :class:`~swarm_env.world.controller.Gains`
    as plain tuples, ``pcat``: the candidate pairs ``[firsts, seconds]``. Returns a bound on the
    top speed (exact up to the rounding of a square root).
    """
    return _command(z, t, a, pcat, g, vel, _scratch(t[2].size, pcat.size // 2))


@njit(cache=True)
def safety_filter(z, v, ecat, pcat, old_sq, R, r_min, dt, max_halvings, new, stuck) -> int:  # type: ignore[no-untyped-def]
    """The safety filter with collision guard (:mod:`swarm_env.world.safety`), in place.

    ``ecat``, ``pcat``: edges and guarded pairs as ``[firsts, seconds]``, ``old_sq`` the pairs'
    current ``dx * dx + dy * dy``. Shrinks ``v``, writes the accepted positions ``z + v * dt``
    into ``new`` and returns how many robots were slowed; or, if a violation persists with every
    robot on it standing still, ``-1 - m`` with those ``m`` robots in ``stuck[:m]``.
    """
    n = z.size
    e = ecat.size // 2
    c = pcat.size // 2
    for i in range(n):
        new[i] = complex(z[i].real + v[i].real * dt, z[i].imag + v[i].imag * dt)
    # A pair violates when it ends closer than both r_min and its current length.
    edge_sq = R * R * (1 - _SQ_MARGIN)
    floor_sq = r_min * r_min * (1 + _SQ_MARGIN)
    ok = True
    for q in range(e):
        a = ecat[q]
        b = ecat[e + q]
        if not _sq(new, a, b) <= edge_sq and not _dist(new, a, b) <= R:
            ok = False
            break
    for j in range(c if ok else 0):
        a = pcat[j]
        b = pcat[c + j]
        if not _sq(new, a, b) >= floor_sq:
            old = _dist(z, a, b) if not old_sq[j] >= floor_sq else r_min
            if not _dist(new, a, b) >= min(old, r_min):
                ok = False
                break
    if ok:
        return 0  # the common case
    # Constraints: edges (length <= bound) then pairs (length >= bound), ends lo, hi.
    ec = e + c
    lo = np.empty(ec, dtype=np.intp)
    hi = np.empty(ec, dtype=np.intp)
    bound = np.empty(ec)
    length = np.empty(ec)
    lo[:e] = ecat[:e]
    hi[:e] = ecat[e:]
    lo[e:] = pcat[:c]
    hi[e:] = pcat[c:]
    bound[:e] = R
    for j in range(c):
        old = _dist(z, lo[e + j], hi[e + j]) if not old_sq[j] >= floor_sq else r_min
        bound[e + j] = min(old, r_min)
    for j in range(ec):
        length[j] = _dist(new, lo[j], hi[j])
    # Robot -> constraints (CSR): items[start[i]:start[i + 1]].
    start = np.zeros(n + 1, dtype=np.intp)
    for j in range(ec):
        start[lo[j] + 1] += 1
        start[hi[j] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:n].copy()
    items = np.empty(2 * ec, dtype=np.intp)
    for j in range(ec):
        for r in (lo[j], hi[j]):
            items[fill[r]] = j
            fill[r] += 1
    mark = np.zeros(n, dtype=np.bool_)
    slowed = np.zeros(n, dtype=np.bool_)
    idx = np.empty(n, dtype=np.intp)
    stamp = np.full(ec, -1, dtype=np.intp)
    cand = np.arange(ec)
    ncand = ec
    cnt = 0
    passes = 0
    while True:
        for q in range(cnt):
            mark[idx[q]] = False
        cnt = 0
        # Only constraints re-measured in the last pass can violate now: the others' ends were
        # not marked, so they did not violate, and did not move.
        for q in range(ncand):
            j = cand[q]
            if (not length[j] <= bound[j]) if j < e else (not length[j] >= bound[j]):
                for r in (lo[j], hi[j]):
                    if not mark[r]:
                        mark[r] = True
                        slowed[r] = True
                        idx[cnt] = r
                        cnt += 1
        if cnt == 0:
            break
        if passes < max_halvings:
            for q in range(cnt):
                i = idx[q]
                v[i] = complex(v[i].real * 0.5, v[i].imag * 0.5)
        else:
            moving = False
            for q in range(cnt):
                moving = moving or v[idx[q]].real != 0.0 or v[idx[q]].imag != 0.0
            # Standing still keeps every length, so this is the state itself violating; the
            # pass bound cannot be reached (each zeroing pass stops a moving robot).
            if not moving or passes > max_halvings + n:
                stuck[:cnt] = idx[:cnt]
                return -1 - cnt
            for q in range(cnt):
                v[idx[q]] = 0.0
        passes += 1
        for q in range(cnt):
            i = idx[q]
            new[i] = complex(z[i].real + v[i].real * dt, z[i].imag + v[i].imag * dt)
        ncand = 0
        for q in range(cnt):
            i = idx[q]
            for s in range(start[i], start[i + 1]):
                j = items[s]
                if stamp[j] != passes:
                    stamp[j] = passes
                    cand[ncand] = j
                    ncand += 1
                    length[j] = _dist(new, lo[j], hi[j])
    return int(slowed.sum())


@njit(cache=True)
def _ready(z, watch, owner, n_groups, limit2, bad) -> bool:  # type: ignore[no-untyped-def]
    """Whether some watched group has every pair with ``dx * dx + dy * dy <= limit2``."""
    for g in range(n_groups):
        bad[g] = False
    for w in range(watch.shape[0]):
        dx = z[watch[w, 0]].real - z[watch[w, 1]].real
        dy = z[watch[w, 0]].imag - z[watch[w, 1]].imag
        if dx * dx + dy * dy > limit2:
            bad[owner[w]] = True
    for g in range(n_groups):
        if not bad[g]:
            return True
    return False


@njit(cache=True)
def run_ticks(  # type: ignore[no-untyped-def]
    z, vel, t, a, pcat, g, max_ticks, watch, owner, n_groups, limit2, io, stuck
) -> tuple[int, int]:
    """Up to ``max_ticks`` ticks in place on ``z``; returns ``(status, ticks run)``.

    ``z``, ``vel``: positions and the last tick's velocities (complex); ``t``, ``a``, ``pcat``,
    ``g`` as for :func:`command`. Watched groups: pairs ``watch[w] = (u, v)`` of group
    ``owner[w]`` in ``0 .. n_groups - 1``; a group is ready when all its pairs have ``dx * dx +
    dy * dy <= limit2``. ``io`` (float, in and out): ``[travel, slowed, stuck]`` -- the bound
    on any robot's move since the pair list was built, the last tick's slowed count, and on
    ``VIOLATION`` how many robots are listed in ``stuck`` (0: a filtered step failed the check).
    """
    n = z.size
    s = _scratch(t[2].size, pcat.size // 2)
    new = np.empty(n, dtype=np.complex128)
    bad = np.empty(n_groups, dtype=np.bool_)
    ecat = t[0]
    dt, R, r_min, half_skin = g[7:]
    ran = 0
    while ran < max_ticks:
        if io[0] > half_skin:
            return REBUILD, ran
        top = _command(z, t, a, pcat, g, vel, s)
        pair_sq = s[6]  # at z, from the command
        slowed = safety_filter(z, vel, ecat, pcat, pair_sq, R, r_min, dt, MAX_HALVINGS, new, stuck)
        if slowed < 0:
            io[2] = -1 - slowed
            return VIOLATION, ran
        # The fast path of the filter measured every edge at `new`: that is the check. After
        # passes, every edge is measured again in full.
        if slowed and not edges_within(new, ecat, R):
            io[2] = 0
            return VIOLATION, ran
        z[:] = new
        # The filter only shrinks moves, so the commanded top speed bounds everyone's travel.
        io[0] += top * dt
        io[1] = slowed
        ran += 1
        if n_groups and _ready(z, watch, owner, n_groups, limit2, bad):
            return READY, ran
    return DONE, ran


@njit(cache=True)
def edge_tables(ecat: NDArray[np.intp], n: int) -> tuple:  # type: ignore[type-arg]
    """``(dup, hkey, hc, hcat, twin, gbounds)`` (:class:`swarm_env.world.controller.EdgeTables`)
    of the edges ``ecat = [u.., v..]`` (indices in ``0 .. n-1``, checked by the caller):
    ``hkey`` the sorted half-edge keys ``c * n + q`` (both orientations of every edge); ``dup``
    is the smallest repeated key, or -1 (and then the rest is valid)."""
    m = ecat.size // 2
    h = 2 * m
    # Stable counting sorts by q, then by c: O(n + h) at any degree (numba's sort is slow).
    c_of, q_of = ecat.astype(np.int64), np.concatenate((ecat[m:], ecat[:m])).astype(np.int64)
    order = np.arange(h)
    for digit in (q_of, c_of):
        fill = np.zeros(n + 1, np.int64)
        for i in range(h):
            fill[digit[i] + 1] += 1
        for v in range(n):
            fill[v + 1] += fill[v]
        nxt = np.empty(h, np.int64)
        for i in order:
            nxt[fill[digit[i]]] = i
            fill[digit[i]] += 1
        order = nxt
    key = c_of[order] * n + q_of[order]
    dup = -1
    for i in range(1, h):
        if key[i] == key[i - 1]:
            dup = key[i]
            break
    hc = np.empty(h, dtype=np.intp)
    hcat = np.empty(2 * h, dtype=np.intp)
    c = 0
    for i in range(h):
        while key[i] >= (c + 1) * n:  # keys ascend: the centre only ever steps up
            c += 1
        hc[i] = c
        hcat[i] = key[i] - c * n
        hcat[h + i] = c
    bounds = np.empty(h + 1, dtype=np.intp)
    ng = 0
    for i in range(h):
        if i == 0 or hc[i] != hc[i - 1]:
            bounds[ng] = i
            ng += 1
    bounds[ng] = h
    gbounds = bounds[: ng + 1].copy()
    twin = np.empty(h, dtype=np.intp)
    if dup >= 0:
        return dup, key, hc, hcat, twin, gbounds
    cursor = np.zeros(n, dtype=np.intp)
    for g in range(ng):
        cursor[hc[gbounds[g]]] = gbounds[g]
    for k in range(h):
        q = hcat[k]
        twin[k] = cursor[q]
        cursor[q] += 1
    return dup, key, hc, hcat, twin, gbounds


@njit(cache=True)
def attraction_tables(pairs, hkey, twin, n, k_mission, k_transfer) -> tuple:  # type: ignore[no-untyped-def, type-arg]
    """``(ha, kt, floor, pull)`` (see :class:`swarm_env.world.controller.Attraction`) for the
    pairs ``au[q] -> aa[q]`` (``pairs[q] = (au[q], aa[q])``)."""
    au, aa = pairs[:, 0], pairs[:, 1]
    h = hkey.size
    m = au.size
    ha = np.empty(m, dtype=np.intp)
    on = np.zeros(m, dtype=np.bool_)
    nh = 0
    for q in range(m if h else 0):
        key = au[q] * n + aa[q]
        k = np.searchsorted(hkey, key)
        if k < h and hkey[k] == key:
            ha[nh] = k
            nh += 1
            on[q] = True
    kt = np.full(h, k_mission)
    floor = np.full(h, -np.inf)
    for q in range(nh):
        for k in (ha[q], twin[ha[q]]):
            kt[k] = k_transfer
            floor[k] = 0.0
    moff = m - nh
    pull = np.empty(2 * moff, dtype=np.intp)
    t = 0
    for q in range(m):
        if not on[q]:
            pull[t] = au[q]
            pull[moff + t] = aa[q]
            t += 1
    return ha[:nh].copy(), kt, floor, pull


@njit(cache=True)
def dense_pairs(points: NDArray[np.float64], r2: float) -> NDArray[np.intp]:
    """``close_pairs`` by brute force, as ``[firsts, seconds]``: pairs ``i < j`` in row-major
    order with ``dx * dx + dy * dy <= r2`` (scipy's ``pdist(points, "sqeuclidean")``)."""
    n = points.shape[0]
    cap = n * (n - 1) // 2
    first = np.empty(cap, dtype=np.intp)
    second = np.empty(cap, dtype=np.intp)
    m = 0
    for i in range(n):
        xi = points[i, 0]
        yi = points[i, 1]
        for j in range(i + 1, n):
            dx = xi - points[j, 0]
            dy = yi - points[j, 1]
            if dx * dx + dy * dy <= r2:
                first[m] = i
                second[m] = j
                m += 1
    out = np.empty(2 * m, dtype=np.intp)
    out[:m] = first[:m]
    out[m:] = second[:m]
    return out


@njit(cache=True)
def equal_pairs(a: NDArray[np.intp], b: NDArray[np.intp]) -> bool:
    """Whether two ``(E, 2)`` index arrays of one shape are equal."""
    for e in range(a.shape[0]):
        if a[e, 0] != b[e, 0] or a[e, 1] != b[e, 1]:
            return False
    return True


@njit(cache=True)
def pairs_valid(pairs: NDArray[np.intp], n: int) -> bool:
    """Whether every row of the ``(E, 2)`` index array is two different robots in ``0..n-1``
    (:func:`swarm_env.world.safety.as_index_pairs`' test, without building its message)."""
    for e in range(pairs.shape[0]):
        a = pairs[e, 0]
        b = pairs[e, 1]
        if a < 0 or a >= n or b < 0 or b >= n or a == b:
            return False
    return True
