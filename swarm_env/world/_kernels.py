"""Compiled (numba) parts of the controller's command and of the safety filter.

Contract
--------
Each kernel performs a stretch of :meth:`swarm_env.world.controller.TreeController.command`
or of the safety filter's passes (:func:`swarm_env.world.safety.filter_inplace`) made of real
IEEE operations only -- ``+ - * /``, comparisons, gathers, scatters and sums taken in a fixed
order. The operations whose numpy implementation is dispatched to CPU-specific SIMD code stay in
numpy between the kernels, so that the reference physics computes them as numpy does on every
call: the complex modulus (a scaled ``sqrt`` with a fused multiply-add), ``arctan2``, complex
products (this includes the filter's halving ``v *= 0.5``, a complex-by-real product) and
``add.reduceat`` (pairwise summation).

The bearing sort of :func:`tree_terms` sorts each robot's half-edges by bearing; when two keys of
one robot are equal (or NaN) the order is not the kernel's to choose: it reports ``TIE`` and the
caller passes numpy's ``argsort`` of the keys back in (``given_order``).

Every kernel is compiled with ``cache=True`` (once per machine, then loaded).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "REPULSION",
    "TIE",
    "advance_offsets",
    "attraction_tables",
    "clip_scale",
    "dense_pairs",
    "edge_tables",
    "incidence",
    "mark_violations",
    "pairs_valid",
    "remeasure",
    "scatter_pairs",
    "tree_terms",
    "within_bounds",
]

#: :func:`tree_terms` return value when two half-edges of one centre have equal sort keys.
TIE = 0
#: Bit set in the return value of :func:`tree_terms` when some pair is within ``r_repulsion``.
REPULSION = 2
#: Groups up to this size are sorted by insertion; larger ones with ``np.argsort`` (any correct
#: sort gives the same order, keys being distinct within a group).
_INSERTION_MAX = 16


@njit(cache=True)
def tree_terms(
    dist: NDArray[np.float64],
    theta: NDArray[np.float64],
    key_off: NDArray[np.float64],
    gbounds: NDArray[np.intp],
    prevnext: NDArray[np.intp],
    shift2: NDArray[np.float64],
    kw: NDArray[np.float64],
    twin: NDArray[np.intp],
    kt: NDArray[np.float64],
    floor: NDArray[np.float64],
    use_floor: bool,
    ha: NDArray[np.intp],
    h: int,
    ma: int,
    consts: NDArray[np.float64],
    coef_f: NDArray[np.float64],
    berr: NDArray[np.float64],
    order: NDArray[np.intp],
    keys: NDArray[np.float64],
    frep: NDArray[np.float64],
    given_order: bool,
) -> int:
    """The real-valued middle of a command: bearing sort, spring, tether, attraction, repulsion.

    ``dist`` holds the moduli of the half-edge, attraction and pair offsets (``h``, ``ma`` and
    the rest), ``theta`` the half-edges' bearings. On return: ``dist[:h]`` is ``1 / d``,
    ``dist[h:h+ma]`` the attraction factors, ``coef_f`` the float view of the half-edge
    coefficients (real: spring, imaginary: bearing), ``frep`` the repulsion factors (only if the
    return value has the ``REPULSION`` bit). ``keys`` receives the sort keys ``theta + key_off``
    and ``order`` the half-edges in (centre, bearing) order -- unless ``given_order``, when
    ``order`` is taken as it is. Returns ``TIE``, having changed nothing else, when two keys of
    one centre are equal (or NaN); else ``1 | REPULSION`` if the closest pair is within
    ``r_repulsion``, else ``1``.
    ``consts`` = ``[k_spring, -k_attract * attract_target, k_attract, r_repulsion, rep_gain]``.
    """
    # Sort keys, sorted per group (the groups are the centres' index ranges).
    for i in range(h):
        keys[i] = theta[i] + key_off[i]
    for g in range(0 if given_order else gbounds.size - 1):
        a = gbounds[g]
        b = gbounds[g + 1]
        if b - a <= _INSERTION_MAX:
            for i in range(a, b):
                order[i] = i
            for i in range(a + 1, b):
                j = order[i]
                kj = keys[j]
                m = i - 1
                while m >= a and keys[order[m]] > kj:
                    order[m + 1] = order[m]
                    m -= 1
                order[m + 1] = j
        else:
            sub = np.argsort(keys[a:b])
            for i in range(b - a):
                order[a + i] = a + sub[i]
        for i in range(a + 1, b):
            if not keys[order[i - 1]] < keys[order[i]]:
                return TIE  # equal keys (or NaN): the caller decides the order
    k_spring = consts[0]
    c_att = consts[1]
    k_att = consts[2]
    rep_r = consts[3]
    rep_gain = consts[4]
    for i in range(h):
        dist[i] = 1.0 / dist[i]
    # Bearing errors, in (centre, bearing) order, scattered back to half-edge order.
    for j in range(h):
        e2 = theta[order[prevnext[j]]] + theta[order[prevnext[h + j]]]
        e2 = e2 - theta[order[j]] * 2.0
        e2 = e2 + shift2[j]
        i = order[j]
        berr[i] = (e2 * kw[i]) * dist[i]
    for k in range(h):
        coef_f[2 * k + 1] = berr[twin[k]] + berr[k]
        r = k_spring - kt[k] * dist[k]
        if use_floor:
            f = floor[k]
            if not (r >= f or r != r):  # np.maximum(r, f), NaN-propagating
                r = f
        coef_f[2 * k] = r
    if use_floor:
        for q in range(ha.size):
            k = ha[q]
            fa = dist[k] * c_att + k_att
            if not (fa >= 0.0 or fa != fa):
                fa = 0.0
            coef_f[2 * k] += fa
    for i in range(h, h + ma):
        f = c_att / dist[i]
        f = f + k_att
        if not (f >= 0.0 or f != f):
            f = 0.0
        dist[i] = f
    c = dist.size - h - ma
    if c == 0:
        return 1
    # The closest pair, NaN-propagating like ndarray.min.
    dmin = np.inf
    for i in range(h + ma, h + ma + c):
        d = dist[i]
        if d != d:
            return 1
        if d < dmin:
            dmin = d
    if not dmin < rep_r:
        return 1
    for j in range(c):
        d = dist[h + ma + j]
        f = rep_r - d
        if not (f >= 0.0 or f != f):
            f = 0.0
        f = f * rep_gain
        f = f / d
        frep[j] = f
    return 1 | REPULSION


@njit(cache=True)
def clip_scale(sp: NDArray[np.float64], vmax: float) -> float:
    """``vmax / max(sp, vmax)`` in place; returns ``sp.max()`` (NaN if any, 0 if empty)."""
    top = 0.0
    if sp.size:
        top = sp[0]
    for i in range(sp.size):
        s = sp[i]
        if s != s or (top == top and s > top):
            top = s
        if not (s >= vmax or s != s):
            s = vmax
        sp[i] = vmax / s
    return top


@njit(cache=True)
def scatter_pairs(
    out_f: NDArray[np.float64], pcat: NDArray[np.intp], dz_f: NDArray[np.float64]
) -> None:
    """Add ``+dz`` to each pair's first robot and ``-dz`` to its second, summed per robot in
    pair order (first robots, then second robots) before being added to ``out``: the order of
    ``np.bincount`` over ``[dz, -dz]``."""
    c = pcat.size // 2
    bins = np.zeros(out_f.size)
    for j in range(c):
        r = pcat[j]
        bins[2 * r] += dz_f[2 * j]
        bins[2 * r + 1] += dz_f[2 * j + 1]
    for j in range(c):
        r = pcat[c + j]
        bins[2 * r] += -dz_f[2 * j]
        bins[2 * r + 1] += -dz_f[2 * j + 1]
    for i in range(out_f.size):
        out_f[i] += bins[i]


@njit(cache=True)
def incidence(
    lo: NDArray[np.intp], hi: NDArray[np.intp], n: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """CSR robot -> constraints: constraint ids touching robot ``i`` are
    ``items[start[i]:start[i + 1]]``."""
    start = np.zeros(n + 1, dtype=np.intp)
    for j in range(lo.size):
        start[lo[j] + 1] += 1
        start[hi[j] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:n].copy()
    items = np.empty(2 * lo.size, dtype=np.intp)
    for j in range(lo.size):
        items[fill[lo[j]]] = j
        fill[lo[j]] += 1
        items[fill[hi[j]]] = j
        fill[hi[j]] += 1
    return start, items


@njit(cache=True)
def mark_violations(
    lengths: NDArray[np.float64],
    sign: NDArray[np.float64],
    bound: NDArray[np.float64],
    lo: NDArray[np.intp],
    hi: NDArray[np.intp],
    cand: NDArray[np.intp],
    mark: NDArray[np.bool_],
    slowed: NDArray[np.bool_],
    idx: NDArray[np.intp],
    prev: int,
) -> int:
    """One pass of the safety filter's test: mark both ends of every violated constraint.

    Constraint ``j`` (an edge or a guarded pair, ends ``lo[j]``, ``hi[j]``) is violated when
    ``not (lengths[j] * sign[j] >= bound[j])`` (see :func:`swarm_env.world.safety.filter_inplace`).
    Only the candidates ``cand`` are tested: every constraint if it is the first pass, else those
    re-measured in the last one (no other can violate: its ends were not marked, so it was not
    violated, and they did not move). Clears the ``prev`` marks listed in ``idx``, then writes
    ``mark``, ors it into ``slowed``, lists the marked robots in ``idx`` in increasing order
    (the order of a boolean-mask selection: numpy's complex product in the caller's
    ``v[idx] *= 0.5`` can depend on an element's position for subnormal inputs) and returns
    how many there are (0: nothing violates).
    """
    for q in range(prev):
        mark[idx[q]] = False
    cnt = 0
    for q in range(cand.size):
        j = cand[q]
        if not lengths[j] * sign[j] >= bound[j]:
            for r in (lo[j], hi[j]):
                if not mark[r]:
                    mark[r] = True
                    slowed[r] = True
                    idx[cnt] = r
                    cnt += 1
    if cnt > _INSERTION_MAX:
        idx[:cnt] = np.sort(idx[:cnt])
    else:
        for i in range(1, cnt):
            r = idx[i]
            m = i - 1
            while m >= 0 and idx[m] > r:
                idx[m + 1] = idx[m]
                m -= 1
            idx[m + 1] = r
    return cnt


@njit(cache=True)
def remeasure(
    z: NDArray[np.complex128],
    v: NDArray[np.complex128],
    dt: float,
    new: NDArray[np.complex128],
    moved: NDArray[np.intp],
    lo: NDArray[np.intp],
    hi: NDArray[np.intp],
    start: NDArray[np.intp],
    items: NDArray[np.intp],
    stamp: NDArray[np.intp],
    pass_id: int,
    kbuf: NDArray[np.intp],
    dbuf: NDArray[np.complex128],
) -> int:
    """Re-integrate the ``moved`` robots (``z + v * dt`` per component, as ``advance``) and
    write the offsets ``new[lo[j]] - new[hi[j]]`` of the constraints touching them (each once:
    ``stamp`` marks those listed in pass ``pass_id``) into ``dbuf``, their ids into ``kbuf``;
    returns how many. Their moduli are numpy's to take.
    """
    zf = z.view(np.float64)
    vf = v.view(np.float64)
    nf = new.view(np.float64)
    for q in range(moved.size):
        i = moved[q]
        nf[2 * i] = zf[2 * i] + vf[2 * i] * dt
        nf[2 * i + 1] = zf[2 * i + 1] + vf[2 * i + 1] * dt
    m = 0
    for q in range(moved.size):
        i = moved[q]
        for t in range(start[i], start[i + 1]):
            j = items[t]
            if stamp[j] != pass_id:
                stamp[j] = pass_id
                a = new[lo[j]]
                b = new[hi[j]]
                kbuf[m] = j
                dbuf[m] = complex(a.real - b.real, a.imag - b.imag)
                m += 1
    return m


@njit(cache=True)
def edge_tables(key: NDArray[np.int64], n: int, kw_value: float) -> tuple:  # type: ignore[type-arg]
    """The fields of :class:`swarm_env.world.controller.EdgeTables`, in order, from the sorted
    half-edge keys (numpy sorts them: numba's sort is several times slower).

    Integer work plus constant assignments (``key_off = 8.0 * c`` is exact). The twin of
    ``(c -> q)`` is ``(q -> c)``: the half-edges into ``q``, in index order, have increasing
    centres, as ``q``'s own group. Around each centre the previous and next half-edge in
    (centre, bearing) order are cyclic within its index range; ``shift2`` unwraps twice the
    bisector at the range's ends (``-2 pi`` first, ``+2 pi`` last, 0 for a single half-edge) and
    ``kw`` is ``kw_value`` except 0 on a leaf's single half-edge.
    """
    h = key.size
    dup = -1
    for i in range(1, h):
        if key[i] == key[i - 1]:
            dup = key[i]
            break
    hc = np.empty(h, dtype=np.intp)
    hq = np.empty(h, dtype=np.intp)
    hcat = np.empty(2 * h, dtype=np.intp)
    key_off = np.empty(h)
    c = 0
    for i in range(h):
        while key[i] >= (c + 1) * n:  # keys ascend: the centre only ever steps up (no division)
            c += 1
        hc[i] = c
        hq[i] = key[i] - c * n
        hcat[i] = hq[i]
        hcat[h + i] = c
        key_off[i] = c * 8.0
    twin = np.empty(0, dtype=np.intp)
    pn = np.empty(0, dtype=np.intp)
    shift2 = np.empty(0)
    kw = np.empty(0)
    if dup >= 0 or h == 0:
        return dup, key, hc, hcat, twin, pn, shift2, kw, key_off, np.zeros(1, dtype=np.intp)
    bounds = np.empty(h + 1, dtype=np.intp)
    ng = 0
    for i in range(h):
        if i == 0 or hc[i] != hc[i - 1]:
            bounds[ng] = i
            ng += 1
    bounds[ng] = h
    gbounds = bounds[: ng + 1].copy()
    # Twins: the half-edges into q, in index order, have increasing centres, as q's own group.
    cursor = np.zeros(n, dtype=np.intp)
    for g in range(ng):
        cursor[hc[gbounds[g]]] = gbounds[g]
    twin = np.empty(h, dtype=np.intp)
    for k in range(h):
        q = hq[k]
        twin[k] = cursor[q]
        cursor[q] += 1
    pn = np.empty(2 * h, dtype=np.intp)
    shift2 = np.zeros(h)
    kw = np.empty(h)
    for i in range(h):
        pn[i] = i - 1
        pn[h + i] = i + 1
        kw[i] = kw_value
    two_pi = 2 * np.pi
    for g in range(ng):
        a = gbounds[g]
        b = gbounds[g + 1] - 1
        pn[a] = b
        pn[h + b] = a
        shift2[b] = two_pi
        shift2[a] -= two_pi
        if a == b:
            kw[a] = 0.0
    return dup, key, hc, hcat, twin, pn, shift2, kw, key_off, gbounds


@njit(cache=True)
def attraction_tables(
    au: NDArray[np.intp],
    aa: NDArray[np.intp],
    hkey: NDArray[np.int64],
    twin: NDArray[np.intp],
    n: int,
    k_mission: float,
    k_transfer: float,
) -> tuple:  # type: ignore[type-arg]
    """The controller's attraction tables (see ``TreeController._attraction_tables``).

    Returns ``(ha, kt, floor, au_off, acat)``: the half-edges ``robot -> anchor`` of the pairs
    that are tree edges (in pair order), the per-half-edge spring gains and floors (tethers on
    those and their twins), and the other pairs' robots and ``[anchors, robots]``.
    """
    h = hkey.size
    m = au.size
    ha = np.empty(m, dtype=np.intp)
    on = np.zeros(m, dtype=np.bool_)
    nh = 0
    if h:
        for q in range(m):
            key = au[q] * n + aa[q]
            k = np.searchsorted(hkey, key)
            if k < h and hkey[k] == key:
                ha[nh] = k
                nh += 1
                on[q] = True
    ha = ha[:nh].copy()
    kt = np.full(h, k_mission)
    floor = np.full(h, -np.inf)
    for q in range(nh):
        for k in (ha[q], twin[ha[q]]):
            kt[k] = k_transfer
            floor[k] = 0.0
    moff = m - nh
    au_off = np.empty(moff, dtype=np.intp)
    acat = np.empty(2 * moff, dtype=np.intp)
    t = 0
    for q in range(m):
        if not on[q]:
            au_off[t] = au[q]
            acat[t] = aa[q]
            acat[moff + t] = au[q]
            t += 1
    return ha, kt, floor, au_off, acat


@njit(cache=True)
def advance_offsets(
    z: NDArray[np.complex128],
    v: NDArray[np.complex128],
    dt: float,
    new: NDArray[np.complex128],
    joined: NDArray[np.intp],
    offsets: NDArray[np.complex128],
) -> None:
    """``new = z + v * dt`` per component (as ``advance``), then the constraint offsets
    ``new[lo[j]] - new[hi[j]]`` for ``joined = [lo, hi]`` (as ``pair_lengths`` before its
    modulus, which is numpy's to take)."""
    zf = z.view(np.float64)
    vf = v.view(np.float64)
    nf = new.view(np.float64)
    for i in range(nf.size):
        nf[i] = zf[i] + vf[i] * dt
    ec = offsets.size
    for j in range(ec):
        a = new[joined[j]]
        b = new[joined[ec + j]]
        offsets[j] = complex(a.real - b.real, a.imag - b.imag)


@njit(cache=True)
def within_bounds(lengths: NDArray[np.float64], e: int, R: float, r_min: float) -> bool:
    """The filter's quick test, as numpy evaluates it: ``not (min(pairs) < r_min)`` and
    ``max(edges) <= R``, where a NaN makes the minimum or the maximum NaN."""
    c = lengths.size - e
    if c:
        lo = np.inf
        for j in range(e, e + c):
            d = lengths[j]
            if d != d:
                lo = d
                break
            if d < lo:
                lo = d
        if lo < r_min:
            return False
    if e:
        hi = -np.inf
        for j in range(e):
            d = lengths[j]
            if d != d:
                return False
            if d > hi:
                hi = d
        if not hi <= R:
            return False
    return True


@njit(cache=True)
def dense_pairs(points: NDArray[np.float64], r2: float) -> NDArray[np.intp]:
    """``close_pairs`` by brute force, as ``[firsts, seconds]``: pairs ``i < j`` in row-major
    order with ``dx * dx + dy * dy <= r2`` -- scipy's ``pdist(points, "sqeuclidean")``, whose
    squared distances are these very operations (tested bit for bit)."""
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
def pairs_valid(pairs: NDArray[np.intp], n: int) -> bool:
    """Whether every row of the ``(E, 2)`` index array is two different robots in ``0..n-1``
    (:func:`swarm_env.world.safety.as_index_pairs`' test, without building its message)."""
    for e in range(pairs.shape[0]):
        a = pairs[e, 0]
        b = pairs[e, 1]
        if a < 0 or a >= n or b < 0 or b >= n or a == b:
            return False
    return True
